//! The extractor: finds the pile (full search, or tracking from the last frame), fits both
//! silhouette edges robustly after undistorting their points, and builds the axis plane with
//! its covariance propagated from the fits.

use crate::edges::{edge_points_near, EdgeParams, EdgePoint, GrayView};
use crate::search::{find_pile, Roi, SearchParams};
use nalgebra::{Matrix3, Vector3};
use plumb_model::camera::CameraModel;
use plumb_model::plane::{axis_plane_from_tangents, ImageLine};
use plumb_model::{Mat3, Vec3};

/// Why a frame gave no axis plane.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExtractError {
    #[error("pile not found: no two long near-vertical edges in the search region")]
    NotFound,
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
    pub search: SearchParams,
    /// Fewest edge points per side for a fit.
    pub min_points: usize,
    /// Points further than `max(reject_sigma × RMS, reject_floor_px)` from a fit are outliers.
    pub reject_sigma: f64,
    pub reject_floor_px: f64,
    /// A fit whose inlier RMS exceeds this is not trusted.
    pub max_rms_px: f64,
    /// Track the pile from frame to frame (a full search only on start-up and on loss).
    pub track: bool,
    /// The operator's region of interest; the whole image when `None`.
    pub roi: Option<Roi>,
}

impl Default for ExtractParams {
    fn default() -> Self {
        Self {
            edges: EdgeParams::default(),
            search: SearchParams::default(),
            min_points: 50,
            reject_sigma: 3.0,
            reject_floor_px: 0.3,
            max_rms_px: 1.0,
            track: true,
            roi: None,
        }
    }
}

/// `u = c0 + c1·(v − v0) + c2·(v − v0)²` in distorted pixels: an edge's path through the image,
/// bowed by the lens, used to predict where to look.
#[derive(Debug, Clone, Copy)]
struct Path {
    c: [f64; 3],
    v0: f64,
}

impl Path {
    fn u_at(&self, v: f64) -> f64 {
        let d = v - self.v0;
        self.c[0] + d * (self.c[1] + d * self.c[2])
    }

    /// Robust least squares of the edge points; `None` with too few.
    fn fit(points: &[EdgePoint], keep: &mut Vec<bool>, floor_px: f64) -> Option<Self> {
        keep.clear();
        keep.resize(points.len(), true);
        let mut path = None;
        for _ in 0..4 {
            let kept = points.iter().zip(keep.iter()).filter(|(_, k)| **k);
            let n = kept.clone().count();
            if n < 8 {
                return None;
            }
            let v0 = kept.clone().map(|(p, _)| p.v).sum::<f64>() / n as f64;
            let (mut a, mut b) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
            for (p, _) in kept {
                let d = (p.v - v0) / 1000.0;
                let x = Vector3::new(1.0, d, d * d);
                a += x * x.transpose();
                b += x * p.u;
            }
            let c = a.try_inverse()? * b;
            let p = Self { c: [c[0], c[1] / 1000.0, c[2] / 1e6], v0 };
            let rms = (points
                .iter()
                .zip(keep.iter())
                .filter(|(_, k)| **k)
                .map(|(q, _)| (q.u - p.u_at(q.v)).powi(2))
                .sum::<f64>()
                / n as f64)
                .sqrt();
            let limit = (3.0
                * robust_sigma(
                    points.iter().zip(keep.iter()).filter(|(_, k)| **k).map(|(q, _)| q.u - p.u_at(q.v)),
                    rms,
                ))
            .max(floor_px);
            let mut changed = false;
            for (q, k) in points.iter().zip(keep.iter_mut()) {
                let inside = (q.u - p.u_at(q.v)).abs() <= limit;
                changed |= inside != *k;
                *k = inside;
            }
            path = Some(p);
            if !changed {
                break;
            }
        }
        path
    }
}

