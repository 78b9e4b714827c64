//! [`Histogram`]: quantiles of a long series (latencies, sizes) in constant memory.

/// Sub-buckets per power of two: relative resolution 1/32 (about 3 %).
const SUB: u32 = 32;
const BUCKETS: usize = 64 * SUB as usize;

/// A log-linear histogram of `u64` values: constant memory (16 KiB) however long the series;
/// quantiles are exact below 32 and within about 3 % above.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    counts: Vec<u64>,
    n: u64,
    max: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram::new()
    }
}

fn bucket(v: u64) -> usize {
    if v < SUB as u64 {
        return v as usize;
    }
    let e = 63 - v.leading_zeros(); // >= 5
    let m = (v >> (e - 5)) as u32 - SUB; // top 5 bits below the leading one
    ((e - 4) * SUB + m) as usize
}

/// The largest value in bucket `b`.
fn upper(b: usize) -> u64 {
    let b = b as u32;
    if b < SUB {
        return b as u64;
    }
    let e = b / SUB + 4;
    let m = (b % SUB + SUB) as u64;
    ((m + 1) << (e - 5)) - 1
}

impl Histogram {
    /// An empty histogram.
    pub fn new() -> Histogram {
        Histogram {
            counts: vec![0; BUCKETS],
            n: 0,
            max: 0,
        }
    }

    /// Adds one value.
    pub fn record(&mut self, v: u64) {
        self.counts[bucket(v).min(BUCKETS - 1)] += 1;
        self.n += 1;
        self.max = self.max.max(v);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// The largest value recorded (exact), if any.
    pub fn max(&self) -> Option<u64> {
        (self.n > 0).then_some(self.max)
    }

    /// The `q` quantile (`0..=1`): the upper edge of the bucket holding it (never above the
    /// maximum), if any value was recorded.
    pub fn quantile(&self, q: f64) -> Option<u64> {
        if self.n == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(upper(b).min(self.max));
            }
        }
        Some(self.max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_cover_values_in_order_and_quantiles_are_close() {
        for v in [0u64, 1, 31, 32, 33, 63, 64, 1000, 123_456_789, u64::MAX / 2] {
            let b = bucket(v);
            assert!(upper(b) >= v, "{v} above its bucket's edge {}", upper(b));
            if b > 0 {
                assert!(upper(b - 1) < v, "{v} also fits bucket {}", b - 1);
            }
        }
        let mut h = Histogram::new();
        assert_eq!(h.quantile(0.5), None);
        for v in 1..=10_000u64 {
            h.record(v);
        }
        let p50 = h.quantile(0.5).unwrap() as f64;
        let p99 = h.quantile(0.99).unwrap() as f64;
        assert!((p50 / 5000.0 - 1.0).abs() < 0.04, "{p50}");
        assert!((p99 / 9900.0 - 1.0).abs() < 0.04, "{p99}");
        assert_eq!(
            (h.max(), h.count(), h.quantile(1.0)),
            (Some(10_000), 10_000, Some(10_000))
        );
    }
}
