//! The camera's tone curve, when it is known, so edges are located in linear light.
//!
//! Why: cameras encode light through a tone curve (gamma, sRGB) after the optics have blurred
//! it. A blurred step that is symmetric in light is no longer symmetric in the encoded levels:
//! its steepest part, and the area method's centre, move towards the darker side by up to about
//! half the blur per unit of log contrast. Where the contrast flips along an edge (sky above the
//! horizon, sea below), that bias flips too and tilts the edge's line. Decoding the levels first
//! removes it. The curve is modelled as a power, `linear = 255·(encoded/255)^gamma`: a camera's
//! `Gamma` feature, or about 2.2 for sRGB. plumb does not estimate it from the image: the
//! edges' asymmetry from a pile's shading near its limb is as large as the tone curve's, and
//! an estimate from it was found to be wrong by ±0.5 (see ARCHITECTURE.md, decisions).

/// Entries of the decoding table over 0..=255 (values between are interpolated).
const TABLE: usize = 512;

/// `linear = 255·(encoded/255)^gamma` as a table, for row-averaged (fractional) levels.
#[derive(Debug, Clone)]
pub struct ToneCurve {
    gamma: f32,
    table: Vec<f32>,
}

impl Default for ToneCurve {
    fn default() -> Self {
        Self::new(1.0)
    }
}

impl ToneCurve {
    pub fn new(gamma: f32) -> Self {
        let table = (0..=TABLE).map(|i| 255.0 * (i as f32 / TABLE as f32).powf(gamma)).collect();
        Self { gamma, table }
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
    fn the_table_decodes_like_the_power() {
        let t = ToneCurve::new(2.2);
        for y in [0.0f32, 0.7, 13.2, 100.0, 254.5, 255.0] {
            let want = 255.0 * (y / 255.0).powf(2.2);
            assert!((t.linear(y) - want).abs() < 0.05, "{y}: {} vs {want}", t.linear(y));
        }
    }
}
