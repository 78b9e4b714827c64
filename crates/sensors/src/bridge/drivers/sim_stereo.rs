//! `sim_stereo`: a simulated stereo range scanner (h-synced cameras, slow processing).
//!
//! Both cameras are triggered by bridge output [`OUTPUT_STEREO`] (3 Hz in the default world);
//! matching takes `processing_ns` (150 ms) before the `640 x 480` z-depth image leaves the
//! device, so readings arrive long after their trigger and are stamped by trigger counter.
//! Depth noise grows with the square of the depth; dark (textureless) and steep surfaces drop
//! out.

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{encode_range_image_with, Meta};
use rand::rngs::SmallRng;
use syncscan_core::{Pose, RangeModel, SensorInfo, Stamp};
use syncscan_sync::Transport;

use crate::bridge::driver::{positive, range_entry_bytes, range_sensor_info, Driver, DriverArgs, DriverEntry, DriverError, StampMethod};
use crate::bridge::sim_driver::{SimDevice, SimDriver};
use crate::sim::render::render_pinhole;
use crate::sim::world::OUTPUT_STEREO;
use crate::sim::{stream_id, HSyncedTiming, RangeNoise, SimWorld};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sim_stereo",
    summary: "simulated stereo scanner: h-synced 640 x 480 depth images after 150 ms processing",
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
    /// Trigger to the depth image leaving the device (matching time), ns.
    pub processing_ns: i64,
    /// Noise model.
    pub noise: RangeNoise,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "stereo".into(),
            width: 640,
            height: 480,
            f: 525.0,
            processing_ns: 150_000_000,
            noise: RangeNoise {
                sigma0_m: 0.0003,
                sigma_k: 0.002,
                exponent: 2.0,
                max_incidence_deg: 70.0,
                min_signal: 0.1,
                min_range_m: 0.2,
                max_range_m: 3.0,
                dropout_prob: 0.01,
            },
        }
    }
}

struct SimStereo {
    params: Params,
    model: RangeModel,
    local_t_sensor: Pose,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    let bad = |detail: String| DriverError::Config { driver: ENTRY.name.into(), detail };
    if params.width == 0 || params.height == 0 || params.width > 4096 || params.height > 4096 || !positive(params.f) || params.processing_ns < 0 {
        return Err(bad("width and height must be 1..=4096, f positive, processing_ns >= 0".into()));
    }
    params.noise.validate().map_err(|e| bad(e.to_string()))?;
    let world = args.world(ENTRY.name)?.clone();
    let model = RangeModel::Pinhole {
        fx: params.f,
        fy: params.f,
        cx: (params.width as f64 - 1.0) / 2.0,
        cy: (params.height as f64 - 1.0) / 2.0,
        z_depth: true,
    };
    let stream = stream_id(&params.name);
    let timing = HSyncedTiming::new(&world, OUTPUT_STEREO, params.processing_ns, Transport::default(), 32, 0, stream)
        .map_err(|e| bad(e.to_string()))?;
    // The left camera, 5 cm left of the rig's origin.
    let local_t_sensor = Pose::new(Vector3::new(-0.05, 0.0, 0.0), UnitQuaternion::identity());
    Ok(SimDriver::boxed(args.id, world, stream, timing, SimStereo { params, model, local_t_sensor }))
}

impl SimDevice for SimStereo {
    const NAME: &'static str = ENTRY.name;
    type Timing = HSyncedTiming;

    fn describe(&self, id: u32, method: StampMethod) -> SensorInfo {
        let (h, w) = (self.params.height, self.params.width);
        range_sensor_info(id, &self.params.name, method, self.params.processing_ns, self.local_t_sensor, h, w, &self.model)
    }

    fn nominal_hz(&self, timing: &HSyncedTiming) -> f64 {
        timing.rate_hz()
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
