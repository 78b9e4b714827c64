//! [`PpsStamper`]: a device clock disciplined by GPS (a Velodyne lidar with a PPS signal and
//! NMEA sentences): while the PPS is locked the device's clock *is* UTC, counted in microseconds
//! past the hour, so a reading's stamp needs only the top of the hour, which the host's UTC wall
//! clock resolves ([`resolve_top_of_hour`]: the hour that puts the device time nearest to the
//! host's, so the host clock may be off by up to half an hour). The UTC instant is mapped to the
//! run's global clock by the offset between the host's wall clock and the global clock at the
//! reading's arrival. While the PPS is not locked the device clock is free-running, and the
//! stamp comes from a [`ClockStamper`] fed with every reading (also the locked ones, so it is
//! warm when the lock is lost).

use syncscan_core::Stamp;

use super::ClockStamper;
use crate::estimate::ClockEstimator;

/// An hour, ns.
pub const HOUR_NS: i64 = 3_600_000_000_000;
const HOUR_US: i64 = 3_600_000_000;

/// The UTC instant (ns since the Unix epoch) of `usec_toh` microseconds past an hour, the hour
/// being the one that puts it nearest to `host_utc_ns` (the host's UTC wall clock, ns since the
/// Unix epoch).
pub fn resolve_top_of_hour(usec_toh: u32, host_utc_ns: i64) -> i64 {
    let dev = i64::from(usec_toh) * 1_000;
    let c = host_utc_ns.div_euclid(HOUR_NS) * HOUR_NS + dev;
    let d = c - host_utc_ns;
    if d > HOUR_NS / 2 {
        c - HOUR_NS
    } else if d < -HOUR_NS / 2 {
        c + HOUR_NS
    } else {
        c
    }
}

/// One stamped reading of a [`PpsStamper`].
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct PpsStamp {
    /// The global stamp.
    pub stamp: Stamp,
    /// Whether it came from the GPS time (PPS locked) rather than the clock estimator.
    pub from_gps: bool,
    /// The device time, unwrapped across hours, ns (the clock estimator's device time).
    pub device_ns: i64,
    /// With the PPS locked, the reading's UTC instant, ns since the Unix epoch.
    pub utc_ns: Option<i64>,
}

/// Stamps readings of a GPS-disciplined device clock in microseconds past the hour. See the
/// module docs.
#[derive(Debug, Clone)]
pub struct PpsStamper<E> {
    fallback: ClockStamper<E>,
    locked: bool,
    hour_base_us: i64,
    last_us: Option<i64>,
    gps_stamps: u64,
    clock_stamps: u64,
}

impl<E: ClockEstimator> PpsStamper<E> {
    /// A stamper falling back to `est` (on a path of constant latency `latency_ns`) while the
    /// PPS is not locked. It starts unlocked.
    pub fn new(est: E, latency_ns: i64) -> PpsStamper<E> {
        PpsStamper {
            fallback: ClockStamper::new(est, latency_ns),
            locked: false,
            hour_base_us: 0,
            last_us: None,
            gps_stamps: 0,
            clock_stamps: 0,
        }
    }

    /// Records the PPS status of the last position packet.
    pub fn set_pps_locked(&mut self, locked: bool) {
        self.locked = locked;
    }

    /// Whether the PPS is locked.
    pub fn pps_locked(&self) -> bool {
        self.locked
    }

    /// The fallback clock stamper.
    pub fn fallback(&self) -> &ClockStamper<E> {
        &self.fallback
    }

