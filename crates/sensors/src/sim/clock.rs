//! [`SimClock`]: the pace of a simulation. [`Pace::Virtual`] runs as fast as the CPU allows
//! (tests: a minute of sensor data in well under a minute), [`Pace::RealTime`] sleeps until each
//! event is due on the host's monotonic clock (`syncscan sim sensors`, the demo).
//!
//! Global time is the simulation's: `Stamp(0)` is the start of the run. In real time, global
//! time is the monotonic time elapsed since [`Pace::real_time_now`] was taken, so every thread of
//! one run shares it.

use std::time::{Duration, Instant};

use syncscan_core::Stamp;

/// How simulated time relates to the host's time.
#[derive(Copy, Clone, Debug)]
pub enum Pace {
    /// No waiting: time jumps to each event.
    Virtual,
    /// Global time `t` is the host instant `start + t`.
    RealTime {
        /// The host instant of global time 0.
        start: Instant,
    },
}

impl Pace {
    /// Real time starting now.
    pub fn real_time_now() -> Pace {
        Pace::RealTime { start: Instant::now() }
    }
}

/// One thread's view of simulated time.
#[derive(Clone, Debug)]
pub struct SimClock {
    pace: Pace,
    now: Stamp,
}

impl SimClock {
    /// A clock at global time 0 with the given pace.
    pub fn new(pace: Pace) -> SimClock {
        SimClock { pace, now: Stamp(0) }
    }

    /// The pace.
    pub fn pace(&self) -> Pace {
        self.pace
    }

    /// The current global time: the last instant waited for (virtual), or the host's elapsed
    /// time (real time).
    pub fn now(&self) -> Stamp {
        match self.pace {
            Pace::Virtual => self.now,
            Pace::RealTime { start } => Stamp(start.elapsed().as_nanos().min(i64::MAX as u128) as i64),
        }
    }

    /// Waits until global time `t` (at once if it has passed) and returns the time after the
    /// wait, which in real time is a little later than `t` (the scheduler's wake-up latency).
    pub fn wait_until(&mut self, t: Stamp) -> Stamp {
        match self.pace {
            Pace::Virtual => {
                if t > self.now {
                    self.now = t;
                }
                self.now
            }
            Pace::RealTime { start } => {
                let target = start + Duration::from_nanos(t.0.max(0) as u64);
                let now = Instant::now();
                if target > now {
                    std::thread::sleep(target - now);
                }
                self.now()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn virtual_time_jumps_and_never_goes_back() {
        let mut c = SimClock::new(Pace::Virtual);
        assert_eq!(c.wait_until(Stamp(5_000_000_000)), Stamp(5_000_000_000));
        assert_eq!(c.wait_until(Stamp(1)), Stamp(5_000_000_000));
        assert_eq!(c.now(), Stamp(5_000_000_000));
    }

    #[test]
    fn real_time_waits_at_least_until_the_target() {
        let mut c = SimClock::new(Pace::real_time_now());
        let t = Stamp(2_000_000);
        assert!(c.wait_until(t) >= t);
        assert!(c.now() >= t);
    }
}
