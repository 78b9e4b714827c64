//! Device clocks for simulation and tests, tick rates, and unwrapping of wrapping counters.
//!
//! [`DeviceClock`] maps global time to what a free-running device clock reads (offset, drift in
//! ppm, read jitter). [`TickRate`] converts a device's tick counts to nanoseconds exactly.
//! [`Unwrapper`] turns an `N`-bit wrapping counter into a monotone count and tells a wrap from a
//! reset.

use crate::bridge::NS_PER_S;
use crate::error::{ConfigError, UnitError};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use syncscan_core::Stamp;

/// A free-running device clock: `device = offset + t + drift_ppm * 1e-6 * (t - origin) + noise`,
/// in nanoseconds, where `t` is global time.
///
/// `origin` is the global instant at which the offset holds (the start of a simulation); it keeps
/// the drift term's arithmetic small. `jitter_ns` is the standard deviation of each *reading*
/// (timestamping noise), not of the oscillator.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct DeviceClock {
    /// Device time minus global time at `origin`, nanoseconds.
    pub offset_ns: i64,
    /// Rate error in parts per million (positive: the device clock runs fast).
    pub drift_ppm: f64,
    /// Standard deviation of the noise on each reading, nanoseconds.
    pub jitter_ns: f64,
    /// Global instant at which `offset_ns` holds.
    pub origin: Stamp,
}

impl DeviceClock {
    /// A clock with the given offset and drift, no read jitter, referenced at global time 0.
    pub fn new(offset_ns: i64, drift_ppm: f64) -> DeviceClock {
        DeviceClock {
            offset_ns,
            drift_ppm,
            jitter_ns: 0.0,
            origin: Stamp(0),
        }
    }

    /// The same clock with read jitter of `jitter_ns` (standard deviation).
    pub fn with_jitter(mut self, jitter_ns: f64) -> DeviceClock {
        self.jitter_ns = jitter_ns.max(0.0);
        self
    }

    /// The same clock with its offset holding at `origin`.
    pub fn with_origin(mut self, origin: Stamp) -> DeviceClock {
        self.origin = origin;
        self
    }

    /// The noise-free device time at global time `t`.
    pub fn ideal_ns(&self, t: Stamp) -> i64 {
        let dt = t.since(self.origin);
        let drift = (dt as f64 * self.drift_ppm * 1e-6).round() as i64;
        t.0.saturating_add(self.offset_ns).saturating_add(drift)
    }

    /// What the device clock reads at global time `t`, with read jitter.
    pub fn read_ns<R: Rng + ?Sized>(&self, t: Stamp, rng: &mut R) -> i64 {
        let noise = if self.jitter_ns > 0.0 {
            Normal::new(0.0, self.jitter_ns)
                .map(|n| n.sample(rng))
                .unwrap_or(0.0)
                .round() as i64
        } else {
            0
        };
        self.ideal_ns(t).saturating_add(noise)
    }

    /// The global time at which the noise-free device clock reads `device_ns` (the inverse of
    /// [`DeviceClock::ideal_ns`], to within a nanosecond).
    pub fn global_at(&self, device_ns: i64) -> Stamp {
        // device - origin - offset = dt * (1 + d)  =>  dt = (device - origin - offset) / (1 + d)
        let rel = device_ns.saturating_sub(self.origin.0).saturating_sub(self.offset_ns);
        let k = self.drift_ppm * 1e-6;
        let corr = (rel as f64 * k / (1.0 + k)).round() as i64;
        Stamp(self.origin.0.saturating_add(rel - corr))
    }
}

/// A tick rate as an exact fraction `num / den` hertz, so conversions are exact integers.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct TickRate {
    num: u64,
    den: u64,
}

impl TickRate {
    /// One tick per nanosecond.
    pub const NANOS: TickRate = TickRate {
        num: 1_000_000_000,
        den: 1,
    };

