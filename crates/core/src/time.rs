//! Global time: [`Stamp`] (nanoseconds of the one global clock), [`SyncKind`] and
//! [`StampMethod`], how a device's readings are tied to that clock, and [`Clock`], the global
//! clock in real or virtual time ([`Pace`]) over the host's monotonic clock
//! ([`monotonic_ns`]).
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

/// The host's monotonic clock (`CLOCK_MONOTONIC`, what `std::time::Instant` reads on Linux),
/// ns. Every process of a machine reads the same clock, so a global time 0 given as a
/// monotonic instant ([`Clock::real_time`]) is shared by all of them.
pub fn monotonic_ns() -> i64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// The CPU time the calling thread has used, ns (`CLOCK_THREAD_CPUTIME_ID`).
pub fn thread_cpu_ns() -> i64 {
    clock_ns(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// The CPU time the calling process has used, ns (`CLOCK_PROCESS_CPUTIME_ID`).
pub fn process_cpu_ns() -> i64 {
    clock_ns(libc::CLOCK_PROCESS_CPUTIME_ID)
}

/// `clock_gettime(id)` in ns, 0 if the clock cannot be read.
fn clock_ns(id: libc::clockid_t) -> i64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec that lives across the call, and `id` is one of
    // the three clocks above, which every Linux kernel since 2.6.12 supports; the call writes
    // only into `ts` (and on an error nothing, which is then reported as 0).
    let rc = unsafe { libc::clock_gettime(id, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec.saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec)
}

/// How global time relates to the host's time.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Pace {
    /// No waiting: time jumps to each instant waited for (tests, fast-forwarding a
    /// simulation).
    Virtual,
    /// Global time `t` is the host's monotonic instant `epoch_ns + t` ([`monotonic_ns`]).
    RealTime {
        /// The monotonic ns of global time 0.
        epoch_ns: i64,
    },
}

impl Pace {
    /// Real time whose global time 0 is now.
    pub fn real_time_now() -> Pace {
        Pace::RealTime {
            epoch_ns: monotonic_ns(),
        }
    }
}

/// The global clock as one thread sees it: in real time, the host's monotonic clock from an
/// epoch every thread and process of a run shares (the supervisor passes it as `--epoch-ns`);
/// in virtual time, the last instant waited for. Drivers wait on it for their next reading,
/// nodes read it to measure latency, simulations pace their events with it.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Clock {
    pace: Pace,
    now: Stamp,
    /// The last arrival [`Clock::wait_for_arrival`] returned.
    last_arrival: Stamp,
}

impl Clock {
    /// A clock at global time 0 with the given pace.
    pub fn new(pace: Pace) -> Clock {
        Clock {
            pace,
            now: Stamp(0),
            last_arrival: Stamp(i64::MIN),
        }
    }

    /// A virtual-time clock at global time 0.
    pub fn virtual_time() -> Clock {
        Clock::new(Pace::Virtual)
    }

    /// A real-time clock whose global time 0 is the monotonic instant `epoch_ns` (in the past
    /// or the future: before it, [`Clock::now`] is negative).
    pub fn real_time(epoch_ns: i64) -> Clock {
        Clock::new(Pace::RealTime { epoch_ns })
    }

    /// A real-time clock whose global time 0 is now.
    pub fn starting_now() -> Clock {
        Clock::new(Pace::real_time_now())
    }

    /// The pace.
    pub fn pace(&self) -> Pace {
        self.pace
    }

    /// The monotonic ns of global time 0 (`None` in virtual time).
    pub fn epoch_ns(&self) -> Option<i64> {
        match self.pace {
            Pace::Virtual => None,
            Pace::RealTime { epoch_ns } => Some(epoch_ns),
        }
    }

    /// The current global time: the last instant waited for (virtual), or the monotonic time
    /// since the epoch (real time).
    pub fn now(&self) -> Stamp {
        match self.pace {
            Pace::Virtual => self.now,
            Pace::RealTime { epoch_ns } => Stamp(monotonic_ns().saturating_sub(epoch_ns)),
        }
    }

