//! The extractor: finds the pile (full search, or tracking from the last frame), fits both
//! silhouette edges robustly after undistorting their points, checks that they are one pile's
//! (enough points, small residuals, straight over their length, seen together over the height),
//! and builds the axis plane with its covariance: the fits' own, with the correlation of
//! neighbouring points (heteroscedasticity- and autocorrelation-consistent), plus a floor for
//! what residuals cannot show (a bias along the edge from the tone curve or the blur).

use crate::edges::{edge_points_both, Background, EdgeParams, EdgePoint, EdgeScratch};
use crate::hue::{HueSpread, Verdict as HueVerdict};
use crate::image::ImageView;
use crate::search::{find_pile, Roi, SearchParams};
use crate::turn::Turn;
use nalgebra::{Matrix3, Vector3};
use plumb_model::camera::CameraModel;
use plumb_model::plane::{axis_plane_from_tangents, ImageLine};
use plumb_model::{Mat3, Vec3};

/// Edge parameters for the pile's left and right edges: the background lies left of the one,
/// right of the other.
fn per_side(p: EdgeParams) -> (EdgeParams, EdgeParams) {
    (EdgeParams { background: Background::Left, ..p }, EdgeParams { background: Background::Right, ..p })
}

/// Why a frame gave no axis plane.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExtractError {
    #[error("no two near-vertical edges seen together")]
    NotFound,
    #[error("{left} left and {right} right edge points, need {need}")]
    EdgesNotFound { left: usize, right: usize, need: usize },
    #[error("residual {rms_px:.2} px, limit {limit_px:.2}")]
    PoorFit { rms_px: f64, limit_px: f64 },
    #[error("{side} edge not straight: off {offset_px:.2} px over a quarter")]
    Bends { side: &'static str, offset_px: f64 },
    #[error("edges seen together over {share:.0}% of the height")]
    Coverage { share: f64 },
    #[error("{side} edge: only {share:.0}% of its points on one line")]
    Scattered { side: &'static str, share: f64 },
    #[error("edge points outside the calibrated field")]
    Undistort,
    #[error("the two edges do not bound a pile")]
    Geometry,
}

impl ExtractError {
    /// Whether the pile was not found at all (rather than found and failing a check).
    pub fn is_not_found(&self) -> bool {
        matches!(self, Self::NotFound | Self::EdgesNotFound { .. })
    }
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
    /// A quarter of an edge whose mean residual is further than this from the line (and than
    /// its own noise allows, plus a quarter of the edge's width: biases along a blurred or
    /// compressed edge vary by that much) means the edge is not straight: not one cylinder's.
    pub max_bend_px: f64,
    /// The share of the silhouette's rows where both edges must be seen.
    pub min_coverage: f64,
    /// The share of an edge's points that must lie on its line.
    pub min_inlier_share: f64,
    /// The floor of σ: an edge position bias that residuals do not show, px, ...
    pub bias_floor_px: f64,
    /// ... plus this share of the edge's width (blur makes tone-curve biases grow) ...
    pub bias_per_width: f64,
    /// ... plus, in a frame with coarse chroma (`ImageView::coarse_chroma`), this much times the
    /// share of the edge's step that is hue: such chroma is coded over 2×2 pixels and
    /// quantised harder than luma, and its step lands a tenth of a pixel or two off, the same
    /// way along a near-vertical edge (measured on 4:2:0 JPEG: BENCHMARKS.md, "4:2:0").
    pub coarse_chroma_bias_px: f64,
    /// Tell a colour frame's coarse hue from its pixels when its source does not say
    /// ([`crate::hue`]: an RGB frame that went through 4:2:0 JPEG), once per stream.
    pub detect_coarse_hue: bool,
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
            max_bend_px: 0.5,
            min_coverage: 0.02,
            min_inlier_share: 0.5,
            bias_floor_px: 0.015,
            bias_per_width: 0.03,
            coarse_chroma_bias_px: 0.1,
            detect_coarse_hue: true,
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
        let (mut residuals, mut kept_abs) = (Vec::with_capacity(points.len()), Vec::with_capacity(points.len()));
        for _ in 0..4 {
            let kept = points.iter().zip(keep.iter()).filter(|(_, k)| **k);
            let n = kept.clone().count();
            if n < 8 {
                return None;
            }
            let v0 = kept.clone().map(|(p, _)| p.v).sum::<f64>() / n as f64;
            // The normal equations from the moments of d = (v − v0)/1000: Σdᵏ (k ≤ 4) and Σu·dᵏ
            // (k ≤ 2), the same products summed in the same order as Σ x·xᵀ with x = (1, d, d²).
            let (mut m, mut mu) = ([0.0f64; 5], [0.0f64; 3]);
            for (p, _) in kept {
                let d = (p.v - v0) / 1000.0;
                let d2 = d * d;
                m[0] += 1.0;
                m[1] += d;
                m[2] += d2;
                m[3] += d * d2;
                m[4] += d2 * d2;
                mu[0] += p.u;
                mu[1] += d * p.u;
                mu[2] += d2 * p.u;
            }
            let a = Matrix3::new(m[0], m[1], m[2], m[1], m[2], m[3], m[2], m[3], m[4]);
            let b = Vector3::new(mu[0], mu[1], mu[2]);
            let c = a.try_inverse()? * b;
            let p = Self { c: [c[0], c[1] / 1000.0, c[2] / 1e6], v0 };
            // Every point's residual once a round: the kept ones give the spread, all of them
            // who is kept next.
            residuals.clear();
            residuals.extend(points.iter().map(|q| q.u - p.u_at(q.v)));
            kept_abs.clear();
            kept_abs.extend(residuals.iter().zip(keep.iter()).filter(|(_, k)| **k).map(|(r, _)| r.abs()));
            let rms = (kept_abs.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt();
            let limit = (3.0 * robust_sigma(&mut kept_abs, rms)).max(floor_px);
            let mut changed = false;
            for (r, k) in residuals.iter().zip(keep.iter_mut()) {
                let inside = r.abs() <= limit;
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
/// `abs_residuals` are reordered.
fn robust_sigma(abs_residuals: &mut [f64], rms: f64) -> f64 {
    if abs_residuals.is_empty() {
        return rms;
    }
    let mid = abs_residuals.len() / 2;
    abs_residuals.select_nth_unstable_by(mid, f64::total_cmp);
    (1.4826 * abs_residuals[mid]).min(rms)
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
    /// Rows the inliers span, first and last.
    span: (f64, f64),
    /// The largest mean residual of a quarter of the inliers, px, and what noise allows there.
    bend: (f64, f64),
    /// Variances of `k` and `b0` from the choice between the plain and the stretched line (added
    /// to the measurement's σ, not to the fit's own checks).
    doubt: (f64, f64),
    /// How the line moves when every inlier moves by `(v − v0)²` px across: `(Δb0, Δk)`. A
    /// line's own moves it follows exactly; a bow (a rolling shutter's shear down a limb) it
    /// follows by where its points lie and weigh.
    bow: (f64, f64),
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

/// One undistorted edge point, its weight, and the stretch of its edge it belongs to.
#[derive(Debug, Clone, Copy)]
struct Sample {
    u: f64,
    v: f64,
    /// Relative weight: the squared step across the edge over the edge's median (the area
    /// method's noise, and its biases, go as 1/step), within [0.1, 3].
    w: f64,
    /// The stretch of the edge with one background and one paint (see [`stretches`]).
    stretch: usize,
}

/// Most stretches an edge is cut into: sky and sea, painted bands, a ring.
const STRETCHES: usize = 6;
/// Parameters of a line fit: intercept, slope, and an offset per stretch after the first.
const PARAMS: usize = STRETCHES + 1;
type Mat = nalgebra::SMatrix<f64, PARAMS, PARAMS>;
type Vector = nalgebra::SVector<f64, PARAMS>;

/// Cuts an edge (its points in row order, with their flanks' luma, outside then inside) into at
/// most six stretches where the levels on both sides stay the same, at the rows where they
/// change most (the horizon, a painted band): binary segmentation on the levels, each cut
/// worth at least `min_change` grey levels, each stretch at least 40 points.
///
/// Why: an edge locator's bias depends on the levels across the edge (a camera's tone curve
/// bends a blurred step; a pile's shading curves near its limb), so it is constant along a
/// stretch and jumps between stretches, where the contrast changes and often flips sign. A
/// line with one intercept per stretch and one slope keeps those jumps out of the slope.
fn stretches(levels: &[(f32, f32)], min_change: f32) -> Vec<usize> {
    let n = levels.len();
    let mut cuts: Vec<usize> = Vec::new();
    let mut spans = vec![(0usize, n)];
    const MIN: usize = 40;
    while cuts.len() + 1 < STRETCHES {
        let mut best: Option<(f32, usize, usize)> = None;
        for (si, &(a, b)) in spans.iter().enumerate() {
            if b - a < 2 * MIN {
                continue;
            }
            // Prefix sums of both levels over the span.
            let mut pre = vec![(0.0f64, 0.0f64); b - a + 1];
            for (i, l) in levels[a..b].iter().enumerate() {
                pre[i + 1] = (pre[i].0 + f64::from(l.0), pre[i].1 + f64::from(l.1));
            }
            for m in a + MIN..=b - MIN {
                let (n1, n2) = ((m - a) as f64, (b - m) as f64);
                let (l1, l2) = (pre[m - a], (pre[b - a].0 - pre[m - a].0, pre[b - a].1 - pre[m - a].1));
                let d = ((l1.0 / n1 - l2.0 / n2).powi(2) + (l1.1 / n1 - l2.1 / n2).powi(2)).sqrt() as f32;
                // Weighted so a cut near the middle of a long span wins over one at an end.
                let score = d * ((n1 * n2) / (n1 + n2)).sqrt() as f32;
                if d >= min_change && best.is_none_or(|(s, _, _)| score > s) {
                    best = Some((score, si, m));
                }
            }
        }
        let Some((_, si, m)) = best else { break };
        let (a, b) = spans.remove(si);
        spans.push((a, m));
        spans.push((m, b));
        cuts.push(m);
    }
    cuts.sort_unstable();
    (0..n).map(|i| cuts.iter().filter(|c| i >= **c).count()).collect()
}

/// A line's weighted least squares: `[b0, k, δ₁, …]` (the offsets of stretches 1… from
/// stretch 0), the row centring, and the inverse normal matrix.
struct Solution {
    coef: Vector,
    v0: f64,
    inv: Mat,
}

impl Solution {
    fn residual(&self, q: &Sample) -> f64 {
        let offset = if q.stretch > 0 && q.stretch < STRETCHES { self.coef[1 + q.stretch] } else { 0.0 };
        q.u - self.coef[0] - self.coef[1] * (q.v - self.v0) - offset
    }
}

/// Weighted least squares of `u = b0 + k·(v − v0) + δ(stretch)`, from per-stretch sums (the
/// stretch indicators are orthogonal, so the normal matrix needs no per-point products).
/// `None` when singular.
fn solve_line(pts: &[Sample], keep: &[bool]) -> Option<Solution> {
    // Per stretch: Σw, Σwv, Σwv², Σwu, Σwuv. A stretch is a run of points in row order, so
    // its sums are kept in registers over the run (through memory, each sum's adds would wait
    // on the last one's store). The adds are the same, in the same order.
    let mut sums = [[0.0f64; 5]; STRETCHES];
    let (mut run, mut t) = (0usize, sums[0]);
    for (q, _) in pts.iter().zip(keep).filter(|(_, k)| **k) {
        let j = q.stretch.min(STRETCHES - 1);
        if j != run {
            sums[run] = t;
            (run, t) = (j, sums[j]);
        }
        t[0] += q.w;
        t[1] += q.w * q.v;
        t[2] += q.w * q.v * q.v;
        t[3] += q.w * q.u;
        t[4] += q.w * q.u * q.v;
    }
    sums[run] = t;
    let total = |i: usize| sums.iter().map(|t| t[i]).sum::<f64>();
    let n = total(0);
    if keep.iter().filter(|k| **k).count() < 4 || n <= 0.0 {
        return None;
    }
    let v0 = total(1) / n;
    // Centred: Σwx = 0 over all, Σwx² and Σwxu about v0, and per stretch Σwx, Σwu.
    let (mut a, mut b) = (Mat::zeros(), Vector::zeros());
    a[(0, 0)] = n;
    a[(1, 1)] = total(2) - n * v0 * v0;
    b[0] = total(3);
    b[1] = total(4) - v0 * total(3);
    for (j, t) in sums.iter().enumerate().skip(1) {
        let sx = t[1] - t[0] * v0;
        a[(0, 1 + j)] = t[0];
        a[(1 + j, 0)] = t[0];
        a[(1, 1 + j)] = sx;
        a[(1 + j, 1)] = sx;
        // A stretch without points has no offset.
        a[(1 + j, 1 + j)] = if t[0] > 0.0 { t[0] } else { 1.0 };
        b[1 + j] = t[3];
    }
    let inv = a.try_inverse()?;
    Some(Solution { coef: inv * b, v0, inv })
}

/// Fits an edge's line `u = k·v + b` to its points (undistorted, in row order), rejecting
/// outliers in a few rounds. Where the edge has stretches (see [`stretches`]), their offsets
/// are taken out when they are significant (|t| ≥ 3) and small (a bias, not another object's
/// edge: under `max_offset_px`, which grows with the blur); otherwise the plain line, which is
/// steadier. The parameter variances allow for correlated neighbours (batch means over 16
/// blocks).
fn robust_line(pts: &[Sample], keep: &mut Vec<bool>, p: &ExtractParams, max_offset_px: f64) -> Option<LineFit> {
    let plain: Vec<Sample> = pts.iter().map(|q| Sample { stretch: 0, ..*q }).collect();
    keep.clear();
    keep.resize(pts.len(), true);
    let (fit, _) = robust_line_with(&plain, keep, p)?;
    // Stretches counted from the first one here: part of an edge (the halves of the
    // straightness test) may start in a later stretch, and the line's intercept is the first
    // stretch's (with none of its points, the intercept and the offsets are one unknown).
    let first = pts.first().map_or(0, |q| q.stretch);
    if pts.iter().all(|q| q.stretch == first) {
        return Some(fit);
    }
    let rebased: Vec<Sample> = pts.iter().map(|q| Sample { stretch: q.stretch.saturating_sub(first), ..*q }).collect();
    let mut trial = keep.clone();
    let Some((cut, offsets)) = robust_line_with(&rebased, &mut trial, p) else { return Some(fit) };
    let t_max = offsets.iter().map(|(_, t)| t.abs()).fold(0.0, f64::max);
    // Near the threshold the choice between the two lines is a toss-up, and the lines'
    // difference is an uncertainty of its own (model averaging: p·(1 − p)·Δ², up to ¼·Δ² at
    // |t| = 3, nothing once |t| ≥ 6 makes the choice plain).
    let doubt = 0.25 * ((6.0 - t_max) / 3.0).clamp(0.0, 1.0);
    let widen = |mut f: LineFit| {
        f.doubt = (doubt * (cut.k - fit.k).powi(2), doubt * (cut.b0 - fit.b0).powi(2));
        f
    };
    if t_max >= 3.0 && offsets.iter().all(|(d, _)| d.abs() < max_offset_px) {
        *keep = trial;
        Some(widen(cut))
    } else {
        Some(widen(fit))
    }
}

/// An edge's line, straight over its whole length: the two halves of its points, fitted on
/// their own, must agree on the slope (within 4σ of their difference, or `min_bend_px` over a
/// quarter of the edge: biases along a blurred or compressed edge bend it by a few tenths of a
/// pixel, smoothly), and no quarter's mean residual may pass `max_quarter_px`. Where they do
/// not, something else's edge runs along the pile's over part of its height (a wire hanging
/// beside the limb, dark like the pile, or a sleeve's edge nearly in line): an eighth of the
/// points is dropped at the end of the half that one line explains clearly worse (where a
/// sleeve over the top meets the pile), else at the end further off the whole's line, down to
/// five eighths of the points. `Err` with how far the edge bends when it stays bent.
fn straight_line(
    pts: &[Sample],
    keep: &mut Vec<bool>,
    p: &ExtractParams,
    limits: BendLimits,
) -> Result<Option<LineFit>, f64> {
    let (mut lo, mut hi) = (0usize, pts.len());
    let eighth = pts.len() / 8;
    let mut sub_keep = Vec::new();
    for trim in 0..=3 {
        let part = &pts[lo..hi];
        let Some(fit) = robust_line(part, &mut sub_keep, p, limits.max_offset_px) else { return Ok(None) };
        let bend = bend_of(part, p, &limits, &fit);
        if bend.score <= 1.0 {
            keep.clear();
            keep.resize(pts.len(), false);
            keep[lo..hi].copy_from_slice(&sub_keep);
            return Ok(Some(fit));
        }
        if eighth < 4 || trim == 3 {
            return Err(bend.bend_px);
        }
        // Drop the eighth at the end of the half that one line explains clearly worse (all its
        // points, outliers too): the other thing's edge runs along that end and meets the
        // pile's in that half. Failing a clear answer (a smooth bow), the end further off the
        // whole's line.
        let half = part.len() / 2;
        let spread = |q: &[Sample], f: &LineFit| {
            let ss: f64 = q.iter().map(|s| s.w * (s.u - f.u_at(s.v)).powi(2)).sum();
            (ss / q.iter().map(|s| s.w).sum::<f64>().max(1e-300)).sqrt()
        };
        let spreads = bend.halves.as_ref().map(|(a, b)| (spread(&part[..half], a), spread(&part[half..], b)));
        let drop_first = match spreads {
            Some((first, last)) if first > 1.5 * last || last > 1.5 * first => first > last,
            _ => {
                let off = |q: &[Sample]| {
                    q.iter().map(|s| (s.u - fit.u_at(s.v)).abs() * s.w).sum::<f64>() / q.len().max(1) as f64
                };
                off(&part[..eighth]) > off(&part[part.len() - eighth..])
            }
        };
        if drop_first {
            lo += eighth;
        } else {
            hi -= eighth;
        }
    }
    Ok(None)
}

/// How far an edge may stray from straight before it is taken for two things' edges.
#[derive(Debug, Clone, Copy)]
struct BendLimits {
    /// A stretch's offset that may be fitted (`robust_line`).
    max_offset_px: f64,
    /// The halves' slopes may differ by 4σ, or by this over a quarter of the edge.
    min_bend_px: f64,
    /// A quarter's mean residual beyond this (or beyond what its noise allows) bends the edge.
    max_quarter_px: f64,
}

/// How bent an edge is.
struct Bend {
    /// The worse of the two tests against its limit: above 1, bent. The halves' slopes apart
    /// (in 4σ, when also beyond `min_bend_px`), and the worst quarter's mean residual.
    score: f64,
    /// The halves' slopes apart over a quarter of the edge, or the worst quarter's residual, px.
    bend_px: f64,
    /// The halves' own fits (first, last), when each had the points for one.
    halves: Option<(LineFit, LineFit)>,
}

/// The halves of `part` fitted on their own against the whole's `fit`, and its quarters'
/// residuals. Too few points in a half to tell: the halves pass.
fn bend_of(part: &[Sample], p: &ExtractParams, limits: &BendLimits, fit: &LineFit) -> Bend {
    let half = part.len() / 2;
    let quarter_limit = limits.max_quarter_px.max(fit.bend.1);
    let quarters = Bend { score: fit.bend.0 / quarter_limit.max(1e-9), bend_px: fit.bend.0, halves: None };
    let line = |q: &[Sample]| robust_line(q, &mut Vec::new(), p, limits.max_offset_px);
    let Some((a, b)) = line(&part[..half]).zip(line(&part[half..])) else { return quarters };
    let dk = (a.k - b.k).abs();
    let bend_px = dk * 0.25 * (fit.span.1 - fit.span.0).abs();
    let t = dk / (a.var_k + b.var_k).sqrt().max(1e-300);
    // Bent only when beyond both the noise (4σ) and `min_bend_px`.
    let score = (t / 4.0).min(bend_px / limits.min_bend_px.max(1e-9));
    let halves = Some((a, b));
    if score >= quarters.score {
        Bend { score, bend_px, halves }
    } else {
        Bend { halves, ..quarters }
    }
}

/// One robust fit; its line, and each stretch's offset with its t-statistic.
fn robust_line_with(pts: &[Sample], keep: &mut Vec<bool>, p: &ExtractParams) -> Option<(LineFit, Vec<(f64, f64)>)> {
    if keep.len() != pts.len() {
        keep.clear();
        keep.resize(pts.len(), true);
    }
    let mut fit = None;
    let root_w: Vec<f64> = pts.iter().map(|q| q.w.sqrt()).collect();
    // Every point's standardised residual |√w·r|, once a round: the kept ones give the spread,
    // all of them who is kept next.
    let mut scaled: Vec<f64> = Vec::with_capacity(pts.len());
    let mut abs_res: Vec<f64> = Vec::with_capacity(pts.len());
    for _round in 0..6 {
        let sol = solve_line(pts, keep)?;
        scaled.clear();
        abs_res.clear();
        let (mut ss, mut sw) = (0.0, 0.0);
        for ((q, rw), kept) in pts.iter().zip(&root_w).zip(keep.iter()) {
            let r = sol.residual(q);
            let a = r.abs() * rw;
            scaled.push(a);
            if *kept {
                ss += q.w * r * r;
                sw += q.w;
                abs_res.push(a);
            }
        }
        let n = abs_res.len();
        let rms = (ss / sw.max(1e-300)).sqrt();
        let mid = n / 2;
        let sigma = if n == 0 {
            rms
        } else {
            abs_res.select_nth_unstable_by(mid, f64::total_cmp);
            (1.4826 * abs_res[mid]).min(rms)
        };
        let limit = (p.reject_sigma * sigma).max(p.reject_floor_px);
        let mut flips = 0usize;
        for (a, kp) in scaled.iter().zip(keep.iter_mut()) {
            let inside = *a <= limit;
            flips += usize::from(inside != *kp);
            *kp = inside;
        }
        fit = Some((sol, n, rms));
        // Converged when at most one point in 500 changes sides: those lie at the limit, where
        // in or out moves the line by a thousandth of their residual, and the rounds that would
        // settle them cost as much as the first ones (a profile: three rounds a fit on average).
        if flips * 500 <= pts.len() {
            break;
        }
    }
    let (sol, n, rms) = fit?;
    let inl: Vec<Sample> = pts.iter().zip(keep.iter()).filter(|(_, k)| **k).map(|(q, _)| *q).collect();
    if inl.len() < 4 {
        return None;
    }
    let res: Vec<f64> = inl.iter().map(|q| sol.residual(q)).collect();
    // The sandwich (XᵀWX)⁻¹ · S · (XᵀWX)⁻¹, S from batch means: the sums of wᵢ·xᵢ·rᵢ over 16
    // blocks of neighbours, so correlation within a block counts in full.
    // A point's design row has three non-zero entries (1, v − v0, its stretch's indicator), so
    // the plain sums Σ (wr)²·xxᵀ are kept per stretch (Σ(wr)², Σ(wr)²·x, Σ(wr)²·x²) and the
    // matrix is put together from them: a few flops a point, not a 7×7 outer product.
    let block = inl.len().div_ceil(16).max(1);
    let mut meat = Mat::zeros();
    let mut plain = [[0.0f64; 3]; STRETCHES];
    let indicator = |q: &Sample| if q.stretch > 0 && q.stretch < STRETCHES { q.stretch } else { 0 };
    for (qs, rs) in inl.chunks(block).zip(res.chunks(block)) {
        let mut sum = Vector::zeros();
        for (q, r) in qs.iter().zip(rs) {
            let (a, x, j) = (q.w * *r, q.v - sol.v0, indicator(q));
            sum[0] += a;
            sum[1] += a * x;
            if j > 0 {
                sum[1 + j] += a;
            }
            let t = &mut plain[j];
            t[0] += a * a;
            t[1] += a * a * x;
            t[2] += a * a * x * x;
        }
        meat += sum * sum.transpose();
    }
    let mut diag = Mat::zeros();
    for (j, t) in plain.iter().enumerate() {
        diag[(0, 0)] += t[0];
        diag[(0, 1)] += t[1];
        diag[(1, 1)] += t[2];
        if j > 0 {
            diag[(0, 1 + j)] = t[0];
            diag[(1, 1 + j)] = t[1];
            diag[(1 + j, 1 + j)] = t[0];
        }
    }
    diag.fill_lower_triangle_with_upper_triangle();
    // Never below the plain (independent) variance.
    let cov = sol.inv * meat * sol.inv;
    let independent = sol.inv * diag * sol.inv;
    let var = |i: usize| cov[(i, i)].max(independent[(i, i)]);
    let used: Vec<usize> = (1..STRETCHES).filter(|j| inl.iter().any(|q| q.stretch == *j)).collect();
    let offsets = used.iter().map(|&j| (sol.coef[1 + j], sol.coef[1 + j] / var(1 + j).sqrt().max(1e-300))).collect();
    // The intercept of the whole edge: the stretches' offsets averaged by their weights.
    let sw: f64 = inl.iter().map(|q| q.w).sum();
    let mean_offset = inl
        .iter()
        .map(|q| if q.stretch > 0 && q.stretch < STRETCHES { q.w * sol.coef[1 + q.stretch] } else { 0.0 })
        .sum::<f64>()
        / sw.max(1e-300);
    let b0 = sol.coef[0] + mean_offset;
    // Straightness: the mean residual of each quarter of the inliers.
    let mut bend = (0.0f64, 0.0f64);
    let q = inl.len() / 4;
    // Points whose row averages overlap are correlated: count one in `overlap` as independent.
    let overlap = p.edges.row_average.div_ceil(p.edges.row_step.max(1)).max(1) as f64;
    if q >= 4 {
        for part in res.chunks(q).take(4) {
            let m = part.iter().sum::<f64>() / part.len() as f64;
            let allowed = 4.0 * rms / ((part.len() as f64 / overlap).max(1.0)).sqrt();
            if m.abs() - allowed > bend.0 - bend.1 {
                bend = (m.abs(), allowed);
            }
        }
    }
    let span = (inl.first().map_or(0.0, |q| q.v), inl.last().map_or(0.0, |q| q.v));
    let bow = {
        let mut rhs = Vector::zeros();
        for q in &inl {
            let x = q.v - sol.v0;
            let a = q.w * x * x;
            rhs[0] += a;
            rhs[1] += a * x;
            let j = indicator(q);
            if j > 0 {
                rhs[1 + j] += a;
            }
        }
        let moved = sol.inv * rhs;
        let offset =
            inl.iter().map(|q| q.w * if indicator(q) > 0 { moved[1 + indicator(q)] } else { 0.0 }).sum::<f64>()
                / sw.max(1e-300);
        (moved[0] + offset, moved[1])
    };
    let line = LineFit {
        k: sol.coef[1],
        b0,
        v0: sol.v0,
        var_k: var(1),
        var_b0: var(0),
        inliers: n,
        rms,
        span,
        bend,
        doubt: (0.0, 0.0),
        bow,
    };
    Some((line, offsets))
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
    /// Median grey-level (or colour-distance) step across the edges.
    pub contrast: f64,
    /// Whether this frame was tracked from the last (`false`: a full search).
    pub tracked: bool,
    /// Half the angle between the two tangent planes, radians: the pile's apparent size.
    pub half_angle_rad: f64,
    /// The share of the silhouette's sampled rows where both edges have inliers.
    pub coverage: f64,
    /// Median width of the edges (the blur), px.
    pub edge_width_px: f64,
    /// Where each edge's fit holds: its line's points at its first and last inliers,
    /// undistorted pixels (a rolling shutter's correction fits its shear over these).
    pub edge_ends: [[(f64, f64); 2]; 2],
    /// How each edge's line moves when its points move across by `x²` px, x the way along the
    /// edge from `x0` (rows, or columns of a camera on its side; undistorted pixels):
    /// `[x0, Δ at x0, Δ per px of x]` (the rolling shutter's correction, in fusion).
    pub edge_bows: [[f64; 3]; 2],
}

fn axis_normal(cam: &CameraModel, l1: &ImageLine, l2: &ImageLine, interior: &Vec3) -> Option<Vec3> {
    axis_plane_from_tangents(&cam.plane_normal_in_hull(l1), &cam.plane_normal_in_hull(l2), interior)
}

/// Buffers reused from frame to frame.
#[derive(Debug, Default)]
struct Scratch {
    edges: EdgeScratch,
    left: Vec<EdgePoint>,
    right: Vec<EdgePoint>,
    pts: Vec<Sample>,
    keep: Vec<bool>,
}

/// Extracts the axis plane frame after frame, tracking the pile between frames.
#[derive(Debug)]
pub struct Extractor {
    pub params: ExtractParams,
    track: Option<(Path, Path)>,
    /// The last frame's inliers per edge: a tracked frame that finds far fewer has lost the
    /// pile (it moved further than the window, or something covers it) and searches again.
    last_inliers: [usize; 2],
    /// The window that covers the edges' blur, found on the full search and kept while tracking.
    window: (usize, usize),
    s: Scratch,
    /// The turn of the last frame ([`Turn`]: a camera on its side or upside down): a tracked
    /// path is in the turned frame's pixels.
    turn: Turn,
    /// Whether the stream's hue is coarse, from its first frames' pixels.
    hue: HueSpread,
}

impl Extractor {
    pub fn new(params: ExtractParams) -> Self {
        let window = (params.edges.half_window, params.edges.flank);
        Self {
            params,
            track: None,
            last_inliers: [0; 2],
            window,
            s: Scratch::default(),
            turn: Turn::Upright,
            hue: HueSpread::default(),
        }
    }

    /// The edge points of the last frame (left, right), distorted pixels: what the fits saw.
    pub fn edge_points(&self) -> [&[crate::edges::EdgePoint]; 2] {
        [&self.s.left, &self.s.right]
    }

    /// What the stream's pixels said of its hue ([`crate::hue`]), once they have said it.
    pub fn hue_verdict(&self) -> Option<HueVerdict> {
        self.hue.verdict()
    }

    /// Forgets the tracked pile: the next frame gets a full search.
    pub fn reset(&mut self) {
        self.track = None;
    }

    /// The axis plane of one frame of camera `cam`. A camera that the rig has on its side or
    /// upside down has its frame turned upright first ([`Turn`]); the fit's edge lines and the
    /// edge points come back in the frame's own pixels.
    pub fn extract(&mut self, img: &ImageView, cam: &CameraModel) -> Result<AxisFit, ExtractError> {
        let turn = Turn::for_camera(cam);
        if turn != self.turn {
            self.track = None;
            self.turn = turn;
        }
        if turn == Turn::Upright {
            return self.extract_upright(img, cam);
        }
        let (w, h) = (img.width(), img.height());
        let roi = self.params.roi;
        self.params.roi = roi.map(|r| turn.roi(r, w, h));
        let fit = self.extract_upright(&img.turned(turn), &turn.camera(cam));
        self.params.roi = roi;
        for e in self.s.left.iter_mut().chain(self.s.right.iter_mut()) {
            (e.u, e.v) = turn.back((e.u, e.v), w, h);
        }
        fit.map(|f| AxisFit {
            edge_lines: f.edge_lines.map(|l| turn.line_back(&l, w, h)),
            edge_ends: f.edge_ends.map(|ends| ends.map(|p| turn.back(p, w, h))),
            edge_bows: f.edge_bows.map(|b| turn.bow_back(b, w, h)),
            ..f
        })
    }

    /// [`Self::extract`] on a frame in which the hull's up is the image's up.
    fn extract_upright(&mut self, img: &ImageView, cam: &CameraModel) -> Result<AxisFit, ExtractError> {
        let coarse = img.coarse_chroma() || (self.params.detect_coarse_hue && self.hue.observe(img));
        let img = &img.with_subsampled_chroma(coarse);
        if self.params.track {
            if let Some(paths) = self.track {
                let before = self.last_inliers;
                if let Ok(fit) = self.refine(img, cam, paths, true) {
                    let kept = |now: usize, then: usize| 10 * now >= 6 * then;
                    if kept(self.last_inliers[0], before[0]) && kept(self.last_inliers[1], before[1]) {
                        return Ok(fit);
                    }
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
        let (wide_l, wide_r) = per_side(wide);
        let predict: [&dyn Fn(f64) -> f64; 2] = [&|v| l.u_at(v), &|v| r.u_at(v)];
        edge_points_both(
            img,
            rows,
            predict,
            [&wide_l, &wide_r],
            &mut self.s.edges,
            &mut self.s.left,
            &mut self.s.right,
        );
        // A window that covers the blur: three widths each side of the edge, flanks beyond.
        let mut widths: Vec<f32> = self.s.left.iter().chain(self.s.right.iter()).map(|e| e.width_px).collect();
        if !widths.is_empty() {
            let mid = widths.len() / 2;
            widths.select_nth_unstable_by(mid, f32::total_cmp);
            let half = ((3.0 * widths[mid]).ceil() as usize).clamp(self.params.edges.half_window, 10);
            self.window = (half, self.params.edges.flank.max(half));
        }
        let floor = self.params.reject_floor_px.max(1.0);
        let too_few = |s: &Scratch| ExtractError::EdgesNotFound { left: s.left.len(), right: s.right.len(), need: 8 };
        let pl = Path::fit(&self.s.left, &mut self.s.keep, floor).ok_or_else(|| too_few(&self.s))?;
        let pr = Path::fit(&self.s.right, &mut self.s.keep, floor).ok_or_else(|| too_few(&self.s))?;
        // The wide pass's paths are good to a pixel or so; a refine from them picks the steps
        // near them, then once more from its own paths, as a tracked frame would: in a faint
        // or compressed edge the step nearest a prediction depends on how good it is.
        self.refine(img, cam, (pl, pr), false)?;
        match self.track {
            Some(paths) => self.refine(img, cam, paths, false),
            None => Err(ExtractError::NotFound),
        }
    }

    /// Edge points near the predicted paths, their fits and checks, and the axis plane.
    fn refine(
        &mut self,
        img: &ImageView,
        cam: &CameraModel,
        paths: (Path, Path),
        tracked: bool,
    ) -> Result<AxisFit, ExtractError> {
        let p = self.params;
        let edges = EdgeParams { half_window: self.window.0, flank: self.window.1, ..p.edges };
        let rows = match p.roi.and_then(|r| r.clamp(img)) {
            Some(r) => r.v0..r.v1,
            None => 0..img.height(),
        };
        let s = &mut self.s;
        let (edges_l, edges_r) = per_side(edges);
        let predict: [&dyn Fn(f64) -> f64; 2] = [&|v| paths.0.u_at(v), &|v| paths.1.u_at(v)];
        edge_points_both(img, rows, predict, [&edges_l, &edges_r], &mut s.edges, &mut s.left, &mut s.right);
        let need = p.min_points;
        if s.left.len() < need || s.right.len() < need {
            return Err(ExtractError::EdgesNotFound { left: s.left.len(), right: s.right.len(), need });
        }
        let candidates = s.left.len() + s.right.len();
        let median = |mut v: Vec<f32>| -> f64 {
            if v.is_empty() {
                return 0.0;
            }
            let mid = v.len() / 2;
            v.select_nth_unstable_by(mid, f32::total_cmp);
            f64::from(v[mid])
        };
        let contrast = median(s.left.iter().chain(s.right.iter()).map(|e| e.step).collect());
        let edge_width_px = median(s.left.iter().chain(s.right.iter()).map(|e| e.width_px).collect());

        // Paths for the next frame, from this frame's points.
        let next =
            (Path::fit(&s.left, &mut s.keep, p.reject_floor_px), Path::fit(&s.right, &mut s.keep, p.reject_floor_px));

        let mut fits = [None, None];
        let mut inlier_rows: [Vec<i64>; 2] = [Vec::new(), Vec::new()];
        for (side, edges) in [&s.left, &s.right].into_iter().enumerate() {
            s.pts.clear();
            // The left edge has the pile on its right, the right edge on its left.
            let levels: Vec<(f32, f32)> = edges
                .iter()
                .map(|e| if side == 0 { (e.levels[0], e.levels[1]) } else { (e.levels[1], e.levels[0]) })
                .collect();
            let median_step = median(edges.iter().map(|e| e.step).collect());
            let min_change = (0.15 * median_step as f32).max(12.0);
            let cut = stretches(&levels, min_change);
            let typical = median_step.max(1e-3);
            for (e, stretch) in edges.iter().zip(cut) {
                let (u, v) = cam.intrinsics.undistort_pixel(e.u, e.v).ok_or(ExtractError::Undistort)?;
                let w = (f64::from(e.step) / typical).powi(2).clamp(0.1, 3.0);
                s.pts.push(Sample { u, v, w, stretch });
            }
            // A tone curve's bias grows with the blur: at most about ½·σ per unit of log contrast.
            let limits = BendLimits {
                max_offset_px: (2.0 * edge_width_px).max(4.0),
                min_bend_px: (0.3 + 0.3 * edge_width_px).max(0.6),
                max_quarter_px: p.max_bend_px + 0.25 * edge_width_px,
            };
            fits[side] = match straight_line(&s.pts, &mut s.keep, &p, limits) {
                Ok(fit) => fit,
                Err(offset_px) => {
                    return Err(ExtractError::Bends { side: if side == 0 { "left" } else { "right" }, offset_px })
                }
            };
            inlier_rows[side] =
                edges.iter().zip(s.keep.iter()).filter(|(_, k)| **k).map(|(e, _)| e.v.round() as i64).collect();
        }
        let [Some(fl), Some(fr)] = fits else {
            return Err(ExtractError::EdgesNotFound { left: s.left.len(), right: s.right.len(), need });
        };
        if fl.inliers < need || fr.inliers < need {
            return Err(ExtractError::EdgesNotFound { left: fl.inliers, right: fr.inliers, need });
        }
        // Most of an edge's points must lie on its line: when they do not, the points are
        // steps of other things (spray, a faint limb's noise) and the few that line up may too.
        for (fit, found, side) in [(&fl, s.left.len(), "left"), (&fr, s.right.len(), "right")] {
            let share = fit.inliers as f64 / found.max(1) as f64;
            if share < p.min_inlier_share {
                return Err(ExtractError::Scattered { side, share: 100.0 * share });
            }
        }
        self.last_inliers = [fl.inliers, fr.inliers];
        let inliers = fl.inliers + fr.inliers;
        let rms = ((fl.rms.powi(2) * fl.inliers as f64 + fr.rms.powi(2) * fr.inliers as f64) / inliers as f64).sqrt();
        if rms > p.max_rms_px {
            return Err(ExtractError::PoorFit { rms_px: rms, limit_px: p.max_rms_px });
        }
        // Both edges must be seen over the same rows: one pile, not a pile's edge and something
        // beside it.
        let coverage = {
            let (a, b) = (&inlier_rows[0], &inlier_rows[1]);
            let first = a.first().copied().unwrap_or(0).min(b.first().copied().unwrap_or(0));
            let last = a.last().copied().unwrap_or(0).max(b.last().copied().unwrap_or(0));
            let step = p.edges.row_step.max(1) as i64;
            let both = a.iter().filter(|v| b.binary_search(v).is_ok()).count();
            both as f64 / (((last - first) / step + 1) as f64).max(1.0)
        };
        if coverage < p.min_coverage {
            return Err(ExtractError::Coverage { share: 100.0 * coverage });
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
        let half_angle_rad = {
            let orient = |n: Vec3| {
                let u = n.normalize();
                if u.dot(&interior) < 0.0 {
                    -u
                } else {
                    u
                }
            };
            let (a, b) = (orient(cam.plane_normal_in_hull(&l1)), orient(cam.plane_normal_in_hull(&l2)));
            0.5 * (std::f64::consts::PI - a.dot(&b).clamp(-1.0, 1.0).acos())
        };

        // What residuals cannot show: a bias along each edge that changes over its length
        // (background, tone curve, blur, coarse chroma), taken as a linear trend of ±bias end
        // to end.
        let bias = p.bias_floor_px + p.bias_per_width * edge_width_px;
        let hue_bias = |points: &[EdgePoint]| {
            if img.coarse_chroma() {
                // The mean, not the median: a limb whose luma is strong in some rows only has
                // its points located on luma there and on hue elsewhere, and the line carries
                // the hue's bias in the share of its points that took it.
                let shares = points.iter().map(|e| f64::from(e.chroma_share));
                p.coarse_chroma_bias_px * shares.sum::<f64>() / points.len().max(1) as f64
            } else {
                0.0
            }
        };
        let biases = [bias + hue_bias(&s.left), bias + hue_bias(&s.right)];
        // First-order propagation: numeric Jacobian of the normal w.r.t. (k, b0) of both fits.
        let mut cov = Mat3::zeros();
        for ((fit, other, left_side), bias) in [(&fl, &fr, true), (&fr, &fl, false)].into_iter().zip(biases) {
            let length = (fit.span.1 - fit.span.0).abs().max(1.0);
            let var_k = fit.var_k + fit.doubt.0 + (2.0 * bias / length).powi(2);
            let var_b0 = fit.var_b0 + fit.doubt.1 + bias * bias;
            for (dk, db, var) in [(1e-6, 0.0, var_k), (0.0, 1e-3, var_b0)] {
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
            half_angle_rad,
            coverage,
            edge_width_px,
            edge_ends: [&fl, &fr].map(|f| [f.span.0, f.span.1].map(|v| (f.u_at(v), v))),
            edge_bows: [&fl, &fr].map(|f| [f.v0, f.bow.0, f.bow.1]),
        })
    }
}

/// One frame without tracking state (tests and tools).
pub fn extract_axis(img: &ImageView, cam: &CameraModel, p: &ExtractParams) -> Result<AxisFit, ExtractError> {
    Extractor::new(ExtractParams { track: false, ..*p }).extract(img, cam)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform noise over `width` centred on 0, from a seeded LCG (reproducible, no crate).
    fn uniform_noise(mut seed: u64, width: f64) -> impl FnMut() -> f64 {
        move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * width
        }
    }

    #[test]
    fn a_sleeve_over_the_top_third_is_trimmed_off_and_the_piles_line_kept() {
        // The pile's edge on u = 100 + 0.001·v over rows 0–1000; over the top 37% a sleeve's
        // edge 3.6 px further out stands in for it, as k3's does (a sleeve's edge with a
        // transition of a few rows where the points fall between the two).
        let mut noise = uniform_noise(7, 0.8);
        let pile = |v: f64| 100.0 + 0.001 * v;
        let pts: Vec<Sample> = (0..500)
            .map(|i| {
                let v = 2.0 * i as f64;
                let sleeve = (3.6 * ((385.0 - v) / 15.0)).clamp(0.0, 3.6);
                Sample { u: pile(v) - sleeve + noise(), v, w: 1.0, stretch: 0 }
            })
            .collect();
        let p = ExtractParams::default();
        let limits = BendLimits { max_offset_px: 4.0, min_bend_px: 0.6, max_quarter_px: 0.8 };
        let mut keep = Vec::new();
        let fit = straight_line(&pts, &mut keep, &p, limits).expect("straight after trimming").expect("a line");
        assert!((fit.k - 0.001).abs() < 2e-4, "slope {}", fit.k);
        assert!((fit.u_at(700.0) - pile(700.0)).abs() < 0.05, "{} vs {}", fit.u_at(700.0), pile(700.0));
        // None of the sleeve's points is kept.
        assert!(pts.iter().zip(&keep).all(|(q, k)| !k || q.v > 370.0));
    }

    #[test]
    fn a_part_of_an_edge_that_starts_in_a_later_stretch_fits_its_offsets() {
        // The lower half of an edge, as the straightness test fits it: its points lie in
        // stretches 2 and 3 (sea, then a painted band), the band's 0.8 px off the line. The
        // offset must be fitted, not taken for a slope.
        let mut noise = uniform_noise(11, 0.2);
        let pts: Vec<Sample> = (0..400)
            .map(|i| {
                let v = 1000.0 + 2.0 * i as f64;
                let stretch = if v < 1500.0 { 2 } else { 3 };
                let offset = if stretch == 3 { 0.8 } else { 0.0 };
                Sample { u: 100.0 + 0.002 * v + offset + noise(), v, w: 1.0, stretch }
            })
            .collect();
        let fit = robust_line(&pts, &mut Vec::new(), &ExtractParams::default(), 4.0).expect("a line");
        assert!((fit.k - 0.002).abs() < 1e-4, "slope {}", fit.k);
        assert!(fit.var_k.is_finite() && fit.doubt.0.is_finite() && fit.doubt.0 < 1e-6, "{fit:?}");
    }

    #[test]
    fn a_bow_moves_the_line_as_the_fits_response_says() {
        // An edge with a gap (a ring), weights that vary, and two stretches with an offset: the
        // line fitted to its points bowed by c·(v − v0)² must be its own line moved by c times
        // the response the fit reports, to the fit's rounding (least squares is linear in u).
        let mut noise = uniform_noise(5, 0.3);
        let pts: Vec<Sample> = (0..600)
            .filter(|i| !(180..260).contains(i))
            .map(|i| {
                let v = 300.0 + 3.0 * i as f64;
                let stretch = usize::from(v > 1400.0);
                let w = 0.5 + (i % 7) as f64 * 0.3;
                Sample { u: 800.0 - 0.01 * v + 0.6 * stretch as f64 + noise(), v, w, stretch }
            })
            .collect();
        let p = ExtractParams::default();
        let mut keep = Vec::new();
        let (fit, _) = robust_line_with(&pts, &mut keep, &p).expect("a line");
        let kept = keep.clone();
        for c in [2e-8, -5e-8] {
            let bowed: Vec<Sample> = pts.iter().map(|q| Sample { u: q.u + c * (q.v - fit.v0).powi(2), ..*q }).collect();
            let mut same = kept.clone();
            let (moved, _) = robust_line_with(&bowed, &mut same, &p).expect("a line");
            assert_eq!(same, kept, "the bow is small: the same points are kept");
            let at = |f: &LineFit, v: f64| f.u_at(v);
            for v in [300.0, 1000.0, 2000.0] {
                let predicted = at(&fit, v) + c * (fit.bow.0 + fit.bow.1 * (v - fit.v0));
                assert!((at(&moved, v) - predicted).abs() < 1e-9, "c {c}, row {v}: {} vs {predicted}", at(&moved, v));
            }
            // A bow is not a shift: the response differs from the mean of (v − v0)² alone.
            assert!(fit.bow.1.abs() > 1e-3, "{:?}", fit.bow);
        }
    }
}
