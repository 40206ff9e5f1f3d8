//! Whether a colour frame's hue is coarser than its luma, told from its pixels: a frame that
//! went through 4:2:0 JPEG (or a camera's soft chroma) and was then stored or sent as plain RGB
//! says nothing of it, and its hue steps land a few tenths of a pixel off.
//!
//! The measure: at strong colour edges across sampled rows, the spread of the hue's gradient
//! across the edge against the luma's, as the difference of their variances. A hue carried at
//! half resolution is the luma's blur convolved with the 2×2 cell and its upsampling, which adds
//! about 1 px² whatever the blur: 0.78–2.5 px² on 4:2:0 frames of both renderers, against
//! −0.3 to 0.69 px² at full chroma (BENCHMARKS.md, "Coarse hue told from the pixels").

use crate::edges::luma;
use crate::image::{ImageView, Layout};

/// Rows sampled per frame (each the mean of 5), evenly from 2% to 98% of the height.
const ROWS: usize = 64;
/// Half the window across an edge over which both gradients' spreads are taken, px.
const HALF: usize = 5;
/// Gradients of hue and of luma that make a colour edge, levels per px on 5-row means.
const MIN_GRADIENT: f32 = 6.0;
/// Edges whose luma spreads wider than this are left out, px²: under a blur of more than
/// about 1.6 px a tone curve moves the two spreads apart more than the 2×2 cell does. A frame
/// where most colour edges are that wide is too blurred to tell (the few sharp ones are the odd
/// ones, and measure 0.5–1.9 px² on the simulator's full-chroma `hard_gamma_blur`).
const MAX_LUMA_PX2: f32 = 3.0;
/// The median spread difference above which the hue is coarse, px²: between the largest at
/// full chroma (0.69: JPEG 4:4:4 at quality 45, whose hue is quantised harder than its luma)
/// and the smallest at 4:2:0 (0.78).
pub const COARSE_PX2: f32 = 0.75;
/// Edges needed for a verdict, and frames to gather them over before giving up (a grey pile on
/// a grey sea has few colour edges, and then its hue hardly weighs in the edges anyway).
const NEED: usize = 50;
const MAX_FRAMES: u32 = 10;

/// The hue's spread against the luma's at the colour edges of one stream's first frames, and
/// the verdict once there are enough of them.
#[derive(Debug, Default, Clone)]
pub struct HueSpread {
    spreads: Vec<f32>,
    /// Colour edges seen, sharp or not.
    seen: usize,
    frames: u32,
    verdict: Option<Verdict>,
}

/// What [`HueSpread`] concluded, and on what.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    pub coarse: bool,
    /// The median of w_C² − w_Y² over the sharp edges, px² (NaN with none).
    pub median_px2: f32,
    /// The sharp colour edges it is the median of, and all colour edges seen.
    pub edges: usize,
    pub seen: usize,
}

impl HueSpread {
    /// Looks at one more frame until a verdict is reached; whether the hue is coarse (false
    /// until known). Only RGB frames are looked at: a grey frame has no hue, and a Bayer
    /// mosaic's bilinear demosaic places a blurred step within 0.01 px (`ImageView::coarse_chroma`).
    pub fn observe(&mut self, img: &ImageView) -> bool {
        if let Some(v) = self.verdict {
            return v.coarse;
        }
        if img.layout() != Layout::Rgb {
            return false;
        }
        self.seen += edge_spreads(img, &mut self.spreads);
        self.frames += 1;
        if self.spreads.len() >= NEED || self.frames >= MAX_FRAMES {
            let edges = self.spreads.len();
            let median_px2 = if edges == 0 {
                f32::NAN
            } else {
                let mid = edges / 2;
                *self.spreads.select_nth_unstable_by(mid, f32::total_cmp).1
            };
            let seen = self.seen;
            let coarse = edges >= NEED && 2 * edges >= seen && median_px2 >= COARSE_PX2;
            self.verdict = Some(Verdict { coarse, median_px2, edges, seen });
            self.spreads = Vec::new();
        }
        self.verdict.is_some_and(|v| v.coarse)
    }

