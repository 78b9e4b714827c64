//! `sim_lrs`: a simulated laser range scanner (a rotating single beam; unsynced, no clock).
//!
//! One revolution per reading (20 Hz of the scanner's own crystal, 30 ppm off), of which
//! `cells` samples over the `fov_deg` in front are kept, as a `1 x N` polar scan in the sensor's
//! x-y plane ([`RangeModel::Polar`]); the scanner is mounted with that plane horizontal in the
//! rig, looking forward. The whole revolution is rendered at its middle instant (the beam turns
//! fast against the rig's motion), which is its acquisition stamp. It reports no time: the host
//! stamps by arrival minus the calibrated latency (half a revolution plus 1 ms of processing
//! plus the link floor), smoothed at the nominal rate.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use syncscan_core::wire::{encode_range_image_with, Meta};
use rand::rngs::SmallRng;
use syncscan_core::{Pose, RangeModel, SensorInfo, Stamp};
use syncscan_sync::{DeviceClock, Transport};

use crate::bridge::driver::{positive, range_entry_bytes, range_sensor_info, Driver, DriverArgs, DriverEntry, DriverError, StampMethod};
use crate::bridge::sim_driver::{SimDevice, SimDriver};
use crate::sim::render::render_polar;
use crate::sim::{stream_id, ArrivalTiming, RangeNoise, SimWorld};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sim_lrs",
    summary: "simulated laser range scanner: rotating beam, 1 x N polar scans stamped by arrival",
    create,
};

/// Parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Revolutions per second.
    pub rate_hz: f64,
    /// Samples kept per revolution.
    pub cells: u32,
    /// Field of view of the kept samples, degrees.
    pub fov_deg: f64,
    /// Noise model.
    pub noise: RangeNoise,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "lrs".into(),
            rate_hz: 20.0,
            cells: 360,
            fov_deg: 270.0,
            noise: RangeNoise {
                sigma0_m: 0.003,
                sigma_k: 0.001,
                exponent: 1.0,
                max_incidence_deg: 85.0,
                min_signal: 0.04,
                min_range_m: 0.05,
                max_range_m: 8.0,
                dropout_prob: 0.002,
            },
        }
    }
}

struct SimLrs {
    params: Params,
    model: RangeModel,
    local_t_sensor: Pose,
    latency_ns: i64,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    let bad = |detail: String| DriverError::Config { driver: ENTRY.name.into(), detail };
    if !positive(params.rate_hz) || params.rate_hz > 1000.0 || params.cells == 0 || params.cells > 100_000 || !positive(params.fov_deg) || params.fov_deg > 360.0 {
        return Err(bad("rate_hz must be in (0, 1000], cells 1..=100000, fov_deg in (0, 360]".into()));
    }
    params.noise.validate().map_err(|e| bad(e.to_string()))?;
    let world = args.world(ENTRY.name)?.clone();
    let fov = params.fov_deg.to_radians();
    let model = RangeModel::Polar { angle0: -fov / 2.0, step: fov / params.cells as f64 };
    // Sensor x -> rig z (forward), sensor y -> rig x, sensor z -> rig y: the scan plane is the
    // rig's x-z plane; 6 cm below the rig's origin.
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[Vector3::z(), Vector3::x(), Vector3::y()]));
    let local_t_sensor = Pose::new(Vector3::new(0.0, 0.06, 0.0), UnitQuaternion::from_rotation_matrix(&r));
    let latency_ns = (0.5e9 / params.rate_hz) as i64 + 1_000_000;
    let stream = stream_id(&params.name);
    let crystal = DeviceClock::new(12_345_678, 30.0);
    let timing = ArrivalTiming::new(&world, params.rate_hz, crystal, latency_ns, Transport::default(), stream);
    Ok(SimDriver::boxed(args.id, world, stream, timing, SimLrs { params, model, local_t_sensor, latency_ns }))
}

impl SimDevice for SimLrs {
    const NAME: &'static str = ENTRY.name;
    type Timing = ArrivalTiming;

    fn describe(&self, id: u32, method: StampMethod) -> SensorInfo {
        let latency_ns = self.latency_ns + Transport::default().floor_ns;
        range_sensor_info(id, &self.params.name, method, latency_ns, self.local_t_sensor, 1, self.params.cells, &self.model)
    }

    fn nominal_hz(&self, _timing: &ArrivalTiming) -> f64 {
        self.params.rate_hz
    }

    fn max_entry_bytes(&self) -> usize {
        range_entry_bytes(self.params.cells as usize)
    }

    fn encode(&self, world: &SimWorld, acq: Stamp, rng: &mut SmallRng, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let pose = world.rig_pose(acq) * self.local_t_sensor;
        let n = self.params.cells;
        let (scene, model, noise) = (&world.scene, &self.model, &self.params.noise);
        Ok(encode_range_image_with(meta, 1, n, out, |cells| render_polar(scene, &pose, model, 1, n, noise, rng, cells))?)
    }
}
