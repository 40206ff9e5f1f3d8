//! Silhouette edge points: along each row, the step nearest a predicted edge, located to a
//! fraction of a pixel by the area method on the frame's colours projected onto the colour
//! difference across the edge (grey frames: the grey level itself), then (where the camera's
//! tone curve is not linear) refined by fitting a blurred step, through the curve, to its profile.

use crate::image::ImageView;
use crate::tone::ToneCurve;

/// How edges are located along rows.
#[derive(Debug, Clone, Copy)]
pub struct EdgeParams {
    /// Locate an edge in every `row_step`-th row (each point averages `row_average` rows
    /// around its own). The default, 2, suits any frame; [`EdgeParams::row_step_for`] picks it
    /// from the frame's height.
    pub row_step: usize,
    /// Smallest grey-level step across an edge that counts.
    pub min_contrast: f32,
    /// Half-width of the window over which an edge's area is summed, px (covers the blur).
    pub half_window: usize,
    /// Pixels beyond the window that give each side's level (fitted as a line, so shading
    /// that changes across the flank does not bias the edge).
    pub flank: usize,
    /// How far from the predicted position the step is searched, px.
    pub search_px: usize,
    /// Rows averaged around each row before the edge is located.
    pub row_average: usize,
    /// A point whose flanks are not flat (another edge, a wire, texture) is dropped: their
    /// residual RMS may be at most this share of the step.
    pub max_flank_residual: f32,
    /// The camera's tone curve exponent (1: linear output), `linear = 255·(level/255)^gamma`:
    /// the profile fit models it (see [`crate::tone`]). Without the fit, levels are decoded
    /// before the area method.
    pub gamma: f32,
    /// How much a colour frame's hue counts against its luma, in where an edge is located and
    /// how much its point weighs, when the frame's chroma is at full resolution (1, the
    /// default: the plain colour difference; grey frames: unused).
    pub chroma_weight: f32,
    /// The same for a frame whose hue is coarser than its luma (`ImageView::coarse_chroma`: a
    /// 4:2:0 JPEG file, a video stream). Such chroma is averaged over 2×2 pixels and then
    /// quantised harder than the luma, and that moves its step by a tenth of a pixel or two,
    /// the same way along a near-vertical edge, so no fit averages it out (measured: Pillow's
    /// 4:2:0 at quality 75 moved the hue of hard_cluttered's limbs by 0.07–0.14 px and their
    /// luma by under 0.02 px). The luma keeps the full resolution.
    /// Why not 0.25 everywhere: a tone curve bends each channel's blurred step towards its own
    /// dark side, and across a change of hue those bends partly cancel in the plain colour
    /// difference, which the luma alone does not (BENCHMARKS.md, "4:2:0").
    pub subsampled_chroma_weight: f32,
    /// On such a frame, a point whose flanks differ in luma by at least this many levels is
    /// located on its luma alone: coarse chroma's error is the same along a stretch of edge, so
    /// no fit averages it out, where the luma's noise does average out. Only a limb told from
    /// its background mostly by hue keeps `subsampled_chroma_weight` of its hue (measured: a
    /// dusk IP camera's 4:2:0 q72 stream, 0.0122 → 0.0025°; BENCHMARKS.md, "Luma first").
    pub luma_enough: f32,
    /// Which flank is the background beside the pile (sky, sea): its level is taken as flat.
    pub background: Background,
    /// Refine each edge's position by a least-squares fit of a blurred step to its profile,
    /// through the tone curve `gamma` (`refine_on_profile`, `refine_through_tone`). The axis
    /// node and `plumb eval` take [`EdgeParams::profile_fit_for`] unless told otherwise.
    pub profile_fit: bool,
}

/// The flank of an edge that lies off the pile. The pile's own flank is shaded (a cylinder
/// darkens fast towards its limb), so its level is a line; the background is flat over a
/// flank's few pixels, and a line there lets a wire or spray at the flank's far end tilt the
/// level under the window (a dip of δ at its last pixel lifts the line there by ½δ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Background {
    /// Not known: both flanks are lines.
    #[default]
    Unknown,
    Left,
    Right,
}

impl EdgeParams {
    /// The row step for frames `height_px` rows tall: 4 from 3000 rows up, else 2.
    ///
    /// Why: a point averages 5 rows, so 4 rows apart the points still cover every row, once,
    /// and 2 apart every row counts two or three times. What the closer points add is to the
    /// robust fits: a wire, a ring or a JPEG block that spoils a point takes 2 rows out, not 4.
    /// On 1000–2600-row frames of small piles that matters: at 4, five held-out scenes lost
    /// 0.004–0.009° (h7 0.016 → 0.022°, g8 0.006 → 0.015°). From 3000 rows up nothing moved
    /// beyond the frames' own noise (40 scenes of 3000–5472 rows, none worse by more than
    /// 0.0008°), and the extraction takes half the time (BENCHMARKS.md, "sixth session").
    pub fn row_step_for(height_px: u32) -> usize {
        if height_px >= 3000 {
            4
        } else {
            2
        }
    }

    /// Whether the profile fit is worth its time for a camera whose tone curve is `gamma`: yes
    /// when the curve is not linear, no when it is.
    ///
    /// Why: a tone curve bends a blurred step towards its darker side, and only the fit, which
    /// carries the curve in its model, takes that out with the camera's levels' noise still
    /// even; with each scene's curve it brings the held-out scenes over 0.01° from ten to three
    /// (BENCHMARKS.md, "The profile fit through the tone curve"). For a linear camera the area
    /// method is already unbiased under a symmetric blur, and the fit's gain there, 30% less
    /// scatter per point (0.0036 → 0.0021° on hard_cluttered_420, the most), costs half as much
    /// time again per frame: at 30 fps on two 8 Mpx cameras, the p99 from frame to measurement
    /// goes from 3.6–5.3 ms to 6.8–6.9 ms on this 2-core host, past the 5 ms line.
    pub fn profile_fit_for(gamma: f32) -> bool {
        gamma != 1.0
    }
}

impl Default for EdgeParams {
    fn default() -> Self {
        Self {
            row_step: 2,
            min_contrast: 8.0,
            half_window: 3,
            flank: 6,
            search_px: 8,
            row_average: 5,
            max_flank_residual: 0.25,
            gamma: 1.0,
            chroma_weight: 1.0,
            subsampled_chroma_weight: 0.25,
            luma_enough: 20.0,
            background: Background::Unknown,
            profile_fit: true,
        }
    }
}

/// One edge found in a row: subpixel column (distorted pixels), the step across it (grey
/// levels, or the colour distance), the luma on each side, and its width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePoint {
    pub u: f64,
    pub v: f64,
    pub step: f32,
    /// Luma of the left and right flanks.
    pub levels: [f32; 2],
    /// The edge's spread: the RMS width of the step's derivative, px (blur, defocus).
    pub width_px: f32,
    /// The share of the (weighted) colour difference that is hue, not luma: 0 for a grey
    /// frame or a step of brightness alone, 1 for a change of hue at the same luma.
    pub chroma_share: f32,
    /// The larger RMS residual of the two flanks about their levels, in the step's levels: the
    /// noise, texture, or another thing's edge beside this one.
    pub flank_residual: f32,
}