    pub fn verdict(&self) -> Option<Verdict> {
        self.verdict
    }
}

/// Appends w_C² − w_Y² (px²) of each sharp colour edge on the sampled rows of an RGB frame;
/// how many colour edges it saw, sharp or not.
pub fn edge_spreads(img: &ImageView, out: &mut Vec<f32>) -> usize {
    let (w, h) = (img.width(), img.height());
    let mut seen = 0;
    if img.channels() != 3 || w < 4 * HALF || h < 8 {
        return seen;
    }
    let mut rgb = Vec::new();
    let (mut y, mut cb, mut cr) = (vec![0.0f32; w], vec![0.0f32; w], vec![0.0f32; w]);
    let (mut gy, mut gb, mut gr) = (vec![0.0f32; w], vec![0.0f32; w], vec![0.0f32; w]);
    for i in 0..ROWS {
        let r = (0.02 * h as f64 + 0.96 * h as f64 * i as f64 / (ROWS - 1) as f64) as usize;
        let r = r.clamp(2, h - 3);
        img.mean_rows(r - 2, r + 2, 0, w, &mut rgb);
        for u in 0..w {
            let (red, green, blue) = (rgb[u], rgb[w + u], rgb[2 * w + u]);
            y[u] = luma(&[red, green, blue]);
            cb[u] = blue - y[u];
            cr[u] = red - y[u];
        }
        for (x, g) in [(&y, &mut gy), (&cb, &mut gb), (&cr, &mut gr)] {
            for u in 1..w - 1 {
                g[u] = 0.5 * (x[u + 1] - x[u - 1]);
            }
        }
        let hue_gradient = |u: usize| gb[u].hypot(gr[u]);
        for c in HALF + 1..w - HALF - 1 {
            let g = hue_gradient(c);
            if g <= MIN_GRADIENT || gy[c].abs() <= MIN_GRADIENT || g < hue_gradient(c - 1) || g < hue_gradient(c + 1) {
                continue;
            }
            // Each gradient projected on its own step's direction (the hue's in the Cb–Cr
            // plane, the luma's sign), clipped at zero: the profile of the step across the edge.
            let (sb, sr) = (cb[c + HALF] - cb[c - HALF], cr[c + HALF] - cr[c - HALF]);
            let norm = sb.hypot(sr);
            if norm < 1e-6 {
                continue;
            }
            let sign_y = (y[c + HALF] - y[c - HALF]).signum();
            let window = c - HALF..=c + HALF;
            let hue = window.clone().map(|u| ((gb[u] * sb + gr[u] * sr) / norm).max(0.0));
            let luma = window.map(|u| (gy[u] * sign_y).max(0.0));
            if let (Some(vc), Some(vy)) = (variance(hue), variance(luma)) {
                seen += 1;
                if vy <= MAX_LUMA_PX2 {
                    out.push(vc - vy);
                }
            }
        }
    }
    seen
}

