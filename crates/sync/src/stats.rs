//! Error statistics of stamps against the truth.

/// Summary of signed stamp errors (stamp minus truth), in nanoseconds.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct ErrorStats {
    /// Number of errors.
    pub count: usize,
    /// Root mean square, ns.
    pub rms_ns: f64,
    /// 99th percentile of the absolute error (nearest rank), ns.
    pub p99_ns: i64,
    /// Largest absolute error, ns.
    pub max_ns: i64,
    /// Mean (signed), ns.
    pub mean_ns: f64,
}

impl ErrorStats {
    /// Statistics of `errors` (all zero when empty).
    pub fn of(errors: impl IntoIterator<Item = i64>) -> ErrorStats {
        let mut abs: Vec<i64> = Vec::new();
        let (mut sum, mut sum2) = (0.0f64, 0.0f64);
        for e in errors {
            sum += e as f64;
            sum2 += (e as f64) * (e as f64);
            abs.push(e.saturating_abs());
        }
        let n = abs.len();
        if n == 0 {
            return ErrorStats::default();
        }
        let rank = (n * 99).div_ceil(100).max(1) - 1;
        let (_, p99, _) = abs.select_nth_unstable(rank);
        let p99 = *p99;
        ErrorStats {
            count: n,
            rms_ns: (sum2 / n as f64).sqrt(),
            p99_ns: p99,
            max_ns: abs.iter().copied().max().unwrap_or(0),
            mean_ns: sum / n as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_is_nearest_rank() {
        let s = ErrorStats::of((1..=100).map(|v| if v % 2 == 0 { v } else { -v }));
        assert_eq!((s.count, s.p99_ns, s.max_ns), (100, 99, 100));
        assert!((s.rms_ns - (338_350.0f64 / 100.0).sqrt()).abs() < 1e-9);
        assert_eq!(ErrorStats::of([]).count, 0);
        assert_eq!(ErrorStats::of([-7]).p99_ns, 7);
    }
}
