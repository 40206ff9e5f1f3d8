//! The pinhole camera with OpenCV distortion (paper Eq. 1): intrinsics K, hull→camera pose, the
//! imaging matrix M = K·[R | t], projection, and distortion/undistortion of points.

use crate::{Mat3, Vec3};
use nalgebra::{Matrix3x4, Vector2};
use serde::{Deserialize, Serialize};

/// Errors of the camera model: every one names what was wrong.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ModelError {
    #[error("intrinsics: {0} must be finite and positive, got {1}")]
    BadIntrinsic(&'static str, f64),
    #[error("intrinsics: distortion coefficients must be finite")]
    BadDistortion,
    #[error("R_hull_cam is not a rotation (|RᵀR − I| = {0:.2e}, det = {1:.6})")]
    NotARotation(f64, f64),
    #[error("t_hull_cam_mm must be finite")]
    BadTranslation,
}

/// Pinhole intrinsics in pixels and OpenCV distortion `[k1, k2, p1, p2, k3]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    #[serde(default)]
    pub dist: [f64; 5],
}

impl Intrinsics {
    /// Checks that the numbers can describe a camera.
    pub fn validate(&self) -> Result<(), ModelError> {
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::BadIntrinsic(name, v));
            }
        }
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(ModelError::BadIntrinsic(name, v));
            }
        }
        if self.width == 0 {
            return Err(ModelError::BadIntrinsic("width", 0.0));
        }
        if self.height == 0 {
            return Err(ModelError::BadIntrinsic("height", 0.0));
        }
        if self.dist.iter().any(|d| !d.is_finite()) {
            return Err(ModelError::BadDistortion);
        }
        Ok(())
    }

    /// The intrinsic matrix K.
    pub fn k(&self) -> Mat3 {
        Mat3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Whether the distortion coefficients are all zero (then (un)distortion is the identity).
    pub fn is_pinhole(&self) -> bool {
        self.dist.iter().all(|d| *d == 0.0)
    }

    /// OpenCV's distortion of normalised image coordinates (x, y) = (X/Z, Y/Z).
    pub fn distort_normalized(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        (xd, yd)
    }

    /// Normalised undistorted coordinates of a distorted pixel.
    ///
    /// Newton's method on the distortion map, started at the distorted point: it converges to
    /// machine precision in a few steps for any lens OpenCV's model describes well, where OpenCV's
    /// own fixed-point loop stops after a set count. Returns `None` when it does not converge
    /// (a pixel far outside the calibrated field).
    pub fn undistort_pixel_normalized(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let xd = (u - self.cx) / self.fx;
        let yd = (v - self.cy) / self.fy;
        if self.is_pinhole() {
            return Some((xd, yd));
        }
        let [k1, k2, p1, p2, k3] = self.dist;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..30 {
            let (fx, fy) = self.distort_normalized(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-15 && ey.abs() < 1e-15 {
                return Some((x, y));
            }
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
            // Jacobian of distort_normalized at (x, y).
            let j11 = radial + 2.0 * x * x * dradial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x;
            let j12 = 2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
            let j21 = 2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
            let j22 = radial + 2.0 * y * y * dradial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x;
            let det = j11 * j22 - j12 * j21;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        let (fx, fy) = self.distort_normalized(x, y);
        ((fx - xd).abs() < 1e-12 && (fy - yd).abs() < 1e-12).then_some((x, y))
    }

    /// The distorted pixel of an undistorted one (the inverse of [`Self::undistort_pixel`]).
    pub fn distort_pixel(&self, u: f64, v: f64) -> (f64, f64) {
        let (x, y) = self.distort_normalized((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        (self.fx * x + self.cx, self.fy * y + self.cy)
    }

    /// The undistorted pixel (in the ideal pinhole image with the same K) of a distorted pixel.
    pub fn undistort_pixel(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let (x, y) = self.undistort_pixel_normalized(u, v)?;
        Some((self.fx * x + self.cx, self.fy * y + self.cy))
    }
}

/// A calibrated camera: intrinsics and the hull→camera pose `X_cam = R·X_hull + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    pub intrinsics: Intrinsics,
    /// `R_hull_cam`: rotates hull-frame vectors into the camera frame.
    pub cam_from_hull: Mat3,
    /// `t_hull_cam_mm`: the hull origin in camera coordinates, mm.
    pub t_cam_from_hull_mm: Vec3,
    /// 1σ of the camera's orientation in the hull frame, radians, about any axis (the rig's
    /// optional `sigma_rotation_deg`, which `calib extrinsics` fills); 0 when taken as exact.
    pub rotation_sigma_rad: f64,
    /// A rolling shutter's readout, seconds: the first row is exposed this long before the
    /// last, and the frame's exposure time is its middle row's (the rig's optional
    /// `readout_ms`); 0 for a global shutter.
    pub readout_s: f64,
}

impl CameraModel {
    /// Builds and validates a camera (K positive, R orthonormal with det +1, t finite).
    pub fn new(intrinsics: Intrinsics, cam_from_hull: Mat3, t_cam_from_hull_mm: Vec3) -> Result<Self, ModelError> {
        intrinsics.validate()?;
        let ortho = (cam_from_hull.transpose() * cam_from_hull - Mat3::identity()).norm();
        let det = cam_from_hull.determinant();
        if !(ortho.is_finite() && ortho < 1e-3 && (det - 1.0).abs() < 1e-3) {
            return Err(ModelError::NotARotation(ortho, det));
        }
        if t_cam_from_hull_mm.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::BadTranslation);
        }
        Ok(Self { intrinsics, cam_from_hull, t_cam_from_hull_mm, rotation_sigma_rad: 0.0, readout_s: 0.0 })
    }

    /// The camera's optical centre in the hull frame, mm: `−Rᵀ·t`.
    pub fn centre_in_hull_mm(&self) -> Vec3 {
        -(self.cam_from_hull.transpose() * self.t_cam_from_hull_mm)
    }

    /// The optical axis (camera +z) in the hull frame.
    pub fn optical_axis_in_hull(&self) -> Vec3 {
        self.cam_from_hull.transpose() * Vec3::z()
    }

    /// The imaging matrix M = K·[R | t] (paper Eq. 1).
    pub fn imaging_matrix(&self) -> Matrix3x4<f64> {
        let mut rt = Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.cam_from_hull);
        rt.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t_cam_from_hull_mm);
        self.intrinsics.k() * rt
    }

    /// A hull-frame point in camera coordinates, mm.
    pub fn to_camera(&self, p_hull_mm: &Vec3) -> Vec3 {
        self.cam_from_hull * p_hull_mm + self.t_cam_from_hull_mm
    }

    /// Projects a hull-frame point to a (distorted) pixel; `None` behind the camera.
    pub fn project(&self, p_hull_mm: &Vec3) -> Option<Vector2<f64>> {
        let pc = self.to_camera(p_hull_mm);
        if pc.z <= 0.0 {
            return None;
        }
        let (xd, yd) = self.intrinsics.distort_normalized(pc.x / pc.z, pc.y / pc.z);
        let k = &self.intrinsics;
        Some(Vector2::new(k.fx * xd + k.cx, k.fy * yd + k.cy))
    }

    /// The hull-frame direction of the ray through a distorted pixel.
    pub fn ray_in_hull(&self, u: f64, v: f64) -> Option<Vec3> {
        let (x, y) = self.intrinsics.undistort_pixel_normalized(u, v)?;
        Some(self.cam_from_hull.transpose() * Vec3::new(x, y, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lens() -> Intrinsics {
        Intrinsics {
            width: 2048,
            height: 4096,
            fx: 7360.27,
            fy: 7359.57,
            cx: 1043.91,
            cy: 2071.70,
            dist: [-0.12, 0.31, 4e-4, -3e-4, -0.2],
        }
    }

    #[test]
    fn undistortion_inverts_distortion_across_the_image() {
        let k = lens();
        for (u, v) in [(0.0, 0.0), (2047.0, 4095.0), (1000.0, 2000.0), (10.0, 3900.0)] {
            let (x, y) = k.undistort_pixel_normalized(u, v).unwrap();
            let (xd, yd) = k.distort_normalized(x, y);
            assert!((k.fx * xd + k.cx - u).abs() < 1e-9);
            assert!((k.fy * yd + k.cy - v).abs() < 1e-9);
        }
    }

    #[test]
    fn rejects_bad_numbers() {
        let mut k = lens();
        k.fx = f64::NAN;
        assert!(k.validate().is_err());
        let r = Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0);
        assert!(matches!(CameraModel::new(lens(), r, Vec3::zeros()), Err(ModelError::NotARotation(..))));
    }

    #[test]
    fn projection_round_trips_through_rays() {
        let cam = CameraModel::new(lens(), Mat3::identity(), Vec3::new(10.0, -20.0, 30.0)).unwrap();
        let p = Vec3::new(120.0, -300.0, 4000.0);
        let px = cam.project(&p).unwrap();
        let ray = cam.ray_in_hull(px.x, px.y).unwrap();
        let to_p = p - cam.centre_in_hull_mm();
        assert!(ray.normalize().cross(&to_p.normalize()).norm() < 1e-12);
    }
}
