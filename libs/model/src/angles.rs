//! The reported angles of a pile axis in the global frame (paper Eq. 8–9, INTERFACES.md §1).

use crate::Vec3;
use serde::{Deserialize, Serialize};

/// Verticality, roll, pitch, inclination and lean azimuth of a pile axis, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PileAngles {
    /// atan(z / √(x²+y²)); 90 is perfectly vertical (Eq. 8).
    pub verticality_deg: f64,
    /// atan(z / x) in (−90, 90] (Eq. 9).
    pub roll_deg: f64,
    /// atan(z / y) in (−90, 90] (Eq. 9).
    pub pitch_deg: f64,
    /// 90 − verticality: the tilt from vertical.
    pub inclination_deg: f64,
    /// atan2(y, x) in [0, 360): where the top leans to, from +X towards +Y.
    pub azimuth_deg: f64,
}

/// The axis oriented upward (z ≥ 0); the sign of a cross product is arbitrary.
pub fn upward(axis: &Vec3) -> Vec3 {
    if axis.z < 0.0 {
        -axis
    } else {
        *axis
    }
}

/// atan(z / c) in (−90°, 90°], with c = 0 giving 90°.
fn atan_ratio_deg(z: f64, c: f64) -> f64 {
    if c == 0.0 {
        90.0
    } else {
        (z / c).atan().to_degrees()
    }
}

impl PileAngles {
    /// The angles of an axis in the global frame; `None` for a zero or non-finite vector.
    pub fn from_axis_global(axis_global: &Vec3) -> Option<Self> {
        let n = axis_global.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        let l = upward(&(axis_global / n));
        let horizontal = l.x.hypot(l.y);
        // atan2 of the two small/large legs keeps full precision near vertical.
        let inclination_deg = horizontal.atan2(l.z).to_degrees();
        let mut azimuth_deg = l.y.atan2(l.x).to_degrees();
        if azimuth_deg < 0.0 {
            azimuth_deg += 360.0;
        }
        if azimuth_deg >= 360.0 {
            azimuth_deg -= 360.0;
        }
        Some(Self {
            verticality_deg: 90.0 - inclination_deg,
            roll_deg: atan_ratio_deg(l.z, l.x),
            pitch_deg: atan_ratio_deg(l.z, l.y),
            inclination_deg,
            azimuth_deg,
        })
    }

    /// An axis direction with a given inclination and lean azimuth (the inverse, for simulation).
    pub fn axis_from_inclination(inclination_deg: f64, azimuth_deg: f64) -> Vec3 {
        let (si, ci) = inclination_deg.to_radians().sin_cos();
        let (sa, ca) = azimuth_deg.to_radians().sin_cos();
        Vec3::new(si * ca, si * sa, ci)
    }
}

/// The difference a − b of two angles in degrees, wrapped into (−180, 180].
pub fn wrap_diff_deg(a: f64, b: f64) -> f64 {
    let mut d = (a - b) % 360.0;
    if d > 180.0 {
        d -= 360.0;
    }
    if d <= -180.0 {
        d += 360.0;
    }
    d
}

/// The difference of two roll or pitch angles, which live on (−90, 90] and wrap at ±90°:
/// 89.9 and −89.9 are 0.2° apart (both nearly vertical).
pub fn wrap_diff_half_turn_deg(a: f64, b: f64) -> f64 {
    let mut d = (a - b) % 180.0;
    if d > 90.0 {
        d -= 180.0;
    }
    if d <= -90.0 {
        d += 180.0;
    }
    d
}