/// The spread of residuals that outliers do not inflate: 1.4826 × the median absolute
/// residual (σ for Gaussian residuals), never above the plain RMS.
fn robust_sigma(residuals: impl Iterator<Item = f64>, rms: f64) -> f64 {
    let mut r: Vec<f64> = residuals.map(f64::abs).collect();
    if r.is_empty() {
        return rms;
    }
    let mid = r.len() / 2;
    r.select_nth_unstable_by(mid, f64::total_cmp);
    (1.4826 * r[mid]).min(rms)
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

/// Fits `u = k·v + b` to the points, rejecting outliers in a few rounds.
fn robust_line(pts: &[(f64, f64)], keep: &mut Vec<bool>, p: &ExtractParams) -> Option<LineFit> {
    keep.clear();
    keep.resize(pts.len(), true);
    let mut fit = None;
    for _round in 0..5 {
        let kept = || pts.iter().zip(keep.iter()).filter(|(_, k)| **k).map(|(q, _)| *q);
        let n = kept().count();
        if n < 2 {
            return None;
        }
        let (v0, u0) = kept().fold((0.0, 0.0), |(sv, su), (u, v)| (sv + v, su + u));
        let (v0, u0) = (v0 / n as f64, u0 / n as f64);
        let (svv, svu) = kept().fold((0.0, 0.0), |(a, b), (u, v)| (a + (v - v0).powi(2), b + (v - v0) * (u - u0)));
        if svv <= 0.0 {
            return None;
        }
        let k = svu / svv;
        let ss: f64 = kept().map(|(u, v)| (u - (k * (v - v0) + u0)).powi(2)).sum();
        let rms = (ss / n as f64).sqrt();
        let sigma2 = ss / n.saturating_sub(2).max(1) as f64;
        fit = Some(LineFit { k, b0: u0, v0, var_k: sigma2 / svv, var_b0: sigma2 / n as f64, inliers: n, rms });
        let sigma = robust_sigma(kept().map(|(u, v)| u - (k * (v - v0) + u0)), rms);
        let limit = (p.reject_sigma * sigma).max(p.reject_floor_px);
        let mut changed = false;
        for (&(u, v), kp) in pts.iter().zip(keep.iter_mut()) {
            let inside = (u - (k * (v - v0) + u0)).abs() <= limit;
            changed |= inside != *kp;
            *kp = inside;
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
    /// Whether this frame was tracked from the last (`false`: a full search).
    pub tracked: bool,
}

fn axis_normal(cam: &CameraModel, l1: &ImageLine, l2: &ImageLine, interior: &Vec3) -> Option<Vec3> {
    axis_plane_from_tangents(&cam.plane_normal_in_hull(l1), &cam.plane_normal_in_hull(l2), interior)
}

/// Buffers reused from frame to frame.
#[derive(Debug, Default)]
struct Scratch {
    segment: Vec<f32>,
    left: Vec<EdgePoint>,
    right: Vec<EdgePoint>,
    pts: Vec<(f64, f64)>,
    keep: Vec<bool>,
}

/// Extracts the axis plane frame after frame, tracking the pile between frames.
#[derive(Debug)]
pub struct Extractor {
    pub params: ExtractParams,
    track: Option<(Path, Path)>,
    s: Scratch,
}

impl Extractor {
    pub fn new(params: ExtractParams) -> Self {
        Self { params, track: None, s: Scratch::default() }
    }

    /// The edge points of the last frame (left, right), distorted pixels: what the fits saw.
    pub fn edge_points(&self) -> [&[crate::edges::EdgePoint]; 2] {
        [&self.s.left, &self.s.right]
    }

    /// Forgets the tracked pile: the next frame gets a full search.
    pub fn reset(&mut self) {
        self.track = None;
    }

    /// The axis plane of one frame of camera `cam`.
    pub fn extract(&mut self, img: &GrayView, cam: &CameraModel) -> Result<AxisFit, ExtractError> {
        if self.params.track {
            if let Some(paths) = self.track {
                if let Ok(fit) = self.refine(img, cam, paths, true) {
                    return Ok(fit);
                }
            }
        }
        self.track = None;
        let roi = match self.params.roi {
            Some(r) => r.clamp(img).ok_or(ExtractError::NotFound)?,
            None => Roi::full(img),
        };
        let (l, r) = find_pile(img, roi, &self.params.search).ok_or(ExtractError::NotFound)?;
        // The vote's lines are good to a few px: look wide once, then fit the paths.
        let wide = EdgeParams { search_px: 12, row_step: 8, ..self.params.edges };
        let rows = roi.v0..roi.v1;
        edge_points_near(img, rows.clone(), |v| l.u_at(v), &wide, &mut self.s.segment, &mut self.s.left);
        edge_points_near(img, rows, |v| r.u_at(v), &wide, &mut self.s.segment, &mut self.s.right);
        let floor = self.params.reject_floor_px.max(1.0);
        let pl = Path::fit(&self.s.left, &mut self.s.keep, floor).ok_or(ExtractError::EdgesNotFound {
            left: self.s.left.len(),
            right: self.s.right.len(),
            need: 8,
        })?;
        let pr = Path::fit(&self.s.right, &mut self.s.keep, floor).ok_or(ExtractError::EdgesNotFound {
            left: self.s.left.len(),
            right: self.s.right.len(),
            need: 8,
        })?;
        self.refine(img, cam, (pl, pr), false)
    }

    /// Edge points near the predicted paths, their fits, and the axis plane.
    fn refine(
        &mut self,
        img: &GrayView,
        cam: &CameraModel,
        paths: (Path, Path),
        tracked: bool,
    ) -> Result<AxisFit, ExtractError> {
        let p = self.params;
        let rows = match p.roi.and_then(|r| r.clamp(img)) {
            Some(r) => r.v0..r.v1,
            None => 0..img.height(),
        };
        let s = &mut self.s;
        edge_points_near(img, rows.clone(), |v| paths.0.u_at(v), &p.edges, &mut s.segment, &mut s.left);
        edge_points_near(img, rows, |v| paths.1.u_at(v), &p.edges, &mut s.segment, &mut s.right);
        let need = p.min_points;
        if s.left.len() < need || s.right.len() < need {
            return Err(ExtractError::EdgesNotFound { left: s.left.len(), right: s.right.len(), need });
        }
        let candidates = s.left.len() + s.right.len();
        let mut steps: Vec<f32> = s.left.iter().chain(s.right.iter()).map(|e| e.step.abs()).collect();
        let mid = steps.len() / 2;
        let contrast = if steps.is_empty() {
            0.0
        } else {
            steps.select_nth_unstable_by(mid, f32::total_cmp);
            f64::from(steps[mid])
        };

        // Paths for the next frame, from this frame's points.
        let next =
            (Path::fit(&s.left, &mut s.keep, p.reject_floor_px), Path::fit(&s.right, &mut s.keep, p.reject_floor_px));

        let mut fits = [None, None];
        for (side, edges) in [&s.left, &s.right].into_iter().enumerate() {
            s.pts.clear();
            for e in edges.iter() {
                s.pts.push(cam.intrinsics.undistort_pixel(e.u, e.v).ok_or(ExtractError::Undistort)?);
            }
            fits[side] = robust_line(&s.pts, &mut s.keep, &p);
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
        if fr.u_at(v_mid) <= fl.u_at(v_mid) + 2.0 {
            return Err(ExtractError::Geometry);
        }
        let u_mid = 0.5 * (fl.u_at(v_mid) + fr.u_at(v_mid));
        let k_inv = cam.intrinsics.k().try_inverse().ok_or(ExtractError::Geometry)?;
        let interior = cam.cam_from_hull.transpose() * (k_inv * Vec3::new(u_mid, v_mid, 1.0));
        let (l1, l2) = (fl.line(), fr.line());
        let normal = axis_normal(cam, &l1, &l2, &interior).ok_or(ExtractError::Geometry)?;

        // First-order propagation: numeric Jacobian of the normal w.r.t. (k, b0) of both fits.
        let mut cov = Mat3::zeros();
        for (fit, other, left_side) in [(&fl, &fr, true), (&fr, &fl, false)] {
            for (dk, db, var) in [(1e-6, 0.0, fit.var_k), (0.0, 1e-3, fit.var_b0)] {
                let moved = fit.with(dk, db);
                let (a, b) = if left_side { (moved, other.line()) } else { (other.line(), moved) };
                let n = axis_normal(cam, &a, &b, &interior).ok_or(ExtractError::Geometry)?;
                let n = if n.dot(&normal) < 0.0 { -n } else { n };
                let d = (n - normal) / (dk + db);
                cov += d * d.transpose() * var;
            }
        }
        if let (Some(a), Some(b)) = next {
            self.track = Some((a, b));
        }
        Ok(AxisFit {
            normal_hull: normal,
            normal_cov: cov,
            edge_lines: [l1, l2],
            inliers,
            candidates,
            residual_rms_px: rms,
            contrast,
            tracked,
        })
    }
}

/// One frame without tracking state (tests and tools).
pub fn extract_axis(img: &GrayView, cam: &CameraModel, p: &ExtractParams) -> Result<AxisFit, ExtractError> {
    Extractor::new(ExtractParams { track: false, ..*p }).extract(img, cam)
}