/// Buffers for edge location, reused from row to row.
#[derive(Debug, Default)]
pub struct EdgeScratch {
    segment: Vec<f32>,
    grad: Vec<f32>,
    proj: Vec<f32>,
    /// The profile on the hue alone, for coarse chroma's blocks.
    hue: Vec<f32>,
    /// The decoding table of `EdgeParams::gamma`, built on first use.
    tone: Option<ToneCurve>,
}

/// The least-squares line through samples at x = first_x, first_x + 1, …: (intercept, slope).
fn flank_line(values: &[f32], first_x: f32) -> (f32, f32) {
    let n = values.len() as f32;
    let mean_x = first_x + (n - 1.0) / 2.0;
    let mean_y = values.iter().sum::<f32>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, &v) in values.iter().enumerate() {
        let dx = first_x + i as f32 - mean_x;
        sxy += dx * (v - mean_y);
        sxx += dx * dx;
    }
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (mean_y - slope * mean_x, slope)
}

/// RMS of the residuals of samples about a line `c + s·x` (x from `first_x`).
fn flank_residual(values: &[f32], first_x: f32, (c, s): (f32, f32)) -> f32 {
    let ss: f32 = values.iter().enumerate().map(|(i, v)| (v - c - s * (first_x + i as f32)).powi(2)).sum();
    (ss / values.len().max(1) as f32).sqrt()
}

/// Subpixel position of a step edge centred near index `i` of `row`, its step, and the larger
/// RMS residual of its two flanks about their lines.
///
/// The area method: with levels `a(x)` left and `b(x)` right of the window (each a line fitted to
/// its flank), each window pixel's value is a mix `a + (b − a)·t`, and the `t`s add up to the
/// length of the window lying right of the edge. That is exact for an area-sampled edge, and a
/// symmetric blur moves no area across it.
/// The levels left and right of a window centred on index `i` of `row`: each a line
/// `c + s·x` fitted to its flank, or flat on the background's side. `None` when the flanks do
/// not fit in the row.
fn flank_levels(row: &[f32], i: usize, p: &EdgeParams) -> Option<[(f32, f32); 2]> {
    let hw = p.half_window;
    let lo = i.checked_sub(hw + p.flank)?;
    let hi = i + hw + p.flank;
    if hi >= row.len() || p.flank < 2 {
        return None;
    }
    let level = |values: &[f32], first_x: f32, flat: bool| {
        if flat {
            (values.iter().sum::<f32>() / values.len() as f32, 0.0)
        } else {
            flank_line(values, first_x)
        }
    };
    Some([
        level(&row[lo..lo + p.flank], lo as f32, p.background == Background::Left),
        level(&row[i + hw + 1..=hi], (i + hw + 1) as f32, p.background == Background::Right),
    ])
}

pub fn subpixel_edge(row: &[f32], i: usize, p: &EdgeParams) -> Option<(f64, f32, f32)> {
    let hw = p.half_window;
    let [(ca, sa), (cb, sb)] = flank_levels(row, i, p)?;
    let (lo, hi) = (i - hw - p.flank, i + hw + p.flank);
    let residual = flank_residual(&row[lo..lo + p.flank], lo as f32, (ca, sa)).max(flank_residual(
        &row[i + hw + 1..=hi],
        (i + hw + 1) as f32,
        (cb, sb),
    ));
    // Levels at the window's middle decide the step's size and sign.
    let mid = i as f32;
    let step = (cb + sb * mid) - (ca + sa * mid);
    if step.abs() < p.min_contrast {
        return None;
    }
    let mut covered = 0.0f32;
    for (x, &value) in row.iter().enumerate().take(i + hw + 1).skip(i - hw) {
        let (a, b) = (ca + sa * x as f32, cb + sb * x as f32);
        let d = b - a;
        if d.abs() < 1e-3 {
            return None;
        }
        covered += ((value - a) / d).clamp(0.0, 1.0);
    }
    let u = (i + hw) as f64 + 0.5 - f64::from(covered);
    // An edge found outside its window is a poor fit of the model (e.g. two steps).
    if (u - i as f64).abs() > hw as f64 {
        return None;
    }
    let u = if p.profile_fit { refine_on_profile(row, i, hw, [(ca, sa), (cb, sb)], u).unwrap_or(u) } else { u };
    Some((u, step, residual))
}

/// Φ and φ, the standard normal's distribution function and density, from one exponential
/// (Abramowitz & Stegun 7.1.26 for erf, within 1.5·10⁻⁷, carries φ's exp(−z²/2)).
fn normal_cdf_pdf(z: f64) -> (f64, f64) {
    const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly =
        t * (0.254_829_592 + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let e = (-0.5 * z * z).exp();
    let erf = 1.0 - poly * e;
    let cdf = if z >= 0.0 { 0.5 * (1.0 + erf) } else { 0.5 * (1.0 - erf) };
    (cdf, e * INV_SQRT_2PI)
}

/// Entries of [`normal_table`] per unit of z, and its reach: beyond ±Z_REACH, Φ is 0 or 1 and
/// φ is 0 to 10⁻¹⁵.
const Z_PER_UNIT: f64 = 128.0;
const Z_REACH: f64 = 8.0;

/// Φ and φ at z = −Z_REACH + k / Z_PER_UNIT, built once.
fn normal_table() -> &'static [(f64, f64)] {
    static TABLE: std::sync::OnceLock<Vec<(f64, f64)>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let n = (2.0 * Z_REACH * Z_PER_UNIT) as usize;
        (0..=n).map(|k| normal_cdf_pdf(-Z_REACH + k as f64 / Z_PER_UNIT)).collect()
    })
}

/// Φ and φ from [`normal_table`], interpolated: within 10⁻⁵ of [`normal_cdf_pdf`], at a
/// tenth of its cost (the profile fit evaluates them at every pixel border, every round).
#[inline]
fn normal_cdf_pdf_fast(table: &[(f64, f64)], z: f64) -> (f64, f64) {
    let x = (z + Z_REACH) * Z_PER_UNIT;
    if x.is_nan() || x < 0.0 {
        return (0.0, 0.0);
    }
    let i = x as usize;
    if i + 1 >= table.len() {
        return (1.0, 0.0);
    }
    let t = x - i as f64;
    let ((c0, d0), (c1, d1)) = (table[i], table[i + 1]);
    (c0 + t * (c1 - c0), d0 + t * (d1 - d0))
}

