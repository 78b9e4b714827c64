//! Online surface reconstruction (seed section VIII-A): a stream of range frames and poses in,
//! the current coloured triangle mesh out, at any moment.
//!
//! # Overview
//! - [`VoxelBlockGrid`] ([`grid`]): a sparse TSDF of 8^3-voxel blocks in a hash map. Depth
//!   images are integrated projectively (the voxels of the touched blocks are projected into
//!   the image); stripe profiles and any other [`PointBatch`](syncscan_core::PointBatch) are
//!   integrated along each point's line of sight, after density limitation. Both paths update
//!   only the truncation band, so memory follows the surface, not the volume.
//! - [`MeshCache`] ([`mesh`]): incremental surface nets. Only blocks whose voxels changed (and
//!   their neighbours) are re-meshed; [`MeshCache::assemble`] welds the per-block meshes into
//!   the current [`TriMesh`], closed wherever the surface was observed.
//! - Colour ([`color`]): [`VoxelBlockGrid::integrate_color`] projects surface voxels into a
//!   camera image with its pose and intrinsics; vertex colours are interpolated from them.
//! - [`Reconstructor`] ([`recon`]) bundles the three behind one object that takes range frames,
//!   point batches and camera images from any source; [`node`] wires it to Multi-Buffers (fifo
//!   for range data, latest for the camera, and mesh deltas out: one `MeshChunk` entry per
//!   changed chunk of [`CHUNK_BLOCKS`]^3 blocks, which a [`ChunkModel`] turns back into the mesh).
//! - [`augment`]: the augmented live image, the current model drawn into a camera image with
//!   the camera's pose at the image's stamp ([`Augmenter`]).
//! - [`ply`]: binary PLY out (with vertex colours), any PLY in. [`eval`]: accuracy and
//!   completeness against a ground truth ([`eval::SceneTruth`] for a virtual scene).
//!   [`frames`]: the on-disk depth-frame sequences used by comparative runs.
//!
//! # Why a TSDF and not the seed's streaming triangulation
//! The seed's method (Bodenmüller's streaming surface reconstruction: density limitation,
//! normal estimation, vertex selection, local triangulation) is incremental by construction but
//! keeps every accepted point and its neighbourhood; the TSDF averages noise over many views
//! at a fixed memory per surface area, its per-frame cost is bounded by the truncation band,
//! and its meshes are watertight. The streaming method's first stage, density limitation, is
//! kept for point batches, where it bounds the cost of dense stripes. Stripe data works because
//! the line-of-sight path needs no image grid.
//!
//! # Example
//! ```
//! use syncscan_apps::surface::{Reconstructor, ReconstructorConfig};
//! use syncscan_core::{Pose, RangeImage, RangeModel};
//!
//! let mut rec = Reconstructor::new(ReconstructorConfig::new(0.01))?;
//! // A 64x48 depth camera looking at a wall 1 m away.
//! let model = RangeModel::Pinhole { fx: 60.0, fy: 60.0, cx: 31.5, cy: 23.5, z_depth: true };
//! let depth = RangeImage::from_vec(48, 64, vec![1.0; 64 * 48])?;
//! rec.integrate_range(depth.view(), &model, &Pose::identity())?;
//! let update = rec.update_mesh();
//! assert!(update.triangles > 0);
//! let mesh = rec.mesh();
//! assert!(mesh.positions.iter().all(|p| (p[2] - 1.0).abs() < 0.005));
//! let ply = syncscan_apps::surface::ply::to_binary(&mesh, &[]);
//! assert!(ply.starts_with(b"ply\n"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod augment;
pub mod checkpoint;
pub mod color;
pub mod error;
pub mod eval;
pub mod frames;
pub mod grid;
pub mod hist;
pub mod mesh;
pub mod node;
pub mod ply;
pub mod recon;

pub use augment::{AugmentStats, Augmenter};
pub use color::ColorStats;
pub use error::{ConfigError, EvalError, FramesError, PlyError, SurfaceError};
pub use grid::{BlockKey, IntegrationStats, TsdfConfig, Voxel, VoxelBlockGrid};
pub use hist::Histogram;
pub use mesh::{chunk_of, ChunkKey, ChunkMesh, ChunkModel, MeshCache, MeshUpdate, TriMesh, CHUNK_BLOCKS};
pub use node::{CameraPoses, DeltaError, NodeError, NodeStats, SurfaceNode, SurfaceNodeConfig};
pub use recon::{Reconstructor, ReconstructorConfig};
