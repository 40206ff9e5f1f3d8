//! End to end: `plumb run` on the default pipeline starts the seven node processes, moves
//! frames through iceoryx2 shared memory, and publishes verticality within 0.1° of the truth.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::process::Stdio;
use std::time::Duration;
use util::*;

const FIELDS: [&str; 14] = [
    "t_ns",
    "seq",
    "verticality_deg",
    "roll_deg",
    "pitch_deg",
    "inclination_deg",
    "azimuth_deg",
    "axis_global",
    "axis_hull",
    "sigma_deg",
    "status",
    "cameras",
    "latency_us",
    "t_ns",
];

#[test]
fn default_pipeline_runs_seven_processes_and_measures_the_tilt() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("e2e");
    let mut child = sb
        .command()
        .arg("run")
        .arg(repo().join("pipeline.toml"))
        .args(["--seconds", "10", "--out"])
        .arg(sb.out())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut most_nodes = 0;
    let mut kinds = std::collections::BTreeSet::new();
    let started = std::time::Instant::now();
    let mut live: Option<serde_json::Value> = None;
    let status = wait_with(&mut child, Duration::from_secs(120), |c| {
        let nodes: Vec<_> = children_of(c.id()).into_iter().filter(|(_, cmd)| cmd.contains(" node ")).collect();
        most_nodes = most_nodes.max(nodes.len());
        // `plumb status` while the run is going: the live graph.
        if live.is_none() && nodes.len() >= 7 && started.elapsed() > Duration::from_secs(5) {
            let out = sb.command().args(["status", "--json"]).arg(repo().join("pipeline.toml")).output().unwrap();
            assert!(out.status.success(), "plumb status: {}", String::from_utf8_lossy(&out.stderr));
            live = Some(serde_json::from_slice(&out.stdout).unwrap());
        }
        for (_, cmd) in nodes {
            if let Some(name) = cmd.split(" --name ").nth(1).and_then(|s| s.split_whitespace().next()) {
                kinds.insert(name.to_string());
            }
        }
    });
    let stdout = std::io::read_to_string(child.stdout.take().unwrap()).unwrap();
    assert!(status.success(), "plumb run failed: {status}\n{stdout}");
    assert!(most_nodes >= 7, "saw at most {most_nodes} node processes: {kinds:?}");
    for n in ["camera-left", "camera-right", "attitude", "axis-left", "axis-right", "fusion", "publish"] {
        assert!(kinds.contains(n), "no {n} process among {kinds:?}");
    }

    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert!(lines.len() >= 50, "only {} measurements", lines.len());
    let summary: serde_json::Value = read_summary(&sb.out());
    let truth = summary["truth"]["verticality_deg"].as_f64().expect("the simulator's truth in summary.json");
    assert!((truth - 89.5).abs() < 1e-9, "truth {truth}");
    let mut ok = 0;
    let mut last_t = i64::MIN;
    for l in &lines {
        for f in FIELDS {
            assert!(l.get(f).is_some(), "field {f} missing in {l}");
        }
        let t = l["t_ns"].as_i64().unwrap();
        assert!(t > last_t, "measurements out of time order");
        last_t = t;
        for cam in ["left", "right"] {
            assert!(l["cameras"][cam]["inliers"].is_u64(), "{l}");
        }
        assert!(l["latency_us"]["total"].as_f64().unwrap() > 0.0);
        if l["status"] == "ok" {
            ok += 1;
            let v = l["verticality_deg"].as_f64().unwrap();
            assert!((v - truth).abs() < 0.1, "verticality {v} vs truth {truth}");
            assert!((l["inclination_deg"].as_f64().unwrap() - 0.5).abs() < 0.1);
        }
    }
    assert!(ok >= 50, "only {ok} ok measurements");
    let max_err = summary["error"]["verticality_deg"]["max_abs"].as_f64().unwrap();
    assert!(max_err < 0.1, "max verticality error {max_err}");
    assert!(stdout.contains("verticality"), "no human lines on stdout:\n{stdout}");
    assert!(stdout.contains("summary:"), "no final summary:\n{stdout}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());

    // The live graph: every node alive with its rate, every service of the graph.
    let live = live.expect("plumb status ran during the run");
    let nodes = live["nodes"].as_array().unwrap();
    for n in ["camera-left", "camera-right", "attitude", "axis-left", "axis-right", "fusion", "publish"] {
        let node = nodes.iter().find(|x| x["name"] == n).unwrap_or_else(|| panic!("{n} not in {live}"));
        assert_eq!(node["alive"], true, "{node}");
    }
    let rate = |n: &str| nodes.iter().find(|x| x["name"] == n).and_then(|x| x["rate_hz"].as_f64()).unwrap_or(0.0);
    assert!(rate("camera-left") > 0.0 && rate("fusion") > 0.0 && rate("attitude") > 0.0, "{live}");
    let services: Vec<&str> =
        live["services"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    for s in ["plumb/left/frames", "plumb/right/axis", "plumb/attitude", "plumb/measurement"] {
        assert!(services.contains(&s), "{s} not in {services:?}");
    }

    // One Rerun recording across the processes, with what operators look at.
    for n in ["camera-left", "camera-right", "attitude", "axis-left", "axis-right", "fusion", "publish"] {
        let f = sb.out().join("rerun").join(format!("{n}.rrd"));
        assert!(f.metadata().map(|m| m.len() > 0).unwrap_or(false), "no recording {}", f.display());
    }
    let out = sb.command().args(["report", "--json"]).arg(sb.out()).output().unwrap();
    assert!(out.status.success(), "plumb report: {}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["rerun"]["recording_ids"].as_array().unwrap().len(), 1, "{}", report["rerun"]);
    let archetypes: std::collections::BTreeSet<&str> = report["rerun"]["files"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|f| f["archetypes"].as_array().unwrap().iter().map(|a| a.as_str().unwrap()))
        .collect();
    for a in ["Image", "LineStrips2D", "Points2D", "Arrows3D", "Pinhole", "Scalars", "TextLog", "Transform3D"] {
        assert!(archetypes.contains(format!("rerun.archetypes.{a}").as_str()), "no {a} in {archetypes:?}");
    }
    assert!(report["rerun"]["files"].as_array().unwrap().iter().any(|f| f["blueprint"] == true));
    let total = &report["latency_us"]["total"];
    assert!(total["p99_us"].as_f64().unwrap() >= total["p50_us"].as_f64().unwrap());
    assert_eq!(total["count"].as_u64().unwrap(), lines.len() as u64);
    let human = sb.command().arg("report").arg(sb.out()).output().unwrap();
    let text = String::from_utf8_lossy(&human.stdout);
    assert!(human.status.success() && text.contains("p99") && text.contains("axis:left"), "{text}");
    assert!(sb.out().join("latency_cdf.png").is_file());
    let summary: serde_json::Value = read_summary(&sb.out());
    assert!(summary["report"]["latency_us"]["total"]["p99_us"].is_number(), "the table is in summary.json");
}
