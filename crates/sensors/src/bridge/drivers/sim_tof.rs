//! `sim_tof`: a simulated time-of-flight camera (unsynced, its own clock).
//!
//! A `176 x 144` camera (distance along each ray) free-running at 20 Hz of its own clock, which
//! is 7.25 s ahead of global time and 50 ppm fast. Each frame carries a 32-bit 10 MHz tick count
//! of its mid-exposure instant (it wraps every 7 minutes) and arrives 5 ms of readout later over
//! the default link; the host maps ticks to global time with the hull estimator. Noise grows
//! linearly with distance; weak returns (dark, steep) drop out.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{encode_range_image_with, Meta};
use syncscan_core::{Pose, RangeModel, SensorInfo, SensorKind, SensorModel, Stamp};
use syncscan_sync::{DeviceClock, Transport};

use crate::bridge::driver::{positive, Driver, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing};
use crate::sim::render::render_pinhole;
use crate::sim::{event_rng, stream_id, ClockTiming, RangeNoise, SimClock, SimWorld};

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
    id: u32,
    params: Params,
    world: Arc<SimWorld>,
    model: RangeModel,
    local_t_sensor: Pose,
    timing: ClockTiming,
    pending: Option<(Stamp, u64)>,
    frames: u64,
    stream: u64,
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
    Ok(Box::new(SimTof { id: args.id, params, world, model, local_t_sensor, timing, pending: None, frames: 0, stream }))
}

impl Driver for SimTof {
    fn describe(&self) -> SensorInfo {
        SensorInfo {
            id: self.id,
            name: self.params.name.clone(),
            kind: SensorKind::Range,
            sync: StampMethod::UnsyncedClock.sync_kind(),
            latency_ns: self.params.readout_ns,
            local_t_sensor: self.local_t_sensor,
            model: SensorModel::Range { nu: self.params.height, nv: self.params.width, model: self.model.clone() },
        }
    }

    fn timing(&self) -> Timing {
        Timing { nominal_hz: self.params.rate_hz, method: StampMethod::UnsyncedClock }
    }

    fn max_entry_bytes(&self) -> usize {
        64 + 8 + 4 * (self.params.width * self.params.height) as usize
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
        let (scene, model, noise) = (&self.world.scene, &self.model, &self.params.noise);
        Ok(encode_range_image_with(meta, h, w, out, |cells| {
            render_pinhole(scene, &pose, model, h, w, noise, &mut rng, cells)
        })?)
    }
}