/// The edge's position refined by least squares on its profile: a Gaussian-blurred step
/// between the flanks' levels, averaged over each pixel, with its position and blur free,
/// over the window and a pixel either side. `None` when the fit does not settle near the area
/// method's `u`.
///
/// Why: the area method weighs every pixel of its window alike, so the noise of the pixels far
/// out in the flat parts counts in full; the profile's fit weighs each pixel by how much the
/// edge's position moves it. On a blurred step with pixel noise that is 30% less scatter in an
/// edge's slope (BENCHMARKS.md, "What holds the ten scenes"). A symmetric blur still moves nothing.
fn refine_on_profile(row: &[f32], i: usize, hw: usize, levels: [(f32, f32); 2], u_area: f64) -> Option<f64> {
    let ((ca, sa), (cb, sb)) = (levels[0], levels[1]);
    fit_profile(row, i, hw, u_area, |x, cover| {
        let x = x as f32;
        let (a, b) = (f64::from(ca + sa * x), f64::from(cb + sb * x));
        (a + (b - a) * cover, b - a)
    })
}

/// A colour edge's levels for [`refine_through_tone`]: each channel's flank lines in the
/// camera's levels, and the weights that project the channels onto the profile.
struct Channels<'a> {
    levels: &'a [[(f32, f32); 2]],
    weights: [f32; 3],
}

/// [`refine_on_profile`] where the camera's tone curve is known: the step is blurred and
/// averaged over each pixel in linear light, between the flanks' levels decoded, and then
/// encoded by the curve, channel by channel, and projected. `profile` is the projected
/// profile in the camera's levels.
///
/// Why not decode the profile and fit in linear light: a JPEG's ringing and a dark frame's
/// clipped noise are symmetric in the camera's levels, so the residuals must be taken there;
/// decoded, they no longer cancel across the edge (BENCHMARKS.md, "With the camera's tone curve
/// known"). The model carries the curve instead, and the residuals stay where the noise is even.
fn refine_through_tone(
    profile: &[f32],
    i: usize,
    hw: usize,
    ch: &Channels,
    tone: &ToneCurve,
    u_area: f64,
) -> Option<f64> {
    // Each pixel's flank levels in light, decoded once: they do not change between rounds.
    let from = i.checked_sub(hw + 1)?;
    let mut light = [[(0.0f64, 0.0f64); 3]; MAX_BORDERS];
    for (j, px) in light.iter_mut().enumerate().take((2 * hw + 3).min(MAX_BORDERS)) {
        let x = (from + j) as f32;
        for (l, &[(ca, sa), (cb, sb)]) in px.iter_mut().zip(ch.levels) {
            let (a, b) = (f64::from(tone.linear(ca + sa * x)), f64::from(tone.linear(cb + sb * x)));
            *l = (a, b - a);
        }
    }
    fit_profile(profile, i, hw, u_area, |x, cover| {
        let (mut model, mut slope) = (0.0, 0.0);
        for (&(a, d), &w) in light[x - from].iter().zip(&ch.weights).take(ch.levels.len()) {
            let (encoded, de_dl) = tone.encoded_with_slope(a + d * cover);
            model += f64::from(w) * encoded;
            slope += f64::from(w) * de_dl * d;
        }
        (model, slope)
    })
}

/// Pixel borders a profile's fit can hold: its window and a pixel either side, and one (a
/// half-window up to 14 px; a wider one keeps the area method's position).
const MAX_BORDERS: usize = 32;

/// Gauss–Newton on an edge's profile for its position `u` and blur `s`, from `u_area`. The
/// model of pixel `x` whose area is `cover` ∈ [0, 1] right of the edge (the blurred step's mean
/// over the pixel) is `model(x, cover)`: (its value, d value / d cover).
fn fit_profile(row: &[f32], i: usize, hw: usize, u_area: f64, model: impl Fn(usize, f64) -> (f64, f64)) -> Option<f64> {
    let (from, to) = (i.checked_sub(hw + 1)?, (i + hw + 1).min(row.len().saturating_sub(1)));
    if from > to {
        return None;
    }
    // Φ and φ at the pixels' borders, each computed once a round: a pixel's right border is the
    // next one's left. The mean of Φ over a pixel is s·(F(z₊) − F(z₋)), F(z) = z·Φ(z) + φ(z).
    let borders = to - from + 2;
    if borders > MAX_BORDERS {
        return None;
    }
    let (mut cdf, mut pdf) = ([0.0f64; MAX_BORDERS], [0.0f64; MAX_BORDERS]);
    let table = normal_table();
    let (mut u, mut s) = (u_area, 1.0f64);
    for _ in 0..3 {
        let z_of = |j: usize| ((from + j) as f64 - 0.5 - u) / s;
        for (j, (c, d)) in cdf.iter_mut().zip(pdf.iter_mut()).take(borders).enumerate() {
            (*c, *d) = normal_cdf_pdf_fast(table, z_of(j));
        }
        let big_f = |j: usize| z_of(j) * cdf[j] + pdf[j];
        let (mut juu, mut jus, mut jss, mut ru, mut rs) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (j, &value) in row[from..=to].iter().enumerate() {
            let (m, d) = model(from + j, s * (big_f(j + 1) - big_f(j)));
            let r = f64::from(value) - m;
            let du = d * (cdf[j] - cdf[j + 1]);
            let ds = d * (pdf[j + 1] - pdf[j]);
            juu += du * du;
            jus += du * ds;
            jss += ds * ds;
            ru += du * r;
            rs += ds * r;
        }
        let det = juu * jss - jus * jus;
        if det.is_nan() || det.abs() <= 1e-12 {
            return None;
        }
        let step_u = (jss * ru - jus * rs) / det;
        let step_s = (juu * rs - jus * ru) / det;
        u += step_u.clamp(-0.5, 0.5);
        s = (s + step_s.clamp(-0.5, 0.5)).clamp(0.3, 4.0);
        if step_u.abs() < 1e-4 && step_s.abs() < 1e-3 {
            break;
        }
    }
    (u.is_finite() && (u - u_area).abs() <= 1.0).then_some(u)
}

/// Pixels across a coded block of a frame whose chroma is coarse: JPEG's 8×8 transform on
/// chroma at half resolution spans 16 pixels (a video codec's 4×4 or 8×8 chroma transforms
/// tile the same grid).
const CHROMA_BLOCK_PX: usize = 16;
/// How far from a step its hue still moves: the 2-pixel cell, the blur and the upsampling.
const BLOCK_MARGIN_PX: usize = 4;
/// Pixels each side of [`locate_over_blocks`]'s window whose mean is that side's level.
const BLOCK_FLANK_PX: usize = 4;
/// How far beyond a step [`locate_over_blocks`] reads: the margin, the block it falls in, the
/// pixel the upsampling bleeds into, and a flank.
const BLOCK_REACH_PX: usize = BLOCK_MARGIN_PX + CHROMA_BLOCK_PX + 1 + BLOCK_FLANK_PX;

