//! `sim_rgb`: a simulated RGB camera (h-synced).
//!
//! A `320 x 240` colour camera triggered by bridge output [`OUTPUT_RGB`] (10 Hz in the default
//! world), read out 8 ms later and sent over the default link; stamped by trigger counter.
//! Pixels are the surfaces' colours with Lambertian shading from a light at the camera and a
//! little sensor noise.

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{encode_image_with, Meta};
use rand::rngs::SmallRng;
use syncscan_core::{CameraModel, PixelFormat, Pose, SensorInfo, SensorKind, SensorModel, Stamp};
use syncscan_sync::Transport;

use crate::bridge::driver::{non_negative, positive, Driver, DriverArgs, DriverEntry, DriverError, StampMethod};
use crate::bridge::sim_driver::{SimDevice, SimDriver};
use crate::sim::render::render_rgb;
use crate::sim::world::OUTPUT_RGB;
use crate::sim::{stream_id, HSyncedTiming, SimWorld};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sim_rgb",
    summary: "simulated RGB camera: h-synced 320 x 240 colour images",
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
    /// Trigger to the image leaving the camera, ns.
    pub readout_ns: i64,
    /// Pixel noise, digital numbers (uniform, +-).
    pub noise_dn: f32,
}

impl Default for Params {
    fn default() -> Self {
        Params { name: "rgb".into(), width: 320, height: 240, f: 260.0, readout_ns: 8_000_000, noise_dn: 3.0 }
    }
}

struct SimRgb {
    params: Params,
    camera: CameraModel,
    local_t_sensor: Pose,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    let bad = |detail: String| DriverError::Config { driver: ENTRY.name.into(), detail };
    if params.width == 0 || params.height == 0 || params.width > 4096 || params.height > 4096 || !positive(params.f) || params.readout_ns < 0 || !non_negative(params.noise_dn as f64) {
        return Err(bad("width and height must be 1..=4096, f positive, readout_ns and noise_dn >= 0".into()));
    }
    let world = args.world(ENTRY.name)?.clone();
    let camera = CameraModel {
        width: params.width,
        height: params.height,
        fx: params.f,
        fy: params.f,
        cx: params.width as f64 / 2.0,
        cy: params.height as f64 / 2.0,
    };
    let stream = stream_id(&params.name);
    let timing = HSyncedTiming::new(&world, OUTPUT_RGB, params.readout_ns, Transport::default(), 32, 0, stream)
        .map_err(|e| bad(e.to_string()))?;
    // 3 cm right of the rig's origin.
    let local_t_sensor = Pose::new(Vector3::new(0.03, 0.0, 0.0), UnitQuaternion::identity());
    Ok(SimDriver::boxed(args.id, world, stream, timing, SimRgb { params, camera, local_t_sensor }))
}

impl SimDevice for SimRgb {
    const NAME: &'static str = ENTRY.name;
    type Timing = HSyncedTiming;

    fn describe(&self, id: u32, method: StampMethod) -> SensorInfo {
        SensorInfo {
            id,
            name: self.params.name.clone(),
            kind: SensorKind::Image,
            sync: method.sync_kind(),
            latency_ns: self.params.readout_ns,
            local_t_sensor: self.local_t_sensor,
            model: SensorModel::Camera(self.camera),
        }
    }

    fn nominal_hz(&self, timing: &HSyncedTiming) -> f64 {
        timing.rate_hz()
    }

    fn max_entry_bytes(&self) -> usize {
        64 + 16 + 3 * (self.params.width * self.params.height) as usize
    }

    fn encode(&self, world: &SimWorld, acq: Stamp, rng: &mut SmallRng, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let pose = world.rig_pose(acq) * self.local_t_sensor;
        let (w, h) = (self.params.width, self.params.height);
        let (scene, cam, noise) = (&world.scene, &self.camera, self.params.noise_dn);
        Ok(encode_image_with(meta, w, h, w * 3, PixelFormat::Rgb8, out, |px| {
            render_rgb(scene, &pose, cam, noise, rng, px)
        })?)
    }
}
