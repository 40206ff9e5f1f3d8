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

/// `plumb eval`'s largest verticality error on the first `frames` frames of `scene` (the same
/// renderer and noise seeds as `plumb sim record`).
fn eval_max_deg(sb: &Sandbox, scene: &str, frames: &str, extra: &[&str]) -> f64 {
    let out = sb
        .command()
        .arg("eval")
        .arg(repo().join("scenes").join(scene))
        .args(["--frames", frames, "--json"])
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success());
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eval[0]["plumb"]["max_abs_verticality_deg"].as_f64().unwrap()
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
    let eval_max = eval_max_deg(&sb, "full_gripper.toml", "15", &[]);
    assert!((eval_max - max_v).abs() < 1e-9, "replay {max_v} vs eval {eval_max}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn a_4_2_0_recording_is_its_jpeg_files_flagged_and_measured_as_eval_measures_it() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("replay420");
    let ds = record(&sb, "hard_cluttered_420.toml", "0.6");
    // The frames are the JPEG files the simulated camera coded, 4:2:0 in their headers.
    let frames: Vec<_> = std::fs::read_dir(ds.join("frames")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(frames.len(), 12);
    for f in &frames {
        assert_eq!(f.extension().unwrap(), "jpg", "{f:?}");
        let bytes = std::fs::read(f).unwrap();
        assert_eq!(plumb_camera::jpeg_chroma_subsampled(&bytes), Some(true), "{f:?}");
    }
    let (status, err) = replay(&sb, &ds);
    assert!(status.success(), "replay failed: {status}\n{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert_eq!(lines.len(), 6, "one line per frame pair");
    assert!(lines.iter().all(|l| l["status"] == "ok"), "{lines:?}");
    let max_v = read_summary(&sb.out())["error"]["verticality_deg"]["max_abs"].as_f64().unwrap();
    // The camera node flagged the files' chroma as eval flags the simulator's: the same figures
    // (unflagged, the extractor weighs the hue in full and the figures differ).
    let eval_max = eval_max_deg(&sb, "hard_cluttered_420.toml", "6", &["--no-baseline"]);
    assert!((eval_max - max_v).abs() < 1e-9, "replay {max_v} vs eval {eval_max}");
    assert!(max_v <= 0.01, "max verticality error {max_v}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn the_recorded_rig_states_the_cameras_tone_curve_and_the_replay_fits_through_it() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("replaygamma");
    let ds = record(&sb, "hard_bands_jpeg.toml", "0.4");
    let rig = std::fs::read_to_string(ds.join("rig.toml")).unwrap();
    assert_eq!(rig.matches("gamma = 2.2\n").count(), 2, "each camera's tone curve: {rig}");
    let max_of = |out: &std::path::Path| {
        let (status, _, err) =
            run_to_end(sb.command().arg("replay").arg(&ds).arg("--out").arg(out), Duration::from_secs(120));
        assert!(status.success(), "replay failed: {status}\n{err}");
        let lines = read_jsonl(&out.join("measurements.jsonl"));
        assert_eq!(lines.len(), 4, "one line per frame pair");
        assert!(lines.iter().all(|l| l["status"] == "ok"), "{lines:?}");
        read_summary(out)["error"]["verticality_deg"]["max_abs"].as_f64().unwrap()
    };
    // The axis nodes take the rig's curve and fit through it, as `plumb eval` does by default.
    let fitted = max_of(&sb.dir.path().join("fitted"));
    let eval_fitted = eval_max_deg(&sb, "hard_bands_jpeg.toml", "4", &["--no-baseline"]);
    assert!((fitted - eval_fitted).abs() < 1e-9, "replay {fitted} vs eval {eval_fitted}");
    // A rig that states no curve: the camera taken as linear, the area method alone.
    std::fs::write(ds.join("rig.toml"), rig.replace("gamma = 2.2\n", "")).unwrap();
    let linear = max_of(&sb.dir.path().join("linear"));
    let eval_linear = eval_max_deg(&sb, "hard_bands_jpeg.toml", "4", &["--no-baseline", "--gamma", "1"]);
    assert!((linear - eval_linear).abs() < 1e-9, "replay {linear} vs eval {eval_linear}");
    assert!((fitted - linear).abs() > 1e-4, "the tone curve moved nothing: {fitted} vs {linear}");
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

/// The bad inputs a dataset can hold, in one replay: a cut PNG, a frame of the wrong size, an
/// attitude row of NaN and one whose clock jumped back. Each is named or flagged; every other
/// measurement is intact. A rig whose R is not a rotation is refused with one line.
#[test]
fn bad_inputs_are_named_or_flagged_and_nothing_else_is_lost() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("badinputs");
    let ds = record(&sb, "full_clean.toml", "0.8");
    let cut = std::fs::read(ds.join("frames/left_000001.png")).unwrap();
    std::fs::write(ds.join("frames/left_000001.png"), &cut[..cut.len() / 2]).unwrap();
    image::GrayImage::new(640, 480).save(ds.join("frames/right_000003.png")).unwrap();
    let attitude = ds.join("attitude.csv");
    let mut rows = std::fs::read_to_string(&attitude).unwrap();
    let first_t: i64 = rows.lines().nth(1).unwrap().split(',').next().unwrap().parse().unwrap();
    rows.push_str(&format!("{},NaN,0.0,0.0\n{},30.0,-30.0,0.0\n", first_t + 1, first_t - 10_000_000_000));
    std::fs::write(&attitude, rows).unwrap();
    let (status, err) = replay(&sb, &ds);
    assert!(status.success(), "{err}");
    assert!(err.contains("left_000001.png") && err.contains("right_000003.png"), "the bad files are named: {err}");
    assert!(err.contains("attitude.csv") && err.contains("finite"), "the NaN row is named: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert_eq!(lines.len(), 8, "one line per pair");
    assert_eq!(lines[1]["status"], "bad_frame:left");
    assert_eq!(lines[3]["status"], "bad_frame:right");
    assert!(err.contains("640"), "the wrong size is said: {err}");
    for (i, l) in lines.iter().enumerate().filter(|(i, _)| ![1, 3].contains(i)) {
        assert_eq!(l["status"], "ok", "line {i}: {l}");
        assert!((l["verticality_deg"].as_f64().unwrap() - 89.5).abs() < 0.01, "line {i}: {l}");
    }
    // A rig whose rotation is not one: refused before anything starts, naming the camera.
    let rig = ds.join("rig.toml");
    let text = std::fs::read_to_string(&rig).unwrap();
    let bent = text.replacen("R_hull_cam = [", "R_hull_cam = [1.5, ", 1);
    let bent = {
        // Keep nine numbers: drop the first original one.
        let (head, tail) = bent.split_once("R_hull_cam = [1.5, ").unwrap();
        let (_, rest) = tail.split_once(',').unwrap();
        format!("{head}R_hull_cam = [1.5,{rest}")
    };
    std::fs::write(&rig, bent).unwrap();
    let (status, err) = replay(&sb, &ds);
    assert!(!status.success());
    assert!(err.contains("rig.toml") && err.contains("rotation"), "{err}");
    assert_eq!(err.lines().filter(|l| l.starts_with("plumb:")).count(), 1, "{err}");
}
