//! The camera's tone curve, which the edge fit carries in its model.
//!
//! Why: cameras encode light through a tone curve (gamma, sRGB) after the optics have blurred
//! it. A blurred step that is symmetric in light is no longer symmetric in the encoded levels:
//! its steepest part, and the area method's centre, move towards the darker side by up to about
//! half the blur per unit of log contrast. Where the contrast flips along an edge (sky above the
//! horizon, sea below), that bias flips too and tilts the edge's line. The profile fit models the
//! step in light and encodes it (`edges::refine_through_tone`), so its residuals stay in the
//! camera's levels, where JPEG and sensor noise are even. The curve is modelled as a power,
//! `linear = 255·(encoded/255)^gamma`: a camera's `Gamma` feature, or about 2.2 for sRGB, as the
//! rig states it. plumb does not estimate it from the image: the edges' asymmetry from a pile's
//! shading near its limb is as large as the tone curve's, and an estimate from it was found to
//! be wrong by ±0.5 (see ARCHITECTURE.md, decisions).

/// Entries of the decoding table over 0..=255 (values between are interpolated).
const TABLE: usize = 512;

/// Entries of the encoding table over √(linear/255) ∈ [0, 1]: spaced by the root, so that
/// the curve's steep start (a power under 1) is as finely sampled as its flat end.
const ENCODE_TABLE: usize = 1024;

/// `linear = 255·(encoded/255)^gamma` as a table, for row-averaged (fractional) levels, and
/// its inverse for the profile fit's model.
#[derive(Debug, Clone)]
pub struct ToneCurve {
    gamma: f32,
    table: Vec<f32>,
    /// `255·t^(2/gamma)` at t = k / ENCODE_TABLE: the encoded level of linear `255·t²`.
    encode: Vec<f64>,
}

impl Default for ToneCurve {
    fn default() -> Self {
        Self::new(1.0)
    }
}

impl ToneCurve {
    pub fn new(gamma: f32) -> Self {
        let table = (0..=TABLE).map(|i| 255.0 * (i as f32 / TABLE as f32).powf(gamma)).collect();
        let power = 2.0 / f64::from(gamma);
        let encode = (0..=ENCODE_TABLE).map(|k| 255.0 * (k as f64 / ENCODE_TABLE as f64).powf(power)).collect();
        Self { gamma, table, encode }
    }

    /// The encoded level of a linear level (clamped to 0.1..=255), and its slope d encoded / d
    /// linear: `255·(linear/255)^(1/gamma)`, within 10⁻³ levels.
    #[inline]
    pub fn encoded_with_slope(&self, linear: f64) -> (f64, f64) {
        let linear = linear.clamp(0.1, 255.0);
        let x = (linear / 255.0).sqrt() * ENCODE_TABLE as f64;
        let i = (x as usize).min(ENCODE_TABLE - 1);
        let t = x - i as f64;
        let encoded = self.encode[i] + t * (self.encode[i + 1] - self.encode[i]);
        (encoded, encoded / (f64::from(self.gamma) * linear))
    }

    pub fn gamma(&self) -> f32 {
        self.gamma
    }

