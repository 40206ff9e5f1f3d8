//! The survey tool as a user runs it: partial-arc sections with 0.1 mm noise, the paper's two
//! static points, and a CSV with a missing column.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use util::*;

#[test]
fn survey_axis_from_partial_arcs_and_from_two_points() {
    let sb = Sandbox::new("survey");
    // A 5 m pile leaning 0.6° towards 120°, surveyed on a 90° arc in 4 sections, ±0.1 mm noise.
    let (si, ci) = 0.6f64.to_radians().sin_cos();
    let (sa, ca) = 120f64.to_radians().sin_cos();
    let axis = [si * ca, si * sa, ci];
    let mut csv = String::from("section,x_mm,y_mm,z_mm\n");
    let mut seed = 11u64;
    let mut noise = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        ((seed % 2001) as f64 / 1000.0 - 1.0) * 0.1
    };
    for k in 0..4 {
        let z = 2000.0 + 4000.0 * k as f64;
        let c = [10_000.0 + axis[0] * z / axis[2], 20_000.0 + axis[1] * z / axis[2]];
        for i in 0..10 {
            let a = f64::to_radians(240.0 + 90.0 * i as f64 / 9.0);
            csv.push_str(&format!(
                "s{k},{},{},{}\n",
                c[0] + 2500.0 * a.cos() + noise(),
                c[1] + 2500.0 * a.sin() + noise(),
                z + noise()
            ));
        }
    }
    let path = sb.dir.path().join("points.csv");
    std::fs::write(&path, &csv).unwrap();
    let out = sb.command().args(["survey", "axis", "--json", "--points"]).arg(&path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let v = j["verticality_deg"].as_f64().unwrap();
    assert!((v - 89.4).abs() < 0.05, "verticality {v}");
    assert_eq!(j["sections"].as_array().unwrap().len(), 4);

    // The field's mess: a shot that hit a shackle 40 mm proud (line 5 of the file) and a
    // section of two points. The shot is dropped and named, the section skipped and named, and
    // the axis is as before.
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let f: Vec<f64> = lines[4].split(',').skip(1).map(|x| x.parse().unwrap()).collect();
    let c = [10_000.0 + axis[0] * 2000.0 / axis[2], 20_000.0 + axis[1] * 2000.0 / axis[2]];
    let (dx, dy) = (f[0] - c[0], f[1] - c[1]);
    let k = (2540.0 / dx.hypot(dy), f[2]);
    lines[4] = format!("s0,{},{},{}", c[0] + dx * k.0, c[1] + dy * k.0, k.1);
    lines.push("stub,0,0,5000".into());
    lines.push("stub,10,0,5000".into());
    let messy = sb.dir.path().join("messy.csv");
    std::fs::write(&messy, lines.join("\n")).unwrap();
    let out = sb.command().args(["survey", "axis", "--json", "--points"]).arg(&messy).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("messy.csv:5") && err.contains("section stub"), "{err}");
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((j["verticality_deg"].as_f64().unwrap() - 89.4).abs() < 0.05, "{j}");
    assert_eq!(j["sections"].as_array().unwrap().len(), 4);
    assert_eq!(j["sections"][0]["dropped_lines"], serde_json::json!([5]), "{j}");
    assert_eq!(j["skipped_sections"][0]["section"], "stub", "{j}");

    // The paper's two static axis points as a total station's export: semicolons, its own
    // capitals, one point per section.
    let two = sb.dir.path().join("two.csv");
    std::fs::write(&two, "Section;X_mm;Y_mm;Z_mm\nbottom;4185;5456;24\ntop;4194;5475;1393\n").unwrap();
    let out = sb.command().args(["survey", "axis", "--json", "--points"]).arg(&two).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((j["verticality_deg"].as_f64().unwrap() - 89.1).abs() < 0.05, "{j}");

    let out = sb
        .command()
        .args(["survey", "axis", "--json", "--from", "4185,5456,24", "--to", "4194,5475,1393"])
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for (k, want) in [("verticality_deg", 89.1), ("roll_deg", 89.6), ("pitch_deg", 89.2)] {
        assert!((j[k].as_f64().unwrap() - want).abs() < 0.05, "{k}: {}", j[k]);
    }

    let bad = sb.dir.path().join("bad.csv");
    std::fs::write(&bad, "section,x_mm,y_mm\n1,2,3\n").unwrap();
    let out = sb.command().args(["survey", "axis", "--points"]).arg(&bad).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("z_mm") && err.lines().count() == 1, "{err}");
}

