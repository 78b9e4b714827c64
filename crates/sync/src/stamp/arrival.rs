//! Stamping of unsynced devices without a clock.

use crate::estimate::{AnyEstimator, ClockEstimator, Method};
use std::collections::VecDeque;
use syncscan_core::Stamp;

/// Arrivals a (re)started smoother labels (`Smoother::label`) before it fits its estimator.
const ACQUIRE: usize = 64;

/// Consecutive arrivals early for their frame (beyond the learning margin) that prove the line
/// too high, and consecutive ones far late that prove it too low (or a new phase).
const EARLY_STREAK: usize = 2;
const LATE_STREAK: usize = 16;

/// Stamps by arrival time minus the path's constant latency, optionally smoothed with the
/// device's known nominal rate.
///
/// Smoothing treats the frame count as a device clock: frame `n` is at device time
/// `n * nominal_period`, and a [`ClockEstimator`] maps it to global time (so the device's real rate,
/// a few ppm off nominal, is learnt like a drift). Delays are never negative, so the frames'
/// times lie on the lower boundary of the arrivals.
///
/// - **Acquisition** (the first 64 arrivals, and again after a restart): every arrival so far is
///   labelled with its frame at once, robustly: the frame phase is the arrival phase that implies
///   the least summed delay (the lower edge of the arrivals' phases, which a few late arrivals,
///   the first one included, do not move), and each arrival belongs to the last frame at or
///   before it. Stamps are on the lower envelope of the labelled arrivals at the nominal rate;
///   at the end the estimator is fitted to all of them.
/// - **Tracking**: each arrival is assigned the frame whose estimated time is the latest one not
///   after it (tolerating a sixteenth of a period of earliness), which handles frames the device
///   dropped; an arrival whose frame was already assigned belongs to an earlier frame (a very
///   long delay reordered it), and arrivals that would put their frame early are stamped but not
///   learnt from. Two arrivals in a row early for their frame prove the estimate too high, and
///   16 in a row far above it prove it too low (or the device restarted with a new phase): the
///   smoother acquires again from those arrivals.
///
/// No stamp is later than the compensated arrival.
#[derive(Clone, Debug)]
pub struct ArrivalStamper {
    latency_ns: i64,
    smoother: Option<Smoother>,
}

#[derive(Clone, Debug)]
struct Smoother {
    period_ns: f64,
    est: AnyEstimator,
    last_frame: Option<i64>,
    /// Bit `i`: frame `last_frame - i` has been assigned an arrival.
    taken: u64,
    /// While acquiring: the arrivals (compensated) since the (re)start, in arrival order.
    acquiring: Option<Vec<Stamp>>,
    /// While tracking: the latest arrivals (compensated), newest last, at most `LATE_STREAK`.
    recent: VecDeque<Stamp>,
    early_streak: usize,
    late_streak: usize,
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

    /// The device time of frame `n`.
    fn dev(&self, n: i64) -> i64 {
        (n as f64 * self.period_ns).round() as i64
    }

    /// Starts acquiring again from `seed` (arrivals in arrival order).
    fn restart(&mut self, seed: Vec<Stamp>) {
        self.acquiring = Some(seed);
        self.recent.clear();
        self.early_streak = 0;
        self.late_streak = 0;
    }