    /// An integer rate in hertz (at least 1).
    pub fn hz(hz: u64) -> Result<TickRate, ConfigError> {
        if hz == 0 {
            return Err(ConfigError::OutOfRange {
                name: "tick rate",
                value: "0".into(),
                expected: "> 0 Hz",
            });
        }
        Ok(TickRate { num: hz, den: 1 })
    }

    /// Parses a decimal rate such as `3312787`, `32768` or `29.97` (at most 9 fraction digits).
    pub fn parse(text: &str) -> Result<TickRate, UnitError> {
        let err = || UnitError {
            text: format!("ticks:{text}"),
        };
        let (int, frac) = text.split_once('.').unwrap_or((text, ""));
        if int.is_empty() && frac.is_empty()
            || frac.len() > 9
            || !int.bytes().all(|b| b.is_ascii_digit())
            || !frac.bytes().all(|b| b.is_ascii_digit())
        {
            return Err(err());
        }
        let den = 10u64.pow(frac.len() as u32);
        let num = format!("{int}{frac}").parse::<u64>().map_err(|_| err())?;
        if num == 0 {
            return Err(err());
        }
        Ok(TickRate { num, den })
    }

    /// The rate in hertz.
    pub fn as_hz(&self) -> f64 {
        self.num as f64 / self.den as f64
    }

    /// Nanoseconds of `ticks` ticks, rounded down; `None` if it does not fit `i64`.
    pub fn ticks_to_ns(&self, ticks: i128) -> Option<i64> {
        let ns = ticks.checked_mul(NS_PER_S as i128)?.checked_mul(self.den as i128)?;
        i64::try_from(ns.div_euclid(self.num as i128)).ok()
    }

    /// Ticks elapsed in `ns` nanoseconds, rounded down.
    pub fn ns_to_ticks(&self, ns: i64) -> i128 {
        (ns as i128 * self.num as i128).div_euclid(NS_PER_S as i128 * self.den as i128)
    }
}

/// What [`Unwrapper::unwrap`] saw in the raw counter.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum CounterEvent {
    /// The first value, or a normal step forward.
    Step,
    /// The counter wrapped around (and stepped forward).
    Wrapped,
    /// A value a little behind the latest one: a reading that arrived out of order. Its count is
    /// returned; the latest one stays the reference.
    Late,
    /// The counter went backwards by more than a late reading can explain: the device restarted.
    /// The unwrapped count restarts at the raw value, in a new epoch.
    Reset,
}

/// Unwraps an `N`-bit counter (`1 <= N <= 63`): a forward step of less than half the range is a
/// step (with a wrap if the raw value fell), a backward step of at most a quarter of the range
/// is a late (reordered) reading, anything else is a reset. A caller that knows better (a
/// "late" reading that is implausibly old) calls [`Unwrapper::restart`].
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Unwrapper {
    bits: u32,
    last_raw: Option<u64>,
    value: i64,
    epoch: u32,
}

impl Unwrapper {
    /// An unwrapper for a counter of `bits` bits (1..=63).
    pub fn new(bits: u32) -> Result<Unwrapper, ConfigError> {
        if !(1..=63).contains(&bits) {
            return Err(ConfigError::OutOfRange {
                name: "counter bits",
                value: bits.to_string(),
                expected: "1..=63",
            });
        }
        Ok(Unwrapper {
            bits,
            last_raw: None,
            value: 0,
            epoch: 0,
        })
    }

    /// The counter width.
    pub fn bits(&self) -> u32 {
        self.bits
    }

