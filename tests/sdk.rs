//! The integrator's way in, end to end: the two examples under `examples/`, built on
//! `plumb-sdk`, run as exec nodes inside the default pipeline. The source replaces plumb's
//! attitude node (a level vessel, as the scene's); the sink writes every measurement as CSV.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::time::Duration;
use util::*;

fn example(name: &str) -> String {
    let path = plumb().parent().unwrap().join("examples").join(name);
    assert!(path.is_file(), "{} is built by `cargo test` (examples/)", path.display());
    path.display().to_string()
}

#[test]
fn an_exec_source_and_sink_join_the_pipeline() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("sdk");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(repo().join("pipeline.toml")).unwrap()).unwrap();
    // At 5 Hz rather than the default 10, so that a slow or shared host keeps the camera rate:
    // this test is about the integrator's nodes, not the camera rate.
    t["pipeline"]["frame_rate_hz"] = toml::Value::from(5.0);
    let nodes = t.get_mut("node").and_then(|n| n.as_array_mut()).unwrap();
    let before = nodes.len();
    nodes.retain(|n| n["kind"].as_str() != Some("attitude"));
    assert_eq!(nodes.len(), before - 1);
    nodes.push(exec_node("my-attitude", &example("attitude_source"), &[], &["plumb/attitude"]));
    nodes.push(exec_node("my-sink", &example("measurement_sink"), &["plumb/measurement"], &[]));
    let path = sb.dir.path().join("pipeline.toml");
    std::fs::write(&path, toml::to_string(&t).unwrap()).unwrap();

    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", "6", "--no-rerun", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{err}");
    assert!(err.contains("my-attitude: stopped after"), "the source stopped cleanly: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert!(lines.len() >= 15, "{} measurements", lines.len());
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    let statuses: Vec<(u64, String)> =
        lines.iter().map(|l| (l["seq"].as_u64().unwrap(), l["status"].as_str().unwrap().to_string())).collect();
    assert!(ok * 10 >= lines.len() * 9, "{ok} of {} ok: {statuses:?}", lines.len());
    let summary: serde_json::Value = read_summary(&sb.out());
    let vert = summary["error"]["verticality_deg"]["max_abs"].as_f64().unwrap();
    assert!(vert < 0.01, "with the source's level vessel: {vert}°");
    // The sink saw what publish wrote, line for line.
    let csv = std::fs::read_to_string(sb.out().join("my-sink.csv")).unwrap();
    let seqs: Vec<u64> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    let written: Vec<u64> = lines.iter().map(|l| l["seq"].as_u64().unwrap()).collect();
    assert_eq!(seqs, written, "{csv}");
    assert!(csv.lines().skip(1).take(3).any(|l| l.contains(",ok,")), "{csv}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}
