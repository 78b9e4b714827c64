//! Stamping of unsynced devices without a clock.

use crate::estimate::{AnyEstimator, ClockEstimator, Method};
use syncscan_core::Stamp;

/// Stamps by arrival time minus the path's constant latency, optionally smoothed with the
/// device's known nominal rate.
///
/// Smoothing treats the frame count as a device clock: frame `n` is at device time
/// `n * nominal_period`, and a [`ClockEstimator`] maps it to global time (so the device's real rate,
/// a few ppm off nominal, is learnt like a drift). Each arrival is assigned the frame whose
/// estimated time is the latest one not after it (tolerating a quarter period of earliness at first, a sixteenth once converged),
/// which handles frames the device dropped; an arrival whose frame was already assigned belongs to
/// an earlier frame (a very long delay reordered it), and arrivals that would put their frame
/// early are stamped but not learnt from. No stamp is later than the compensated
/// arrival. After 16 arrivals in a row that are all far above the estimate (the device restarted
/// with a new phase) the smoothing starts over.
#[derive(Clone, Debug)]
pub struct ArrivalStamper {
    latency_ns: i64,
    smoother: Option<Smoother>,
}

#[derive(Clone, Debug)]
struct Smoother {
    period_ns: f64,
    method: Method,
    est: AnyEstimator,
    last_frame: Option<i64>,
    /// Bit `i`: frame `last_frame - i` has been assigned an arrival.
    taken: u64,
    /// Arrivals learnt from since the (re)start.
    fed: u64,
    streak: u32,
}

impl Smoother {
    fn is_taken(&self, n: i64) -> bool {
        let last = self.last_frame.unwrap_or(n);
        let back = last.saturating_sub(n);
        (0..64).contains(&back) && self.taken & (1 << back) != 0
    }

    fn take(&mut self, n: i64) {
        let Some(last) = self.last_frame else {
            self.last_frame = Some(n);
            self.taken = 1;
            return;
        };
        if n > last {
            let shift = n.saturating_sub(last);
            self.taken = if shift >= 64 { 0 } else { self.taken << shift };
            self.taken |= 1;
            self.last_frame = Some(n);
        } else if last.saturating_sub(n) < 64 {
            self.taken |= 1 << (last - n);
        }
    }
}

impl ArrivalStamper {
    /// Stamps `arrival - latency_ns`, unsmoothed.
    pub fn new(latency_ns: i64) -> ArrivalStamper {
        ArrivalStamper {
            latency_ns,
            smoother: None,
        }
    }

    /// The same stamper smoothing with a nominal frame rate of `rate_hz` and the given estimation
    /// method. A rate that is not positive and finite turns smoothing off.
    pub fn with_nominal_rate(mut self, rate_hz: f64, method: Method) -> ArrivalStamper {
        self.smoother = (rate_hz.is_finite() && rate_hz > 0.0).then(|| Smoother {
            period_ns: 1e9 / rate_hz,
            method,
            est: method.build(),
            last_frame: None,
            taken: 0,
            fed: 0,
            streak: 0,
        });
        self
    }

    /// Stamps a reading that arrived at `arrival`.
    pub fn stamp(&mut self, arrival: Stamp) -> Stamp {
        let bound = arrival - self.latency_ns;
        let Some(s) = &mut self.smoother else { return bound };
        let period_ns = s.period_ns;
        let dev = |n: i64| (n as f64 * period_ns).round() as i64;
        let Some(last) = s.last_frame else {
            s.est.observe(0, bound);
            s.fed = 1;
            s.take(0);
            return bound;
        };
        let g_last = s.est.estimate(dev(last)).unwrap_or(bound);
        let g_next = s.est.estimate(dev(last.saturating_add(1))).unwrap_or(bound);
        let period = ((g_next - g_last) as f64).max(s.period_ns * 0.5);
        // Tolerate arrivals a little early for their frame: a quarter period while the estimate
        // is young, a sixteenth once it has converged (so only delays of 15/16 of a period are
        // taken for the next frame).
        let early = if s.fed < 64 { 0.25 } else { 1.0 / 16.0 };
        let mut n = last.saturating_add(((bound - g_last) as f64 / period + early).floor() as i64);
        // A frame already assigned, and this arrival no clean fit for it (early, or more than an
        // eighth of a period late): it is an earlier frame that a long delay reordered.
        let lateness_of = |s: &Smoother, n: i64| (bound - s.est.estimate(dev(n)).unwrap_or(bound)) as f64;
        if s.is_taken(n) {
            let l = lateness_of(s, n);
            if l < -period / 32.0 || l > period / 8.0 {
                if let Some(free) = (n.saturating_sub(3)..n).rev().find(|&m| !s.is_taken(m)) {
                    n = free;
                }
            }
        }
        let lateness = lateness_of(s, n);
        // Learn only from arrivals at most slightly early for their frame: a wider margin while
        // the estimate is young (it is then an upper bound well above the truth), a narrow one
        // after, so that a very late arrival taken for the next frame cannot pull it down.
        let margin = if s.fed < 64 { period / 8.0 } else { period / 32.0 };
        if lateness > -margin {
            s.est.observe(dev(n), bound);
            s.fed += 1;
        }
        s.streak = if lateness > period / 8.0 {
            s.streak.saturating_add(1)
        } else {
            0
        };
        s.take(n);
        let stamp = s.est.estimate(dev(n)).unwrap_or(bound).min(bound);
        if s.streak >= 16 {
            s.est = s.method.build();
            s.last_frame = None;
            s.streak = 0;
            s.fed = 0;
        }
        stamp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unsmoothed_subtracts_the_latency() {
        assert_eq!(ArrivalStamper::new(500).stamp(Stamp(2_000)), Stamp(1_500));
    }

    #[test]
    fn smoothing_recovers_a_periodic_train_through_delays_and_drops() {
        let mut s = ArrivalStamper::new(1_000).with_nominal_rate(100.0, Method::Passive);
        let delays = [0, 3_000_000, 200_000, 0, 7_000_000, 5, 1_500_000, 0, 0, 2_000_000];
        let mut worst = 0;
        for (k, d) in delays.iter().cycle().take(300).enumerate() {
            if k % 7 == 3 {
                continue; // dropped by the device
            }
            let truth = 5_000_000_000 + k as i64 * 10_000_000;
            let st = s.stamp(Stamp(truth + 1_000 + d));
            if k > 10 {
                worst = worst.max((st.0 - truth).abs());
            }
        }
        assert!(worst <= 5_000, "worst {worst}");
    }
}
