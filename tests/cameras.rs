//! A rig of three cameras, end to end: recorded and replayed through the real graph (one camera
//! and axis node per camera), with one camera blinded for a few pairs, and live.
//!
//! With three cameras the axis is the weighted intersection of three planes. A blinded camera
//! (its lens covered: a dark frame, `pile_not_found`) is left out and the other two still
//! measure: the measurement stays `ok`, says `cameras_used: 2`, and the blinded camera's entry
//! says `used: false` and why. Two blinded cameras leave one, which cannot measure.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::path::Path;
use std::time::Duration;
use util::*;

/// A small static scene (1024×1536 per camera) with a third camera, `mid`, on the centre line.
fn scene_toml() -> String {
    format!(
        r#"
pile_diameter_mm = 5000.0
pile_top_mm = 25000.0
inclination_deg = 0.5
azimuth_deg = 110.0
[layout]
distance_s_mm = 30000.0
axis_angle_deg = 90.0
[[layout.extra_camera]]
name = "mid"
at_hull_mm = [0.0, -10000.0, 17000.0]
{SMALL_CAMERA_AND_LOOK}"#
    )
}

/// A dark frame in place of `file`: the lens covered.
fn blind(ds: &Path, file: &str) {
    let path = ds.join("frames").join(file);
    let (w, h) = image::image_dimensions(&path).unwrap();
    image::GrayImage::from_pixel(w, h, image::Luma([3])).save(&path).unwrap();
}

fn used(l: &serde_json::Value, camera: &str) -> bool {
    l["cameras"][camera]["used"].as_bool().unwrap()
}

#[test]
fn three_cameras_measure_with_any_two() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("three");
    let scene = sb.dir.path().join("three.toml");
    std::fs::write(&scene, scene_toml()).unwrap();
    let ds = sim_record(&sb, "ds", &scene, &["--seconds", "1.0"]);
    let rig = std::fs::read_to_string(ds.join("rig.toml")).unwrap();
    assert!(rig.contains("[cameras.mid]"), "{rig}");
    // Pairs 2–4: mid blinded; pair 6: left blinded; pair 8: left and right blinded.
    for k in [2, 3, 4] {
        blind(&ds, &format!("mid_{k:06}.png"));
    }
    blind(&ds, "left_000006.png");
    blind(&ds, "left_000008.png");
    blind(&ds, "right_000008.png");

    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(&ds).arg("--out").arg(sb.out()).arg("--no-rerun"),
        Duration::from_secs(180),
    );
    assert!(status.success(), "{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let got: Vec<&str> = lines.iter().map(|l| l["status"].as_str().unwrap()).collect();
    assert_eq!(lines.len(), 10, "{got:?}");
    for (k, l) in lines.iter().enumerate() {
        let cameras_used = l["cameras_used"].as_u64().unwrap();
        match k {
            2..=4 => {
                assert_eq!((got[k], cameras_used), ("ok", 2), "{l}");
                assert!(!used(l, "mid") && used(l, "left") && used(l, "right"), "{l}");
                assert_eq!(l["cameras"]["mid"]["status"], "pile_not_found", "{l}");
                assert!(l["cameras"]["mid"]["detail"].as_str().is_some_and(|d| !d.is_empty()), "{l}");
            }
            6 => {
                assert_eq!((got[k], cameras_used), ("ok", 2), "{l}");
                assert!(!used(l, "left") && used(l, "mid") && used(l, "right"), "{l}");
            }
            8 => {
                assert_eq!(got[k], "pile_not_found:left", "{l}");
                assert!(l["verticality_deg"].is_null(), "{l}");
            }
            _ => {
                assert_eq!((got[k], cameras_used), ("ok", 3), "{l}");
                assert!(["left", "mid", "right"].iter().all(|c| used(l, c)), "{l}");
            }
        }
    }
    // Every ok pair, with three cameras or two, within 0.01° of the truth.
    let summary: serde_json::Value = read_summary(&sb.out());
    let err = &summary["error"]["verticality_deg"];
    assert_eq!(err["n"], 9, "{summary}");
    assert!(err["max_abs"].as_f64().unwrap() <= 0.01, "{summary}");
    assert_eq!(summary["frames"]["mid"]["in_ok"], 6, "{summary}");
    assert!(sb.leftovers().is_empty(), "{:?}", sb.leftovers());
}

#[test]
fn a_live_three_camera_pipeline() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("three_live");
    let mut nodes = String::new();
    for cam in ["left", "mid", "right"] {
        nodes += &format!(
            "[[node]]\nname = \"camera-{cam}\"\nkind = \"camera\"\ncamera = \"{cam}\"\nsource = \"sim\"\n\n\
             [[node]]\nname = \"axis-{cam}\"\nkind = \"axis\"\ncamera = \"{cam}\"\n\n"
        );
    }
    let scene: String = scene_toml()
        .lines()
        .map(|l| {
            // The scene's tables under [scene].
            if let Some(t) = l.strip_prefix("[[").and_then(|t| t.strip_suffix("]]")) {
                format!("[[scene.{t}]]\n")
            } else if let Some(t) = l.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
                format!("[scene.{t}]\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let (head, tables) = scene.split_once("[scene.").unwrap();
    let pipeline = format!(
        "[pipeline]\nframe_rate_hz = 5.0\nout = \"out\"\n\n[rig]\nfrom_scene = true\n\n[rerun]\nenabled = true\nfiles = true\n\n\
         [scene]\n{head}[scene.{tables}\n{nodes}\
         [[node]]\nname = \"attitude\"\nkind = \"attitude\"\nsource = \"sim\"\nrate_hz = 20.0\n\n\
         [[node]]\nname = \"fusion\"\nkind = \"fusion\"\n\n[[node]]\nname = \"publish\"\nkind = \"publish\"\n"
    );
    let path = sb.dir.path().join("three.toml");
    std::fs::write(&path, &pipeline).unwrap();
    let (status, _, err) =
        run_to_end(sb.command().arg("run").arg(&path).args(["--seconds", "4"]), Duration::from_secs(120));
    assert!(status.success(), "{err}\n{pipeline}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok: Vec<_> = lines.iter().filter(|l| l["status"] == "ok").collect();
    assert!(ok.len() >= 10, "{} of {} ok", ok.len(), lines.len());
    // Every ok pair used all three cameras, but at start-up: a camera not ready for the run's
    // first slot (its first render, on a loaded host) leaves the first pair to the other two.
    for (k, l) in lines.iter().enumerate().filter(|(_, l)| l["status"] == "ok" && l["cameras_used"] != 3) {
        let lost = ["left", "mid", "right"].iter().filter(|c| l["cameras"][**c]["status"] == "lost").count();
        assert!(k < 2 && l["cameras_used"] == 2 && lost == 1, "pair {k}: {l}");
    }
    let summary: serde_json::Value = read_summary(&sb.out());
    assert!(summary["error"]["verticality_deg"]["max_abs"].as_f64().unwrap() <= 0.01, "{summary}");
    // Every camera's nodes logged their own recording.
    for node in ["camera-mid", "axis-mid", "fusion"] {
        assert!(sb.out().join("rerun").join(format!("{node}.rrd")).exists(), "{node}.rrd");
    }
    assert!(sb.leftovers().is_empty(), "{:?}", sb.leftovers());
}
