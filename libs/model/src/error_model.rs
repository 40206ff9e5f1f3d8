//! The error model and layout formulas of paper §3.5 (Eq. 10–19), as plain functions.

/// Verticality error ω (radians) caused by a line-angle error Δθ (radians) and a line offset Δr
/// (pixels, with focal length f in pixels) in one camera, for optical-axis elevation `a` and
/// azimuth offset β (radians) (Eq. 11).
pub fn verticality_error(delta_theta: f64, delta_r_over_f: f64, a: f64, beta: f64) -> f64 {
    let (sdt, cdt) = delta_theta.sin_cos();
    let num = sdt * a.cos() + delta_r_over_f * a.sin();
    let den = cdt * beta.cos() + sdt * a.cos() * beta.sin() - delta_r_over_f * a.cos() * beta.sin();
    num.atan2(den)
}

/// ω at optical-axis angle φ between the cameras, given ω0 at 90° (Eq. 16–17):
/// `ω = arctan(tan ω0 / cos(φ − 90°))`. Radians in, radians out.
pub fn error_at_axis_angle(omega0: f64, phi: f64) -> f64 {
    (omega0.tan() / (phi - std::f64::consts::FRAC_PI_2).cos()).atan()
}

/// Camera spacing `L = 2·S·tan(θ/2)` for distance S from the cameras' line to the pile and
/// optical-axis angle θ (Eq. 18). Same length unit in and out.
pub fn camera_spacing(distance_s: f64, axis_angle: f64) -> f64 {
    2.0 * distance_s * (axis_angle / 2.0).tan()
}

/// Camera–pile distance `D = √(S² + (L/2)²)` (Eq. 19).
pub fn camera_distance(distance_s: f64, spacing_l: f64) -> f64 {
    distance_s.hypot(spacing_l / 2.0)
}
