//! Every status a measurement can carry, produced end to end by the real graph (docs/STATUS.md
//! says what each means):
//!
//! | status | produced by |
//! | --- | --- |
//! | `ok` | every test here, on the good pairs |
//! | `bad_frame:<camera>` | `frames_that_fail_each_check` (an unreadable file) |
//! | `pile_not_found:<camera>` | `frames_that_fail_each_check` (a frame without a pile) |
//! | `poor_fit:<camera>` | `frames_that_fail_each_check` (a bent silhouette) |
//! | `camera_lost:<camera>` | `frames_that_fail_each_check` (a frame missing from frames.csv) |
//! | `inconsistent_cameras` | `cameras_and_frames_that_disagree` (the cameras see different piles) |
//! | `inconsistent_frames` | `cameras_and_frames_that_disagree` (the pile changes size) |
//! | `degenerate_geometry` | `planes_that_meet_at_too_small_an_angle` |
//! | `no_attitude` | `no_attitude_at_all` |
//! | `imprecise` | `a_sigma_over_the_limit` |
//! | `attitude_extrapolated`, `attitude_stale` | `udp.rs`: `a_sensor_dropout_shows_in_the_status_at_once` |
//!
//! Not-ok measurements carry no angles (`null`), and name what failed.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::path::{Path, PathBuf};
use std::time::Duration;
use util::*;

/// A small static scene (1024×1536), so recording is quick; `diameter` changes the pile.
fn scene(diameter_mm: f64) -> String {
    format!(
        r#"
pile_diameter_mm = {diameter_mm}
pile_top_mm = 25000.0
inclination_deg = 0.5
azimuth_deg = 40.0
[layout]
distance_s_mm = 30000.0
axis_angle_deg = 90.0
{SMALL_CAMERA_AND_LOOK}"#
    )
}

fn record(sb: &Sandbox, name: &str, diameter_mm: f64, seconds: &str) -> PathBuf {
    let path = sb.dir.path().join(format!("{name}.toml"));
    std::fs::write(&path, scene(diameter_mm)).unwrap();
    sim_record(sb, name, &path, &["--seconds", seconds])
}

fn replay(sb: &Sandbox, ds: &Path) -> Vec<serde_json::Value> {
    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(ds).arg("--out").arg(sb.out()).arg("--no-rerun"),
        Duration::from_secs(180),
    );
    assert!(status.success(), "{err}");
    read_jsonl(&sb.out().join("measurements.jsonl"))
}

fn statuses(lines: &[serde_json::Value]) -> Vec<String> {
    lines.iter().map(|l| l["status"].as_str().unwrap_or("?").to_string()).collect()
}

/// Not ok: no angles anywhere, and a detail saying why.
fn check_not_ok(l: &serde_json::Value) {
    for k in ["verticality_deg", "roll_deg", "pitch_deg", "inclination_deg", "azimuth_deg", "sigma_deg"] {
        assert!(l[k].is_null(), "{k} of a {} measurement: {l}", l["status"]);
    }
    assert!(l["axis_global"].as_array().unwrap().iter().all(|v| v.is_null()), "{l}");
    assert!(l["status_detail"].as_str().is_some_and(|d| !d.is_empty()), "{l}");
}

fn gray(path: &Path) -> image::GrayImage {
    image::open(path).unwrap().to_luma8()
}

#[test]
fn frames_that_fail_each_check() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("checks");
    let ds = record(&sb, "ds", 6000.0, "0.8");
    // Pair 2: an unreadable left frame.
    std::fs::write(ds.join("frames/left_000002.png"), b"not a png").unwrap();
    // Pair 3: a right frame of sea and sky only.
    let mut blank = gray(&ds.join("frames/right_000003.png"));
    for (u, v, p) in blank.enumerate_pixels_mut() {
        let _ = u;
        *p = image::Luma([if v < 700 { 200 } else { 60 }]);
    }
    blank.save(ds.join("frames/right_000003.png")).unwrap();
    // Pair 4: a left frame whose silhouette bends (rows shifted by a bow of 12 px).
    let src = gray(&ds.join("frames/left_000004.png"));
    let (w, h) = src.dimensions();
    let bent = image::GrayImage::from_fn(w, h, |u, v| {
        let t = (f64::from(v) - f64::from(h) / 2.0) / (f64::from(h) / 2.0);
        let shift = (12.0 * t * t).round() as i64;
        let su = (i64::from(u) - shift).clamp(0, i64::from(w) - 1) as u32;
        *src.get_pixel(su, v)
    });
    bent.save(ds.join("frames/left_000004.png")).unwrap();
    // Pair 5: the right camera's frame never arrives.
    let csv = std::fs::read_to_string(ds.join("frames.csv")).unwrap();
    let csv: String = csv.lines().filter(|l| !l.ends_with("right_000005.png")).map(|l| format!("{l}\n")).collect();
    std::fs::write(ds.join("frames.csv"), csv).unwrap();

    let lines = replay(&sb, &ds);
    let got = statuses(&lines);
    assert_eq!(lines.len(), 8, "{got:?}");
    assert_eq!(got[2], "bad_frame:left", "{got:?}");
    assert_eq!(got[3], "pile_not_found:right", "{got:?}");
    assert_eq!(got[4], "poor_fit:left", "{got:?} {}", lines[4]);
    assert_eq!(got[5], "camera_lost:right", "{got:?}");
    for i in [0, 1, 6, 7] {
        assert_eq!(got[i], "ok", "{got:?}");
    }
    for l in &lines[2..6] {
        check_not_ok(l);
    }
    // The camera at fault says what it saw.
    assert!(lines[3]["cameras"]["right"]["status"] == "pile_not_found", "{}", lines[3]);
    assert!(lines[4]["cameras"]["left"]["detail"].as_str().is_some_and(|d| !d.is_empty()), "{}", lines[4]);
}

