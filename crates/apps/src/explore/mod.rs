//! Work-cell exploration (seed, section VIII-B): an occupancy map of the robot's work cell,
//! updated from any range sensor, and a next-best-view planner that picks where to look next.
//!
//! # Overview
//! - [`GridSpec`] ([`grid`]): a dense voxel grid (the seed's work cell: 4000 x 4000 x 2000 mm
//!   at 20 mm, [`GridSpec::work_cell`]) and its exact 3D DDA ray walk (Amanatides-Woo).
//! - [`OccupancyMap`] ([`map`]): log-odds occupancy (free / occupied / unknown) with
//!   OctoMap's sensor model and per-frame update rule, fed by world points and the sensor origin
//!   ([`OccupancyMap::insert_points`], [`OccupancyMap::insert_batch`]) or by a range image with
//!   its model and pose ([`OccupancyMap::insert_range_image`]).
//! - [`NbvPlanner`] ([`nbv`]): expected information gain of a candidate view (unknown volume
//!   the sensor's rays reach before an occupied voxel, weighted by the sensor's detection
//!   model), over candidates drawn within the robot's [`Reach`].
//!
//! - [`Exploration`] ([`run`]): the loop plan, move, scan, integrate, with the next-best-view
//!   [`Strategy`] or the random baseline, over any [`Scanner`]: in process ([`SimScanner`], a
//!   [`RangeCamera`] over a `syncscan_scene::Scene`) or through Multi-Buffers with the latest
//!   pattern ([`LiveScanner`] reading what a [`SimRig`] or a real sensor publishes, [`live`]).
//!
//! The map and planner know nothing about transport: they take world points with the sensor
//! origin, or a range image with its model and pose.

pub mod grid;
pub mod live;
pub mod map;
pub mod nbv;
pub mod run;
pub mod sim;

mod error;

pub use error::ExploreError;
pub use grid::{GridSpec, Walk, MAX_VOXELS};
pub use live::{LiveScanner, RigConfig, Robot, SimRig, SimRobot};
pub use map::{InsertStats, MapCounts, Occupancy, OccupancyMap, OccupancyParams};
pub use nbv::{look_at, NbvPlanner, Reach, ViewGain, ViewModel};
pub use run::{Exploration, ExploreConfig, Scanner, SimScanner, Strategy, ViewRecord};
pub use sim::RangeCamera;
