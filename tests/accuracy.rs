//! The accuracy line, held in CI: `plumb eval --max-deg` on small scenes of the catalogue (the
//! cluttered scene of issue 10 and the raw Bayer camera) passes at 0.01° with every pair ok and
//! σ covering the errors, and fails, naming the scene, when the target is out of reach.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::time::Duration;
use util::*;

fn eval(sb: &Sandbox, max_deg: &str) -> (std::process::ExitStatus, String, String) {
    let scenes = ["scenes/hard_cluttered.toml", "scenes/hard_offcentre_bayer.toml"].map(|s| repo().join(s));
    run_to_end(
        sb.command().arg("eval").args(scenes).args(["--frames", "4", "--no-baseline", "--json", "--max-deg", max_deg]),
        Duration::from_secs(300),
    )
}

#[test]
fn eval_holds_the_accuracy_line_and_fails_when_a_scene_misses_it() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("accuracy");
    let (status, out, err) = eval(&sb, "0.01");
    assert!(status.success(), "{err}");
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    for row in rows.as_array().unwrap() {
        let p = &row["plumb"];
        assert_eq!(p["frames_ok"], p["frames"], "{row}");
        assert!(p["max_abs_verticality_deg"].as_f64().unwrap() <= 0.01, "{row}");
        assert!(p["within_3_sigma"].as_f64().unwrap() >= 0.9, "{row}");
        assert!(p["median_sigma_deg"].as_f64().unwrap() <= 0.01, "{row}");
    }
    // A target no scene can reach: exit 1, and the scene named.
    let (status, _, err) = eval(&sb, "0.00001");
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("hard_cluttered: max |Δvert|"), "{err}");
}
