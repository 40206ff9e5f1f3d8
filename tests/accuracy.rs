//! The accuracy line, held in CI: `plumb eval --max-deg` on small scenes of the catalogue (the
//! cluttered scene of issue 10 and the raw Bayer camera) passes at 0.01° with every pair ok and
//! σ covering the errors, and fails, naming the scene, when the target is out of reach. And the
//! line that matters most: on the held-out scenes where a wrong `ok` came closest (wires and a
//! tower beside the limbs, the smallest piles, the hardest JPEG), no ok pair is off by more
//! than 0.02°, whether or not the pairs are ok.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::time::Duration;
use util::*;

/// `plumb eval` of `scenes` (paths under `scenes/`) in JSON, without the baseline, with `args`.
fn eval_scenes(sb: &Sandbox, scenes: &[&str], args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let scenes = scenes.iter().map(|s| repo().join("scenes").join(s));
    run_to_end(
        sb.command().arg("eval").args(scenes).args(["--no-baseline", "--json"]).args(args),
        Duration::from_secs(600),
    )
}

fn eval(sb: &Sandbox, max_deg: &str) -> (std::process::ExitStatus, String, String) {
    eval_scenes(sb, &["hard_cluttered.toml", "hard_offcentre_bayer.toml"], &["--frames", "4", "--max-deg", max_deg])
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

#[test]
fn no_wrong_ok_on_the_held_out_scenes_with_wires_and_towers_by_the_limbs() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("accuracy-guard");
    // n5 and n7 are refused in every pair today (wires hugging the limbs, a tower 1.5–9 px from
    // one): an edge locator that mends such points without a check that catches what is left
    // made n7 `ok` at 0.03–0.09° (BENCHMARKS.md, "A wire beside a limb, taken apart"). The
    // others are the scenes whose ok pairs come nearest 0.02°.
    let scenes = [
        "held_out_5/n5_5mp_bayer_bggr_wires_hugging_limbs.toml",
        "held_out_5/n7_4mp_square_grey_q62_offcentre_tower_by_limb.toml",
        "held_out_4/m5_2mp_far_slim_backlit_windfarm_spray_q65.toml",
        "held_out_2/g5_yawed_night_floodlit.toml",
        "held_out_6/o4_2mp_rgb420_q50_offcentre_orange_wires_haze_spray.toml",
        "held_out_6/o8_2mp_grey_q50_control_twin_of_o4.toml",
    ];
    let (status, out, err) =
        eval_scenes(&sb, &scenes, &["--frames", "10", "--max-deg", "0.02", "--min-ok", "0", "--min-3sigma", "0"]);
    assert!(status.success(), "{err}");
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 6, "{out}");
    for row in rows.as_array().unwrap() {
        let p = &row["plumb"];
        if p["frames_ok"].as_u64().unwrap() > 0 {
            assert!(p["max_abs_verticality_deg"].as_f64().unwrap() <= 0.02, "{row}");
        }
    }
}

#[test]
fn a_rolling_shutter_on_a_rolling_vessel_is_taken_out_or_flagged() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("accuracy-shutter");
    // Each row 30 ms apart first to last while the vessel rolls ±2.5°: taken as a global
    // shutter, its ok pairs were off by up to 0.02° and 0 of 10 within 3σ (BENCHMARKS.md,
    // "A rolling shutter"). With the readout in the rig, fusion turns each row back to the
    // frame's time, through each edge fit's response to a bow, and σ takes what that leaves.
    // Two points a quarter and three quarters down each line, the first way, left 0.007°.
    let (status, out, err) = eval_scenes(
        &sb,
        &["hard_rolling_shutter.toml"],
        &["--frames", "10", "--max-deg", "0.02", "--min-ok", "0.9", "--min-3sigma", "0.9"],
    );
    assert!(status.success(), "{err}\n{out}");
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p = &rows[0]["plumb"];
    assert!(p["max_abs_verticality_deg"].as_f64().unwrap() <= 0.003, "{p}");
    assert!(p["within_3_sigma"].as_f64().unwrap() >= 0.9, "{p}");
}
