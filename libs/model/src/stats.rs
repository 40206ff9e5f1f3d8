//! The statistics that the summary, the evaluation and the tools report: quantiles by nearest
//! rank, the median, error statistics (count, max |e|, RMS) and a histogram that keeps a run of
//! any length in bounded memory, in one place so that every figure plumb prints is computed the
//! same way.

use std::collections::BTreeMap;

/// The quantile `q` (0–1) of sorted values, by nearest rank; NaN when there are none.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// The median of values in any order (nearest rank, as [`quantile`]); NaN when there are none.
pub fn median(values: &[f64]) -> f64 {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    quantile(&s, 0.5)
}

/// A distribution of positive values (latencies, σ) in bounded memory, for runs of any length:
/// the count, min and max exactly, and quantiles by nearest rank to within [`Histogram::RESOLUTION`]
/// of the value. Values go into log-spaced buckets, kept only where something fell, so a
/// latency from 1 µs to 100 s needs at most ~18,000 of them whatever the run's length.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Histogram {
    n: u64,
    min: f64,
    max: f64,
    /// Bucket `k` holds the values in `[r^k, r^(k+1))`, `r = 1 + RESOLUTION`; values ≤ 0 go to
    /// `i32::MIN`.
    buckets: BTreeMap<i32, u64>,
}

impl Histogram {
    /// The relative width of a bucket: a quantile is within 0.1% of the value nearest rank gives.
    pub const RESOLUTION: f64 = 1e-3;

    fn bucket(v: f64) -> i32 {
        if v <= 0.0 {
            i32::MIN
        } else {
            (v.ln() / Self::RESOLUTION.ln_1p()).floor().clamp(f64::from(i32::MIN + 1), f64::from(i32::MAX)) as i32
        }
    }

    /// Adds a value; non-finite values are skipped.
    pub fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        if self.n == 0 {
            (self.min, self.max) = (v, v);
        } else {
            (self.min, self.max) = (self.min.min(v), self.max.max(v));
        }
        self.n += 1;
        *self.buckets.entry(Self::bucket(v)).or_default() += 1;
    }

    pub fn len(&self) -> u64 {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The largest value; NaN when empty.
    pub fn max(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.max
        }
    }

    /// The quantile `q` (0–1) by nearest rank, as [`quantile`] would give on the values, to
    /// within the resolution (the first and last ranks exactly); NaN when empty.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.n == 0 {
            return f64::NAN;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        if rank == 1 {
            return self.min;
        }
        if rank == self.n {
            return self.max;
        }
        let mut seen = 0;
        for (&k, &count) in &self.buckets {
            seen += count;
            if seen >= rank {
                if k == i32::MIN {
                    return self.min.min(0.0);
                }
                // The bucket's geometric middle, never outside what was seen.
                let mid = ((f64::from(k) + 0.5) * Self::RESOLUTION.ln_1p()).exp();
                return mid.clamp(self.min, self.max);
            }
        }
        self.max
    }
}

/// Errors against a truth: how many, the largest |e|, the RMS. Non-finite errors are skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ErrorStats {
    pub n: usize,
    pub max_abs: f64,
    sum_sq: f64,
}

impl ErrorStats {
    pub fn add(&mut self, e: f64) {
        if e.is_finite() {
            self.n += 1;
            self.max_abs = self.max_abs.max(e.abs());
            self.sum_sq += e * e;
        }
    }

    /// The root mean square; NaN with no errors.
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_histogram_gives_the_quantiles_within_its_resolution() {
        let mut h = Histogram::default();
        assert!(h.quantile(0.5).is_nan() && h.max().is_nan());
        // A long tail over five decades, shuffled, with a zero and a NaN.
        let mut v: Vec<f64> = (0..20_000).map(|i| 10f64.powf(f64::from((i * 7919) % 20_000) / 4000.0)).collect();
        v.push(0.0);
        for x in v.iter().chain([f64::NAN].iter()) {
            h.add(*x);
        }
        v.sort_by(f64::total_cmp);
        assert_eq!(h.len(), v.len() as u64);
        for q in [0.0, 0.001, 0.1, 0.5, 0.9, 0.99, 0.999, 1.0] {
            let (exact, approx) = (quantile(&v, q), h.quantile(q));
            assert!((approx - exact).abs() <= exact * Histogram::RESOLUTION, "q {q}: {approx} against {exact}");
        }
        assert_eq!(h.quantile(1.0), v[v.len() - 1]);
        assert_eq!(h.quantile(0.0), 0.0);
        // Bounded: a million values within one decade take the decade's 2,304 buckets at most.
        let mut d = Histogram::default();
        for i in 0..1_000_000 {
            d.add(1.0 + 9.0 * f64::from(i) / 1e6);
        }
        assert!(d.buckets.len() <= 2_305, "{} buckets", d.buckets.len());
    }

    #[test]
    fn quantiles_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
    }

    #[test]
    fn errors_count_only_finite_values() {
        let mut e = ErrorStats::default();
        assert!(e.rms().is_nan());
        for x in [0.3, -0.4, f64::NAN] {
            e.add(x);
        }
        assert_eq!(e.n, 2);
        assert_eq!(e.max_abs, 0.4);
        assert!((e.rms() - (0.125f64).sqrt()).abs() < 1e-12);
    }
}
