//! The paper's calibration (§4.2): Tables 1, 3 and 4 through EPnP + LM give Table 5's poses.
//!
//! As printed (after text extraction), the targets do not fit a pinhole camera in a right-handed
//! frame: read as (x, y, z) the best pose misses by 30–90 px. Of all 4096 sign patterns, only
//! z < 0 fits (max 0.57 px); the equivalent right-handed reading with z > 0 takes the first two
//! printed coordinates in the other order, (x, y, z) = (2nd, 1st, 3rd), and that is the hull
//! frame of Table 5: its rotations and translations are reproduced within 0.005 and 40 mm (in
//! magnitude: the printed signs were lost).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

use plumb_model::camera::Intrinsics;
use plumb_model::Vec3;
use plumb_vision::calib::pose_from_targets;

fn fit(k: Intrinsics, targets: &[([f64; 3], [f64; 2])]) -> plumb_vision::calib::PoseFit {
    let t: Vec<(Vec3, (f64, f64))> = targets.iter().map(|(p, q)| (Vec3::new(p[1], p[0], p[2]), (q[0], q[1]))).collect();
    pose_from_targets(&k, &t).unwrap()
}

fn show(f: &plumb_vision::calib::PoseFit) -> String {
    format!(
        "R {}\nt {}\nresiduals {:?}",
        f.camera.cam_from_hull,
        f.camera.t_cam_from_hull_mm.transpose(),
        f.residuals_px
    )
}

#[test]
fn tables_3_and_4_give_table_5() {
    let left =
        Intrinsics { width: 2048, height: 4096, fx: 7360.27, fy: 7359.57, cx: 1043.91, cy: 2071.70, dist: [0.0; 5] };
    let right =
        Intrinsics { width: 2048, height: 4096, fx: 7314.79, fy: 7312.89, cx: 1068.55, cy: 2069.58, dist: [0.0; 5] };
    let l = fit(
        left,
        &[
            ([8971.0, 6819.0, 2460.0], [427.16, 1473.50]),
            ([7966.0, 8547.0, 2242.0], [1973.33, 1788.52]),
            ([8644.0, 7377.0, 1190.0], [955.39, 2580.13]),
            ([6630.0, 5617.0, 370.0], [1451.83, 3166.67]),
        ],
    );
    let r = fit(
        right,
        &[
            ([10124.0, 4835.0, 2449.0], [315.03, 1584.92]),
            ([9279.0, 6291.0, 2296.0], [1689.68, 1593.21]),
            ([9877.0, 5232.0, 1112.0], [672.09, 2673.25]),
            ([6766.0, 5373.0, 355.0], [1710.23, 3172.72]),
        ],
    );
    check(&l, [0.6396, 0.7686, 0.0055, 0.1524, 0.1338, 0.9792, 0.7534, 0.6255, 0.2028], [1829.0, 527.0, 2692.0]);
    check(&r, [0.9687, 0.2479, 0.0096, 0.0427, 0.2046, 0.9779, 0.2445, 0.9469, 0.2088], [3063.0, 464.0, 2478.0]);
}

fn check(f: &plumb_vision::calib::PoseFit, r_abs: [f64; 9], t_abs: [f64; 3]) {
    let r = f.camera.cam_from_hull;
    for (i, want) in r_abs.iter().enumerate() {
        let got = r[(i / 3, i % 3)].abs();
        assert!((got - want).abs() < 0.005, "R[{i}] = {got:.4} vs |{want:.4}|\n{}", show(f));
    }
    for (i, want) in t_abs.iter().enumerate() {
        let got = f.camera.t_cam_from_hull_mm[i].abs();
        assert!((got - want).abs() < 40.0, "t[{i}] = {got:.1} vs |{want}|\n{}", show(f));
    }
    // Without Table 1's distortion (its signs were lost too) the targets reproject within 0.6 px
    // (left) and 3 px (right); the paper, with distortion, reports 0.031 and 0.048 px.
    assert!(f.residuals_px.iter().all(|r| *r < 4.0), "{}", show(f));
}

#[test]
fn fewer_than_four_targets_are_refused() {
    let k = Intrinsics { width: 100, height: 100, fx: 100.0, fy: 100.0, cx: 50.0, cy: 50.0, dist: [0.0; 5] };
    let t = vec![(Vec3::new(0.0, 0.0, 1000.0), (50.0, 50.0)); 3];
    assert!(pose_from_targets(&k, &t).unwrap_err().to_string().contains("at least 4"));
}