/// The variance of positions −HALF..=HALF weighted by `g` (`None` when the weights sum to 0).
fn variance(g: impl Iterator<Item = f32> + Clone) -> Option<f32> {
    let at = |i: usize| i as f32 - HALF as f32;
    let sum: f32 = g.clone().sum();
    if sum <= 0.0 {
        return None;
    }
    let mean = g.clone().enumerate().map(|(i, x)| x * at(i)).sum::<f32>() / sum;
    Some(g.enumerate().map(|(i, x)| x * (at(i) - mean).powi(2)).sum::<f32>() / sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An RGB frame of colour stripes, each step blurred by a Gaussian of `sigma_px`, with the
    /// hue (not the luma) blurred `extra_px2` more in variance: `extra_px2 = 1` is about what
    /// 4:2:0 adds.
    fn stripes(sigma_px: f64, extra_px2: f64) -> Vec<u8> {
        let (w, h) = (400usize, 64usize);
        let cdf = |x: f64, s: f64| 0.5 * (1.0 + libm_erf(x / (s * std::f64::consts::SQRT_2)));
        let colours = [[200.0, 180.0, 40.0], [60.0, 90.0, 120.0]];
        let mut data = vec![0u8; w * h * 3];
        for u in 0..w {
            let x = u as f64 + 0.5;
            // Steps every 40 px, alternating the two colours.
            let (mut luma_mix, mut hue_mix) = (0.0, 0.0);
            for k in 1..10 {
                let at = 40.0 * k as f64 + 0.3 * k as f64;
                let s = if k % 2 == 1 { 1.0 } else { -1.0 };
                luma_mix += s * cdf(x - at, sigma_px);
                hue_mix += s * cdf(x - at, (sigma_px * sigma_px + extra_px2).sqrt());
            }
            let px = |mix: f64, c: usize| colours[0][c] * (1.0 - mix) + colours[1][c] * mix;
            let (yl, yh) = (
                luma(px(luma_mix, 0), px(luma_mix, 1), px(luma_mix, 2)),
                luma(px(hue_mix, 0), px(hue_mix, 1), px(hue_mix, 2)),
            );
            for v in 0..h {
                for c in 0..3 {
                    // The luma from the sharp mix, the hue from the blurred one.
                    let value = px(hue_mix, c) - yh + yl;
                    data[(v * w + u) * 3 + c] = value.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        data
    }

    fn luma(r: f64, g: f64, b: f64) -> f64 {
        0.299 * r + 0.587 * g + 0.114 * b
    }

    /// erf by Abramowitz–Stegun 7.1.26 (|error| < 1.5e-7): enough for a test frame.
    fn libm_erf(x: f64) -> f64 {
        let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
        let poly =
            t * (0.254_829_592 + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
        let y = 1.0 - poly * (-x * x).exp();
        if x < 0.0 {
            -y
        } else {
            y
        }
    }

    fn verdict(data: &[u8]) -> Verdict {
        let img = ImageView::new(data, 400, 64, 1200, Layout::Rgb).expect("frame");
        let mut spread = HueSpread::default();
        for _ in 0..MAX_FRAMES {
            spread.observe(&img);
        }
        spread.verdict().expect("a verdict after MAX_FRAMES")
    }

    #[test]
    fn a_hue_blurred_a_pixel_more_than_the_luma_is_coarse_and_one_blurred_less_is_not() {
        for sigma_px in [0.7, 1.2] {
            let full = verdict(&stripes(sigma_px, 0.0));
            let coarse = verdict(&stripes(sigma_px, 1.0));
            assert!(full.edges >= NEED && coarse.edges >= NEED, "{full:?} {coarse:?}");
            assert!(!full.coarse && full.median_px2.abs() < 0.3, "blur {sigma_px}: {full:?}");
            assert!(coarse.coarse && (coarse.median_px2 - 1.0).abs() < 0.2, "blur {sigma_px}: {coarse:?}");
            // Half of that: a hue quantised harder than its luma (JPEG 4:4:4 at low quality).
            let softer = verdict(&stripes(sigma_px, 0.5));
            assert!(!softer.coarse, "blur {sigma_px}: {softer:?}");
        }
    }

    #[test]
    fn a_frame_too_blurred_to_tell_is_not_called_coarse() {
        let v = verdict(&stripes(2.5, 1.0));
        assert!(!v.coarse && v.seen >= NEED && 2 * v.edges < v.seen, "{v:?}");
    }

    #[test]
    fn a_grey_frame_and_a_flat_one_get_no_coarse_verdict() {
        let flat = vec![128u8; 400 * 64 * 3];
        let v = verdict(&flat);
        assert!(!v.coarse && v.edges == 0 && v.median_px2.is_nan(), "{v:?}");
        let grey = vec![128u8; 400 * 64];
        let img = ImageView::gray(&grey, 400, 64, 400).expect("frame");
        let mut spread = HueSpread::default();
        assert!(!spread.observe(&img) && spread.verdict().is_none());
    }
}
