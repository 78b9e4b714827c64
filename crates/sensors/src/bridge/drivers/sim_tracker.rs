//! `sim_tracker`: a simulated optical tracker (s-synced) measuring the rig's `world_T_local`.
//!
//! A camera bar at `camera_at` samples at 200 Hz of its own clock (4.2 s behind global time,
//! 50 ppm slow); it receives the bridge's sync messages on a deterministic bus and stamps each
//! sample itself, then needs 4 ms of processing before the pose leaves over the default link.
//! Poses carry Gaussian noise (0.15 mm, 0.02 degrees); when the scene blocks the line of sight
//! from the camera bar to the rig the sample has quality 0 (not valid).

use rand::rngs::SmallRng;
use syncscan_core::wire::PoseMsg;
use syncscan_core::Stamp;
use syncscan_scene::{Ray, Vec3};
use syncscan_sync::{DeviceClock, Transport};

use crate::bridge::driver::{non_negative, positive, Driver, DriverArgs, DriverEntry, DriverError};
use crate::bridge::sim_driver::{PoseSource, SimDriver, SimPose};
use crate::sim::noise::noisy_pose;
use crate::sim::{stream_id, SSyncedTiming, SimWorld};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sim_tracker",
    summary: "simulated optical tracker: s-synced 200 Hz rig poses with latency, noise and occlusion",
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
    /// Sample to the pose leaving the tracker, ns.
    pub processing_ns: i64,
    /// Position noise per axis, metres.
    pub sigma_t_m: f64,
    /// Rotation noise per axis, degrees.
    pub sigma_r_deg: f64,
    /// Where the camera bar is (world), metres.
    pub camera_at: [f64; 3],
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "tracker".into(),
            rate_hz: 200.0,
            processing_ns: 4_000_000,
            sigma_t_m: 0.00015,
            sigma_r_deg: 0.02,
            camera_at: [0.0, -2.0, 2.4],
        }
    }
}

/// The rig's pose seen from the camera bar: noisy, and not valid when the scene blocks the
/// line of sight.
struct RigSighting {
    params: Params,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    if !positive(params.rate_hz) || params.rate_hz > 10_000.0 || params.processing_ns < 0 || !non_negative(params.sigma_t_m) || !non_negative(params.sigma_r_deg) || params.camera_at.iter().any(|v| !v.is_finite()) {
        return Err(DriverError::Config {
            driver: ENTRY.name.into(),
            detail: "rate_hz must be in (0, 10000], processing_ns and sigmas >= 0, camera_at finite".into(),
        });
    }
    let world = args.world(ENTRY.name)?.clone();
    let stream = stream_id(&params.name);
    let clock = DeviceClock::new(-4_200_000_000, -50.0).with_jitter(200.0);
    let bus = Transport { floor_ns: 20_000, jitter_mean_ns: 1_000.0, long_delay_prob: 0.0, long_delay_ns: 0, loss_prob: 0.0 };
    let timing = SSyncedTiming::new(&world, params.rate_hz, clock, bus, params.processing_ns, Transport::default(), stream);
    let (name, rate_hz, latency_ns) = (params.name.clone(), params.rate_hz, params.processing_ns);
    let device = SimPose { name, rate_hz, latency_ns, source: RigSighting { params } };
    Ok(SimDriver::boxed(args.id, world, stream, timing, device))
}

impl PoseSource for RigSighting {
    const NAME: &'static str = ENTRY.name;
    type Timing = SSyncedTiming;

    fn measure(&self, world: &SimWorld, acq: Stamp, rng: &mut SmallRng) -> PoseMsg {
        let truth = world.rig_pose(acq);
        let p = &self.params;
        let measured = noisy_pose(&truth, p.sigma_t_m, p.sigma_r_deg.to_radians(), rng);
        let cam = Vec3::new(p.camera_at[0] as f32, p.camera_at[1] as f32, p.camera_at[2] as f32);
        let t = truth.translation();
        let to = Vec3::new(t.x as f32, t.y as f32, t.z as f32) - cam;
        let visible = !world.scene.occluded(&Ray::new(cam, to), to.norm() - 0.01);
        PoseMsg { quality: if visible { 1.0 } else { 0.0 }, world_t_local: measured }
    }
}
