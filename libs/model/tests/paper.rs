//! The worked examples of PAPER-NOTES.md (paper §3.5, §4.3, §4.4.2), to the printed precision.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

use plumb_model::angles::PileAngles;
use plumb_model::attitude::{global_from_hull_relative, EulerDeg, InclinometerDeg};
use plumb_model::error_model::{camera_distance, camera_spacing, error_at_axis_angle, verticality_error};
use plumb_model::{Mat3, Vec3};

fn angles(v: Vec3) -> PileAngles {
    PileAngles::from_axis_global(&v).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn static_total_station_truth() {
    let p1 = Vec3::new(4185.0, 5456.0, 24.0);
    let p2 = Vec3::new(4194.0, 5475.0, 1393.0);
    let l_g = p2 - p1;
    assert_eq!(l_g, Vec3::new(9.0, 19.0, 1369.0));
    let a = angles(l_g);
    assert!(close(a.verticality_deg, 89.120, 5e-4), "{a:?}");
    assert!(close(a.roll_deg, 89.623, 5e-4), "{a:?}");
    assert!(close(a.pitch_deg, 89.205, 5e-4), "{a:?}");
    assert!(close(a.inclination_deg, 90.0 - a.verticality_deg, 1e-12));
    // The top leans towards +X +Y, closer to +Y.
    assert!(a.azimuth_deg > 45.0 && a.azimuth_deg < 90.0, "{a:?}");
}

#[test]
fn static_system_vector() {
    let a = angles(Vec3::new(7.23e12, 2.76e13, 1.61e15));
    assert!(close(a.verticality_deg, 88.985, 5e-4), "{a:?}");
    assert!(close(a.roll_deg, 89.743, 5e-4), "{a:?}");
    assert!(close(a.pitch_deg, 89.018, 5e-4), "{a:?}");
    // The sign of the vector does not matter.
    let b = angles(-Vec3::new(7.23e12, 2.76e13, 1.61e15));
    assert_eq!(a, b);
}

fn assert_matrix(m: &Mat3, printed: [f64; 9], tol: f64) {
    for (i, p) in printed.iter().enumerate() {
        let (r, c) = (i / 3, i % 3);
        assert!(close(m[(r, c)], *p, tol), "element ({r},{c}) = {} vs printed {p}\n{m}", m[(r, c)]);
    }
}

#[test]
fn dynamic_inclinometer_to_euler() {
    let e0 = InclinometerDeg { alpha_deg: -0.69, beta_deg: 0.82, kappa_deg: 84.31 }.to_euler().unwrap();
    let e1 = InclinometerDeg { alpha_deg: 2.95, beta_deg: 3.04, kappa_deg: 88.31 }.to_euler().unwrap();
    assert!(close(e0.roll_deg, 0.8201, 5e-5), "{e0:?}");
    assert!(close(e0.pitch_deg, -0.69, 1e-12));
    assert!(close(e1.roll_deg, 3.0440, 5e-5), "{e1:?}");
    assert!(close(e1.pitch_deg, 2.95, 1e-12));
    assert!(InclinometerDeg { alpha_deg: 0.0, beta_deg: f64::NAN, kappa_deg: 0.0 }.to_euler().is_none());
}

#[test]
fn dynamic_rotation_matrices() {
    let e0 = EulerDeg::new(0.8201, -0.69, 84.31);
    let e1 = EulerDeg::new(3.0440, 2.95, 88.31);
    // Printed to 4 decimals: allow the rounding plus the rounding of the inputs.
    let tol = 6e-5;
    assert_matrix(
        &e0.global_from_hull(),
        [0.0991, -0.9950, 0.0130, 0.9950, 0.0990, -0.0134, 0.0120, 0.0143, 0.9998],
        tol,
    );
    assert_matrix(
        &e1.global_from_hull(),
        [0.0295, -0.9981, 0.0546, 0.9982, 0.0322, 0.0498, -0.0515, 0.0530, 0.9973],
        tol,
    );
    let r_sg = global_from_hull_relative(&e0, &e1);
    assert_matrix(&r_sg, [0.9956, -0.0663, 0.0670, 0.0687, 0.9970, -0.0351, -0.0644, 0.0396, 0.9971], 1.2e-4);
    // Round trip of the Euler decomposition.
    let back = EulerDeg::from_global_from_hull(&e1.global_from_hull());
    assert!(close(back.roll_deg, e1.roll_deg, 1e-12));
    assert!(close(back.pitch_deg, e1.pitch_deg, 1e-12));
    assert!(close(back.yaw_deg, e1.yaw_deg, 1e-12));
}

#[test]
fn dynamic_axis_in_global_frame() {
    let e0 = EulerDeg::new(0.8201, -0.69, 84.31);
    let e1 = EulerDeg::new(3.0440, 2.95, 88.31);
    let r_sg = global_from_hull_relative(&e0, &e1);
    let l_s = Vec3::new(-1.61e14, -5.53e12, 9.57e14);
    let l_g = r_sg * l_s;
    let printed = Vec3::new(-9.582e13, -5.019e13, 9.644e14);
    // l_s is printed to three figures: its rounding moves l_g by up to ~0.5% of |l_s|.
    assert!((l_g - printed).norm() / printed.norm() < 5e-3, "{l_g} vs {printed}");
    let a = angles(l_g);
    assert!(close(a.verticality_deg, 83.60, 0.01), "{a:?}");
    assert!(close(a.roll_deg, -84.33, 0.01), "{a:?}");
    assert!(close(a.pitch_deg, -87.02, 0.01), "{a:?}");
    // From the printed l_g itself, to the printed precision.
    let p = angles(printed);
    assert!(close(p.verticality_deg, 83.60, 5e-3), "{p:?}");
    assert!(close(p.roll_deg, -84.33, 5e-3), "{p:?}");
    assert!(close(p.pitch_deg, -87.02, 5e-3), "{p:?}");
}

#[test]
fn error_model_figure_10() {
    let w0 = 0.5_f64.to_radians();
    for (phi, expect) in [(60.0, 0.5773), (120.0, 0.5773), (75.0, 0.5176), (105.0, 0.5176), (90.0, 0.5000)] {
        let w = error_at_axis_angle(w0, f64::to_radians(phi)).to_degrees();
        assert!(close(w, expect, 5e-5), "φ = {phi}: {w}");
    }
}

#[test]
fn error_model_reductions_eq13_eq15() {
    let a = 12_f64.to_radians();
    // Δr = 0: tan ω ≈ tan Δθ·cos a / cos β (Eq. 13).
    for beta in [0.0_f64, 0.2, -0.4] {
        let dt = 1e-4;
        let w = verticality_error(dt, 0.0, a, beta);
        let approx = (dt.tan() * a.cos() / beta.cos()).atan();
        assert!((w - approx).abs() < 1e-7 * dt.max(1e-12) * 1e3, "β = {beta}: {w} vs {approx}");
    }
    // Δθ = 0: tan ω ≈ (Δr/f)·sin a / cos β (Eq. 15).
    let drf = 2.0 / 7360.0;
    let w = verticality_error(0.0, drf, a, 0.0);
    assert!((w.tan() - drf * a.sin()).abs() < 1e-12);
}

#[test]
fn layout_eq18_eq19() {
    let l = camera_spacing(30.0, 90_f64.to_radians());
    assert!(close(l, 60.0, 1e-9));
    let d = camera_distance(30.0, l);
    assert!(close(d, 42.426, 1e-3), "{d}");
}
