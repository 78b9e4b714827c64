//! The timing facts of one reading ([`Reading`], [`DeviceTime`]): what a device, simulated
//! ([`crate::sim`]) or real ([`crate::bridge`]), tells about when a reading was made. Below both,
//! so the simulation does not depend on the bridge that drives it.

use syncscan_core::Stamp;

/// What a device told about a reading's time.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum DeviceTime {
    /// A trigger counter (h-synced devices).
    Counter(u64),
    /// A tick counter of the device's own clock (unsynced devices with a clock).
    Ticks(u64),
    /// A global stamp the device made itself (s-synced devices).
    Global(Stamp),
    /// Nothing (unsynced devices without a clock).
    None,
}

/// The timing facts of one reading, as [`Driver::read`](crate::bridge::Driver::read) returns them.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Reading {
    /// When the reading arrived at the host (global time).
    pub arrival: Stamp,
    /// What the device reported about its time.
    pub device_time: DeviceTime,
    /// The true acquisition instant, known only in simulation (for stamp error statistics).
    pub truth: Option<Stamp>,
}
