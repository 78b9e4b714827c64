//! The [`Driver`] trait: what the protocol bridge needs from every sensor, simulated or real.
//!
//! A driver turns one device's protocol into stamped, unified readings in four steps, which the
//! bridge's host loop ([`super::host`]) calls in this order:
//! 1. [`Driver::describe`]: the stream's [`SensorInfo`] (id, name, kind, sync kind, calibrated
//!    latency, `local_T_sensor`, measurement model) and [`Driver::timing`] (nominal rate and
//!    how stamps are made), asked once before opening;
//! 2. [`Driver::open`]: connect (a simulated device binds to its world);
//! 3. [`Driver::read`]: block until the next reading has arrived, returning its timing facts
//!    (arrival time, what the device reported about time, and in simulation the true
//!    acquisition instant);
//! 4. [`Driver::stamp`]: the reading's global acquisition [`Stamp`], made by the stamper of the
//!    device's sync kind (from `syncscan-sync`) with the calibrated latency compensated; then
//!    [`Driver::encode`] writes the payload into the stream's Multi-Buffer slot, in the wire
//!    format, in place.

use syncscan_core::wire::{EncodeError, Meta};
use syncscan_core::{SensorInfo, Stamp};

use syncscan_core::Clock;

/// How a stream's stamps are made (one type with the sync simulation's device kinds).
pub use syncscan_core::StampMethod;

/// A stream's timing contract.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Timing {
    /// The nominal reading rate, Hz.
    pub nominal_hz: f64,
    /// How stamps are made.
    pub method: StampMethod,
}

pub use crate::reading::{DeviceTime, Reading};

/// Why a driver failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    /// The driver's configuration is wrong.
    #[error("driver {driver:?}: bad configuration: {detail}")]
    Config {
        /// The driver's registry name.
        driver: String,
        /// What is wrong.
        detail: String,
    },
    /// The driver needs a simulated world and none was given.
    #[error("driver {0:?} simulates a device and needs a simulated world")]
    NeedsWorld(String),
    /// No driver has this name.
    #[error("no driver named {name:?} (known: {known})")]
    Unknown {
        /// The name asked for.
        name: String,
        /// The registry's names.
        known: String,
    },
    /// The device's connection failed.
    #[error("driver {driver:?}: {source}")]
    Io {
        /// The driver.
        driver: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A reading could not be encoded.
    #[error("encoding a reading: {0}")]
    Encode(#[from] EncodeError),
    /// `read` or `encode` was called out of order (encode before any read).
    #[error("driver {0:?}: encode called with no pending reading")]
    NoReading(String),
}

/// One sensor of the protocol bridge. See the module docs for the call order.
pub trait Driver: Send {
    /// The stream's sensor description (stable for the driver's life).
    fn describe(&self) -> SensorInfo;

    /// The nominal rate and the stamping method.
    fn timing(&self) -> Timing;

    /// The largest encoded entry this driver writes, bytes (sizes the Multi-Buffer slots).
    fn max_entry_bytes(&self) -> usize;

    /// Connects to the device.
    fn open(&mut self, clock: &mut Clock) -> Result<(), DriverError>;

    /// Blocks until the next reading has arrived (on `clock`) and returns its timing facts;
    /// `Ok(None)` when the device has no more readings.
    fn read(&mut self, clock: &mut Clock) -> Result<Option<Reading>, DriverError>;

    /// The global acquisition stamp of `reading`, or `None` when it cannot be stamped yet (an
    /// estimator without data): the bridge counts such readings and drops them.
    fn stamp(&mut self, reading: &Reading) -> Option<Stamp>;

    /// Encodes the last read reading with `meta` into `out` (8-aligned); returns the bytes
    /// written.
    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError>;

    /// Called by the host before [`Driver::open`] with the global time at which the run ends
    /// and the run's stop flag. A driver whose `read` waits on the outside world (a socket)
    /// returns `Ok(None)` once the clock passes `end` or `stop` is set, so a run without data
    /// still ends. Simulated drivers need neither (the default ignores them).
    fn bound_run(&mut self, end: Stamp, stop: &std::sync::Arc<std::sync::atomic::AtomicBool>) {
        let _ = (end, stop);
    }

    /// The address a network driver is bound to (known after creation, also for port 0), for
    /// listings and tests; `None` for drivers without a socket.
    fn local_addr(&self) -> Option<std::net::SocketAddr> {
        None
    }

    /// Input the driver received and rejected so far (malformed or foreign datagrams); each was
    /// logged (rate-limited) and skipped.
    fn rejected(&self) -> u64 {
        0
    }
}

/// What a driver constructor of the registry gets.
#[derive(Clone, Copy, Debug)]
pub struct DriverArgs<'a> {
    /// The sensor id for the wire header and the [`SensorInfo`].
    pub id: u32,
    /// The driver's parameters (a JSON object; `null` for the defaults).
    pub params: &'a serde_json::Value,
    /// The simulated world, for simulated drivers.
    pub world: Option<&'a std::sync::Arc<crate::sim::SimWorld>>,
    /// The run's topic prefix, for drivers that read another stream of the run (the
    /// commanded `sim_robot` reads its goals from `<prefix>.<goal>`); `None` outside a run.
    pub prefix: Option<&'a str>,
}

