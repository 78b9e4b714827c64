//! Global time: [`Stamp`] (nanoseconds of the one global clock) and [`SyncKind`], how a device's
//! readings are tied to that clock.
//!
//! A `Stamp` always names the *acquisition* instant of a reading (mid-exposure for a camera, the
//! sample instant for a scanner), never its arrival. Only the `sync` and `sensors` crates create
//! stamps from device data; everything else carries them along.

use std::fmt;
use std::ops::{Add, Sub};

/// An instant of the global clock, in signed 64-bit nanoseconds.
///
/// The epoch is the global clock's own (the sync bridge's, or the Unix epoch for replayed data);
/// ±292 years of range. Arithmetic with [`Duration`](std::time::Duration) is not offered on
/// purpose: differences are signed, so they are plain `i64` nanoseconds.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[repr(transparent)]
#[serde(transparent)]
pub struct Stamp(pub i64);

impl Stamp {
    /// The earliest representable instant.
    pub const MIN: Stamp = Stamp(i64::MIN);
    /// The latest representable instant.
    pub const MAX: Stamp = Stamp(i64::MAX);

    /// A stamp from nanoseconds of the global clock.
    pub const fn from_nanos(ns: i64) -> Stamp {
        Stamp(ns)
    }

    /// A stamp from seconds, rounded to the nearest nanosecond (saturating).
    pub fn from_secs_f64(s: f64) -> Stamp {
        Stamp((s * 1e9).round() as i64)
    }

    /// Nanoseconds of the global clock.
    pub const fn nanos(self) -> i64 {
        self.0
    }

    /// Seconds of the global clock, as f64 (sub-microsecond precision over decades).
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Signed nanoseconds from `earlier` to `self` (saturating).
    pub const fn since(self, earlier: Stamp) -> i64 {
        self.0.saturating_sub(earlier.0)
    }

    /// This stamp moved by `ns` nanoseconds (saturating).
    pub const fn offset(self, ns: i64) -> Stamp {
        Stamp(self.0.saturating_add(ns))
    }
}

impl Add<i64> for Stamp {
    type Output = Stamp;
    fn add(self, ns: i64) -> Stamp {
        self.offset(ns)
    }
}

impl Sub<i64> for Stamp {
    type Output = Stamp;
    fn sub(self, ns: i64) -> Stamp {
        Stamp(self.0.saturating_sub(ns))
    }
}

impl Sub<Stamp> for Stamp {
    type Output = i64;
    fn sub(self, other: Stamp) -> i64 {
        self.since(other)
    }
}

impl fmt::Display for Stamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.0.div_euclid(1_000_000_000);
        let ns = self.0.rem_euclid(1_000_000_000);
        write!(f, "{s}.{ns:09}")
    }
}

/// How a device's readings are tied to the global clock.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum SyncKind {
    /// Triggered by the sync bridge's electrical pulse; the reading is matched to the pulse by its
    /// trigger counter and gets the pulse's global time.
    HSynced = 1,
    /// Receives the sync bridge's messages on a deterministic bus and stamps with them.
    SSynced = 2,
    /// Not synchronized: a device clock or the arrival time, corrected by an estimator.
    Unsynced = 3,
}

impl SyncKind {
    /// The wire code of this kind.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The kind for a wire code, if it is one.
    pub const fn from_code(code: u8) -> Option<SyncKind> {
        match code {
            1 => Some(SyncKind::HSynced),
            2 => Some(SyncKind::SSynced),
            3 => Some(SyncKind::Unsynced),
            _ => None,
        }
    }

    /// The kind named `name`: [`SyncKind::name`]'s spelling (`h_synced`, `s_synced`,
    /// `unsynced`); the older `hsynced` and `ssynced` are still accepted.
    pub fn from_name(name: &str) -> Option<SyncKind> {
        match name {
            "h_synced" | "hsynced" => Some(SyncKind::HSynced),
            "s_synced" | "ssynced" => Some(SyncKind::SSynced),
            "unsynced" => Some(SyncKind::Unsynced),
            _ => None,
        }
    }

