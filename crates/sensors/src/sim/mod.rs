//! Simulated 3D-Modeller: the physics and timing of simulated devices over a virtual
//! [`Scene`](syncscan_scene::Scene).
//!
//! - [`SimWorld`] ([`world`]): the scene, the rig's and the robot's [`Trajectory`]
//!   ([`trajectory`]: [`HandSweep`], [`RobotMoves`]; [`commanded`]: [`CommandedMoves`], moves
//!   appended at run time), the simulated sync bridge and the seed.
//! - [`render`]: range images for every [`RangeModel`](syncscan_core::RangeModel) (pinhole,
//!   light plane, polar) and RGB images, through a [`RangeNoise`] ([`noise`]: noise growing with
//!   distance, dropouts at grazing angles and on dark surfaces).
//! - [`devices`]: timing models per sync kind (what a device reports, when it arrives, and
//!   the host stamper that stamps it).
//! - [`timing`]: deterministic per-event randomness, the host's sync message feed and h-synced
//!   trigger schedules. The devices wait on the one global [`Clock`](syncscan_core::Clock),
//!   in virtual time (tests) or real time ([`Pace`]).
//!
//! The devices themselves are drivers of the protocol bridge, one file each under
//! [`crate::bridge::drivers`] (`sim_lsp`, `sim_lrs`, `sim_stereo`, `sim_tof`, `sim_rgb`,
//! `sim_tracker`, `sim_robot`).

pub mod commanded;
pub mod devices;
pub mod noise;
pub mod render;
pub mod timing;
pub mod trajectory;
pub mod world;

pub use commanded::{CommandedMoves, Move, MoveLimits};
pub use devices::{ArrivalTiming, ClockTiming, HSyncedTiming, SSyncedTiming, SimTiming};
pub use noise::RangeNoise;
/// The pace of a simulation (the core clock's: re-exported where the simulation is set up).
pub use syncscan_core::time::Pace;
pub use timing::{event_rng, stream_id, HTrigger, SimSyncFeed};
pub use trajectory::{look_at, Fixed, HandSweep, RobotMoves, Trajectory};
pub use world::{Motion, SimWorld, WorldError, COMMANDED_HOME_EYE, COMMANDED_HOME_TARGET};
