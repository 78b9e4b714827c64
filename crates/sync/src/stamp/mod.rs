//! Stampers, one per sync kind: each turns what a device reports into the global [`Stamp`] of the
//! acquisition instant.
//!
//! | kind | device reports | stamper |
//! | --- | --- | --- |
//! | h-synced | its trigger counter | [`HSyncStamper`]: counter matched to the bridge's pulses |
//! | s-synced | its clock, plus the sync messages it received | [`SSyncStamper`]: interpolation between messages |
//! | unsynced, with a clock | its clock | [`ClockStamper`] over a [`crate::ClockEstimator`] |
//! | unsynced, GPS-disciplined clock | µs past the hour, PPS status | [`PpsStamper`]: UTC with the hour from the host's wall clock while locked, else a [`ClockStamper`] |
//! | unsynced, no clock | nothing (arrival only) | [`ArrivalStamper`]: arrival minus latency, optionally smoothed at the nominal rate |
//!
//! [`LatencyCompensation`] holds each sensor's calibrated constant latency, the value the protocol
//! bridge hands to these stampers.
//!
//! [`Stamp`]: syncscan_core::Stamp

mod arrival;
mod clock;
mod hsync;
mod latency;
mod pps;
mod ssync;

pub use arrival::ArrivalStamper;
pub use clock::ClockStamper;
pub use hsync::{HSyncConfig, HSyncStamp, HSyncStamper};
pub use latency::{LatencyCompensation, UnknownSensor};
pub use pps::{resolve_top_of_hour, PpsStamp, PpsStamper, HOUR_NS};
pub use ssync::SSyncStamper;
