//! Image lines to object-image planes (paper Eq. 2–4), the axis plane of a cylinder from its two
//! silhouette tangent planes, and the pile axis as the intersection of two planes (Eq. 5).

use crate::camera::CameraModel;
use crate::Vec3;

/// A line `a·u + b·v + c = 0` in undistorted pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageLine {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

impl ImageLine {
    /// The paper's form `u = k·v + b` (a near-vertical line, Eq. 2): `u − k·v − b = 0`.
    pub fn from_u_of_v(k: f64, b: f64) -> Self {
        Self { a: 1.0, b: -k, c: -b }
    }

    /// The line through two pixels.
    pub fn through(p: (f64, f64), q: (f64, f64)) -> Self {
        let l = Vec3::new(p.0, p.1, 1.0).cross(&Vec3::new(q.0, q.1, 1.0));
        Self { a: l.x, b: l.y, c: l.z }
    }

    pub fn as_vec(&self) -> Vec3 {
        Vec3::new(self.a, self.b, self.c)
    }

    /// Signed value of the line equation at a pixel (its sign says the side).
    pub fn eval(&self, u: f64, v: f64) -> f64 {
        self.a * u + self.b * v + self.c
    }
}

impl CameraModel {
    /// Normal, in the hull frame, of the plane through the optical centre and an image line given
    /// in undistorted pixels: the plane is `Mᵀ·ℓ` (Eq. 3–4) and its normal `Rᵀ·Kᵀ·ℓ`, which does
    /// not depend on t. Not normalised.
    pub fn plane_normal_in_hull(&self, line: &ImageLine) -> Vec3 {
        self.cam_from_hull.transpose() * (self.intrinsics.k().transpose() * line.as_vec())
    }

    /// The same normal written as the paper's Eq. 4, from the entries of M for `u = k·v + b`.
    /// Kept to show that the two forms agree; the nodes use [`Self::plane_normal_in_hull`].
    pub fn plane_normal_eq4(&self, k: f64, b: f64) -> Vec3 {
        let m = self.imaging_matrix();
        Vec3::from_fn(|j, _| k * m[(1, j)] + b * m[(2, j)] - m[(0, j)])
    }
}

/// The plane through a camera that contains a cylinder's axis, from the two planes tangent to
/// the cylinder along its silhouette edges.
///
/// By symmetry the axis plane bisects the two tangent planes. With both normals oriented so that
/// `interior` (any direction from the camera into the silhouette, e.g. the ray through the
/// midpoint between the edges) is on their positive side, the axis plane is where the two
/// angular distances agree, `n̂1·d = n̂2·d`, so its normal is `n̂1 − n̂2`. The image midline of the
/// two edges is only an approximation of this plane (PAPER-NOTES.md).
pub fn axis_plane_from_tangents(n1: &Vec3, n2: &Vec3, interior: &Vec3) -> Option<Vec3> {
    let orient = |n: &Vec3| -> Option<Vec3> {
        let unit = n.try_normalize(1e-300)?;
        Some(if unit.dot(interior) < 0.0 { -unit } else { unit })
    };
    let normal = orient(n1)? - orient(n2)?;
    normal.try_normalize(1e-15)
}

/// The pile direction in the hull frame: the cross product of the two axis-plane normals (Eq. 5).
/// Not normalised; its length is `|n_l|·|n_r|·sin(angle between the planes)`.
pub fn axis_from_planes(n_left: &Vec3, n_right: &Vec3) -> Vec3 {
    n_left.cross(n_right)
}

/// The sine of the angle between two planes given by their normals: near 0 the planes are nearly
/// parallel and their intersection is ill-conditioned (degenerate geometry).
pub fn plane_intersection_sine(n_left: &Vec3, n_right: &Vec3) -> f64 {
    let denom = n_left.norm() * n_right.norm();
    if denom > 0.0 {
        n_left.cross(n_right).norm() / denom
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::Mat3;

    #[test]
    fn eq4_and_homogeneous_forms_agree() {
        let k = Intrinsics {
            width: 2048,
            height: 4096,
            fx: 7360.27,
            fy: 7359.57,
            cx: 1043.91,
            cy: 2071.70,
            dist: [0.0; 5],
        };
        let r = *nalgebra::Rotation3::from_euler_angles(0.3, -1.1, 2.0).matrix();
        let cam = CameraModel::new(k, r, Vec3::new(100.0, 2000.0, -300.0)).unwrap();
        let (kk, bb) = (0.013, 987.5);
        let a = cam.plane_normal_in_hull(&ImageLine::from_u_of_v(kk, bb));
        let b = cam.plane_normal_eq4(kk, bb);
        assert!(a.normalize().cross(&b.normalize()).norm() < 1e-12);
        let _: Mat3 = r;
    }
}
