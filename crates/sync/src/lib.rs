//! syncscan-sync: global synchronization. Every reading gets the [`Stamp`] of its acquisition on
//! the one global clock, whichever way its device is tied to that clock.
//!
//! # Overview
//! - **The sync bridge** ([`bridge`], [`wire`]): a [`PulseTrain`] at a base rate with per-device
//!   dividers, and at the same instants [`SyncMessage`]s with the pulse index and its global time.
//!   Stampers receive messages through the [`SyncBridge`] trait, fed by the simulation
//!   ([`sim::SimSyncLink`]) or by a hardware bridge ([`wire::UdpSyncBridge`], or
//!   [`wire::FrameDecoder`] on a serial line). [`wire`] documents the 32-byte frame so a bridge can
//!   be built.
//! - **Stampers** ([`stamp`]), one per sync kind: [`HSyncStamper`] (trigger counter matched to
//!   pulses; robust to missed pulses, wraps, resets), [`SSyncStamper`] (interpolation between
//!   received sync messages), [`ClockStamper`] (a device clock mapped by a [`ClockEstimator`]), [`PpsStamper`] (a
//!   GPS-disciplined clock: UTC while the PPS is locked) and
//!   [`ArrivalStamper`] (arrival minus latency, optionally smoothed at the nominal rate).
//!   [`LatencyCompensation`] holds each sensor's calibrated constant latency.
//! - **Clock estimators** ([`estimate`]): the [`ClockEstimator`] trait with
//!   [`PassiveEstimator`] (Olson, IROS 2010: never worse than arrival stamping),
//!   [`HullEstimator`] (one-way convex hull: tracks drift; the default) and [`KalmanEstimator`].
//! - **Simulation** ([`sim`], [`clock`], [`transport`]): [`SimBridge`] (pulse jitter),
//!   [`DeviceClock`] (offset, drift, jitter), [`Transport`] (latency, jitter, long delays, loss),
//!   and [`sim::SyncScenario`], the discrete-event run behind `syncscan sim sync`.
//! - **Logs** ([`log`]): read `device_time,arrival_time` pairs in any units and stamp them
//!   (`syncscan sync estimate`).
//!
//! # How the sensor layer uses it
//! A simulated or real driver picks the stamper for its device's kind, hands it what the device
//! reports (counter, device time, or nothing) with the arrival time, and gets the acquisition
//! stamp. Sync messages from the bridge go to every [`HSyncStamper`] (and, for s-synced devices
//! that report receive times, to an [`SSyncStamper`]). Latencies come from
//! [`LatencyCompensation`]. Only this crate and `syncscan-sensors` create stamps.
//!
//! # Example
//! An unsynced device with a clock 3 s ahead and 50 ppm fast, on a link with jittery latency:
//! ```
//! use syncscan_core::Stamp;
//! use syncscan_sync::{ClockStamper, DeviceClock, HullEstimator, Transport};
//! use rand::SeedableRng;
//!
//! let mut rng = rand::rngs::StdRng::seed_from_u64(7);
//! let clock = DeviceClock::new(3_000_000_000, 50.0);
//! let link = Transport::default();
//! let mut stamper = ClockStamper::new(HullEstimator::default(), link.floor_ns);
//! let mut worst = 0;
//! for k in 0..3_000 {
//!     let truth = Stamp(k * 33_333_333); // 30 Hz for 100 s
//!     let Some(arrival) = link.deliver(truth, &mut rng) else { continue };
//!     let stamp = stamper.stamp_ns(clock.ideal_ns(truth), arrival);
//!     if k > 300 {
//!         worst = worst.max((stamp - truth).abs());
//!     }
//! }
//! assert!(worst < 100_000, "worst error {worst} ns"); // arrival stamping: > 20 ms
//! ```
//! See also `examples/simulate.rs` (`cargo run -p syncscan-sync --example simulate`).
#![deny(missing_docs)]

pub mod bridge;
pub mod clock;
pub mod error;
pub mod estimate;
pub mod log;
pub mod sim;
pub mod stamp;
pub mod stats;
pub mod transport;
pub mod wire;

pub use bridge::{Pulse, PulseTrain, SimBridge, SyncBridge, SyncMessage};
pub use clock::{CounterEvent, DeviceClock, TickRate, Unwrapper};
pub use error::{BridgeError, ConfigError, LogError, LogLineError, UnitError};
pub use estimate::{AnyEstimator, ClockEstimator, HullEstimator, KalmanEstimator, Method, PassiveEstimator};
pub use stamp::{
    resolve_top_of_hour, ArrivalStamper, ClockStamper, HSyncConfig, HSyncStamp, HSyncStamper, LatencyCompensation,
    PpsStamp, PpsStamper, SSyncStamper,
};
pub use stats::ErrorStats;
pub use syncscan_core::{Stamp, StampMethod};
pub use transport::Transport;