    /// The short snake-case name used on the command line and in JSON (`h_synced`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            SyncKind::HSynced => "h_synced",
            SyncKind::SSynced => "s_synced",
            SyncKind::Unsynced => "unsynced",
        }
    }
}

/// How a stream's stamps are made: the [`SyncKind`], with unsynced devices split by whether
/// they report a clock. Drivers declare it (`syncscan_sensors::bridge::Timing`) and the sync
/// simulation names its devices by it (`syncscan_sync::sim`).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StampMethod {
    /// Triggered by the sync bridge's pulse, matched by trigger counter.
    HSynced,
    /// Stamped by the device with the bridge's sync messages.
    SSynced,
    /// The device's own clock, mapped to global time by an estimator.
    UnsyncedClock,
    /// Arrival time minus the calibrated latency (smoothed at the nominal rate).
    UnsyncedArrival,
    /// A GPS-disciplined device clock (`syncscan_sync::PpsStamper`): UTC while the device
    /// reports its PPS locked (the top of the hour from the host's wall clock, mapped to global
    /// time), else the device clock through an estimator as [`StampMethod::UnsyncedClock`].
    DeviceClockPps,
}

impl StampMethod {
    /// Every method, in declaration order.
    pub const ALL: [StampMethod; 5] = [
        StampMethod::HSynced,
        StampMethod::SSynced,
        StampMethod::UnsyncedClock,
        StampMethod::UnsyncedArrival,
        StampMethod::DeviceClockPps,
    ];

    /// The sync kind carried in the wire header.
    pub const fn sync_kind(self) -> SyncKind {
        match self {
            StampMethod::HSynced => SyncKind::HSynced,
            StampMethod::SSynced => SyncKind::SSynced,
            StampMethod::UnsyncedClock | StampMethod::UnsyncedArrival | StampMethod::DeviceClockPps => {
                SyncKind::Unsynced
            }
        }
    }

    /// `h_synced`, `s_synced`, `unsynced_clock`, `unsynced_arrival` or `device_clock_pps` (the
    /// serde spelling).
    pub const fn name(self) -> &'static str {
        match self {
            StampMethod::HSynced => "h_synced",
            StampMethod::SSynced => "s_synced",
            StampMethod::UnsyncedClock => "unsynced_clock",
            StampMethod::UnsyncedArrival => "unsynced_arrival",
            StampMethod::DeviceClockPps => "device_clock_pps",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sync_kind_names_round_trip() {
        for k in [SyncKind::HSynced, SyncKind::SSynced, SyncKind::Unsynced] {
            assert_eq!(SyncKind::from_name(k.name()), Some(k));
        }
        assert_eq!(SyncKind::from_name("hsynced"), Some(SyncKind::HSynced));
        assert_eq!(SyncKind::from_name("H_SYNCED"), None);
    }

    #[test]
    fn display_handles_negative_stamps() {
        assert_eq!(Stamp(1_500_000_000).to_string(), "1.500000000");
        assert_eq!(Stamp(-1).to_string(), "-1.999999999");
    }

    #[test]
    fn arithmetic_saturates() {
        assert_eq!(Stamp::MAX + 5, Stamp::MAX);
        assert_eq!(Stamp::MIN - 5, Stamp::MIN);
        assert_eq!(Stamp(10) - Stamp(3), 7);
        assert_eq!(Stamp::from_secs_f64(1.25).nanos(), 1_250_000_000);
    }

    #[test]
    fn stamp_method_names_are_the_serde_spelling() {
        for m in StampMethod::ALL {
            assert_eq!(serde_json::to_value(m).unwrap(), serde_json::Value::from(m.name()));
        }
        assert_eq!(StampMethod::DeviceClockPps.sync_kind(), SyncKind::Unsynced);
        assert_eq!(StampMethod::SSynced.sync_kind(), SyncKind::SSynced);
    }

    #[test]
    fn sync_kind_codes_round_trip() {
        for k in [SyncKind::HSynced, SyncKind::SSynced, SyncKind::Unsynced] {
            assert_eq!(SyncKind::from_code(k.code()), Some(k));
        }
        assert_eq!(SyncKind::from_code(0), None);
    }
}
