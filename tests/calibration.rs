//! The calibration workflow as a user runs it, on simulated views with a known truth: chessboards
//! → `calib intrinsics`, surveyed ArUco targets (or picked pixel centres) → `calib extrinsics`,
//! `calib rig`, then `plumb replay --rig` measuring within 0.02° of the truth. Bad input is
//! named and skipped, or refused with the reason.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::path::Path;
use std::time::Duration;
use util::*;

/// A 1920×1200 lens with strong radial and some tangential distortion.
const LENS: &str = "width = 1920\nheight = 1200\nfx = 1710.0\nfy = 1705.5\ncx = 968.4\ncy = 590.2\ndist = [-0.21, 0.09, 0.0008, -0.0005, -0.015]\n";

fn plumb_ok(sb: &Sandbox, args: &[&dyn AsRef<std::ffi::OsStr>]) -> std::process::Output {
    let out = sb.command().args(args.iter().map(|a| a.as_ref())).output().unwrap();
    assert!(out.status.success(), "plumb failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn intrinsics_json(sb: &Sandbox, images: &Path, out: &Path) -> std::process::Output {
    sb.command()
        .args(["calib", "intrinsics", "--board", "11x8", "--square-mm", "30", "--json", "--images"])
        .arg(images)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn calib_intrinsics_recovers_a_known_lens_and_names_what_it_skips() {
    let sb = Sandbox::new("intrinsics");
    let lens = sb.dir.path().join("lens.toml");
    std::fs::write(&lens, LENS).unwrap();
    let views = sb.dir.path().join("views");
    plumb_ok(&sb, &[&"sim", &"chessboard", &views, &"--intrinsics", &lens]);
    // A file that is not an image, and an image without the board.
    std::fs::write(views.join("broken.png"), b"not a png").unwrap();
    image::GrayImage::from_pixel(1920, 1200, image::Luma([90])).save(views.join("empty.png")).unwrap();

    let out_file = sb.dir.path().join("k.toml");
    let r = intrinsics_json(&sb, &views, &out_file);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let f = |k: &str| j[k].as_f64().unwrap();
    assert!((f("fx") / 1710.0 - 1.0).abs() < 0.002 && (f("fy") / 1705.5 - 1.0).abs() < 0.002, "{j}");
    assert!((f("cx") - 968.4).abs() < 2.0 && (f("cy") - 590.2).abs() < 2.0, "{j}");
    assert_eq!(j["views"].as_array().unwrap().len(), 18);
    let skipped: Vec<String> = j["skipped"].as_array().unwrap().iter().map(|s| s["file"].to_string()).collect();
    assert_eq!(skipped, ["\"broken.png\"", "\"empty.png\""], "{j}");
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("skipped broken.png") && stderr.contains("unreadable"), "{stderr}");
    // The written file is one camera's keys, as `calib extrinsics` and the rig reader take them.
    let written: toml::Table = toml::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    assert!((written["fx"].as_float().unwrap() - f("fx")).abs() < 1e-9);
    assert_eq!(written["dist"].as_array().unwrap().len(), 5);

    // Too few usable views: refused, with the reason.
    let few = sb.dir.path().join("few");
    std::fs::create_dir(&few).unwrap();
    for i in 0..3 {
        std::fs::copy(views.join(format!("view_{i:02}.png")), few.join(format!("v{i}.png"))).unwrap();
    }
    let r = intrinsics_json(&sb, &few, &sb.dir.path().join("few.toml"));
    assert!(!r.status.success());
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("only 3 of 3 views are usable") && stderr.contains("at least 5"), "{stderr}");
    // The squares counted instead of the inner corners: refused, with the size the views show.
    // A malformed size is named.
    for (board, says) in [("12x9", "shows 11x8 inner corners"), ("11-8", "--board")] {
        let r = sb
            .command()
            .args(["calib", "intrinsics", "--square-mm", "30", "--board", board, "--images"])
            .arg(&few)
            .arg("--out")
            .arg(sb.dir.path().join("x.toml"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && stderr.contains(says), "{board}: {stderr}");
    }
}

#[test]
fn a_rig_calibrated_by_the_tools_measures_within_a_fiftieth_of_a_degree() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("calibrig");
    let scene = repo().join("scenes/full_distortion.toml");
    let camp = sb.dir.path().join("campaign");
    plumb_ok(&sb, &[&"sim", &"calib", &camp, &"--scene", &scene]);
    for cam in ["left", "right"] {
        let dir = camp.join(cam);
        let r = intrinsics_json(&sb, &dir.join("chessboard"), &dir.join("intrinsics.toml"));
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    // Left: the ArUco route (markers found and matched to the survey by id).
    let left = camp.join("left");
    let r = plumb_ok(
        &sb,
        &[
            &"calib",
            &"extrinsics",
            &"--json",
            &"--intrinsics",
            &left.join("intrinsics.toml"),
            &"--points",
            &camp.join("survey.csv"),
            &"--images",
            &left.join("targets.png"),
            &"--out",
            &left.join("camera.toml"),
        ],
    );
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let residuals = j["residuals_px"].as_array().unwrap();
    assert!(residuals.len() >= 10, "{j}");
    assert!(residuals.iter().all(|r| r["px"].as_f64().unwrap() < 1.5), "{j}");
    // Right: the picked-pixel route.
    let right = camp.join("right");
    plumb_ok(
        &sb,
        &[
            &"calib",
            &"extrinsics",
            &"--intrinsics",
            &right.join("intrinsics.toml"),
            &"--points",
            &right.join("targets.csv"),
            &"--out",
            &right.join("camera.toml"),
        ],
    );
    let rig = sb.dir.path().join("rig.toml");
    plumb_ok(
        &sb,
        &[
            &"calib",
            &"rig",
            &"--left",
            &left.join("camera.toml"),
            &"--right",
            &right.join("camera.toml"),
            &"--out",
            &rig,
        ],
    );

    let ds = sb.dir.path().join("ds");
    plumb_ok(&sb, &[&"sim", &"record", &ds, &"--scene", &scene, &"--seconds", &"1"]);
    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(&ds).arg("--rig").arg(&rig).arg("--out").arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "replay failed: {status}\n{err}");
    let summary: serde_json::Value = read_summary(&sb.out());
    for angle in ["verticality_deg", "roll_deg", "pitch_deg"] {
        let e = summary["error"][angle]["max_abs"].as_f64().unwrap();
        assert!(e < 0.02, "{angle}: max error {e}° with the calibrated rig");
    }
    assert_eq!(summary["by_status"]["ok"], 10, "{summary}");
    // The rig carries each camera's orientation uncertainty, and σ covers the calibration's error.
    let rig_text = std::fs::read_to_string(&rig).unwrap();
    assert_eq!(rig_text.matches("sigma_rotation_deg").count(), 2, "{rig_text}");
    let within = summary["sigma"]["within_3_sigma"].as_f64().unwrap();
    assert!(within >= 0.9, "{within} of the measurements within 3σ: {summary}");
    assert!(sb.leftovers().is_empty());
}
