//! syncscan-core: the data every other syncscan crate speaks.
//!
//! # Overview
//! - [`Stamp`] and [`SyncKind`] ([`time`]): one global clock, and how a device is tied to it.
//! - [`Pose`] and [`PoseSample`] ([`geometry`]): rigid transforms `world_T_local`, on nalgebra.
//! - [`RangeImage`] and [`RangeModel`] ([`range`]): calibrated range images and the one
//!   mapping `p_ij = o_ij + d_ij * r_ij` to 3D points that covers every range sensor.
//! - [`ImageFrame`] ([`image`]), [`PointBatch`] ([`points`]) and [`SensorInfo`] ([`sensor`]).
//! - [`ply`]: the PLY mesh and point-cloud format, read and written for every crate.
//! - [`wire`]: the only definition of the wire format, with encoding into caller-provided
//!   buffers and zero-copy decoding into views.
//!
//! This crate does no I/O and spawns no threads.
//!
//! # Example
//! ```
//! use syncscan_core::{range, wire, Pose, RangeImage, RangeModel, Stamp, SyncKind};
//!
//! // A 2x2 ToF frame, encoded as a Multi-Buffer writer would encode it in its slot.
//! let model = RangeModel::Pinhole { fx: 2.0, fy: 2.0, cx: 0.5, cy: 0.5, z_depth: true };
//! let image = RangeImage::from_vec(2, 2, vec![1.0, 1.0, f32::NAN, 2.0])?;
//! let meta = wire::Meta { sensor_id: 1, sequence: 0, stamp: Stamp(5), sync: SyncKind::HSynced };
//! let buf = wire::encode_to_buf(&wire::Message::RangeImage(image.view()), &meta)?;
//!
//! // A reader decodes it without copying the distances and maps them to world points.
//! let (header, msg) = wire::decode(buf.as_slice())?;
//! let wire::Message::RangeImage(view) = msg else { unreachable!() };
//! let mut points = vec![[0.0f32; 3]; 4];
//! let n = range::map_to_world(&model, view, &Pose::identity(), &mut points)?;
//! assert_eq!((header.meta.stamp, n), (Stamp(5), 3));
//! assert_eq!(points[2], [0.5, 0.5, 2.0]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

#[cfg(target_endian = "big")]
compile_error!("syncscan's wire format and zero-copy views assume a little-endian host");

pub mod geometry;
pub mod image;
pub mod ply;
pub mod points;
pub mod range;
pub mod sensor;
pub mod time;
pub mod wire;

pub use geometry::{Affine32, Pose, PoseError, PoseSample};
pub use image::{ImageFrame, ImageView, PixelFormat};
pub use points::{PointBatch, PointBatchView};
pub use range::{MappingError, RangeImage, RangeImageView, RangeModel, RayTable};
pub use sensor::{info_parent, info_topic, CameraModel, SensorInfo, SensorKind, SensorModel, INFO_SUFFIX};
pub use time::{Clock, Pace, Stamp, StampMethod, SyncKind};
