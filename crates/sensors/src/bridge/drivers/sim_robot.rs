//! `sim_robot`: a simulated robot arm (s-synced) reporting the pose of its flange.
//!
//! The controller samples the flange pose `world_T_flange` (the robot base is the world frame)
//! at 250 Hz of its own clock (1.5 s ahead, 20 ppm fast), stamps each sample with the bridge's
//! sync messages received on its fieldbus, and sends it 1 ms later over the default link. The
//! flange follows the world's commanded moves; its repeatability gives 0.02 mm, 0.005 degrees
//! of noise.
//!
//! **Commanded.** With `goal = "STREAM"` (and the pipeline's `motion = "commanded"`) the robot
//! also takes goals: at each sample it polls the goal topic `<prefix>.STREAM`, checks the goal
//! against its `workspace` and moves there within its `limits` (Cartesian speed 0.5 m/s and
//! 90 deg/s peak by default), answering every goal on `<prefix>.STREAM.status`; see
//! [`crate::bridge::goals`]. Refused and undecodable goals are counted as rejected input.

use std::sync::Arc;

use rand::rngs::SmallRng;
use syncscan_core::wire::{Meta, PoseMsg};
use syncscan_core::{SensorInfo, Stamp};
use syncscan_sync::{DeviceClock, Transport};

use crate::bridge::driver::{non_negative, positive, Driver, DriverArgs, DriverEntry, DriverError, Reading, Timing};
use crate::bridge::goals::{GoalLink, Workspace};
use crate::sim::{CommandedMoves, MoveLimits};
use syncscan_core::Clock;
use crate::bridge::sim_driver::{PoseSource, SimDriver, SimPose};
use crate::sim::noise::noisy_pose;
use crate::sim::{stream_id, SSyncedTiming, SimWorld};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sim_robot",
    summary: "simulated robot arm: s-synced 250 Hz flange poses along commanded moves",
    create,
};

/// Parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Sample rate of its own clock, Hz.
    pub rate_hz: f64,
    /// Sample to the pose leaving the controller, ns.
    pub processing_ns: i64,
    /// Position noise per axis, metres.
    pub sigma_t_m: f64,
    /// Rotation noise per axis, degrees.
    pub sigma_r_deg: f64,
    /// The goal stream to take commanded moves from (needs `motion = "commanded"`).
    pub goal: Option<String>,
    /// Where the flange can go (commanded only).
    pub workspace: Workspace,
    /// Speed limits of commanded moves.
    pub limits: MoveLimits,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "robot".into(),
            rate_hz: 250.0,
            processing_ns: 1_000_000,
            sigma_t_m: 0.00002,
            sigma_r_deg: 0.005,
            goal: None,
            workspace: Workspace::default(),
            limits: MoveLimits::default(),
        }
    }
}

/// The flange pose of the world's robot, with the arm's repeatability as noise.
struct Flange {
    sigma_t_m: f64,
    sigma_r_deg: f64,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    if !positive(params.rate_hz) || params.rate_hz > 10_000.0 || params.processing_ns < 0 || !non_negative(params.sigma_t_m) || !non_negative(params.sigma_r_deg) {
        return Err(DriverError::Config {
            driver: ENTRY.name.into(),
            detail: "rate_hz must be in (0, 10000], processing_ns and sigmas >= 0".into(),
        });
    }
    let world = args.world(ENTRY.name)?.clone();
    let bad = |detail: &str| DriverError::Config { driver: ENTRY.name.into(), detail: detail.into() };
    let commanded = match &params.goal {
        None => None,
        Some(goal) => {
            if goal.is_empty() || !goal.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(bad("goal must be a stream name (letters, digits, '_', '-')"));
            }
            if !params.workspace.is_valid() {
                return Err(bad("workspace: need finite values, 0 <= min_reach < max_reach, min_z < max_z"));
            }
            if !params.limits.is_valid() {
                return Err(bad("limits: speeds and min_move_s must be finite and positive"));
            }
            let Some(robot) = world.commanded.clone() else {
                return Err(bad("goal needs the pipeline's motion = \"commanded\""));
            };
            Some((goal.clone(), robot))
        }
    };
    let stream = stream_id(&params.name);
    let clock = DeviceClock::new(1_500_000_000, 20.0).with_jitter(100.0);
    let bus = Transport { floor_ns: 10_000, jitter_mean_ns: 500.0, long_delay_prob: 0.0, long_delay_ns: 0, loss_prob: 0.0 };
    let timing = SSyncedTiming::new(&world, params.rate_hz, clock, bus, params.processing_ns, Transport::default(), stream);
    let source = Flange { sigma_t_m: params.sigma_t_m, sigma_r_deg: params.sigma_r_deg };
    let device = SimPose { name: params.name, rate_hz: params.rate_hz, latency_ns: params.processing_ns, source };
    let inner = SimDriver::boxed(args.id, world, stream, timing, device);
    match commanded {
        None => Ok(inner),
        Some((goal, robot)) => Ok(Box::new(Commanded {
            inner,
            goal_topic: args.prefix.map(|p| format!("{p}.{goal}")),
            workspace: params.workspace,
            robot,
            link: None,
        })),
    }
}

/// The robot with a goal stream: the flange driver plus the [`GoalLink`], polled at each
/// sample.
struct Commanded {
    inner: Box<dyn Driver>,
    /// `None` outside a run (no prefix): then the robot cannot open its goal topic.
    goal_topic: Option<String>,
    workspace: Workspace,
    robot: Arc<CommandedMoves>,
    link: Option<GoalLink>,
}

impl Driver for Commanded {
    fn describe(&self) -> SensorInfo {
        self.inner.describe()
    }
    fn timing(&self) -> Timing {
        self.inner.timing()
    }
    fn max_entry_bytes(&self) -> usize {
        self.inner.max_entry_bytes()
    }
    fn open(&mut self, clock: &mut Clock) -> Result<(), DriverError> {
        let Some(topic) = &self.goal_topic else {
            return Err(DriverError::Config {
                driver: ENTRY.name.into(),
                detail: "a goal stream needs the run's topic prefix (run it in a pipeline)".into(),
            });
        };
        let link = GoalLink::open(topic, self.workspace, self.robot.clone()).map_err(|detail| DriverError::Config {
            driver: ENTRY.name.into(),
            detail,
        })?;
        self.link = Some(link);
        self.inner.open(clock)
    }
    fn read(&mut self, clock: &mut Clock) -> Result<Option<Reading>, DriverError> {
        let r = self.inner.read(clock)?;
        if let Some(link) = &mut self.link {
            link.poll(clock.now());
        }
        Ok(r)
    }
    fn stamp(&mut self, reading: &Reading) -> Option<Stamp> {
        self.inner.stamp(reading)
    }
    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        self.inner.encode(meta, out)
    }
    fn rejected(&self) -> u64 {
        self.link.as_ref().map_or(0, |l| {
            let c = l.counts();
            c.refused + c.errors
        })
    }
}

impl PoseSource for Flange {
    const NAME: &'static str = ENTRY.name;
    type Timing = SSyncedTiming;

    fn measure(&self, world: &SimWorld, acq: Stamp, rng: &mut SmallRng) -> PoseMsg {
        let truth = world.robot.pose_at(acq);
        let measured = noisy_pose(&truth, self.sigma_t_m, self.sigma_r_deg.to_radians(), rng);
        PoseMsg { quality: 1.0, world_t_local: measured }
    }
}