    /// Labels every arrival of the acquisition with its frame.
    ///
    /// The phase of arrival `b` is `(b - b0) mod P`, the frame phase plus its delay (mod `P`).
    /// The frame phase is taken as the arrival phase that minimizes the summed delays it implies:
    /// with most delays short, that is the lower edge of the arrivals' cluster of phases (a late
    /// arrival, or one just inside the cluster, would make the arrivals below it almost a period
    /// late). Each arrival is labelled with the last frame at or before it. O(n log n) in the
    /// (at most 64) arrivals.
    fn label(&self, arrivals: &[Stamp]) -> Vec<i64> {
        let p = self.period_ns;
        let b0 = arrivals.first().copied().unwrap_or(Stamp(0));
        let rel: Vec<f64> = arrivals.iter().map(|b| b.0.saturating_sub(b0.0) as f64).collect();
        let phase: Vec<f64> = rel.iter().map(|r| r.rem_euclid(p)).collect();
        // The summed delays if frame times had phase `q`: arrivals of a phase below `q` are
        // taken for the period before, so over the sorted phases, `q_j` implies
        // `sum_i q_i - n q_j + j P` (the first of equal phases has the right `j`).
        let mut sorted = phase.clone();
        sorted.sort_by(f64::total_cmp);
        let total: f64 = sorted.iter().sum();
        let count = sorted.len() as f64;
        let mut best = (f64::INFINITY, 0.0);
        for (j, &q) in sorted.iter().enumerate() {
            let d = total - count * q + j as f64 * p;
            if d < best.0 {
                best = (d, q);
            }
        }
        // The frame at or before the first arrival starts at `anchor` (relative to it).
        let anchor = match best.1 {
            q if q > 0.0 => q - p,
            _ => 0.0,
        };
        rel.iter().map(|r| ((r - anchor) / p).floor() as i64).collect()
    }

    /// Fits the estimator to the labelled arrivals of a finished acquisition.
    fn fit(&mut self, arrivals: &[Stamp], labels: &[i64]) {
        self.est.reset();
        self.last_frame = None;
        self.taken = 0;
        for (&b, &n) in arrivals.iter().zip(labels) {
            self.est.observe(self.dev(n), b);
            self.take(n);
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
            est: method.build(),
            last_frame: None,
            taken: 0,
            acquiring: Some(Vec::with_capacity(ACQUIRE)),
            recent: VecDeque::with_capacity(LATE_STREAK + 1),
            early_streak: 0,
            late_streak: 0,
        });
        self
    }

    /// Stamps a reading that arrived at `arrival`.
    pub fn stamp(&mut self, arrival: Stamp) -> Stamp {
        let bound = arrival - self.latency_ns;
        let Some(s) = &mut self.smoother else { return bound };
        if s.acquiring.is_none() {
            if let Some(stamp) = s.track(bound) {
                return stamp;
            }
        }
        // Acquiring (from the start, or again after `track` found the estimate wrong). Until the
        // estimator is fitted, frames are on the lower envelope of the arrivals at the nominal
        // rate (a young estimator's line, e.g. a hull's clamped slope through few points, can be
        // far from the points).
        let mut arrivals = s.acquiring.take().unwrap_or_default();
        arrivals.push(bound);
        let labels = s.label(&arrivals);
        let n = labels.last().copied().unwrap_or(0);
        let offset = arrivals
            .iter()
            .zip(&labels)
            .map(|(b, &m)| b.0.saturating_sub(s.dev(m)))
            .min()
            .unwrap_or(bound.0);
        if arrivals.len() < ACQUIRE {
            s.acquiring = Some(arrivals);
        } else {
            s.fit(&arrivals, &labels);
        }
        Stamp(offset.saturating_add(s.dev(n))).min(bound)
    }
}

