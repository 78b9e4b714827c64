//! `sim_rgb`: a simulated RGB camera (h-synced).
//!
//! A `320 x 240` colour camera triggered by bridge output [`OUTPUT_RGB`] (10 Hz in the default
//! world), read out 8 ms later and sent over the default link; stamped by trigger counter.
//! Pixels are the surfaces' colours with Lambertian shading from a light at the camera and a
//! little sensor noise.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{encode_image_with, Meta};
use syncscan_core::{CameraModel, PixelFormat, Pose, SensorInfo, SensorKind, SensorModel, Stamp};
use syncscan_sync::Transport;

use crate::bridge::driver::{non_negative, positive, Driver, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing};
use crate::sim::render::render_rgb;
use crate::sim::world::OUTPUT_RGB;
use crate::sim::{event_rng, stream_id, HSyncedTiming, SimClock, SimWorld};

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
    id: u32,
    params: Params,
    world: Arc<SimWorld>,
    camera: CameraModel,
    local_t_sensor: Pose,
    timing: HSyncedTiming,
    pending: Option<(Stamp, u64)>,
    frames: u64,
    stream: u64,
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
    Ok(Box::new(SimRgb { id: args.id, params, world, camera, local_t_sensor, timing, pending: None, frames: 0, stream }))
}

impl Driver for SimRgb {
    fn describe(&self) -> SensorInfo {
        SensorInfo {
            id: self.id,
            name: self.params.name.clone(),
            kind: SensorKind::Image,
            sync: StampMethod::HSynced.sync_kind(),
            latency_ns: self.params.readout_ns,
            local_t_sensor: self.local_t_sensor,
            model: SensorModel::Camera(self.camera),
        }
    }

    fn timing(&self) -> Timing {
        Timing { nominal_hz: self.timing.rate_hz(), method: StampMethod::HSynced }
    }

    fn max_entry_bytes(&self) -> usize {
        64 + 16 + 3 * (self.params.width * self.params.height) as usize
    }

    fn open(&mut self, _clock: &mut SimClock) -> Result<(), DriverError> {
        Ok(())
    }

    fn read(&mut self, clock: &mut SimClock) -> Result<Option<Reading>, DriverError> {
        let r = self.timing.next(clock);
        self.pending = Some((r.truth.unwrap_or(r.arrival), self.frames));
        self.frames += 1;
        Ok(Some(r))
    }

    fn stamp(&mut self, reading: &Reading) -> Option<Stamp> {
        self.timing.stamp(reading)
    }

    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let (acq, frame) = self.pending.take().ok_or_else(|| DriverError::NoReading(ENTRY.name.into()))?;
        let pose = self.world.rig_pose(acq) * self.local_t_sensor;
        let mut rng = event_rng(self.world.seed, self.stream ^ 0xF00D, frame);
        let (w, h) = (self.params.width, self.params.height);
        let (scene, cam, noise) = (&self.world.scene, &self.camera, self.params.noise_dn);
        Ok(encode_image_with(meta, w, h, w * 3, PixelFormat::Rgb8, out, |px| {
            render_rgb(scene, &pose, cam, noise, &mut rng, px)
        })?)
    }
}
