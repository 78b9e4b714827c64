//! syncscan-core: the data every other syncscan crate speaks.
//!
//! # Overview
//! - [`Stamp`] and [`SyncKind`] ([`time`]): one global clock, and how a device is tied to it.
//! - [`Pose`] and [`PoseSample`] ([`geometry`]): rigid transforms `world_T_local`, on nalgebra.
//! - [`RangeImage`] and [`RangeModel`] ([`range`]): calibrated range images and the one
//!   mapping `p_ij = o_ij + d_ij * r_ij` to 3D points that covers every range sensor.
//! - [`ImageFrame`] ([`image`]), [`PointBatch`] ([`points`]) and [`SensorInfo`] ([`sensor`]).
//! - [`wire`]: the only definition of the wire format, with encoding into caller-provided
//!   buffers and zero-copy decoding into views.
//!
//! This crate does no I/O and spawns no threads.
#![deny(missing_docs)]

#[cfg(target_endian = "big")]
compile_error!("syncscan's wire format and zero-copy views assume a little-endian host");

pub mod geometry;
pub mod time;

pub use geometry::{Pose, PoseError, PoseSample};
pub use time::{Stamp, SyncKind};