impl Smoother {
    /// Tracks with the converged estimate: the stamp of `bound`, or `None` when the estimate
    /// proved wrong and acquisition restarted (from the arrivals that proved it, `bound` not
    /// included).
    ///
    /// Root cause of a former bug (the CI counterexample `smoothed_arrival_counterexample_from_ci`):
    /// the estimate was started from the first arrival alone and then only learnt from arrivals
    /// at most slightly early for their frame (to guard against a long-delayed arrival taken for
    /// the next frame). When the first arrival was late (9 ms there, at 30 Hz), every later one
    /// looked early, none was learnt, and the line stayed too high (its young hull slope clamped
    /// at 500 ppm made it worse); arrivals earlier than the tolerance were then assigned the
    /// previous frame, a slip of one period, until 16 of them in a row restarted the smoothing.
    /// Now acquisition labels its arrivals robustly (by the phase that all of them imply, not by
    /// the first one) and stamps on their lower envelope until the estimator has 64 of them, and
    /// two early arrivals in a row (never seen while the line is right: delays are not negative)
    /// restart it at once instead of being ignored.
    fn track(&mut self, bound: Stamp) -> Option<Stamp> {
        let last = self.last_frame?;
        let g_last = self.est.estimate(self.dev(last)).unwrap_or(bound);
        let g_next = self.est.estimate(self.dev(last.saturating_add(1))).unwrap_or(bound);
        let period = ((g_next - g_last) as f64).max(self.period_ns * 0.5);
        // Tolerate arrivals a sixteenth of a period early for their frame (so only delays of
        // 15/16 of a period are taken for the next frame).
        let mut n = last.saturating_add(((bound - g_last) as f64 / period + 1.0 / 16.0).floor() as i64);
        // A frame already assigned, and this arrival no clean fit for it (early, or more than an
        // eighth of a period late): it is an earlier frame that a long delay reordered.
        let lateness_of = |s: &Smoother, n: i64| (bound - s.est.estimate(s.dev(n)).unwrap_or(bound)) as f64;
        if self.is_taken(n) {
            let l = lateness_of(self, n);
            if l < -period / 32.0 || l > period / 8.0 {
                if let Some(free) = (n.saturating_sub(3)..n).rev().find(|&m| !self.is_taken(m)) {
                    n = free;
                }
            }
        }
        let lateness = lateness_of(self, n);
        self.recent.push_back(bound);
        if self.recent.len() > LATE_STREAK {
            self.recent.pop_front();
        }
        // Learn only from arrivals at most slightly early for their frame, so that a very late
        // arrival taken for the next frame cannot pull the estimate down.
        let margin = period / 32.0;
        if lateness > -margin {
            self.est.observe(self.dev(n), bound);
            self.early_streak = 0;
        } else {
            self.early_streak += 1;
        }
        self.late_streak = if lateness > period / 8.0 {
            self.late_streak + 1
        } else {
            0
        };
        let streak = if self.early_streak >= EARLY_STREAK {
            self.early_streak
        } else if self.late_streak >= LATE_STREAK {
            self.late_streak
        } else {
            0
        };
        if streak > 0 {
            // Acquire again from the streak's arrivals (`stamp` adds this one).
            let end = self.recent.len().saturating_sub(1);
            let seed: Vec<Stamp> = self
                .recent
                .range(end.saturating_sub(streak - 1)..end)
                .copied()
                .collect();
            self.restart(seed);
            return None;
        }
        self.take(n);
        Some(self.est.estimate(self.dev(n)).unwrap_or(bound).min(bound))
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

    /// Runs a 30 Hz device through `frames` frames (the `k`-th frame at `truth(k)`, arriving
    /// `delay(k)` after it, dropped by the device when `delay` is `None`) and returns each
    /// delivered frame's stamp error.
    fn run(
        method: Method,
        frames: usize,
        truth: impl Fn(usize) -> i64,
        delay: impl Fn(usize) -> Option<i64>,
    ) -> Vec<(usize, i64)> {
        let mut s = ArrivalStamper::new(500_000).with_nominal_rate(30.0, method);
        (0..frames)
            .filter_map(|k| {
                let d = delay(k)?;
                let t = truth(k);
                Some((k, s.stamp(Stamp(t + 500_000 + d)).0 - t))
            })
            .collect()
    }

    const P: f64 = 1e9 / 30.0;
    const DELAYS: [i64; 10] = [0, 3_000_000, 200_000, 0, 7_000_000, 5, 1_500_000, 0, 0, 2_000_000];

    fn worst(errs: &[(usize, i64)], from: usize) -> i64 {
        errs.iter()
            .filter(|e| e.0 >= from)
            .map(|e| e.1.abs())
            .max()
            .unwrap_or(0)
    }

    #[test]
    fn a_late_first_arrival_does_not_hold_the_estimate_up() {
        // The first frame 9 ms late (a quarter period and more): the estimate used to start
        // from it and stay too high, stamping every frame by its arrival.
        for method in Method::ALL {
            let errs = run(
                method,
                200,
                |k| 1_000_000_000 + (k as f64 * P) as i64,
                |k| Some(if k == 0 { 9_000_000 } else { DELAYS[k % 10] }),
            );
            assert!(errs
                .iter()
                .all(|e| e.1 <= if e.0 == 0 { 9_000_000 } else { DELAYS[e.0 % 10] }));
            // Exact from the first frame that arrives without delay on.
            let w = worst(&errs, 3);
            assert!(w <= 20_000, "{method}: worst {w} ns");
        }
    }

    #[test]
    fn a_late_arrival_that_ends_acquisition_is_labelled_right() {
        // Arrival 64 (the last one acquisition labels) 23 ms late, as in a CI counterexample.
        let errs = run(
            Method::Hull,
            300,
            |k| 1_000_000_000 + (k as f64 * P) as i64,
            |k| Some(if k == ACQUIRE - 1 { 23_000_000 } else { DELAYS[k % 10] }),
        );
        let w = worst(&errs, ACQUIRE);
        assert!(w <= 5_000, "worst {w} ns");
    }

    #[test]
    fn an_estimate_slightly_too_high_is_dropped_at_once() {
        // After 200 frames the device's frames come 1.8 ms earlier (between a 32nd and a 16th of
        // a period): two early arrivals in a row restart the smoothing, rather than every frame
        // being stamped by its arrival from then on.
        let errs = run(
            Method::Hull,
            400,
            |k| 1_000_000_000 + (k as f64 * P) as i64 - if k >= 200 { 1_800_000 } else { 0 },
            |k| Some(DELAYS[k % 10]),
        );
        let w = worst(&errs, 203);
        assert!(w <= 20_000, "worst {w} ns");
        assert!(errs.iter().all(|e| e.1 <= DELAYS[e.0 % 10] + 1_800_000));
    }

    #[test]
    fn a_phase_jump_is_followed_after_a_streak() {
        // Frames a third of a period later from frame 200 on (a device restart): after 16 late
        // arrivals in a row the smoothing starts over, and some frames are also dropped then.
        let errs = run(
            Method::Hull,
            400,
            |k| 1_000_000_000 + (k as f64 * P) as i64 + if k >= 200 { 11_000_000 } else { 0 },
            |k| (!(200..205).contains(&k)).then(|| DELAYS[k % 10]),
        );
        let w = worst(&errs, 205 + 16 + 2);
        assert!(w <= 20_000, "worst {w} ns");
    }

    #[test]
    fn stamps_are_never_after_the_compensated_arrival() {
        let mut s = ArrivalStamper::new(500_000).with_nominal_rate(30.0, Method::Hull);
        for k in 0..300i64 {
            let arrival = Stamp(k * 33_000_000 + (k * 7_919 % 5_000_000));
            assert!(s.stamp(arrival) <= arrival - 500_000);
        }
    }

    #[test]
    fn labels_imply_the_least_summed_delay() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let st = ArrivalStamper::new(0).with_nominal_rate(30.0, Method::Hull);
        let s = st.smoother.as_ref().unwrap();
        let p = s.period_ns;
        for _ in 0..200 {
            let n = rng.random_range(1..=ACQUIRE);
            let mut t = 1_000_000_000i64;
            let arrivals: Vec<Stamp> = (0..n)
                .map(|_| {
                    t += rng.random_range(0..80_000_000);
                    Stamp(t)
                })
                .collect();
            let labels = s.label(&arrivals);
            // Every arrival is at most a period after its frame, all frames on one phase.
            let rel: Vec<f64> = arrivals.iter().map(|b| (b.0 - arrivals[0].0) as f64).collect();
            let delay: Vec<f64> = rel.iter().zip(&labels).map(|(r, &m)| r - m as f64 * p).collect();
            let phase = delay.iter().cloned().fold(f64::INFINITY, f64::min);
            assert!(
                delay.iter().all(|d| (0.0..p + 1e-3).contains(&(d - phase))),
                "{delay:?}"
            );
            // And no arrival's phase implies less delay in total (brute force).
            let summed: f64 = delay.iter().map(|d| d - phase).sum();
            let brute = rel
                .iter()
                .map(|q| rel.iter().map(|r| (r - q).rem_euclid(p)).sum::<f64>())
                .fold(f64::INFINITY, f64::min);
            assert!((summed - brute).abs() < 1e-3 * n as f64, "{summed} vs {brute}");
        }
    }
}
