//! [`SimWorld`]: what every simulated device of one run shares: the scene, the motion of the
//! hand-held rig and of the robot, the simulated sync bridge and its link, and the run's seed.

use std::sync::Arc;

use nalgebra::Vector3;
use syncscan_core::Stamp;
use syncscan_scene::{Scene, SceneError, TABLE_HEIGHT};
use syncscan_sync::{ConfigError, PulseTrain, SimBridge, Transport};

use super::commanded::{CommandedMoves, MoveLimits};
use super::timing::SimSyncFeed;
use super::trajectory::{look_at, HandSweep, RobotMoves, Trajectory};

/// The bridge's base rate in the default world, Hz.
pub const BASE_RATE_HZ: u32 = 600;
/// The divided outputs of the default world: 0 drives the stripe profiler (50 Hz), 1 the RGB
/// camera (10 Hz), 2 the stereo cameras (3 Hz).
pub const DIVIDERS: [u32; 3] = [12, 60, 200];
/// Output of the stripe profiler.
pub const OUTPUT_LSP: usize = 0;
/// Output of the RGB camera.
pub const OUTPUT_RGB: usize = 1;
/// Output of the stereo cameras.
pub const OUTPUT_STEREO: usize = 2;

/// What moves the rig that carries the range sensors.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// A person sweeps the rig around the object (the tracker follows it).
    Sweep,
    /// The rig is on the robot flange and follows the commanded moves.
    Robot,
    /// The rig is on the robot flange, which goes where a planner tells it at run time
    /// ([`CommandedMoves`], starting at [`COMMANDED_HOME_EYE`] looking at
    /// [`COMMANDED_HOME_TARGET`]; the `sim_robot` driver with a `goal` stream commands it).
    Commanded,
}

/// Where the flange of a [`Motion::Commanded`] world starts (the work cell's home view).
pub const COMMANDED_HOME_EYE: [f64; 3] = [0.0, -0.6, 1.5];
/// What the flange of a [`Motion::Commanded`] world looks at when it starts.
pub const COMMANDED_HOME_TARGET: [f64; 3] = [0.0, 0.6, 0.6];

/// Why a world cannot be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WorldError {
    /// The scene is unknown or invalid.
    #[error("scene: {0}")]
    Scene(#[from] SceneError),
    /// The bridge configuration is invalid.
    #[error("sync bridge: {0}")]
    Bridge(#[from] ConfigError),
}

/// Everything the simulated devices of one run share.
#[derive(Clone, Debug)]
pub struct SimWorld {
    /// The name of the scene (a built-in name, or what the caller chose).
    pub scene_name: String,
    /// The scene.
    pub scene: Arc<Scene>,
    /// `world_T_local` of the rig carrying the range sensors and cameras (the tracker's body).
    pub rig: Arc<dyn Trajectory>,
    /// `world_T_flange` of the robot (the same trajectory as `rig` under [`Motion::Robot`]).
    pub robot: Arc<dyn Trajectory>,
    /// The commanded robot of a [`Motion::Commanded`] world (the same trajectory as `robot`
    /// and `rig`); `None` otherwise.
    pub commanded: Option<Arc<CommandedMoves>>,
    /// The simulated sync bridge (pulse edges with jitter).
    pub bridge: SimBridge,
    /// The link that carries sync messages to the host.
    pub sync_link: Transport,
    /// The run's seed: the same seed gives the same data.
    pub seed: u64,
}

impl SimWorld {
    /// The default world around a built-in scene: a 600 Hz bridge with outputs [`DIVIDERS`],
    /// 20 ns pulse jitter, the sync link of `syncscan sim sync`, the rig swept by hand around the
    /// table's centre or carried by the robot.
    pub fn builtin(scene: &str, motion: Motion, seed: u64) -> Result<SimWorld, WorldError> {
        let s = Scene::builtin(scene)?;
        Self::with_scene(scene, s, motion, seed)
    }

    /// The default world around any scene, looking at a point 12 cm above the table centre.
    pub fn with_scene(name: &str, scene: Scene, motion: Motion, seed: u64) -> Result<SimWorld, WorldError> {
        let center = Vector3::new(0.0, 0.0, TABLE_HEIGHT + 0.12);
        let mut robot: Arc<dyn Trajectory> = Arc::new(RobotMoves::stations(center, 6, 0.5, 0.35));
        let mut commanded = None;
        if motion == Motion::Commanded {
            let [x, y, z] = COMMANDED_HOME_EYE;
            let [tx, ty, tz] = COMMANDED_HOME_TARGET;
            let home = look_at(Vector3::new(x, y, z), Vector3::new(tx, ty, tz), Vector3::z());
            let c = Arc::new(CommandedMoves::new(home, MoveLimits::default()));
            robot = c.clone();
            commanded = Some(c);
        }
        let rig: Arc<dyn Trajectory> = match motion {
            Motion::Sweep => Arc::new(HandSweep::around(center)),
            Motion::Robot | Motion::Commanded => robot.clone(),
        };
        let train = PulseTrain::new(BASE_RATE_HZ, &DIVIDERS)?;
        Ok(SimWorld {
            scene_name: name.to_string(),
            scene: Arc::new(scene),
            rig,
            robot,
            commanded,
            bridge: SimBridge::new(train, 20.0, seed ^ 0xB41D),
            sync_link: Transport {
                floor_ns: 100_000,
                jitter_mean_ns: 50_000.0,
                long_delay_prob: 0.0,
                long_delay_ns: 0,
                loss_prob: 0.001,
            },
            seed,
        })
    }

    /// A host-side feed of the bridge's sync messages (each driver gets its own; they agree).
    pub fn sync_feed(&self) -> SimSyncFeed {
        SimSyncFeed::new(self.bridge.clone(), self.sync_link, self.seed)
    }

    /// The rig's pose at `t`.
    pub fn rig_pose(&self, t: Stamp) -> syncscan_core::Pose {
        self.rig.pose_at(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_worlds_build_and_unknown_scenes_fail() {
        let w = SimWorld::builtin("object", Motion::Sweep, 1).unwrap();
        assert_eq!(w.bridge.train().dividers(), &DIVIDERS);
        let r = SimWorld::builtin("tabletop", Motion::Robot, 1).unwrap();
        let t = Stamp::from_secs_f64(2.0);
        assert_eq!(r.rig.pose_at(t), r.robot.pose_at(t));
        assert!(matches!(
            SimWorld::builtin("moon", Motion::Sweep, 1),
            Err(WorldError::Scene(_))
        ));
    }
}
