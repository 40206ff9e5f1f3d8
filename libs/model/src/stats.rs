//! The statistics that the summary, the evaluation and the tools report: quantiles by nearest
//! rank, the median, and error statistics (count, max |e|, RMS), in one place so that every
//! figure plumb prints is computed the same way.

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

/// Errors against a truth: how many, the largest |e|, the RMS. Non-finite errors are skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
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