    /// How many resets have been seen (the epoch of the current count).
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// The unwrapped count for a new raw reading (higher bits of `raw` are ignored).
    pub fn unwrap(&mut self, raw: u64) -> (i64, CounterEvent) {
        let modulus = 1u64 << self.bits;
        let raw = raw & (modulus - 1);
        let Some(last) = self.last_raw else {
            self.last_raw = Some(raw);
            self.value = raw as i64;
            return (self.value, CounterEvent::Step);
        };
        let delta = raw.wrapping_sub(last) & (modulus - 1);
        self.last_raw = Some(raw);
        if delta < modulus / 2 {
            self.value = self.value.saturating_add(delta as i64);
            let ev = if raw < last {
                CounterEvent::Wrapped
            } else {
                CounterEvent::Step
            };
            (self.value, ev)
        } else if modulus - delta <= modulus / 4 {
            self.last_raw = Some(last);
            (self.value.saturating_sub((modulus - delta) as i64), CounterEvent::Late)
        } else {
            self.epoch += 1;
            self.value = raw as i64;
            (self.value, CounterEvent::Reset)
        }
    }
}

impl Unwrapper {
    /// Declares a reset at `raw`: the count restarts there, in a new epoch.
    pub fn restart(&mut self, raw: u64) -> i64 {
        let raw = raw & ((1u64 << self.bits) - 1);
        self.epoch += 1;
        self.last_raw = Some(raw);
        self.value = raw as i64;
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn unwrapper_tells_wrap_from_reset() {
        let mut u = Unwrapper::new(16).unwrap();
        assert_eq!(u.unwrap(65_534), (65_534, CounterEvent::Step));
        assert_eq!(u.unwrap(65_535), (65_535, CounterEvent::Step));
        assert_eq!(u.unwrap(1), (65_537, CounterEvent::Wrapped));
        assert_eq!(u.unwrap(65_535), (65_535, CounterEvent::Late));
        assert_eq!(u.unwrap(2), (65_538, CounterEvent::Step));
        assert_eq!(u.unwrap(30_002), (95_538, CounterEvent::Step));
        assert_eq!(u.unwrap(3), (3, CounterEvent::Reset));
        assert_eq!(u.epoch(), 1);
        assert_eq!(u.restart(9), 9);
        assert_eq!(u.unwrap(10), (10, CounterEvent::Step));
        assert!(Unwrapper::new(0).is_err() && Unwrapper::new(64).is_err());
    }

    #[test]
    fn tick_rates_parse_and_convert_exactly() {
        let r = TickRate::parse("3312787").unwrap();
        // A real OptiTrack mid-exposure stamp (the NatNet capture of `tests/data/natnet`).
        assert_eq!(r.ticks_to_ns(1_416_497_730_518), Some(427_584_909_780_797));
        let r = TickRate::parse("29.97").unwrap();
        assert_eq!(r.ticks_to_ns(2997), Some(100_000_000_000));
        for bad in ["", ".", "x", "1.2.3", "-5", "0", "1.0000000001"] {
            assert!(TickRate::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(TickRate::hz(10_000_000).unwrap().ns_to_ticks(1_000), 10);
    }

    proptest! {
        #[test]
        fn clock_inverse_round_trips(off in -1_000_000_000_000i64..1_000_000_000_000, d in -200.0f64..200.0, t in -1_000_000_000_000i64..1_000_000_000_000) {
            let c = DeviceClock::new(off, d).with_origin(Stamp(123));
            let back = c.global_at(c.ideal_ns(Stamp(t)));
            prop_assert!((back.0 - t).abs() <= 1, "{} vs {}", back.0, t);
        }

        #[test]
        fn unwrapping_recovers_a_monotone_count(bits in 4u32..40, start in any::<u64>(), steps in proptest::collection::vec(0u64..7, 1..300)) {
            let mask = (1u64 << bits) - 1;
            let mut u = Unwrapper::new(bits).unwrap();
            let mut truth = start & mask;
            let (v0, _) = u.unwrap(truth);
            let base = v0 - truth as i64;
            for s in steps {
                truth += s;
                let (v, ev) = u.unwrap(truth & mask);
                prop_assert_eq!(v - base, truth as i64);
                prop_assert_ne!(ev, CounterEvent::Reset);
            }
        }
    }
}
