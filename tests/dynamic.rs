//! A vessel that moves: record a rolling scene with its attitude as raw TSS1 sentences (some
//! garbled), replay it, and measure within 0.02° with the attitude aligned in time, where a
//! "latest sample" fusion is worse.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::time::Duration;
use util::*;

#[test]
fn rolling_vessel_through_tss1_sentences_with_garbage() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("dyn");
    let ds =
        sim_record(&sb, "ds", &repo().join("scenes/full_swell.toml"), &["--seconds", "1.5", "--attitude-log", "tss1"]);
    // Garble every 7th sentence and add lines that are not sentences at all.
    let log = std::fs::read_to_string(ds.join("attitude.log")).unwrap();
    let mut garbled = String::new();
    for (i, line) in log.lines().enumerate() {
        if i % 7 == 3 {
            let (t, s) = line.split_once('\t').unwrap();
            garbled.push_str(&format!("{t}\t{}\n", &s[..s.len() / 2]));
            garbled.push_str("not a line at all\n");
        } else {
            garbled.push_str(line);
            garbled.push('\n');
        }
    }
    std::fs::write(ds.join("attitude.log"), garbled).unwrap();

    let (status, _, err) =
        run_to_end(sb.command().arg("replay").arg(&ds).arg("--out").arg(sb.out()), Duration::from_secs(120));
    assert!(status.success(), "{err}");
    assert!(err.contains("skipping"), "garbled sentences are reported: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert_eq!(lines.len(), 15);
    assert!(
        lines.iter().all(|l| l["status"] == "ok"),
        "{:?}",
        lines.iter().map(|l| l["status"].clone()).collect::<Vec<_>>()
    );
    let summary: serde_json::Value = read_summary(&sb.out());
    let aligned = summary["error"]["verticality_deg"]["max_abs"].as_f64().unwrap();
    let latest = summary["error"]["latest_sample.verticality_deg"]["max_abs"].as_f64().unwrap();
    assert!(aligned <= 0.02, "aligned in time: max {aligned}°");
    assert!(
        latest > 2.0 * aligned,
        "the latest-sample comparison ({latest}°) shows what alignment is worth ({aligned}°)"
    );
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}