impl<'a> DriverArgs<'a> {
    /// The driver's parameters as `T` (missing fields take their defaults, unknown fields are an
    /// error naming the driver).
    pub fn params<T: serde::de::DeserializeOwned + Default>(&self, driver: &str) -> Result<T, DriverError> {
        if self.params.is_null() {
            return Ok(T::default());
        }
        serde_json::from_value(self.params.clone()).map_err(|e| DriverError::Config {
            driver: driver.to_string(),
            detail: e.to_string(),
        })
    }

    /// The simulated world, or [`DriverError::NeedsWorld`].
    pub fn world(&self, driver: &str) -> Result<&'a std::sync::Arc<crate::sim::SimWorld>, DriverError> {
        self.world.ok_or_else(|| DriverError::NeedsWorld(driver.to_string()))
    }
}

/// A registry entry: a driver's name, a one-line summary and its constructor.
#[derive(Clone, Copy)]
pub struct DriverEntry {
    /// The name configurations use (`sim_lsp`).
    pub name: &'static str,
    /// One line for `--help` and listings.
    pub summary: &'static str,
    /// Builds the driver.
    pub create: fn(&DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError>,
}

impl std::fmt::Debug for DriverEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DriverEntry")
            .field("name", &self.name)
            .field("summary", &self.summary)
            .finish()
    }
}

/// Whether `v` is finite and positive (for validating driver parameters).
pub fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// Whether `v` is finite and not negative.
pub fn non_negative(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

/// The CPU time the calling thread has used, nanoseconds (`CLOCK_THREAD_CPUTIME_ID`).
pub use syncscan_core::time::thread_cpu_ns;

/// What a pose sensor describes: kind pose, its local frame being the sensor frame, stamped by
/// `method`, with `latency_ns` compensated by the bridge.
pub fn pose_sensor_info(id: u32, name: &str, method: StampMethod, latency_ns: i64) -> SensorInfo {
    SensorInfo {
        id,
        name: name.to_owned(),
        kind: syncscan_core::SensorKind::Pose,
        sync: method.sync_kind(),
        latency_ns,
        local_t_sensor: syncscan_core::Pose::identity(),
        model: syncscan_core::SensorModel::None,
    }
}

/// The encoded size of one pose message (the entry size of a pose stream).
pub fn pose_entry_bytes() -> usize {
    syncscan_core::wire::Message::Pose(syncscan_core::wire::PoseMsg {
        quality: 0.0,
        world_t_local: syncscan_core::Pose::identity(),
    })
    .encoded_len()
}

/// What a range sensor describes: an `nu x nv` range image of `model`, stamped by `method`,
/// with `latency_ns` compensated by the bridge.
#[allow(clippy::too_many_arguments)]
pub fn range_sensor_info(
    id: u32,
    name: &str,
    method: StampMethod,
    latency_ns: i64,
    local_t_sensor: syncscan_core::Pose,
    nu: u32,
    nv: u32,
    model: &syncscan_core::RangeModel,
) -> SensorInfo {
    SensorInfo {
        id,
        name: name.to_owned(),
        kind: syncscan_core::SensorKind::Range,
        sync: method.sync_kind(),
        latency_ns,
        local_t_sensor,
        model: syncscan_core::SensorModel::Range {
            nu,
            nv,
            model: model.clone(),
        },
    }
}

/// The largest encoded range image of `cells` cells (the entry size of a range stream).
pub fn range_entry_bytes(cells: usize) -> usize {
    64 + 8 + 4 * cells
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_core::SyncKind;

    #[test]
    fn stamp_methods_map_to_wire_kinds_and_names() {
        assert_eq!(StampMethod::UnsyncedClock.sync_kind(), SyncKind::Unsynced);
        assert_eq!(StampMethod::HSynced.name(), "h_synced");
        assert_eq!(
            serde_json::to_string(&StampMethod::UnsyncedArrival).unwrap(),
            "\"unsynced_arrival\""
        );
    }

    #[test]
    fn thread_cpu_time_advances_with_work() {
        let a = thread_cpu_ns();
        let mut x = 0u64;
        for i in 0..5_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        let b = thread_cpu_ns();
        assert!(b > a, "{a} {b}");
    }
}
