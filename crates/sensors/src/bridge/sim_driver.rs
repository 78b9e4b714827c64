//! What the simulated drivers share: [`SimDriver`] runs any [`SimDevice`] on its timing model
//! ([`SimTiming`]): read the next reading (remembering its true acquisition instant and its
//! frame number), stamp it with the model's host stamper, and encode it by rendering the world
//! at that instant with the frame's own deterministic randomness. Each `sim_*` driver file keeps
//! only what is specific to its device: parameters, description and rendering.

use std::sync::Arc;

use rand::rngs::SmallRng;
use syncscan_core::wire::Meta;
use syncscan_core::{SensorInfo, Stamp};

use super::driver::{Driver, DriverError, Reading, StampMethod, Timing};
use crate::sim::{event_rng, SimClock, SimTiming, SimWorld};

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
        let (acq, frame) = self
            .pending
            .take()
            .ok_or_else(|| DriverError::NoReading(D::NAME.into()))?;
        let mut rng = event_rng(self.world.seed, self.stream ^ 0xF00D, frame);
        self.device.encode(&self.world, acq, &mut rng, meta, out)
    }
}
