//! Hull → global rotations: from Euler angles (paper Eq. 6), from inclinometer readings (Eq. 22),
//! and relative to a reference attitude (Eq. 26–27).

use crate::Mat3;
use serde::{Deserialize, Serialize};

/// Euler angles in degrees: roll ω about X, pitch φ about Y, yaw κ about Z.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EulerDeg {
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
}

impl EulerDeg {
    pub fn new(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Self {
        Self { roll_deg, pitch_deg, yaw_deg }
    }

    pub fn is_finite(&self) -> bool {
        self.roll_deg.is_finite() && self.pitch_deg.is_finite() && self.yaw_deg.is_finite()
    }

    /// `R_sg = Rz(κ)·Ry(φ)·Rx(ω)` (Eq. 6).
    pub fn global_from_hull(&self) -> Mat3 {
        rotation_from_euler_deg(self.roll_deg, self.pitch_deg, self.yaw_deg)
    }

    /// The Euler angles of a rotation `Rz(κ)·Ry(φ)·Rx(ω)`, pitch in [−90°, 90°].
    pub fn from_global_from_hull(r: &Mat3) -> Self {
        let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
        let roll = r[(2, 1)].atan2(r[(2, 2)]);
        let yaw = r[(1, 0)].atan2(r[(0, 0)]);
        Self::new(roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees())
    }
}

/// `Rz(κ)·Ry(φ)·Rx(ω)` from degrees (paper Eq. 6, INTERFACES.md §1).
pub fn rotation_from_euler_deg(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Mat3 {
    let (sw, cw) = roll_deg.to_radians().sin_cos();
    let (sp, cp) = pitch_deg.to_radians().sin_cos();
    let (sk, ck) = yaw_deg.to_radians().sin_cos();
    let rx = Mat3::new(1.0, 0.0, 0.0, 0.0, cw, -sw, 0.0, sw, cw);
    let ry = Mat3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rz = Mat3::new(ck, -sk, 0.0, sk, ck, 0.0, 0.0, 0.0, 1.0);
    rz * ry * rx
}

/// Readings of the paper's dual-axis inclinometer (α, β: the sensor axes' angles to the
/// horizontal) and single-axis angle meter (κ), degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InclinometerDeg {
    pub alpha_deg: f64,
    pub beta_deg: f64,
    pub kappa_deg: f64,
}

impl InclinometerDeg {
    /// Euler angles from the readings (Eq. 22): φ = α, ω = asin(sin β / cos α), κ as read.
    /// `None` when the readings are impossible (|sin β / cos α| > 1, or not finite).
    pub fn to_euler(&self) -> Option<EulerDeg> {
        let (a, b) = (self.alpha_deg.to_radians(), self.beta_deg.to_radians());
        let s = b.sin() / a.cos();
        if !(s.is_finite() && s.abs() <= 1.0 && self.kappa_deg.is_finite()) {
            return None;
        }
        Some(EulerDeg::new(s.asin().to_degrees(), self.alpha_deg, self.kappa_deg))
    }
}

/// `R_sg = R(reference)ᵀ · R(current)` (Eq. 26–27): the global frame is the hull frame as it was
/// at the reference attitude.
pub fn global_from_hull_relative(reference: &EulerDeg, current: &EulerDeg) -> Mat3 {
    reference.global_from_hull().transpose() * current.global_from_hull()
}
