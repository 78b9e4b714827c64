//! `sim_robot`: a simulated robot arm (s-synced) reporting the pose of its flange.
//!
//! The controller samples the flange pose `world_T_flange` (the robot base is the world frame)
//! at 250 Hz of its own clock (1.5 s ahead, 20 ppm fast), stamps each sample with the bridge's
//! sync messages received on its fieldbus, and sends it 1 ms later over the default link. The
//! flange follows the world's commanded moves; its repeatability gives 0.02 mm, 0.005 degrees
//! of noise.

use rand::rngs::SmallRng;
use syncscan_core::wire::PoseMsg;
use syncscan_core::Stamp;
use syncscan_sync::{DeviceClock, Transport};

use crate::bridge::driver::{non_negative, positive, Driver, DriverArgs, DriverEntry, DriverError};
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
}

impl Default for Params {
    fn default() -> Self {
        Params { name: "robot".into(), rate_hz: 250.0, processing_ns: 1_000_000, sigma_t_m: 0.00002, sigma_r_deg: 0.005 }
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
    let stream = stream_id(&params.name);
    let clock = DeviceClock::new(1_500_000_000, 20.0).with_jitter(100.0);
    let bus = Transport { floor_ns: 10_000, jitter_mean_ns: 500.0, long_delay_prob: 0.0, long_delay_ns: 0, loss_prob: 0.0 };
    let timing = SSyncedTiming::new(&world, params.rate_hz, clock, bus, params.processing_ns, Transport::default(), stream);
    let source = Flange { sigma_t_m: params.sigma_t_m, sigma_r_deg: params.sigma_r_deg };
    let device = SimPose { name: params.name, rate_hz: params.rate_hz, latency_ns: params.processing_ns, source };
    Ok(SimDriver::boxed(args.id, world, stream, timing, device))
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
