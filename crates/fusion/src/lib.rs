//! syncscan-fusion: local synchronization. Range frames and pose samples, each stamped on the
//! one global clock, are merged on demand by comparing stamps (seed paper, sections VI and
//! VIII): the range sensor's pose at a frame's stamp is `world_T_local(t) * local_T_sensor`,
//! and the frame becomes world points with the sensor origin.
//!
//! # Overview
//! - [`PoseTrack`] ([`track`]): one pose sensor's samples, bounded by age and count; lookup at
//!   any stamp, exact or interpolated ([`Interpolation::Linear`]: linear translation and SLERP on
//!   the shortest arc; [`Interpolation::CubicHermite`] for fast motion), with distinct errors for
//!   too old, not yet available and a gap too large ([`LookupError`]). It never extrapolates
//!   unless asked ([`PoseTrack::lookup_extrapolated`]).
//! - [`Fuser`] ([`fuser`]): fed range frames and pose samples in any order (from any Multi-Buffer
//!   reader pattern, a recording, or a network channel, through [`Fuser::push_message`] or a
//!   [`MessageSource`]), polled for [`FusedFrame`]s. A frame that arrives before the pose samples
//!   bracketing it *waits* (bounded by [`FuserConfig::max_delay_ns`]) instead of failing; several
//!   [`PoseSource`]s are tried in order of preference with fall-back when one goes silent; every
//!   frame not fused is counted by [`DropReason`] in [`FuserStats`].
//! - [`calib`]: hand-eye calibration `AX = XB` ([`hand_eye`]: Park-Martin closed form, then
//!   Levenberg-Marquardt) and the time offset between a pose stream and a range stream
//!   ([`estimate_time_offset`]).
//! - [`cloud`] (voxel downsampling, nearest neighbours, the [`consistency`] check of a fused
//!   sequence) and [`ply`] (binary PLY writer and reader).
//! - [`tum`]: TUM RGB-D sequences and [`tum::replay`], the `syncscan replay tum` pipeline.
//!
//! Consumers (surface reconstruction, occupancy mapping, recognition) take
//! [`FusedFrame::points`], a [`PointBatch`](syncscan_core::PointBatch) of world points with the
//! sensor origin for each point's line of sight, and [`FusedFrame::world_t_sensor`] when they
//! need the rays or the image itself ([`FusedFrame::image`]).
//!
//! This crate spawns no threads and maps no memory itself ([`shm_source`] reads Multi-Buffers
//! through `syncscan-shm`); only [`tum`] and [`ply`] do file I/O.
//!
//! # Example
//! A depth frame arrives before the pose sample after its stamp, waits, and is fused when the
//! sample comes:
//! ```
//! use syncscan_core::wire::Meta;
//! use syncscan_core::{Pose, PoseSample, RangeImage, RangeModel, Stamp, SyncKind};
//! use syncscan_fusion::{Fuser, FuserConfig};
//!
//! let model = RangeModel::Pinhole { fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0, z_depth: true };
//! let mut fuser = Fuser::new(FuserConfig::new(10, model, 1, Pose::identity()))?;
//! let pose = |ns, x| PoseSample {
//!     sensor_id: 1,
//!     stamp: Stamp(ns),
//!     quality: 1.0,
//!     world_t_local: Pose::from_translation_quaternion([x, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap(),
//! };
//! let image = RangeImage::from_vec(1, 1, vec![2.0])?;
//! let meta = Meta { sensor_id: 10, sequence: 0, stamp: Stamp(15_000_000), sync: SyncKind::HSynced };
//!
//! fuser.push_pose(pose(10_000_000, 1.0));
//! fuser.push_range(&meta, image.view()); // no sample after 15 ms yet: the frame waits
//! assert!(fuser.poll().is_none());
//! fuser.push_pose(pose(20_000_000, 2.0));
//! let frame = fuser.poll().expect("fused once the bracketing sample arrived");
//! assert_eq!(frame.points.origin, [1.5, 0.0, 0.0]);
//! assert_eq!(frame.points.points, vec![[1.5, 0.0, 2.0]]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//! A longer program: `examples/fuse_simulated.rs` (`cargo run -p syncscan-fusion --example
//! fuse_simulated`).
#![deny(missing_docs)]

pub mod calib;
pub mod cloud;
mod error;
pub mod fuser;
pub mod ply;
pub mod shm_source;
mod so3;
pub mod track;
pub mod tum;

pub use calib::{estimate_time_offset, hand_eye, CalibrationError, HandEye, HandEyeOptions, TimeOffset};
pub use cloud::{consistency, ConsistencyOptions, NeighbourIndex, VoxelDownsampler};
pub use error::ConfigError;
pub use fuser::{
    DropReason, FusedFrame, Fuser, FuserConfig, FuserStats, LocalSource, MessageSource, PoseSource, Routed,
};
pub use shm_source::{EntryReader, NewestOnly, ShmSource};
pub use track::{lerp_pose, Interpolation, Lookup, LookupError, LookupMethod, PoseTrack, PushOutcome, TrackConfig};