    /// Readings stamped from the GPS time and from the clock estimator so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.gps_stamps, self.clock_stamps)
    }

    /// The device time `usec_toh` unwrapped across the hourly wrap, ns.
    pub fn unwrap_ns(&mut self, usec_toh: u32) -> i64 {
        let us = i64::from(usec_toh);
        if let Some(last) = self.last_us {
            if us + HOUR_US / 2 < last {
                self.hour_base_us += HOUR_US;
            } else if us > last + HOUR_US / 2 && self.hour_base_us >= HOUR_US {
                // A late packet from before the wrap.
                return (self.hour_base_us - HOUR_US + us) * 1_000;
            }
        }
        self.last_us = Some(us);
        (self.hour_base_us + us) * 1_000
    }

    /// Stamps a reading whose device time is `usec_toh`, which arrived at global time `arrival`
    /// while the host's UTC wall clock read `host_utc_ns`.
    pub fn stamp(&mut self, usec_toh: u32, arrival: Stamp, host_utc_ns: i64) -> PpsStamp {
        let device_ns = self.unwrap_ns(usec_toh);
        let est = self.fallback.stamp_ns(device_ns, arrival);
        if self.locked {
            let utc = resolve_top_of_hour(usec_toh, host_utc_ns);
            self.gps_stamps += 1;
            PpsStamp {
                stamp: Stamp(utc - (host_utc_ns - arrival.0)),
                from_gps: true,
                device_ns,
                utc_ns: Some(utc),
            }
        } else {
            self.clock_stamps += 1;
            PpsStamp {
                stamp: est,
                from_gps: false,
                device_ns,
                utc_ns: None,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::HullEstimator;

    /// 2026-12-18 10:00:00 UTC, ns.
    const TEN: i64 = 1_797_588_000 * 1_000_000_000;

    #[test]
    fn the_top_of_the_hour_is_resolved_across_the_boundary() {
        assert_eq!(TEN % HOUR_NS, 0);
        // Host just before 11:00, the device just after: the next hour.
        let host = TEN + HOUR_NS - 100_000_000;
        assert_eq!(resolve_top_of_hour(200_000, host), TEN + HOUR_NS + 200_000_000);
        // Host just after 11:00, the device just before: the previous hour.
        let host = TEN + HOUR_NS + 100_000_000;
        assert_eq!(resolve_top_of_hour(3_599_900_000, host), TEN + HOUR_NS - 100_000_000);
        // Same hour; a host clock 20 minutes off still resolves it.
        assert_eq!(
            resolve_top_of_hour(1_800_000_000, TEN + 20 * 60 * 1_000_000_000),
            TEN + HOUR_NS / 2
        );
        assert_eq!(resolve_top_of_hour(0, TEN + 29 * 60 * 1_000_000_000), TEN);
        assert_eq!(resolve_top_of_hour(0, TEN + 31 * 60 * 1_000_000_000), TEN + HOUR_NS);
        // Before the epoch too.
        assert_eq!(resolve_top_of_hour(1_000, -HOUR_NS + 10), -HOUR_NS + 1_000_000);
    }

    #[test]
    fn locked_readings_are_utc_on_the_global_clock_and_unlocked_fall_back() {
        // The run's global clock started at host UTC 10:59:59.5.
        let start = TEN + HOUR_NS - 500_000_000;
        let mut s = PpsStamper::new(HullEstimator::default(), 0);
        s.set_pps_locked(true);
        let mut stamps = Vec::new();
        // Packets every 100 ms across 11:00, acquired 1 ms before they arrive; the host clock
        // runs 3 ms ahead of GPS.
        for k in 0..20i64 {
            let utc = TEN + HOUR_NS - 400_000_000 + k * 100_000_000;
            let usec = ((utc % HOUR_NS) / 1_000) as u32;
            let arrival = Stamp(utc + 1_000_000 - start);
            let host = utc + 1_000_000 + 3_000_000;
            let st = s.stamp(usec, arrival, host);
            assert!(st.from_gps);
            assert_eq!(st.utc_ns, Some(utc));
            // The host's 3 ms error is in the map to global time; the hour is right.
            assert_eq!(st.stamp, Stamp(utc - start - 3_000_000));
            stamps.push(st);
        }
        // The device time unwrapped across the hour.
        assert!(stamps
            .windows(2)
            .all(|w| w[1].device_ns - w[0].device_ns == 100_000_000));
        s.set_pps_locked(false);
        let utc = TEN + HOUR_NS + 1_600_000_000;
        let st = s.stamp(
            ((utc % HOUR_NS) / 1_000) as u32,
            Stamp(utc + 1_000_000 - start),
            utc + 4_000_000,
        );
        assert!(!st.from_gps);
        // The estimator learnt the device-to-global map from the locked readings: within the
        // latency of the path.
        assert!((st.stamp.0 - (utc - start)).abs() <= 1_000_000, "{:?}", st.stamp);
        assert_eq!(s.counts(), (20, 1));
    }
}
