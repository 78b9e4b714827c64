//! syncscan-apps: the applications of the seed paper's section VIII, each a library that a
//! process wires to Multi-Buffers.
//!
//! - [`surface`]: online surface reconstruction (VIII-A). A sparse voxel-block TSDF
//!   ([`surface::VoxelBlockGrid`]) integrates depth images projectively and stripe profiles
//!   (any [`syncscan_core::PointBatch`]) along each point's line of sight; an incremental
//!   surface-nets mesher keeps the current mesh ([`surface::MeshCache`]) up to date per dirty
//!   block; camera images colour it; [`surface::ply`] writes binary PLY and
//!   [`surface::eval`] scores a mesh against a ground-truth scene.
//! - [`explore`]: work-cell exploration (VIII-B). A dense log-odds occupancy grid
//!   ([`explore::OccupancyMap`], the seed's 4 x 4 x 2 m cell at 20 mm) updated by 3D DDA ray
//!   insertion, a next-best-view planner ([`explore::NbvPlanner`], expected information gain
//!   over reachable candidates) and the exploration loop ([`explore::Exploration`]) over an
//!   in-process or a latest-pattern Multi-Buffer scanner ([`explore::LiveScanner`]).
//! - [`recognize`]: object recognition (VIII-C). Table plane (RANSAC), Euclidean clusters and
//!   upright cylinder fits ([`recognize::Recognizer`]) locate bottles and glasses in the robot
//!   frame; [`recognize::TabletopRig`] simulates the pan-tilt stereo scanner over the `tabletop`
//!   scene through the fuser.
//!
//! See `examples/` for runnable programs (`render_frames`, `integrate_frames`, `stripe_sweep`,
//! `tum_mesh`, `eval_surface`).
#![deny(missing_docs)]

pub mod explore;
pub mod recognize;
pub mod surface;
