//! Robust line fits of the edge points (after undistortion) and the axis plane with its
//! covariance, propagated from the fits.

use crate::edges::{find_edge_points, EdgeParams, EdgePoint, GrayView};
use plumb_model::camera::CameraModel;
use plumb_model::plane::{axis_plane_from_tangents, ImageLine};
use plumb_model::{Mat3, Vec3};

/// Why a frame gave no axis plane.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExtractError {
    #[error("edges not found: {left} left and {right} right edge points (need {need})")]
    EdgesNotFound { left: usize, right: usize, need: usize },
    #[error("poor edge fit: residual RMS {rms_px:.3} px (limit {limit_px:.3})")]
    PoorFit { rms_px: f64, limit_px: f64 },
    #[error("edge points could not be undistorted (outside the calibrated field)")]
    Undistort,
    #[error("the two edges do not bound a pile (they cross or coincide)")]
    Geometry,
}

/// Parameters of the extraction.
#[derive(Debug, Clone, Copy)]
pub struct ExtractParams {
    pub edges: EdgeParams,
    /// Fewest edge points per side for a fit.
    pub min_points: usize,
    /// Points further than `max(reject_sigma × RMS, reject_floor_px)` from a fit are outliers.
    pub reject_sigma: f64,
    pub reject_floor_px: f64,
    /// A fit whose inlier RMS exceeds this is not trusted.
    pub max_rms_px: f64,
}

impl Default for ExtractParams {
    fn default() -> Self {
        Self { edges: EdgeParams::default(), min_points: 50, reject_sigma: 3.0, reject_floor_px: 0.25, max_rms_px: 1.0 }
    }
}

/// Buffers reused from frame to frame.
#[derive(Debug, Default)]
pub struct Scratch {
    left: Vec<EdgePoint>,
    right: Vec<EdgePoint>,
    pts: Vec<(f64, f64)>,
    keep: Vec<bool>,
}

/// A line `u = k·(v − v0) + b0` fitted in undistorted pixels, with its parameter variances
/// (`k` and `b0` are uncorrelated because v is centred at v0).
#[derive(Debug, Clone, Copy)]
struct LineFit {
    k: f64,
    b0: f64,
    v0: f64,
    var_k: f64,
    var_b0: f64,
    inliers: usize,
    rms: f64,
}

impl LineFit {
    fn line(&self) -> ImageLine {
        ImageLine::from_u_of_v(self.k, self.b0 - self.k * self.v0)
    }
    fn with(&self, dk: f64, db: f64) -> ImageLine {
        let k = self.k + dk;
        ImageLine::from_u_of_v(k, self.b0 + db - k * self.v0)
    }
    fn u_at(&self, v: f64) -> f64 {
        self.k * (v - self.v0) + self.b0
    }
}

/// Least squares of u on v over the points marked in `keep`.
fn least_squares(pts: &[(f64, f64)], keep: &[bool]) -> Option<(f64, f64, f64, usize)> {
    let (mut n, mut sv, mut su) = (0usize, 0.0, 0.0);
    for (&(u, v), _) in pts.iter().zip(keep).filter(|(_, k)| **k) {
        n += 1;
        sv += v;
        su += u;
    }
    if n < 2 {
        return None;
    }
    let (v0, u0) = (sv / n as f64, su / n as f64);
    let (mut svv, mut svu) = (0.0, 0.0);
    for (&(u, v), _) in pts.iter().zip(keep).filter(|(_, k)| **k) {
        svv += (v - v0) * (v - v0);
        svu += (v - v0) * (u - u0);
    }
    if svv <= 0.0 {
        return None;
    }
    Some((svu / svv, u0, v0, n))
}

