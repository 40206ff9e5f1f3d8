//! The soak, short: `plumb soak` runs the default pipeline for 24 s and samples it from outside
//! every 2 s. What it asserts is growth that cannot happen in a healthy run: open file
//! descriptors and shared-memory segments (every port and segment is made at start). Memory is
//! only reported here; the 30-minute figures are in BENCHMARKS.md.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::time::Duration;
use util::*;

#[test]
fn a_short_soak_shows_no_descriptor_or_shared_memory_growth() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("soak");
    let (status, out, err) = run_to_end(
        sb.command()
            .arg("soak")
            .arg(repo().join("pipeline.toml"))
            .args(["--seconds", "24", "--every", "2", "--fps", "10", "--out"])
            .arg(sb.out()),
        Duration::from_secs(180),
    );
    let log = std::fs::read_to_string(sb.out().join("run.log")).unwrap_or_default();
    assert!(status.success(), "{out}\n{err}\n{log}");
    assert!(out.contains("shared memory:") && out.contains("private MiB/h"), "{out}");
    // Every process was sampled through the run.
    let csv = std::fs::read_to_string(sb.out().join("soak_processes.csv")).unwrap();
    for node in ["launcher", "camera-left", "camera-right", "attitude", "axis-left", "axis-right", "fusion", "publish"]
    {
        let n = csv.lines().filter(|l| l.split(',').nth(1) == Some(node)).count();
        assert!(n >= 8, "{node} sampled {n} times:\n{csv}");
    }
    let run = std::fs::read_to_string(sb.out().join("soak_run.csv")).unwrap();
    let last: Vec<&str> = run.lines().last().unwrap().split(',').collect();
    assert!(last[4].parse::<u64>().unwrap() >= 150, "measurements: {run}");
    assert!(last[1].parse::<u64>().unwrap() > 0, "no shared memory seen: {run}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}