/// A hue step on a frame with coarse chroma, located by the area method over the whole coded
/// blocks that hold it: the window runs from the boundary of the block that `row[i − 4]` lies
/// in to the end of the block of `row[i + 4]`, and a pixel beyond each end (the upsampling
/// gives it a quarter of the block's first or last cell), with a flat level each side from
/// the `BLOCK_FLANK_PX` pixels beyond; `first_col` is the frame column of `row[0]` and `phase`
/// where blocks begin ([`ImageView::block_phase`]). `None` when the row is too short, the
/// levels are too close, the window's stretch outside the usual one is not flat (a wire, a
/// ring: something else in the block) or the result falls outside the window.
///
/// Why: such chroma is averaged over 2×2 pixels, and its 8×8 transform of those cells then
/// drops the fine frequencies, which spreads a step's hue over its whole block as ringing.
/// Within a block that moves no colour in or out of it; the usual 7-pixel window cuts the
/// ringing, and its located step sticks to one cell column while the limb crosses two
/// (hard_cluttered_420, the yellow limb at the sea's grey: +0.5 px, then −0.6 px, a tilt of
/// 1.3 px along 900 rows; over whole blocks 0.01 px in the prototype, and the scene's edges'
/// RMS tilt 0.255 → 0.114 px: BENCHMARKS.md, "Hue over whole blocks").
fn locate_over_blocks(row: &[f32], i: usize, first_col: usize, phase: usize, p: &EdgeParams) -> Option<f64> {
    let b = CHROMA_BLOCK_PX;
    // Block boundaries in row indices: columns `c` with (c + b − phase) % b == 0.
    let floor_to_block = |x: usize| {
        let col = first_col + x;
        let off = (col + b - phase % b) % b;
        x.checked_sub(off)
    };
    let lo = floor_to_block(i.checked_sub(BLOCK_MARGIN_PX)?)?.checked_sub(1)?;
    let hi = floor_to_block(i + BLOCK_MARGIN_PX)? + b + 1; // exclusive
    let (flank_lo, flank_hi) = (lo.checked_sub(BLOCK_FLANK_PX)?, hi + BLOCK_FLANK_PX);
    if flank_hi > row.len() {
        return None;
    }
    let mean = |r: &[f32]| r.iter().sum::<f32>() / r.len() as f32;
    let (a, c) = (mean(&row[flank_lo..lo]), mean(&row[hi..flank_hi]));
    let step = c - a;
    if step.abs() < p.min_contrast {
        return None;
    }
    // Outside the usual window and flanks, the block holds the levels and their ringing, not
    // another step: each side's RMS about its level within the flank residual's share.
    let (near_lo, near_hi) =
        (i.saturating_sub(p.half_window + p.flank).max(lo), (i + p.half_window + p.flank + 1).min(hi));
    let outer = flank_residual(&row[lo..near_lo], 0.0, (a, 0.0)).max(flank_residual(&row[near_hi..hi], 0.0, (c, 0.0)));
    if outer > p.max_flank_residual * step.abs() {
        return None;
    }
    let covered: f32 = row[lo..hi].iter().map(|&x| (x - a) / step).sum();
    let u = hi as f64 - 0.5 - f64::from(covered);
    (u >= lo as f64 && u < hi as f64).then_some(u)
}

/// How far a point located on a frame with coarse chroma moves when the hue's part of it is
/// located over whole blocks ([`locate_over_blocks`]) rather than in the usual window: the
/// shift of the hue-only profile's step between the two, times the hue's share of the point's
/// located step. `d` is the colour difference across the point, `chroma_weight` the hue's
/// weight in the profile it was located on, and `(first_col, phase)` where the segment and
/// the blocks begin; 0 when either location fails.
///
/// Why the hue alone: the luma is coded at full resolution, and a lit pile's luma rolls off
/// towards its limb, which the usual window's line flank follows and a flat level beyond the
/// blocks does not (o2, a light-green limb 13 levels of luma above the sky: located over whole
/// blocks with its luma, 1 px into the pile).
#[allow(clippy::too_many_arguments)] // the segment, the point, the grid and a scratch row
fn hue_over_blocks_shift(
    seg: &[f32],
    n: usize,
    i: usize,
    d: [f32; 3],
    chroma_weight: f32,
    (first_col, phase): (usize, usize),
    p: &EdgeParams,
    hue: &mut Vec<f32>,
) -> f64 {
    let along_luma = weigh_chroma(d, 3, 0.0);
    let chroma = [0, 1, 2].map(|c| d[c] - along_luma[c]);
    let norm2 = |v: [f32; 3]| v.iter().map(|x| x * x).sum::<f32>();
    let (luma2, chroma2) = (norm2(along_luma), norm2(chroma));
    let norm = chroma2.sqrt();
    if norm < p.min_contrast {
        return 0.0;
    }
    let unit = chroma.map(|x| x / norm);
    hue.clear();
    hue.extend((0..n).map(|x| unit[0] * seg[x] + unit[1] * seg[n + x] + unit[2] * seg[2 * n + x]));
    // Located as the point was (the area method, or the profile's fit), so that only the
    // window's cut of the blocks is taken out.
    let window = subpixel_edge(hue, i, p).map(|(u, ..)| u);
    let (Some(window), Some(blocks)) = (window, locate_over_blocks(hue, i, first_col, phase, p)) else {
        return 0.0;
    };
    // Each part's share of the point's step in the profile it was located on: the luma's
    // |d_Y|², the hue's `chroma_weight`·|d_C|².
    let hue_share = chroma_weight * chroma2 / (luma2 + chroma_weight * chroma2);
    f64::from(hue_share) * (blocks - window)
}

/// The step to take in `grad[lo..=hi]` (a two-pixel difference magnitude): of the local maxima
/// at least half as strong as the strongest, the one nearest `centre`; `None` when even the
/// strongest is weaker than half the contrast floor. Nearest, not strongest: a wire or another
/// edge beside the pile's must not pull the point off the predicted edge.
pub fn step_near(grad: &[f32], lo: usize, hi: usize, centre: usize, p: &EdgeParams) -> Option<usize> {
    let (lo, hi) = (lo.max(1), hi.min(grad.len().saturating_sub(2)));
    if lo > hi {
        return None;
    }
    let best = grad[lo..=hi].iter().copied().fold(0.0f32, f32::max);
    if best < p.min_contrast * 0.5 {
        return None;
    }
    (lo..=hi)
        .filter(|&i| grad[i] >= 0.5 * best && grad[i] >= grad[i - 1] && grad[i] > grad[i + 1])
        .min_by_key(|&i| i.abs_diff(centre))
}

/// The strongest step in `row[lo..=hi]`: where the two-pixel difference peaks. `None` when it is
/// weaker than half the contrast floor.
pub fn strongest_step(row: &[f32], lo: usize, hi: usize, p: &EdgeParams) -> Option<usize> {
    let (mut best, mut at) = (0.0f32, None);
    for i in lo.max(1)..=hi.min(row.len().saturating_sub(2)) {
        let d = (row[i + 1] - row[i - 1]).abs();
        if d > best {
            best = d;
            at = Some(i);
        }
    }
    at.filter(|_| best >= p.min_contrast * 0.5)
}

/// A colour difference `d` (one entry per channel) with its chroma scaled by `weight`: its part
/// along the Rec. 601 luma direction ŷ kept, the part orthogonal to it (a change of hue at the
/// same luma, which ŷ does not see) scaled: `(d·ŷ)·ŷ + weight·(d − (d·ŷ)·ŷ)`. At weight 0 the
/// profile projected on it is the luma.
fn weigh_chroma(d: [f32; 3], channels: usize, weight: f32) -> [f32; 3] {
    if channels != 3 || weight == 1.0 {
        return d;
    }
    const Y: [f32; 3] = [0.299, 0.587, 0.114];
    let y2 = Y[0] * Y[0] + Y[1] * Y[1] + Y[2] * Y[2];
    let along_y = (d[0] * Y[0] + d[1] * Y[1] + d[2] * Y[2]) / y2;
    [0, 1, 2].map(|c| along_y * Y[c] + weight * (d[c] - along_y * Y[c]))
}