#[test]
fn plan_reproduces_figure_10() {
    let sb = Sandbox::new("plan");
    let out = sb.command().args(["plan", "--json", "--step-deg", "15"]).output().unwrap();
    assert!(out.status.success());
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let at = |deg: f64| {
        rows.as_array()
            .unwrap()
            .iter()
            .find(|r| (r["axis_angle_deg"].as_f64().unwrap() - deg).abs() < 1e-9)
            .unwrap()
            .clone()
    };
    for (deg, want) in [(60.0, 0.5773), (90.0, 0.5), (120.0, 0.5773), (75.0, 0.5176)] {
        assert!((at(deg)["verticality_error_deg"].as_f64().unwrap() - want).abs() < 5e-5, "{deg}°");
    }
    assert!((at(90.0)["spacing_m"].as_f64().unwrap() - 60.0).abs() < 1e-9);
    assert!((at(90.0)["distance_m"].as_f64().unwrap() - 42.43).abs() < 0.01);

    // The plot of Figure 10: a PNG whose curve (the series colour) spans the chart.
    let png = sb.dir.path().join("plan.png");
    let out = sb.command().args(["plan", "--target-deg", "0.55", "--plot"]).arg(&png).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("keeps ω ≤ 0.55°"), "{text}");
    let img = image::open(&png).unwrap().to_rgb8();
    let curve: Vec<u32> = img.enumerate_pixels().filter(|(_, _, p)| p.0 == [0, 114, 178]).map(|(x, _, _)| x).collect();
    let (lo, hi) = (curve.iter().min().unwrap(), curve.iter().max().unwrap());
    assert!(hi - lo > img.width() / 2, "the curve spans {lo}..{hi} of {} px", img.width());
    let bad = sb.command().args(["plan", "--distance-m", "-3"]).output().unwrap();
    assert!(!bad.status.success());
}

/// `plumb plan | head -1`: a reader that has gone ends the output, not the command (Rust
/// ignores SIGPIPE, so `println!` panicked on the closed pipe).
#[test]
fn a_reader_that_goes_away_ends_the_output_not_the_command() {
    let sb = Sandbox::new("pipe");
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = sb
        .command()
        .args(["plan", "--step-deg", "5"])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn calib_extrinsics_from_the_papers_left_targets() {
    let sb = Sandbox::new("calib");
    let k = sb.dir.path().join("left.toml");
    std::fs::write(&k, "width = 2048\nheight = 4096\nfx = 7360.27\nfy = 7359.57\ncx = 1043.91\ncy = 2071.70\n")
        .unwrap();
    // Table 3, read in the hull axes of Table 5 (see libs/vision/tests/paper_extrinsics.rs).
    let pts = sb.dir.path().join("targets.csv");
    std::fs::write(
        &pts,
        "id,x_mm,y_mm,z_mm,u_px,v_px\n0,6819,8971,2460,427.16,1473.50\n14,8547,7966,2242,1973.33,1788.52\n144,7377,8644,1190,955.39,2580.13\n197,5617,6630,370,1451.83,3166.67\n",
    )
    .unwrap();
    let out = sb.dir.path().join("cam.toml");
    let r = sb
        .command()
        .args(["calib", "extrinsics", "--json", "--intrinsics"])
        .arg(&k)
        .arg("--points")
        .arg(&pts)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let r00 = j["R_hull_cam"][0].as_f64().unwrap().abs();
    assert!((r00 - 0.6396).abs() < 0.005, "{j}");
    assert!(j["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("only 4 targets")));
    // The written table is a rig camera: it parses as one.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("R_hull_cam") && text.contains("[cameras.camera]"));

    // Two camera tables merge into a rig file that plumb reads.
    let rig = sb.dir.path().join("rig.toml");
    let r = sb
        .command()
        .args(["calib", "rig", "--left"])
        .arg(&out)
        .arg("--right")
        .arg(&out)
        .arg("--out")
        .arg(&rig)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&rig).unwrap();
    assert!(text.contains("[cameras.left]") && text.contains("[cameras.right]"), "{text}");

    std::fs::write(&pts, "id,x_mm,y_mm,z_mm,u_px,v_px\n0,1,2,3,4,5\n1,1,2,3,4,5\n2,1,2,3,4,5\n").unwrap();
    let r = sb
        .command()
        .args(["calib", "extrinsics", "--intrinsics"])
        .arg(&k)
        .arg("--points")
        .arg(&pts)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("at least 4"));
}