    /// The host instant of global time `t` in real time (`None` in virtual time), for APIs that
    /// take a [`std::time::Instant`].
    pub fn instant_of(&self, t: Stamp) -> Option<std::time::Instant> {
        let Pace::RealTime { .. } = self.pace else {
            return None;
        };
        let now = std::time::Instant::now();
        let ahead = t.since(self.now());
        let d = std::time::Duration::from_nanos(ahead.unsigned_abs());
        if ahead >= 0 {
            now.checked_add(d)
        } else {
            now.checked_sub(d)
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
            Pace::RealTime { .. } => {
                // A sleep may end early (a signal): sleep again until the target has passed.
                loop {
                    let ahead = t.since(self.now());
                    if ahead <= 0 {
                        break;
                    }
                    std::thread::sleep(std::time::Duration::from_nanos(ahead as u64));
                }
                self.now()
            }
        }
    }

    /// Waits until a reading that reaches the host at global time `t` has arrived, and returns
    /// its arrival as the host's network stack stamps it on receipt (a kernel receive
    /// timestamp): `t` itself, however late this thread woke on a loaded machine, but never
    /// before an arrival returned earlier (a host receives in order). In virtual time this is
    /// [`Clock::wait_until`].
    ///
    /// Stampers match readings to pulses and clocks by their arrival: the instant a thread
    /// gets to a reading is late by however long it was not scheduled, and on a loaded machine
    /// that lag (hundreds of ms) made h-synced readings match pulses many periods after theirs.
    pub fn wait_for_arrival(&mut self, t: Stamp) -> Stamp {
        let woke = self.wait_until(t);
        let at = match self.pace {
            Pace::Virtual => woke,
            Pace::RealTime { .. } => t.max(self.last_arrival),
        };
        self.last_arrival = at;
        at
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
    fn virtual_time_jumps_and_never_goes_back() {
        let mut c = Clock::virtual_time();
        assert_eq!(c.epoch_ns(), None);
        assert_eq!(c.wait_until(Stamp(5_000_000_000)), Stamp(5_000_000_000));
        assert_eq!(c.wait_until(Stamp(1)), Stamp(5_000_000_000));
        assert_eq!(c.now(), Stamp(5_000_000_000));
    }

    #[test]
    fn real_time_waits_at_least_until_the_target() {
        let mut c = Clock::starting_now();
        let t = Stamp(2_000_000);
        assert!(c.wait_until(t) >= t);
        assert!(c.now() >= t);
    }

    #[test]
    fn the_real_time_clock_is_shared_through_its_epoch() {
        let c = Clock::starting_now();
        let epoch = c.epoch_ns().unwrap();
        let again = Clock::real_time(epoch);
        let (a, b) = (c.now(), again.now());
        assert!(a.0 >= 0 && b.0 >= a.0);
        // A clock whose time 0 is a second ahead reads negative until then.
        let ahead = Clock::real_time(monotonic_ns() + 1_000_000_000);
        assert!(ahead.now().0 < 0);
        assert!(ahead.now().0 >= -1_000_000_000);
        // Its time 0 is an instant about a second from now.
        let wait = ahead
            .instant_of(Stamp(0))
            .unwrap()
            .saturating_duration_since(std::time::Instant::now());
        assert!(
            wait > std::time::Duration::from_millis(900) && wait <= std::time::Duration::from_secs(1),
            "{wait:?}"
        );
        assert_eq!(Clock::virtual_time().instant_of(Stamp(0)), None);
    }

    #[test]
    fn cpu_clocks_advance_with_work() {
        let (t0, p0) = (thread_cpu_ns(), process_cpu_ns());
        let mut x = 0u64;
        while thread_cpu_ns() - t0 < 1_000_000 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(7));
        }
        // The loop ended: the thread's clock advanced. The process clock is read (0 would be a
        // failed read) and does not go back; how soon it shows this thread's work is the
        // kernel's accounting, not asserted.
        let p1 = process_cpu_ns();
        assert!(p0 > 0 && p1 >= p0, "{p0} {p1}");
        assert!(monotonic_ns() > 0);
    }

    #[test]
    fn sync_kind_codes_round_trip() {
        for k in [SyncKind::HSynced, SyncKind::SSynced, SyncKind::Unsynced] {
            assert_eq!(SyncKind::from_code(k.code()), Some(k));
        }
        assert_eq!(SyncKind::from_code(0), None);
    }
}