#[test]
fn cameras_and_frames_that_disagree() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("disagree");
    let a = record(&sb, "a", 6000.0, "1.2");
    let b = record(&sb, "b", 6600.0, "1.2");
    // Pairs 0–6 see pile A; pair 7 has A's left frame and B's right frame; pairs 8–11 see B.
    for k in 7..12 {
        let name = format!("right_{k:06}.png");
        std::fs::copy(b.join("frames").join(&name), a.join("frames").join(&name)).unwrap();
    }
    for k in 8..12 {
        let name = format!("left_{k:06}.png");
        std::fs::copy(b.join("frames").join(&name), a.join("frames").join(&name)).unwrap();
    }
    let lines = replay(&sb, &a);
    let got = statuses(&lines);
    assert_eq!(lines.len(), 12, "{got:?}");
    assert!(got[..7].iter().all(|s| s == "ok"), "{got:?}");
    assert_eq!(got[7], "inconsistent_cameras", "{got:?}");
    check_not_ok(&lines[7]);
    assert!(lines[7]["status_detail"].as_str().unwrap().contains("diameter"), "{}", lines[7]);
    // Both cameras now agree on a pile 10% wider than the one of the last frames.
    assert_eq!(got[8], "inconsistent_frames", "{got:?}");
    check_not_ok(&lines[8]);
    let d = lines[0]["cameras"]["left"]["diameter_mm"].as_f64().unwrap();
    assert!((d - 6000.0).abs() < 30.0, "the diameter each camera implies: {d} mm");
}

/// The default pipeline with edits, run live for `seconds`; its measurements.
fn live(sb: &Sandbox, edit: impl Fn(String) -> String, seconds: &str) -> Vec<serde_json::Value> {
    let text = edit(std::fs::read_to_string(repo().join("pipeline.toml")).unwrap());
    let path = sb.dir.path().join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", seconds, "--no-rerun", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{err}");
    let mut lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    // A live camera that was not ready on the run's first slot (its first render took longer
    // than the launcher's lead, on a loaded machine) has no frame for the first pairs, and the
    // cameras stop one after the other at the end: those edge pairs are rightly `camera_lost`,
    // and are not what these tests look at.
    let lost = |l: &serde_json::Value| l["status"].as_str().is_some_and(|s| s.starts_with("camera_lost:"));
    let start_up = lines.iter().take(5).take_while(|l| lost(l)).count();
    lines.drain(..start_up);
    let at_stop = lines.iter().rev().take(2).take_while(|l| lost(l)).count();
    lines.truncate(lines.len() - at_stop);
    lines
}

#[test]
fn planes_that_meet_at_too_small_an_angle() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("degenerate");
    // Optical axes 12° apart, and fusion asks for planes at least 20° apart.
    let lines = live(
        &sb,
        |t| {
            t.replace("axis_angle_deg = 90.0", "axis_angle_deg = 12.0")
                .replace("pair_tolerance_ms = 20.0", "pair_tolerance_ms = 20.0\nmin_plane_angle_deg = 20.0")
        },
        "3",
    );
    assert!(lines.len() >= 10, "{}", lines.len());
    for l in &lines {
        assert_eq!(l["status"], "degenerate_geometry", "{l}");
        check_not_ok(l);
    }
}

#[test]
fn no_attitude_at_all() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("noattitude");
    // A UDP sensor nobody sends to.
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let lines = live(
        &sb,
        |t| t.replace("source = \"sim\"\nrate_hz = 20.0", &format!("source = \"udp\"\nlisten = \"127.0.0.1:{port}\"")),
        "3",
    );
    assert!(lines.len() >= 10, "{}", lines.len());
    for l in &lines {
        assert_eq!(l["status"], "no_attitude", "{l}");
        check_not_ok(l);
    }
}

#[test]
fn a_sigma_over_the_limit() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("imprecise");
    // Every check passes, but fusion asks for a σ no measurement has.
    let lines =
        live(&sb, |t| t.replace("pair_tolerance_ms = 20.0", "pair_tolerance_ms = 20.0\nmax_sigma_deg = 0.00001"), "3");
    assert!(lines.len() >= 10, "{}", lines.len());
    for l in &lines {
        assert_eq!(l["status"], "imprecise", "{l}");
        check_not_ok(l);
        assert!(l["status_detail"].as_str().unwrap().contains("over the limit"), "{l}");
    }
}
