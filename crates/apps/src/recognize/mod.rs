//! Object recognition (seed, section VIII-C): bottles and glasses on a table, seen by a stereo
//! scanner on a pan-tilt head, located in the robot frame.
//!
//! # Overview
//! - [`Recognizer`] ([`detect`]): from points in the robot frame, segment the table plane
//!   (RANSAC), cluster what stands on it (Euclidean clustering), fit an upright cylinder to each
//!   cluster (circle fit in the plane: RANSAC, algebraic, then Gauss-Newton) and report each
//!   object's [`Detection`]: position (the axis's foot on the table), radius, height, class.
//! - [`fit`]: the plane, cluster and circle fits on their own.
//! - [`tabletop`]: the seed's task in simulation. [`TabletopRig::acquire`] sweeps the head
//!   over the built-in `tabletop` scene, streams the head's soft-synced poses and the scanner's
//!   frames through `syncscan_fusion::Fuser` (so each frame is placed with the head pose
//!   interpolated at its stamp) and returns fused frames in the robot frame;
//!   [`tabletop::evaluate`] scores detections against [`tabletop::ground_truth`].
//!
//! The recognizer knows nothing about transport or simulation: it takes points. A recognition
//! process reads the newest fused frames (the latest pattern: recognition is slower than the
//! scanner's cycle) and runs [`Recognizer::recognize`] on them.
//!
//! # Example
//! ```no_run
//! use syncscan_apps::recognize::{tabletop, Recognizer, RecognizerConfig, TabletopRig};
//! use syncscan_scene::Scene;
//!
//! let scene = Scene::builtin("tabletop")?;
//! let rig = TabletopRig::default();
//! let frames = rig.acquire(&scene)?;
//! let points: Vec<[f32; 3]> = frames.iter().flat_map(|f| f.points.points.iter().copied()).collect();
//! let found = Recognizer::new(RecognizerConfig::default())?.recognize(&points)?;
//! let score = tabletop::evaluate(&found.detections, &tabletop::ground_truth(&scene, &rig.world_t_robot), 0.03);
//! println!("{} of {} objects, worst error {:.1} mm", score.found, score.objects, score.max_position_error * 1e3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod detect;
pub mod fit;
pub mod tabletop;

pub use detect::{Detection, ObjectClass, Recognition, Recognizer, RecognizerConfig};
pub use tabletop::{Evaluation, Match, TabletopRig, TruthObject};

use crate::explore::ExploreError;

/// Why recognition or its simulation failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecognizeError {
    /// A setting is unusable.
    #[error("invalid recognizer setting: {0}")]
    InvalidConfig(&'static str),
    /// No table plane was found among the points in the region of interest.
    #[error("no table plane found among {points} points in the region of interest")]
    NoTable {
        /// Points in the region of interest.
        points: usize,
    },
    /// The simulated scanner failed.
    #[error("simulation failed: {0}")]
    Simulation(#[source] ExploreError),
    /// Fusing range frames with poses failed.
    #[error("fusion failed: {0}")]
    Fusion(String),
}
