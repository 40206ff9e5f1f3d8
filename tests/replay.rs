//! Record and replay: `plumb sim record` writes a dataset; `plumb replay` runs the node graph over
//! it, measures every frame pair (no frame dropped), exits 0 after the last, and reproduces the
//! figures of `plumb eval` on the same frames. A broken frame becomes a flagged line.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::time::Duration;
use util::*;

fn record(sb: &Sandbox, scene: &str, seconds: &str) -> std::path::PathBuf {
    sim_record(sb, "ds", &repo().join("scenes").join(scene), &["--seconds", seconds, "--rate", "10"])
}

fn replay(sb: &Sandbox, ds: &std::path::Path) -> (std::process::ExitStatus, String) {
    let (status, _, err) =
        run_to_end(sb.command().arg("replay").arg(ds).arg("--out").arg(sb.out()), Duration::from_secs(120));
    (status, err)
}

#[test]
fn replay_measures_every_pair_and_matches_eval() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("replay");
    let ds = record(&sb, "full_gripper.toml", "1.5");
    let (status, err) = replay(&sb, &ds);
    assert!(status.success(), "replay failed: {status}\n{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert_eq!(lines.len(), 15, "one line per frame pair");
    assert!(lines.iter().all(|l| l["status"] == "ok"), "{lines:?}");
    let summary: serde_json::Value = read_summary(&sb.out());
    let max_v = summary["error"]["verticality_deg"]["max_abs"].as_f64().unwrap();
    assert!(max_v <= 0.01, "max verticality error {max_v}");
    assert_eq!(summary["frames"]["left"]["dropped"], 0);

    // The same frames through `plumb eval` (same renderer, same noise seeds) give the same figures.
    let out = sb
        .command()
        .arg("eval")
        .arg(repo().join("scenes/full_gripper.toml"))
        .args(["--frames", "15", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let eval_max = eval[0]["plumb"]["max_abs_verticality_deg"].as_f64().unwrap();
    assert!((eval_max - max_v).abs() < 1e-9, "replay {max_v} vs eval {eval_max}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn a_broken_frame_is_a_flagged_line_and_nothing_else_is_lost() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("broken");
    let ds = record(&sb, "full_clean.toml", "0.5");
    std::fs::write(ds.join("frames/left_000002.png"), b"not a png").unwrap();
    let (status, err) = replay(&sb, &ds);
    assert!(status.success(), "{err}");
    assert!(err.contains("left_000002.png"), "the bad file is named: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert_eq!(lines.len(), 5);
    assert_eq!(lines[2]["status"], "bad_frame:left");
    assert!(lines[2]["cameras"]["left"]["detail"].as_str().is_some_and(|d| d.contains("bad")), "{}", lines[2]);
    assert!(lines[2]["verticality_deg"].is_null());
    assert_eq!(lines.iter().filter(|l| l["status"] == "ok").count(), 4);
}

#[test]
fn a_dataset_with_a_bad_header_is_refused_with_one_line() {
    let sb = Sandbox::new("badcsv");
    let ds = record(&sb, "full_clean.toml", "0.2");
    std::fs::write(ds.join("frames.csv"), "t_ns,file\n1,frames/left_000000.png\n").unwrap();
    let (status, err) = replay(&sb, &ds);
    assert!(!status.success());
    assert!(err.contains("frames.csv") && err.contains("no column \"camera\""), "{err}");
}