/// Fits `u = k·v + b` to the points, rejecting outliers in a few rounds.
fn robust_fit(pts: &[(f64, f64)], keep: &mut Vec<bool>, p: &ExtractParams) -> Option<LineFit> {
    keep.clear();
    keep.resize(pts.len(), true);
    let mut fit = None;
    for _round in 0..4 {
        let (k, b0, v0, n) = least_squares(pts, keep)?;
        let ss: f64 = pts
            .iter()
            .zip(keep.iter())
            .filter(|(_, k)| **k)
            .map(|(&(u, v), _)| (u - (k * (v - v0) + b0)).powi(2))
            .sum();
        let rms = (ss / n as f64).sqrt();
        let mut svv = 0.0;
        for (&(_, v), _) in pts.iter().zip(keep.iter()).filter(|(_, k)| **k) {
            svv += (v - v0) * (v - v0);
        }
        let dof = (n.saturating_sub(2)).max(1) as f64;
        let sigma2 = ss / dof;
        fit = Some(LineFit { k, b0, v0, var_k: sigma2 / svv, var_b0: sigma2 / n as f64, inliers: n, rms });
        let limit = (p.reject_sigma * rms).max(p.reject_floor_px);
        let mut changed = false;
        for (i, &(u, v)) in pts.iter().enumerate() {
            let inside = (u - (k * (v - v0) + b0)).abs() <= limit;
            if inside != keep[i] {
                keep[i] = inside;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    fit
}

/// The axis plane of one frame, in the hull frame, with the quality of its fits.
#[derive(Debug, Clone, Copy)]
pub struct AxisFit {
    /// Unit normal of the plane through the camera containing the pile's axis.
    pub normal_hull: Vec3,
    /// Covariance of `normal_hull`, propagated from the two line fits.
    pub normal_cov: Mat3,
    /// Left and right silhouette edges, undistorted pixels.
    pub edge_lines: [ImageLine; 2],
    pub inliers: usize,
    pub candidates: usize,
    pub residual_rms_px: f64,
    /// Median grey-level step across the edges.
    pub contrast: f64,
}

fn axis_normal(cam: &CameraModel, l1: &ImageLine, l2: &ImageLine, interior: &Vec3) -> Option<Vec3> {
    axis_plane_from_tangents(&cam.plane_normal_in_hull(l1), &cam.plane_normal_in_hull(l2), interior)
}

/// Extracts the axis plane of the pile from one frame of camera `cam`.
pub fn extract_axis(
    img: &GrayView,
    cam: &CameraModel,
    p: &ExtractParams,
    s: &mut Scratch,
) -> Result<AxisFit, ExtractError> {
    find_edge_points(img, &p.edges, &mut s.left, &mut s.right);
    let need = p.min_points;
    if s.left.len() < need || s.right.len() < need {
        return Err(ExtractError::EdgesNotFound { left: s.left.len(), right: s.right.len(), need });
    }
    let candidates = s.left.len() + s.right.len();
    let mut contrast: Vec<f32> = s.left.iter().chain(s.right.iter()).map(|e| e.step.abs()).collect();
    let mid = contrast.len() / 2;
    contrast.select_nth_unstable_by(mid, f32::total_cmp);
    let contrast = f64::from(contrast[mid]);

    let mut fits = [None, None];
    for (side, edges) in [&s.left, &s.right].into_iter().enumerate() {
        s.pts.clear();
        for e in edges.iter() {
            let (u, v) = cam.intrinsics.undistort_pixel(e.u, e.v).ok_or(ExtractError::Undistort)?;
            s.pts.push((u, v));
        }
        fits[side] = robust_fit(&s.pts, &mut s.keep, p);
    }
    let [Some(fl), Some(fr)] = fits else {
        return Err(ExtractError::EdgesNotFound { left: s.left.len(), right: s.right.len(), need });
    };
    if fl.inliers < need || fr.inliers < need {
        return Err(ExtractError::EdgesNotFound { left: fl.inliers, right: fr.inliers, need });
    }
    let inliers = fl.inliers + fr.inliers;
    let rms = ((fl.rms.powi(2) * fl.inliers as f64 + fr.rms.powi(2) * fr.inliers as f64) / inliers as f64).sqrt();
    if rms > p.max_rms_px {
        return Err(ExtractError::PoorFit { rms_px: rms, limit_px: p.max_rms_px });
    }
    // The interior: the ray through the middle of the silhouette at its middle row.
    let v_mid = 0.5 * (fl.v0 + fr.v0);
    let u_mid = 0.5 * (fl.u_at(v_mid) + fr.u_at(v_mid));
    if fr.u_at(v_mid) <= fl.u_at(v_mid) {
        return Err(ExtractError::Geometry);
    }
    let k_inv = cam.intrinsics.k().try_inverse().ok_or(ExtractError::Geometry)?;
    let interior = cam.cam_from_hull.transpose() * (k_inv * Vec3::new(u_mid, v_mid, 1.0));
    let (l1, l2) = (fl.line(), fr.line());
    let normal = axis_normal(cam, &l1, &l2, &interior).ok_or(ExtractError::Geometry)?;

    // First-order propagation: numeric Jacobian of the normal w.r.t. (k, b0) of both fits.
    let mut cov = Mat3::zeros();
    let steps = [(1e-6, 0.0), (0.0, 1e-3)];
    for (fit, other, left_side) in [(&fl, &fr, true), (&fr, &fl, false)] {
        for (j, &(dk, db)) in steps.iter().enumerate() {
            let moved = fit.with(dk, db);
            let (a, b) = if left_side { (moved, other.line()) } else { (other.line(), moved) };
            let n = axis_normal(cam, &a, &b, &interior).ok_or(ExtractError::Geometry)?;
            let n = if n.dot(&normal) < 0.0 { -n } else { n };
            let h = if j == 0 { dk } else { db };
            let d = (n - normal) / h;
            let var = if j == 0 { fit.var_k } else { fit.var_b0 };
            cov += d * d.transpose() * var;
        }
    }
    Ok(AxisFit {
        normal_hull: normal,
        normal_cov: cov,
        edge_lines: [l1, l2],
        inliers,
        candidates,
        residual_rms_px: rms,
        contrast,
    })
}