/// Rec. 601 luma of a colour given per channel (one channel: itself).
pub(crate) fn luma(c: &[f32]) -> f32 {
    match c {
        [r, g, b] => 0.299 * r + 0.587 * g + 0.114 * b,
        [x, ..] => *x,
        [] => 0.0,
    }
}

/// Edge points along a predicted curve `u = predict(v)`, in every `row_step`-th row of `rows`:
/// on the mean of `row_average` neighbouring rows (a near-vertical edge barely moves over a
/// few rows, and the noise drops by √n), the step nearest the prediction, its colours projected
/// onto the colour difference between its flanks (the direction in which the edge is
/// strongest; grey frames need none), located by the area method.
pub fn edge_points_near(
    img: &ImageView,
    rows: std::ops::Range<usize>,
    predict: impl Fn(f64) -> f64,
    p: &EdgeParams,
    s: &mut EdgeScratch,
    out: &mut Vec<EdgePoint>,
) {
    out.clear();
    push_edge_points(img, rows, &predict, p, s, out);
}

/// Sampled rows of a band that both edges read before the next band.
const BAND_ROWS: usize = 64;
/// How many sampled rows ahead the frame's rows are fetched: a few hundred ns of work each,
/// against a memory latency of 100–200 ns.
const AHEAD_ROWS: usize = 3;
/// Pixels fetched beyond an edge's window each side, for an edge that leans or bows.
const PREFETCH_SLACK: usize = 8;

/// A silhouette's two edges, as [`edge_points_near`] finds each, in one sweep down the frame:
/// band by band of rows, the left edge's points of a band, then the right's. The same points,
/// but each band's rows are fetched once, and their pages mapped once, for both edges: a frame
/// that another process has just written is in no cache, and its 4 KiB pages (two or three
/// rows each) are more than the TLB holds, so two sweeps pay every miss twice.
#[allow(clippy::too_many_arguments)] // the two edges' predictions, parameters and outputs
pub fn edge_points_both(
    img: &ImageView,
    rows: std::ops::Range<usize>,
    predict: [&dyn Fn(f64) -> f64; 2],
    p: [&EdgeParams; 2],
    s: &mut EdgeScratch,
    left: &mut Vec<EdgePoint>,
    right: &mut Vec<EdgePoint>,
) {
    left.clear();
    right.clear();
    let band = BAND_ROWS * p[0].row_step.max(1);
    let same_rows = p[0].row_step.max(1) == p[1].row_step.max(1);
    if !same_rows {
        push_edge_points(img, rows.clone(), predict[0], p[0], s, left);
        push_edge_points(img, rows, predict[1], p[1], s, right);
        return;
    }
    let mut start = rows.start;
    while start < rows.end {
        let end = (start + band).min(rows.end);
        push_edge_points(img, start..end, predict[0], p[0], s, left);
        push_edge_points(img, start..end, predict[1], p[1], s, right);
        start = end;
    }
}