    /// The linear level of an encoded level (clamped to 0..=255).
    #[inline]
    pub fn linear(&self, encoded: f32) -> f32 {
        let x = (encoded.clamp(0.0, 255.0)) * (TABLE as f32 / 255.0);
        let i = (x as usize).min(TABLE - 1);
        let t = x - i as f32;
        self.table[i] + t * (self.table[i + 1] - self.table[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::{subpixel_edge, EdgeParams};

    /// An area-sampled step at `e` from light `a` to `b`, blurred by a Gaussian of `sigma` px,
    /// encoded by `gamma`: one profile of `n` samples.
    fn encoded_step(n: usize, e: f64, (a, b): (f64, f64), sigma: f64, gamma: f64) -> Vec<f32> {
        let erf = |x: f64| {
            // Abramowitz–Stegun 7.1.26, to 1.5e-7.
            let t = 1.0 / (1.0 + 0.3275911 * x.abs());
            let y = 1.0
                - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t + 0.254829592)
                    * t
                    * (-x * x).exp();
            if x >= 0.0 {
                y
            } else {
                -y
            }
        };
        // The pixel's area-sampled blurred step: the blurred edge integrated over [x − ½, x + ½).
        (0..n)
            .map(|x| {
                let steps = 16;
                let cover: f64 = (0..steps)
                    .map(|k| {
                        let s = x as f64 - 0.5 + (k as f64 + 0.5) / steps as f64;
                        0.5 * (1.0 + erf((s - e) / (sigma * std::f64::consts::SQRT_2)))
                    })
                    .sum::<f64>()
                    / steps as f64;
                let light = a + (b - a) * cover;
                (255.0 * (light / 255.0).powf(1.0 / gamma)) as f32
            })
            .collect()
    }

    #[test]
    fn decoding_makes_a_blurred_step_symmetric_and_unbiased() {
        let p = EdgeParams { half_window: 5, flank: 6, min_contrast: 1e-3, ..EdgeParams::default() };
        let n = 2 * (5 + 6) + 1;
        for (a, b) in [(20.0, 200.0), (220.0, 40.0)] {
            let e = 11.3;
            let raw = encoded_step(n, e, (a, b), 1.5, 2.2);
            let biased =
                subpixel_edge(&raw.iter().map(|&y| if b > a { y } else { -y }).collect::<Vec<_>>(), 11, &p).unwrap().0;
            let tone = ToneCurve::new(2.2);
            let lin: Vec<f32> = raw.iter().map(|&y| if b > a { tone.linear(y) } else { -tone.linear(y) }).collect();
            let fixed = subpixel_edge(&lin, 11, &p).unwrap().0;
            assert!((biased - e).abs() > 0.2, "{a}→{b}: the tone curve should bias the encoded edge, got {biased}");
            assert!((fixed - e).abs() < 0.02, "{a}→{b}: decoded edge {fixed}, true {e}");
        }
    }

    #[test]
    fn the_profile_fit_through_the_tone_curve_finds_the_edge_in_the_camera_levels() {
        use crate::edges::{edge_points_near, EdgeScratch};
        use crate::image::ImageView;
        // Rows of a step in light, blurred (σ 1.3 px), encoded by gamma 2.2, 8-bit, with noise
        // that is even in the camera's levels (±4): as a JPEG's or a sensor's after the curve.
        let (w, h, e) = (64usize, 64usize, 31.3);
        for (a, b) in [(25.0, 190.0), (200.0, 30.0)] {
            let clean = encoded_step(w, e, (a, b), 1.3, 2.2);
            let mut seed = 11u64;
            let raw: Vec<u8> = (0..h)
                .flat_map(|_| clean.clone())
                .map(|y| {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    let n = ((seed >> 33) as f32 / (1u64 << 31) as f32 - 0.5) * 8.0;
                    (y + n).round().clamp(0.0, 255.0) as u8
                })
                .collect();
            let img = ImageView::gray(&raw, w, h, w).unwrap();
            let mean_u = |p: EdgeParams| {
                let mut out = Vec::new();
                edge_points_near(&img, 3..h - 3, |_| 31.0, &p, &mut EdgeScratch::default(), &mut out);
                assert!(out.len() > 20, "{} points", out.len());
                out.iter().map(|q| q.u).sum::<f64>() / out.len() as f64
            };
            let through_tone = mean_u(EdgeParams { gamma: 2.2, ..EdgeParams::default() });
            let as_linear = mean_u(EdgeParams { gamma: 1.0, ..EdgeParams::default() });
            assert!((through_tone - e).abs() < 0.03, "{a}→{b}: the fit through the curve gives {through_tone}");
            assert!((as_linear - e).abs() > 0.2, "{a}→{b}: levels taken as linear give {as_linear}");
        }
    }

    #[test]
    fn the_table_encodes_like_the_power_and_its_slope() {
        for gamma in [0.5f32, 1.0, 2.2, 2.6] {
            let t = ToneCurve::new(gamma);
            for light in [0.2f64, 0.37, 2.0, 13.2, 100.0, 254.5] {
                let want = 255.0 * (light / 255.0).powf(1.0 / f64::from(gamma));
                let (e, slope) = t.encoded_with_slope(light);
                assert!((e - want).abs() < 1e-3, "gamma {gamma}, {light}: {e} vs {want}");
                let h = 1e-4 * light;
                let numeric = (t.encoded_with_slope(light + h).0 - t.encoded_with_slope(light - h).0) / (2.0 * h);
                assert!(
                    (slope - numeric).abs() < 0.02 * slope.abs() + 1e-3,
                    "gamma {gamma}, {light}: slope {slope} vs {numeric}"
                );
            }
        }
    }

    #[test]
    fn the_table_decodes_like_the_power() {
        let t = ToneCurve::new(2.2);
        for y in [0.0f32, 0.7, 13.2, 100.0, 254.5, 255.0] {
            let want = 255.0 * (y / 255.0).powf(2.2);
            assert!((t.linear(y) - want).abs() < 0.05, "{y}: {} vs {want}", t.linear(y));
        }
    }
}
