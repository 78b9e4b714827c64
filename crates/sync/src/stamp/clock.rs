//! Stamping of unsynced devices that have a clock.

use crate::clock::{CounterEvent, TickRate, Unwrapper};
use crate::estimate::ClockEstimator;
use syncscan_core::Stamp;

/// Stamps readings of an unsynced device with a clock: the device's time of each reading and its
/// arrival feed a [`ClockEstimator`], which maps the device time to global time.
///
/// Around the estimator it handles what real devices do:
/// - tick counters in any unit and width ([`ClockStamper::with_ticks`]), unwrapped across wraps;
/// - latency compensation: the path's constant latency is subtracted from arrivals;
/// - device clock resets: a counter reset, or an estimate off by more than the reset threshold
///   (default 1 s), restarts the estimator;
/// - no stamp is ever later than the compensated arrival (the acquisition cannot be later), which
///   only ever moves a stamp closer to the truth.
#[derive(Clone, Debug)]
pub struct ClockStamper<E> {
    est: E,
    latency_ns: i64,
    rate: TickRate,
    unwrap: Option<Unwrapper>,
    reset_threshold_ns: i64,
    resets: u64,
}

impl<E: ClockEstimator> ClockStamper<E> {
    /// A stamper for device times in nanoseconds, on a path of constant latency `latency_ns`.
    pub fn new(est: E, latency_ns: i64) -> ClockStamper<E> {
        ClockStamper {
            est,
            latency_ns,
            rate: TickRate::NANOS,
            unwrap: None,
            reset_threshold_ns: 1_000_000_000,
            resets: 0,
        }
    }

    /// The same stamper for device times in ticks of `rate`, unwrapped by `unwrap` if the counter
    /// wraps (`None`: raw values are taken as they are).
    pub fn with_ticks(mut self, rate: TickRate, unwrap: Option<Unwrapper>) -> ClockStamper<E> {
        self.rate = rate;
        self.unwrap = unwrap;
        self
    }

    /// The same stamper restarting its estimator when an arrival is more than `ns` away from the
    /// estimate.
    pub fn with_reset_threshold(mut self, ns: i64) -> ClockStamper<E> {
        self.reset_threshold_ns = ns.max(1);
        self
    }

    /// The estimator.
    pub fn estimator(&self) -> &E {
        &self.est
    }

    /// How often the estimator was restarted.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Stamps a reading whose device time is `ticks` (raw counter value) and which arrived at
    /// `arrival`.
    pub fn stamp_ticks(&mut self, ticks: u64, arrival: Stamp) -> Stamp {
        let count = match &mut self.unwrap {
            Some(u) => {
                let (v, ev) = u.unwrap(ticks);
                if ev == CounterEvent::Reset {
                    self.est.reset();
                    self.resets += 1;
                }
                v as i128
            }
            None => ticks as i128,
        };
        match self.rate.ticks_to_ns(count) {
            Some(ns) => self.stamp_ns(ns, arrival),
            None => arrival - self.latency_ns,
        }
    }

    /// Stamps a reading whose device time is `device_ns` nanoseconds (of the device clock) and
    /// which arrived at `arrival`.
    pub fn stamp_ns(&mut self, device_ns: i64, arrival: Stamp) -> Stamp {
        let bound = arrival - self.latency_ns;
        if let Some(e) = self.est.estimate(device_ns) {
            if (bound - e).saturating_abs() > self.reset_threshold_ns {
                self.est.reset();
                self.resets += 1;
            }
        }
        self.est.observe(device_ns, bound);
        self.est.estimate(device_ns).unwrap_or(bound).min(bound)
    }
}
