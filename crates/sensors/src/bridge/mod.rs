//! The protocol bridge: drivers marshal hardware-specific protocols into generic, stamped
//! sensor events, one Multi-Buffer per stream.
//!
//! - [`driver`]: the [`Driver`] trait (describe, open, read, stamp, encode) and what it
//!   exchanges ([`Reading`], [`DeviceTime`], [`Timing`], [`StampMethod`]).
//! - [`drivers`]: one file per driver and the registry ([`drivers::REGISTRY`]); adding a sensor
//!   is its file plus one line there.
//! - [`host`]: [`ProtocolBridge`], which runs each stream in its own thread into its own
//!   Multi-Buffer and reports rate, stamp error and CPU per stream.
//! - [`sim_driver`]: what the simulated drivers share ([`sim_driver::SimDriver`] runs a
//!   [`sim_driver::SimDevice`] on its timing model); each `sim_*` file keeps only its device.
//! - [`udp_driver`]: what the real-device drivers share (a live UDP socket or a capture
//!   replay, rejected-datagram accounting); each device file implements only
//!   [`udp_driver::DatagramDevice`].

pub mod driver;
pub mod drivers;
pub mod goals;
pub mod host;
pub mod sim_driver;
pub mod udp_driver;

pub use driver::{DeviceTime, Driver, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing};
pub use host::{BridgeError, ProtocolBridge, RunConfig, SinkConfig, StreamReport, SIM_MODELLER};
