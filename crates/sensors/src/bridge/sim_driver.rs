//! What the simulated drivers share: [`SimDriver`] runs any [`SimDevice`] on its timing model
//! ([`SimTiming`]): read the next reading (remembering its true acquisition instant and its
//! frame number), stamp it with the model's host stamper, and encode it by rendering the world
//! at that instant with the frame's own deterministic randomness. Each `sim_*` driver file keeps
//! only what is specific to its device: parameters, description and rendering. A pose sensor
//! is a [`SimPose`] around its [`PoseSource`] (what it measures at an instant).

use std::sync::Arc;

use rand::rngs::SmallRng;
use syncscan_core::wire::{encode, Message, Meta, PoseMsg};
use syncscan_core::{SensorInfo, Stamp};

use super::driver::{pose_entry_bytes, pose_sensor_info, Driver, DriverError, Reading, StampMethod, Timing};
use crate::sim::{event_rng, SimTiming, SimWorld};
use syncscan_core::Clock;

/// The device-specific part of a simulated driver.
pub trait SimDevice: Send {
    /// The driver's registry name (named in errors).
    const NAME: &'static str;
    /// The timing model the device runs on.
    type Timing: SimTiming;

    /// The stream's description, for sensor `id` stamped by `method`.
    fn describe(&self, id: u32, method: StampMethod) -> SensorInfo;

    /// The nominal reading rate, Hz.
    fn nominal_hz(&self, timing: &Self::Timing) -> f64;

    /// The largest encoded entry, bytes.
    fn max_entry_bytes(&self) -> usize;

    /// Encodes the reading acquired at `acq` (the true instant) with `meta` into `out`, drawing
    /// its noise from `rng` (the frame's own stream); returns the bytes written.
    fn encode(
        &self,
        world: &SimWorld,
        acq: Stamp,
        rng: &mut SmallRng,
        meta: &Meta,
        out: &mut [u8],
    ) -> Result<usize, DriverError>;
}

/// A [`Driver`] made of a simulated device and its timing model.
pub struct SimDriver<D: SimDevice> {
    id: u32,
    world: Arc<SimWorld>,
    stream: u64,
    timing: D::Timing,
    device: D,
    pending: Option<(Stamp, u64)>,
    frames: u64,
}

impl<D: SimDevice + 'static> SimDriver<D> {
    /// The driver for sensor `id` in `world`, with randomness stream `stream` (the timing model
    /// uses `stream`, the rendering `stream ^ 0xF00D`).
    pub fn boxed(id: u32, world: Arc<SimWorld>, stream: u64, timing: D::Timing, device: D) -> Box<dyn Driver> {
        Box::new(SimDriver {
            id,
            world,
            stream,
            timing,
            device,
            pending: None,
            frames: 0,
        })
    }
}

impl<D: SimDevice> Driver for SimDriver<D> {
    fn describe(&self) -> SensorInfo {
        self.device.describe(self.id, D::Timing::METHOD)
    }

    fn timing(&self) -> Timing {
        Timing {
            nominal_hz: self.device.nominal_hz(&self.timing),
            method: D::Timing::METHOD,
        }
    }

    fn max_entry_bytes(&self) -> usize {
        self.device.max_entry_bytes()
    }

    fn open(&mut self, _clock: &mut Clock) -> Result<(), DriverError> {
        Ok(())
    }

    fn read(&mut self, clock: &mut Clock) -> Result<Option<Reading>, DriverError> {
        let r = self.timing.next(clock);
        self.pending = Some((r.truth.unwrap_or(r.arrival), self.frames));
        self.frames += 1;
        Ok(Some(r))
    }

    fn stamp(&mut self, reading: &Reading) -> Option<Stamp> {
        self.timing.stamp(reading)
    }

    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let (acq, frame) = self
            .pending
            .take()
            .ok_or_else(|| DriverError::NoReading(D::NAME.into()))?;
        let mut rng = event_rng(self.world.seed, self.stream ^ 0xF00D, frame);
        self.device.encode(&self.world, acq, &mut rng, meta, out)
    }
}

/// The device-specific part of a simulated pose sensor: the pose it measures at an instant.
pub trait PoseSource: Send {
    /// The driver's registry name.
    const NAME: &'static str;
    /// The timing model the sensor runs on.
    type Timing: SimTiming;

    /// The measured pose at `acq` (the true instant), its noise drawn from `rng`.
    fn measure(&self, world: &SimWorld, acq: Stamp, rng: &mut SmallRng) -> PoseMsg;
}

/// A simulated pose sensor: a pose stream named `name` at `rate_hz`, whose latency the bridge
/// compensates, measuring what `source` measures.
pub struct SimPose<S> {
    /// Stream name.
    pub name: String,
    /// Nominal rate, Hz.
    pub rate_hz: f64,
    /// Acquisition to the pose leaving the device, ns.
    pub latency_ns: i64,
    /// What it measures.
    pub source: S,
}

impl<S: PoseSource> SimDevice for SimPose<S> {
    const NAME: &'static str = S::NAME;
    type Timing = S::Timing;

    fn describe(&self, id: u32, method: StampMethod) -> SensorInfo {
        pose_sensor_info(id, &self.name, method, self.latency_ns)
    }

    fn nominal_hz(&self, _timing: &S::Timing) -> f64 {
        self.rate_hz
    }

    fn max_entry_bytes(&self) -> usize {
        pose_entry_bytes()
    }

    fn encode(
        &self,
        world: &SimWorld,
        acq: Stamp,
        rng: &mut SmallRng,
        meta: &Meta,
        out: &mut [u8],
    ) -> Result<usize, DriverError> {
        let msg = self.source.measure(world, acq, rng);
        Ok(encode(&Message::Pose(msg), meta, out)?)
    }
}
