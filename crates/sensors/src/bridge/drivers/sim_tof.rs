//! `sim_tof`: a simulated time-of-flight camera (unsynced, its own clock).
//!
//! A `176 x 144` camera (distance along each ray) free-running at 20 Hz of its own clock, which
//! is 7.25 s ahead of global time and 50 ppm fast. Each frame carries a 32-bit 10 MHz tick count
//! of its mid-exposure instant (it wraps every 7 minutes) and arrives 5 ms of readout later over
//! the default link; the host maps ticks to global time with the hull estimator. Noise grows
//! linearly with distance; weak returns (dark, steep) drop out.

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{encode_range_image_with, Meta};
use rand::rngs::SmallRng;
use syncscan_core::{Pose, RangeModel, SensorInfo, Stamp};
use syncscan_sync::{DeviceClock, Transport};

use crate::bridge::driver::{positive, range_entry_bytes, range_sensor_info, Driver, DriverArgs, DriverEntry, DriverError, StampMethod};
use crate::bridge::sim_driver::{SimDevice, SimDriver};
use crate::sim::render::render_pinhole;
use crate::sim::{stream_id, ClockTiming, RangeNoise, SimWorld};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sim_tof",
    summary: "simulated ToF camera: unsynced 176 x 144 range images stamped by its own clock",
    create,
};

/// Parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Focal length, pixels.
    pub f: f64,
    /// Frame rate of its own clock, Hz.
    pub rate_hz: f64,
    /// Mid-exposure to the frame leaving the device, ns.
    pub readout_ns: i64,
    /// Noise model.
    pub noise: RangeNoise,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "tof".into(),
            width: 176,
            height: 144,
            f: 200.0,
            rate_hz: 20.0,
            readout_ns: 5_000_000,
            noise: RangeNoise {
                sigma0_m: 0.004,
                sigma_k: 0.002,
                exponent: 1.0,
                max_incidence_deg: 80.0,
                min_signal: 0.05,
                min_range_m: 0.1,
                max_range_m: 5.0,
                dropout_prob: 0.001,
            },
        }
    }
}

struct SimTof {
    params: Params,
    model: RangeModel,
    local_t_sensor: Pose,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    let bad = |detail: String| DriverError::Config { driver: ENTRY.name.into(), detail };
    if params.width == 0 || params.height == 0 || params.width > 4096 || params.height > 4096 || !positive(params.f) || !positive(params.rate_hz) || params.rate_hz > 1000.0 || params.readout_ns < 0 {
        return Err(bad("width and height must be 1..=4096, f positive, rate_hz in (0, 1000], readout_ns >= 0".into()));
    }
    params.noise.validate().map_err(|e| bad(e.to_string()))?;
    let world = args.world(ENTRY.name)?.clone();
    let model = RangeModel::Pinhole {
        fx: params.f,
        fy: params.f,
        cx: (params.width as f64 - 1.0) / 2.0,
        cy: (params.height as f64 - 1.0) / 2.0,
        z_depth: false,
    };
    let stream = stream_id(&params.name);
    let clock = DeviceClock::new(7_250_000_000, 50.0).with_jitter(1_000.0);
    let timing = ClockTiming::new(&world, params.rate_hz, clock, 10_000_000, 32, params.readout_ns, Transport::default(), stream)
        .map_err(|e| bad(e.to_string()))?;
    // 4 cm above the rig's origin, looking along it.
    let local_t_sensor = Pose::new(Vector3::new(0.0, -0.04, 0.0), UnitQuaternion::identity());
    Ok(SimDriver::boxed(args.id, world, stream, timing, SimTof { params, model, local_t_sensor }))
}

impl SimDevice for SimTof {
    const NAME: &'static str = ENTRY.name;
    type Timing = ClockTiming;

    fn describe(&self, id: u32, method: StampMethod) -> SensorInfo {
        let (h, w) = (self.params.height, self.params.width);
        range_sensor_info(id, &self.params.name, method, self.params.readout_ns, self.local_t_sensor, h, w, &self.model)
    }

    fn nominal_hz(&self, _timing: &ClockTiming) -> f64 {
        self.params.rate_hz
    }

    fn max_entry_bytes(&self) -> usize {
        range_entry_bytes((self.params.width * self.params.height) as usize)
    }

    fn encode(&self, world: &SimWorld, acq: Stamp, rng: &mut SmallRng, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let pose = world.rig_pose(acq) * self.local_t_sensor;
        let (w, h) = (self.params.width, self.params.height);
        let (scene, model, noise) = (&world.scene, &self.model, &self.params.noise);
        Ok(encode_range_image_with(meta, h, w, out, |cells| render_pinhole(scene, &pose, model, h, w, noise, rng, cells))?)
    }
}
