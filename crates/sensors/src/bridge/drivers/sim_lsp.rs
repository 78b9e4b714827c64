//! `sim_lsp`: a simulated laser stripe profiler (h-synced, `1 x N` profile, light-plane model).
//!
//! A camera on the rig sees a laser plane fanned from an emitter `baseline_m` below it; each
//! image column gives one distance along its light-plane ray ([`RangeModel::LightPlane`]).
//! Triggered by bridge output [`OUTPUT_LSP`] (50 Hz in the default world), read out 2 ms after
//! the trigger, sent over the default link; stamped by trigger counter (16 bits, wrapping).
//! Noise grows with the square of the distance (triangulation); cells drop out where the camera
//! or the laser is occluded, at grazing angles and on dark surfaces.

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{encode_range_image_with, Meta};
use rand::rngs::SmallRng;
use syncscan_core::{Pose, RangeModel, SensorInfo, Stamp};
use syncscan_sync::Transport;

use crate::bridge::driver::{positive, range_entry_bytes, range_sensor_info, Driver, DriverArgs, DriverEntry, DriverError, StampMethod};
use crate::bridge::sim_driver::{SimDevice, SimDriver};
use crate::sim::render::{render_light_plane, stripe_geometry};
use crate::sim::world::OUTPUT_LSP;
use crate::sim::{stream_id, HSyncedTiming, RangeNoise, SimWorld};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sim_lsp",
    summary: "simulated laser stripe profiler: h-synced 1 x N light-plane profiles",
    create,
};

/// Parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Profile length (camera columns).
    pub columns: u32,
    /// Camera focal length, pixels.
    pub fx: f64,
    /// Camera to laser emitter, metres.
    pub baseline_m: f64,
    /// Where the laser plane crosses the optical axis, metres.
    pub working_distance_m: f64,
    /// Trigger to reading leaving the device, ns.
    pub readout_ns: i64,
    /// Noise model.
    pub noise: RangeNoise,
}

impl Params {
    /// The profile's light-plane model and the laser emitter's position (sensor frame), from
    /// the camera's focal length, the column count (principal point in the middle), the
    /// baseline and the working distance.
    pub fn geometry(&self) -> (RangeModel, [f64; 3]) {
        stripe_geometry(self.fx, (self.columns as f64 - 1.0) / 2.0, self.baseline_m, self.working_distance_m)
    }
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "lsp".into(),
            columns: 256,
            fx: 240.0,
            baseline_m: 0.08,
            working_distance_m: 0.45,
            readout_ns: 2_000_000,
            noise: RangeNoise {
                sigma0_m: 0.0001,
                sigma_k: 0.0008,
                exponent: 2.0,
                max_incidence_deg: 80.0,
                min_signal: 0.06,
                min_range_m: 0.1,
                max_range_m: 1.2,
                dropout_prob: 0.002,
            },
        }
    }
}

struct SimLsp {
    params: Params,
    model: RangeModel,
    laser: [f64; 3],
    local_t_sensor: Pose,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    let bad = |detail: String| DriverError::Config { driver: ENTRY.name.into(), detail };
    if params.columns == 0 || params.columns > 8192 || !positive(params.fx) || !positive(params.baseline_m) || !positive(params.working_distance_m) {
        return Err(bad("columns must be 1..=8192 and fx, baseline_m, working_distance_m positive".into()));
    }
    params.noise.validate().map_err(|e| bad(e.to_string()))?;
    let world = args.world(ENTRY.name)?.clone();
    let (model, laser) = params.geometry();
    let stream = stream_id(&params.name);
    let timing = HSyncedTiming::new(&world, OUTPUT_LSP, params.readout_ns, Transport::default(), 16, 65_000, stream)
        .map_err(|e| bad(e.to_string()))?;
    // The profiler's camera sits 2 cm below the rig's origin, tilted 5 degrees down.
    let local_t_sensor = Pose::new(Vector3::new(0.0, 0.02, 0.0), UnitQuaternion::from_euler_angles(-0.087, 0.0, 0.0));
    Ok(SimDriver::boxed(args.id, world, stream, timing, SimLsp { params, model, laser, local_t_sensor }))
}

impl SimDevice for SimLsp {
    const NAME: &'static str = ENTRY.name;
    type Timing = HSyncedTiming;

    fn describe(&self, id: u32, method: StampMethod) -> SensorInfo {
        let p = &self.params;
        range_sensor_info(id, &p.name, method, p.readout_ns, self.local_t_sensor, 1, p.columns, &self.model)
    }

    fn nominal_hz(&self, timing: &HSyncedTiming) -> f64 {
        timing.rate_hz()
    }

    fn max_entry_bytes(&self) -> usize {
        range_entry_bytes(self.params.columns as usize)
    }

    fn encode(&self, world: &SimWorld, acq: Stamp, rng: &mut SmallRng, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let pose = world.rig_pose(acq) * self.local_t_sensor;
        let (scene, model, laser, noise, nv) = (&world.scene, &self.model, self.laser, &self.params.noise, self.params.columns);
        Ok(encode_range_image_with(meta, 1, nv, out, |cells| {
            render_light_plane(scene, &pose, model, nv, laser, noise, rng, cells)
        })?)
    }
}