/// The points of [`edge_points_near`], appended to `out`.
fn push_edge_points(
    img: &ImageView,
    rows: std::ops::Range<usize>,
    predict: &dyn Fn(f64) -> f64,
    p: &EdgeParams,
    s: &mut EdgeScratch,
    out: &mut Vec<EdgePoint>,
) {
    let reach = p.search_px + p.half_window + p.flank + 1;
    let half = p.row_average / 2;
    let (w, nc) = (img.width(), img.channels());
    let (hw, fl) = (p.half_window, p.flank);
    let chroma_weight = if img.coarse_chroma() { p.subsampled_chroma_weight } else { p.chroma_weight };
    // Coarse hue is located over whole blocks, which reach further than the usual window.
    let over_blocks = img.coarse_chroma() && nc == 3 && p.subsampled_chroma_weight > 0.0;
    let fetch = if over_blocks { reach.max(p.search_px + BLOCK_REACH_PX + 1) } else { reach };
    let phase = img.block_phase(CHROMA_BLOCK_PX);
    let step = p.row_step.max(1);
    if let Some(c) = Some(predict(rows.start as f64)).filter(|c| c.is_finite() && *c >= 0.0) {
        // The rows of the first few samples, which the hints below come too late for.
        let lo = (c as usize).saturating_sub(reach + PREFETCH_SLACK);
        for r in rows.start.saturating_sub(half)..(rows.start + AHEAD_ROWS * step + half).min(rows.end) {
            img.prefetch(r, lo, 2 * (reach + PREFETCH_SLACK) + 1);
        }
    }
    for v in rows.clone().step_by(step) {
        if v >= img.height() {
            break;
        }
        let c = predict(v as f64);
        if !c.is_finite() {
            continue;
        }
        let c = c.round() as i64;
        if c - (reach as i64) < 0 || c + reach as i64 >= w as i64 {
            continue;
        }
        let (lo, hi) = ((c - fetch as i64).max(0), (c + fetch as i64).min(w as i64 - 1));
        let (lo, n) = (lo as usize, (hi - lo + 1) as usize);
        // The rows that the row `AHEAD` samples on adds to its average, fetched now: by the
        // time it is reached they are in cache (the edge barely moves over a few rows, and a
        // window of slack covers it).
        let ahead = v + AHEAD_ROWS * step + half;
        for r in ahead + 1 - step.min(ahead + 1)..=ahead {
            img.prefetch(r, lo.saturating_sub(PREFETCH_SLACK), n + 2 * PREFETCH_SLACK);
        }
        let (r0, r1) = (v.saturating_sub(half), (v + half).min(img.height() - 1));
        img.mean_rows(r0, r1, lo, n, &mut s.segment);
        let seg = &s.segment;
        let centre = c as usize - lo;
        let margin = hw + fl;
        let (from, to) = (centre.saturating_sub(p.search_px).max(margin), (centre + p.search_px).min(n - margin - 1));
        // The gradient only where a step is looked for (and one beyond, for its local maxima).
        s.grad.clear();
        s.grad.resize(n, 0.0);
        let span = from.saturating_sub(1).max(1)..=(to + 1).min(n - 2);
        if nc == 1 {
            // Grey: the difference's magnitude, with no square root to wait for.
            for i in span {
                s.grad[i] = (seg[i + 1] - seg[i - 1]).abs();
            }
        } else {
            for i in span {
                let mut g = 0.0f32;
                for ch in 0..nc {
                    let d = seg[ch * n + i + 1] - seg[ch * n + i - 1];
                    g += d * d;
                }
                s.grad[i] = g.sqrt();
            }
        }
        let Some(i) = step_near(&s.grad, from, to, centre, p) else {
            continue;
        };
        // The colour difference between the flanks: the direction to project on.
        let mut left = [0.0f32; 3];
        let mut right = [0.0f32; 3];
        for ch in 0..nc {
            let row = &seg[ch * n..(ch + 1) * n];
            left[ch] = row[i - hw - fl..i - hw].iter().sum::<f32>() / fl as f32;
            right[ch] = row[i + hw + 1..=i + hw + fl].iter().sum::<f32>() / fl as f32;
        }
        let d = [right[0] - left[0], right[1] - left[1], right[2] - left[2]];
        let norm = d.iter().map(|x| x * x).sum::<f32>().sqrt();
        if norm < p.min_contrast {
            continue;
        }
        // The difference to project on; the step across it in the camera's levels; and how the
        // point's weight (its step) compares with the plain difference's: a step carried by hue
        // counts `chroma_weight` of one carried by luma.
        let d0 = d;
        let chroma_weight = if img.coarse_chroma() && luma(&d).abs() >= p.luma_enough { 0.0 } else { chroma_weight };
        let d = weigh_chroma(d, nc, chroma_weight);
        let chroma_share = {
            let luma_part = weigh_chroma(d, nc, 0.0);
            let total = d.iter().map(|x| x * x).sum::<f32>();
            let hue = (0..nc).map(|c| (d[c] - luma_part[c]).powi(2)).sum::<f32>();
            if nc == 3 && total > 0.0 {
                (hue / total).clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        let (norm, level_step, weight_scale) = if d == d0 {
            (norm, norm, 1.0)
        } else {
            let scaled = d.iter().map(|x| x * x).sum::<f32>().sqrt();
            let along = (0..nc).map(|c| d0[c] * d[c]).sum::<f32>();
            if scaled < 1e-3 || along <= 1e-3 {
                continue;
            }
            (scaled, along / scaled, scaled * scaled / along)
        };
        // The profile on the colour difference, over the window and its flanks (a grey
        // frame's own levels, signed so the step rises).
        let (a, b) = (i - hw - fl, i + hw + fl);
        s.proj.clear();
        s.proj.resize(n, 0.0);
        let hue_over_blocks = over_blocks && chroma_weight > 0.0 && (p.gamma == 1.0 || p.profile_fit);
        let located = if p.gamma == 1.0 || p.profile_fit {
            // The unit colour difference, so each pixel costs a dot product, not a division
            // (grey: the level, signed).
            let unit = if nc == 1 { [d[0].signum(), 0.0, 0.0] } else { d.map(|x| x / norm) };
            if nc == 1 {
                for (dst, &y) in s.proj[a..=b].iter_mut().zip(&seg[a..=b]) {
                    *dst = y * unit[0];
                }
            } else {
                for x in a..=b {
                    s.proj[x] = unit[0] * seg[x] + unit[1] * seg[n + x] + unit[2] * seg[2 * n + x];
                }
            }
            if p.gamma == 1.0 {
                subpixel_edge(&s.proj, i, p)
            } else {
                // A known tone curve with the profile's fit: the area method's start in the
                // camera's levels, then the fit with the curve in its model.
                if s.tone.as_ref().is_none_or(|t| t.gamma() != p.gamma) {
                    s.tone = Some(ToneCurve::new(p.gamma));
                }
                let Some(tone) = s.tone.as_ref() else { continue };
                subpixel_edge(&s.proj, i, &EdgeParams { profile_fit: false, ..*p }).map(|(u, step, residual)| {
                    let mut levels = [[(0.0f32, 0.0f32); 2]; 3];
                    let mut all = true;
                    for (ch, lv) in levels.iter_mut().enumerate().take(nc) {
                        match flank_levels(&seg[ch * n..(ch + 1) * n], i, p) {
                            Some(l) => *lv = l,
                            None => all = false,
                        }
                    }
                    let channels = Channels { levels: &levels[..nc], weights: unit };
                    let refined = all.then(|| refine_through_tone(&s.proj, i, hw, &channels, tone, u)).flatten();
                    (refined.unwrap_or(u), step, residual)
                })
            }
        } else {
            // In linear light: the colour difference and the profile from decoded levels. The
            // contrast floor was met in the camera's levels; the step reported stays in them
            // (weights, stretches, status), and the flanks' residual keeps its share of it.
            if s.tone.as_ref().is_none_or(|t| t.gamma() != p.gamma) {
                s.tone = Some(ToneCurve::new(p.gamma));
            }
            let Some(tone) = s.tone.as_ref() else { continue };
            let mut dl = [0.0f32; 3];
            for (ch, dc) in dl.iter_mut().enumerate().take(nc) {
                let row = &seg[ch * n..(ch + 1) * n];
                let l: f32 = row[a..i - hw].iter().map(|&y| tone.linear(y)).sum();
                let r: f32 = row[i + hw + 1..=b].iter().map(|&y| tone.linear(y)).sum();
                *dc = (r - l) / fl as f32;
            }
            let dl = weigh_chroma(dl, nc, chroma_weight);
            let norm_l = dl.iter().map(|x| x * x).sum::<f32>().sqrt();
            if norm_l <= 1e-3 {
                continue;
            }
            for x in a..=b {
                s.proj[x] = (0..nc).map(|ch| dl[ch] * tone.linear(seg[ch * n + x])).sum::<f32>() / norm_l;
            }
            subpixel_edge(&s.proj, i, &EdgeParams { min_contrast: 1e-3, ..*p }).map(|(u, step, residual)| {
                let scale = level_step / step.abs().max(1e-3);
                (u, step.signum() * level_step, residual * scale)
            })
        };
        let Some((u, step, residual)) = located else { continue };
        if residual > p.max_flank_residual * step.abs() {
            continue;
        }
        let u = if hue_over_blocks {
            u + hue_over_blocks_shift(seg, n, i, d0, chroma_weight, (lo, phase), p, &mut s.hue)
        } else {
            u
        };
        let step = step * weight_scale;
        // The edge's spread: the RMS width of the projected profile's derivative.
        let (mut m0, mut m2) = (0.0f32, 0.0f32);
        for x in i - hw..=i + hw {
            let g = ((s.proj[x + 1] - s.proj[x - 1]) * 0.5 * step.signum()).max(0.0);
            m0 += g;
            m2 += g * (x as f32 - u as f32).powi(2);
        }
        let width_px = if m0 > 0.0 { (m2 / m0).sqrt() } else { 0.0 };
        // The mean row of the average is the row the point belongs to.
        out.push(EdgePoint {
            u: u + lo as f64,
            v: (r0 + r1) as f64 / 2.0,
            step: step.abs(),
            levels: [luma(&left[..nc]), luma(&right[..nc])],
            width_px,
            chroma_share,
            flank_residual: residual,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An area-sampled step from level a to b at position e, with a shading slope on the right.
    fn row_with_edge(n: usize, e: f64, a: f32, b: f32, slope_b: f32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let x = i as f64;
                let t = ((x + 0.5) - e.max(x - 0.5)).clamp(0.0, 1.0) as f32;
                let bb = b + slope_b * (x as f32 - e as f32);
                (a + (bb - a) * t).round()
            })
            .collect()
    }

    #[test]
    fn subpixel_area_method_is_exact_to_quantisation() {
        let p = EdgeParams::default();
        for k in 0..20 {
            let e = 40.0 + k as f64 * 0.05;
            for (a, b, slope) in [(50.0, 200.0, 0.0), (200.0, 50.0, 0.0), (60.0, 180.0, 3.0)] {
                let row = row_with_edge(100, e, a, b, slope);
                let i = strongest_step(&row, 34, 50, &p).unwrap();
                let (u, _, _) = subpixel_edge(&row, i, &p).unwrap();
                // A grey level of rounding in one pixel is under 1/100 px at these steps.
                assert!((u - e).abs() < 0.03, "edge {e} ({a}→{b}, slope {slope}): got {u}");
            }
        }
    }

    #[test]
    fn the_normal_table_is_the_normal() {
        let table = normal_table();
        for k in -1000..=1000 {
            let z = k as f64 * 0.00937;
            let ((c, d), (tc, td)) = (normal_cdf_pdf(z), normal_cdf_pdf_fast(table, z));
            assert!((c - tc).abs() < 1e-5 && (d - td).abs() < 1e-5, "z {z}: ({c}, {d}) vs ({tc}, {td})");
        }
        assert!((normal_cdf_pdf(1.0).0 - 0.841_344_746).abs() < 2e-7);
        assert!((normal_cdf_pdf(-0.5).1 - 0.352_065_327).abs() < 1e-9);
        assert_eq!(normal_cdf_pdf_fast(table, 40.0), (1.0, 0.0));
        assert_eq!(normal_cdf_pdf_fast(table, -40.0), (0.0, 0.0));
        assert_eq!(normal_cdf_pdf_fast(table, f64::NAN), (0.0, 0.0));
    }

    #[test]
    fn the_profile_fit_finds_a_blurred_edge_and_scatters_less_under_noise() {
        // A step from 60 to 180, Gaussian-blurred (σ 1.1 px) and averaged over each pixel.
        let big_f = |z: f64| {
            let (c, d) = normal_cdf_pdf(z);
            z * c + d
        };
        let blurred = |e: f64, x: usize| {
            60.0 + 120.0 * 1.1 * (big_f((x as f64 + 0.5 - e) / 1.1) - big_f((x as f64 - 0.5 - e) / 1.1))
        };
        let area = EdgeParams { profile_fit: false, ..EdgeParams::default() };
        let fit = EdgeParams { profile_fit: true, ..area };
        let (mut seed, mut scatter) = (5u64, [0.0f64; 2]);
        for k in 0..40 {
            let e = 40.0 + k as f64 * 0.025;
            let clean: Vec<f32> = (0..100).map(|x| blurred(e, x) as f32).collect();
            let i = strongest_step(&clean, 34, 50, &fit).unwrap();
            let (u, _, _) = subpixel_edge(&clean, i, &fit).unwrap();
            assert!((u - e).abs() < 0.005, "edge {e}: got {u}");
            // With 4 levels of noise: the fit's positions scatter less than the area method's.
            let noisy: Vec<f32> = clean
                .iter()
                .map(|v| {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    v + ((seed >> 33) as f32 / (1u64 << 31) as f32 - 0.5) * 4.0 * 12f32.sqrt()
                })
                .collect();
            for (j, p) in [area, fit].iter().enumerate() {
                let (u, _, _) = subpixel_edge(&noisy, i, p).unwrap();
                scatter[j] += (u - e).powi(2);
            }
        }
        assert!(
            scatter[1] < 0.8 * scatter[0],
            "RMS {:.4} px (fit) against {:.4} px (area)",
            (scatter[1] / 40.0).sqrt(),
            (scatter[0] / 40.0).sqrt()
        );
    }

    #[test]
    fn a_low_chroma_weight_locates_a_colour_edge_on_its_luma() {
        // Grey 100 → grey 160 at u = 29.5 (a luma step), then at u = 31.5 a change of hue at
        // the same luma (Rec. 601): where a frame's chroma is coarser than its luma, it smears.
        let (w, h) = (64usize, 8usize);
        let colour = |u: usize| -> [u8; 3] {
            if u < 30 {
                [100, 100, 100]
            } else if u < 32 {
                [160, 160, 160]
            } else {
                [200, 140, 160]
            }
        };
        let raw: Vec<u8> = (0..h).flat_map(|_| (0..w).flat_map(colour)).collect();
        let img = ImageView::new(&raw, w, h, 3 * w, crate::image::Layout::Rgb).unwrap();
        // The area method: an unblurred step with another 2 px beside it, inside the window, is
        // not the blurred step that the profile's fit models.
        let area = EdgeParams { profile_fit: false, ..EdgeParams::default() };
        let locate = |chroma_weight: f32| {
            let p = EdgeParams { chroma_weight, row_average: 1, row_step: 1, ..area };
            let mut out = Vec::new();
            edge_points_near(&img, 3..4, |_| 30.0, &p, &mut EdgeScratch::default(), &mut out);
            out[0]
        };
        let (plain, luma) = (locate(1.0), locate(0.05));
        // The plain colour difference puts the edge between the two steps; the luma, on the first.
        assert!(plain.u > 29.8, "{}", plain.u);
        assert!((luma.u - 29.5).abs() < 0.05, "{}", luma.u);
        // A step whose colour difference is part hue weighs less.
        assert!(luma.step < plain.step);
        // A frame its source marks as carrying chroma at half resolution: its flanks differ by
        // 60 levels of luma, so the point is located on its luma alone ...
        let coarse = img.with_subsampled_chroma(true);
        assert!(coarse.coarse_chroma() && !img.coarse_chroma());
        let on_coarse = |luma_enough: f32| {
            let p = EdgeParams { subsampled_chroma_weight: 0.05, luma_enough, row_average: 1, row_step: 1, ..area };
            let mut out = Vec::new();
            edge_points_near(&coarse, 3..4, |_| 30.0, &p, &mut EdgeScratch::default(), &mut out);
            out[0]
        };
        let luma_alone = on_coarse(20.0);
        assert_eq!(luma_alone, locate(0.0));
        assert!(luma_alone.chroma_share == 0.0 && plain.chroma_share > 0.0, "{luma_alone:?} {plain:?}");
        // ... and where its luma is not enough, it keeps the subsampled weight of its hue.
        let weak_luma = on_coarse(61.0);
        // (Its hue, located over its blocks, moves it by its 0.2% share of the step.)
        assert!((weak_luma.u - luma.u).abs() < 1e-3, "{weak_luma:?} {luma:?}");
        assert_eq!(EdgePoint { u: luma.u, ..weak_luma }, luma);
        assert!(weak_luma.chroma_share > 0.0 && weak_luma.chroma_share < plain.chroma_share, "{weak_luma:?}");
    }

    #[test]
    fn a_wire_at_the_far_end_of_the_background_flank_does_not_move_the_edge() {
        // A pile (shaded: its level falls towards the limb) left of a sky at 200, its right limb
        // at 40.3, and a dark wire's blurred shoulder in the last two pixels of the sky's flank.
        let e = 40.3;
        for profile_fit in [false, true] {
            let p = EdgeParams { profile_fit, ..EdgeParams::default() };
            let (hw, fl) = (p.half_window, p.flank);
            let mut row = row_with_edge(100, e, 60.0, 200.0, 0.0);
            for (x, value) in row.iter_mut().enumerate().take(40) {
                *value = 60.0 + 2.0 * (x as f32 - 40.0);
            }
            let far = 40 + hw + fl;
            row[far - 1] -= 12.0;
            row[far] -= 30.0;
            let locate = |background| subpixel_edge(&row, 40, &EdgeParams { background, ..p }).map(|(u, ..)| u);
            let (line, flat) = (locate(Background::Unknown).unwrap(), locate(Background::Right).unwrap());
            // A line through the sky's flank tilts down to the wire and lifts the sky's level
            // under the window (the area method: 0.36 px; the profile's fit, which weighs the
            // pixels at the edge most, less); a flat sky moves the edge by a sixth of that.
            assert!((line - e).abs() > 0.15, "fit {profile_fit}, line flanks: {line}");
            assert!((flat - e).abs() < 0.1, "fit {profile_fit}, flat background: {flat}");
            // The shaded pile's side still needs its line: taken flat, the edge moves.
            let wrong = locate(Background::Left).unwrap();
            assert!((wrong - e).abs() > (flat - e).abs(), "fit {profile_fit}: {wrong} vs {flat}");
        }
    }

    #[test]
    fn one_sweep_finds_the_points_that_two_do() {
        // A dark pile between u ≈ 40 and u ≈ 90 on a bright sky, leaning, over three bands of
        // rows and a part of one: the joint sweep must give each edge's points, in row order.
        let (w, h) = (128usize, 300usize);
        let (left, right) = (|v: f64| 40.0 + 0.01 * v, |v: f64| 90.0 + 0.012 * v);
        let raw: Vec<u8> = (0..h)
            .flat_map(|v| {
                let (a, b) = (left(v as f64), right(v as f64));
                (0..w).map(move |u| {
                    let x = u as f64 + 0.5;
                    let inside = (x - a).clamp(0.0, 1.0).min((b - x).clamp(0.0, 1.0));
                    (200.0 - 140.0 * inside).round() as u8
                })
            })
            .collect();
        let img = ImageView::gray(&raw, w, h, w).unwrap();
        let p = EdgeParams::default();
        let (pl, pr) =
            (EdgeParams { background: Background::Left, ..p }, EdgeParams { background: Background::Right, ..p });
        let mut s = EdgeScratch::default();
        let (mut l1, mut r1, mut l2, mut r2) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        edge_points_near(&img, 3..h, left, &pl, &mut s, &mut l1);
        edge_points_near(&img, 3..h, right, &pr, &mut s, &mut r1);
        edge_points_both(&img, 3..h, [&left, &right], [&pl, &pr], &mut s, &mut l2, &mut r2);
        assert!(l1.len() > 140 && r1.len() > 140, "{} {}", l1.len(), r1.len());
        assert_eq!((l1, r1), (l2, r2));
    }

    /// A row of hue through 4:2:0 coding without its noise: a step at `e` (Gaussian blur
    /// σ 0.9 px, area-sampled), averaged over 2-pixel cells, each block of 8 cells keeping
    /// only its 3 coarsest cosines (a hard quantiser's ringing), and upsampled as libjpeg does
    /// (¾ of a pixel's own cell, ¼ of the next one's).
    fn coded_hue_row(n: usize, e: f64) -> Vec<f64> {
        let big_f = |z: f64| {
            let (c, d) = normal_cdf_pdf(z);
            z * c + d
        };
        let step: Vec<f64> =
            (0..n).map(|x| 0.9 * (big_f((x as f64 + 0.5 - e) / 0.9) - big_f((x as f64 - 0.5 - e) / 0.9))).collect();
        let cells: Vec<f64> = step.chunks(2).map(|c| 0.5 * (c[0] + c[1])).collect();
        let basis = |k: usize, x: usize| {
            let scale = if k == 0 { (1.0f64 / 8.0).sqrt() } else { (2.0f64 / 8.0).sqrt() };
            scale * ((2 * x + 1) as f64 * k as f64 * std::f64::consts::PI / 16.0).cos()
        };
        let mut coded = vec![0.0; cells.len()];
        for (block, out) in cells.chunks(8).zip(coded.chunks_mut(8)) {
            let coefficients: Vec<f64> = (0..3).map(|k| (0..8).map(|x| basis(k, x) * block[x]).sum()).collect();
            for (x, o) in out.iter_mut().enumerate() {
                *o = coefficients.iter().enumerate().map(|(k, c)| c * basis(k, x)).sum();
            }
        }
        let m = coded.len();
        (0..n)
            .map(|x| {
                let (cell, next) = (x / 2, if x % 2 == 0 { (x / 2).saturating_sub(1) } else { (x / 2 + 1).min(m - 1) });
                0.75 * coded[cell] + 0.25 * coded[next]
            })
            .collect()
    }

    #[test]
    fn coarse_hue_is_located_over_its_whole_blocks() {
        // A change of hue at one luma (red up, green down: Rec. 601 sees no step) crossing a
        // block boundary (column 48), coded as coarse chroma is.
        let (w, h) = (128usize, 12usize);
        let p = EdgeParams::default();
        let (mut coarse_err, mut window_err) = (0.0f64, 0.0f64);
        let mut e = 40.0;
        while e <= 56.0 {
            let t = coded_hue_row(w, e);
            let raw: Vec<u8> = (0..h)
                .flat_map(|_| {
                    t.iter().flat_map(|&t| [110.0 + 70.0 * t, 146.0 - 35.66 * t, 80.0]).map(|c| c.round() as u8)
                })
                .collect();
            let img = ImageView::new(&raw, w, h, 3 * w, crate::image::Layout::Rgb).unwrap();
            let mut s = EdgeScratch::default();
            let mut out = Vec::new();
            let predict = |_: f64| e.round();
            edge_points_near(&img.with_subsampled_chroma(true), 5..7, predict, &p, &mut s, &mut out);
            let coarse = out.first().map(|pt| pt.u).expect("the coarse frame's point");
            edge_points_near(&img, 5..7, predict, &p, &mut s, &mut out);
            let window = out.first().map(|pt| pt.u).expect("the full-chroma frame's point");
            coarse_err = coarse_err.max((coarse - e).abs());
            window_err = window_err.max((window - e).abs());
            e += 0.25;
        }
        // The usual window cuts the block's ringing (up to 3.1 px off); over whole blocks its
        // hue is all counted (0.07 px).
        assert!(coarse_err < 0.1, "over blocks: {coarse_err} px");
        assert!(window_err > 1.0, "the usual window: {window_err} px");
    }

    #[test]
    fn no_edge_in_a_flat_row() {
        let row = vec![100.0f32; 100];
        assert!(strongest_step(&row, 10, 90, &EdgeParams::default()).is_none());
    }
}
