//! Image lines to object-image planes (paper Eq. 2–4), the axis plane of a cylinder from its two
//! silhouette tangent planes, and the pile axis as the intersection of two planes (Eq. 5).

use crate::camera::CameraModel;
use crate::{Mat3, Vec3};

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

    /// The line's point at `t` along the way it runs: at row `t` when it is nearer vertical
    /// than horizontal (an upright camera's limb), else at column `t` (a camera on its side).
    /// `None` for a degenerate line.
    pub fn point_at(&self, t: f64) -> Option<(f64, f64)> {
        let p =
            if self.runs_down() { (-(self.b * t + self.c) / self.a, t) } else { (t, -(self.a * t + self.c) / self.b) };
        (p.0.is_finite() && p.1.is_finite()).then_some(p)
    }

    /// Whether [`Self::point_at`] goes down the rows (else along the columns).
    pub fn runs_down(&self) -> bool {
        self.a.abs() >= self.b.abs()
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

/// The pile direction where N ≥ 2 planes through it meet, with its uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanesAxis {
    /// Unit direction (its sign is arbitrary).
    pub axis: Vec3,
    /// Covariance of the unit direction, on the plane normal to it.
    pub cov: Mat3,
    /// Per plane, `n·a` over its standard deviation: how far (in σ) the plane is from the
    /// axis. All near 0 for two planes, which always meet.
    pub residual_sigmas: Vec<f64>,
}

/// The weighted least-squares intersection of planes through the axis (the cameras' axis
/// planes, hull frame): the unit `a` that minimises `Σ (n_i·a)² / v_i`, where
/// `v_i = aᵀ·C_i·a` is the variance of `n_i·a` from the normal's covariance `C_i`. A first pass
/// weights by `1/|n_i|²`, a second by the `v_i` at its axis.
///
/// Only `n_i`'s component along the axis moves the axis (turning a plane about the axis leaves
/// it), so to first order the direction's covariance is `M⁺`, the pseudo-inverse of
/// `M = Σ n_i·n_iᵀ / v_i` on the plane normal to `a`. For two planes this is the propagation of
/// `n_l × n_r` (Eq. 5). A zero covariance is taken as exact (σ 0). `None` when fewer than two
/// planes are given or they do not fix a direction.
pub fn axis_from_planes_weighted(normals: &[Vec3], covs: &[Mat3]) -> Option<PlanesAxis> {
    if normals.len() < 2 || covs.len() != normals.len() {
        return None;
    }
    let smallest = |m: &Mat3| -> Option<(Vec3, Mat3)> {
        let e = m.symmetric_eigen();
        let (mut order, values) = ([0usize, 1, 2], e.eigenvalues);
        order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
        let [min, a, b] = order;
        // The direction must be fixed: the two other eigenvalues clear of the smallest.
        if !(values[a] > 0.0 && values[a].is_finite() && values[b].is_finite()) {
            return None;
        }
        let (ea, eb) = (e.eigenvectors.column(a).into_owned(), e.eigenvectors.column(b).into_owned());
        let cov = ea * ea.transpose() / values[a] + eb * eb.transpose() / values[b];
        Some((e.eigenvectors.column(min).into_owned(), cov))
    };
    let variance = |a: &Vec3, n: &Vec3, c: &Mat3| (a.transpose() * c * a)[(0, 0)].max(1e-30 * n.norm_squared());
    let unweighted: Mat3 = normals.iter().filter_map(|n| n.try_normalize(1e-300)).map(|n| n * n.transpose()).sum();
    let (mut axis, _) = smallest(&unweighted)?;
    let mut cov = Mat3::zeros();
    for _ in 0..2 {
        let m: Mat3 = normals.iter().zip(covs).map(|(n, c)| n * n.transpose() / variance(&axis, n, c)).sum();
        (axis, cov) = smallest(&m)?;
    }
    let residual_sigmas = normals.iter().zip(covs).map(|(n, c)| n.dot(&axis) / variance(&axis, n, c).sqrt()).collect();
    axis.iter().all(|v| v.is_finite()).then_some(PlanesAxis { axis, cov, residual_sigmas })
}

/// The point of the axis line nearest `near`: on every plane (through the camera centre
/// `centres[i]` with normal `normals[i]`) in the least-squares sense, along the unit `axis`.
pub fn point_on_axis(normals: &[Vec3], centres: &[Vec3], axis: &Vec3, near: &Vec3) -> Option<Vec3> {
    let mut m = axis * axis.transpose();
    let mut rhs = axis * axis.dot(near);
    for (n, c) in normals.iter().zip(centres) {
        let n = n.try_normalize(1e-300)?;
        m += n * n.transpose();
        rhs += n * n.dot(c);
    }
    let p = m.try_inverse()? * rhs;
    p.iter().all(|v| v.is_finite()).then_some(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;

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

    /// Planes through a known axis, from cameras around it.
    fn planes(axis: &Vec3, point: &Vec3, centres: &[Vec3]) -> Vec<Vec3> {
        centres.iter().map(|c| (point - c).cross(axis).normalize()).collect()
    }

    #[test]
    fn n_planes_meet_on_the_axis_and_two_propagate_as_eq5() {
        let axis = Vec3::new(0.004, -0.007, 1.0).normalize();
        let point = Vec3::new(500.0, 30_000.0, 0.0);
        let centres = [
            Vec3::new(-30_000.0, 0.0, 15_000.0),
            Vec3::new(30_000.0, 0.0, 15_000.0),
            Vec3::new(0.0, -5_000.0, 15_000.0),
        ];
        let n = planes(&axis, &point, &centres);
        let c = |s: f64, n: &Vec3| (Mat3::identity() - n * n.transpose()) * s * s;
        let covs: Vec<Mat3> = n.iter().zip([1e-5, 3e-5, 2e-5]).map(|(n, s)| c(s, n)).collect();
        for k in [2, 3] {
            let got = axis_from_planes_weighted(&n[..k], &covs[..k]).unwrap();
            assert!(got.axis.cross(&axis).norm() < 1e-12, "{k} planes");
            assert!(got.residual_sigmas.iter().all(|r| r.abs() < 1e-6));
            let p = point_on_axis(&n[..k], &centres[..k], &got.axis, &Vec3::zeros()).unwrap();
            assert!((p - point).cross(&axis).norm() < 1e-6);
        }
        // Two planes: the same covariance as propagating n_l × n_r.
        let skew = |v: &Vec3| Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0);
        let a = n[0].cross(&n[1]);
        let cov_a = skew(&n[1]) * covs[0] * skew(&n[1]).transpose() + skew(&n[0]) * covs[1] * skew(&n[0]).transpose();
        let u = a.normalize();
        let proj = Mat3::identity() - u * u.transpose();
        let eq5 = proj * cov_a * proj / a.norm_squared();
        let got = axis_from_planes_weighted(&n[..2], &covs[..2]).unwrap().cov;
        assert!((got - eq5).norm() < 1e-6 * eq5.norm(), "{got} vs {eq5}");
        // A third camera narrows it; a plane turned off the axis stands out in σ.
        let three = axis_from_planes_weighted(&n, &covs).unwrap().cov;
        assert!(three.trace() < got.trace());
        let mut off = n.clone();
        off[2] = (off[2] + axis * 2e-4).normalize();
        let r = axis_from_planes_weighted(&off, &covs).unwrap().residual_sigmas;
        assert!(r.iter().map(|r| r.abs()).fold(0.0, f64::max) > 3.0, "{r:?}");
        // Parallel planes fix no direction.
        assert!(axis_from_planes_weighted(&[n[0], n[0]], &covs[..2]).is_none());
    }
}
