//! `dtrack`: an ART DTrack2/3 tracker's ASCII output, one 6DOF body per stream, live or
//! replayed.
//!
//! Parameters: the source keys of [`crate::bridge::udp_driver`] (DTrack sends to the port set
//! in its output settings, e.g. `{"bind": "0.0.0.0:5000"}`), plus `body` (the 0-based `6d` id,
//! default 0), `name`, `rate_hz` (nominal, 60) and `latency_ns` (acquisition to arrival floor).
//!
//! Stamping (unsynced): a frame with a `ts` record (seconds since midnight, the tracker's
//! clock) is stamped by a [`ClockStamper`] (hull estimator; midnight's wrap restarts it); a
//! frame without one by arrival, smoothed at the nominal rate ([`ArrivalStamper`]). A body
//! DTrack lost is published with quality 0, so consumers see the loss.

use std::collections::VecDeque;

use syncscan_core::wire::{encode, Message, Meta, PoseMsg};
use syncscan_core::{SensorInfo, Stamp};
use syncscan_sync::{ArrivalStamper, ClockStamper, HullEstimator, Method};

use crate::bridge::driver::{positive, DeviceTime, DriverArgs, DriverEntry, DriverError, Reading, Timing};
use crate::bridge::udp_driver::{pose_entry_bytes, split_params, tracker_info, tracker_timing, DatagramDevice, UdpDriver};
use crate::decode::capture::Datagram;
use crate::decode::dtrack;

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "dtrack",
    summary: "ART DTrack2/3 ASCII (live UDP or capture): one 6d body's poses, stamped by its ts clock",
    create,
};

/// Device parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// The `6d` body id to publish (0-based, as DTrack sends it).
    pub body: u32,
    /// Nominal frame rate, Hz.
    pub rate_hz: f64,
    /// Latency floor from acquisition to arrival, ns.
    pub latency_ns: i64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "dtrack".into(),
            body: 0,
            rate_hz: 60.0,
            latency_ns: 0,
        }
    }
}

struct Dtrack {
    id: u32,
    params: Params,
    by_clock: ClockStamper<HullEstimator>,
    by_arrival: ArrivalStamper,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    let (source, params): (_, Params) = split_params(args, ENTRY.name)?;
    if !positive(params.rate_hz) || params.latency_ns < 0 {
        return Err(DriverError::Config {
            driver: ENTRY.name.into(),
            detail: "rate_hz must be positive and latency_ns >= 0".into(),
        });
    }
    let device = Dtrack {
        id: args.id,
        by_clock: ClockStamper::new(HullEstimator::default(), params.latency_ns),
        by_arrival: ArrivalStamper::new(params.latency_ns).with_nominal_rate(params.rate_hz, Method::Hull),
        params,
    };
    UdpDriver::boxed(ENTRY.name, &source, device)
}

/// The pose and the frame's `ts`, ns.
type Item = (PoseMsg, Option<i64>);

/// Why the DTrack device rejected a datagram.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DtrackRejected {
    /// It is not a DTrack ASCII frame.
    #[error(transparent)]
    Decode(#[from] dtrack::DtrackError),
    /// It holds neither a frame counter nor a body record.
    #[error("no DTrack records (`fr`, `6d`) in the datagram")]
    NoRecords,
}

impl DatagramDevice for Dtrack {
    type Error = DtrackRejected;
    type Item = Item;

    fn describe(&self) -> SensorInfo {
        tracker_info(self.id, &self.params.name, self.params.latency_ns)
    }

    fn timing(&self) -> Timing {
        tracker_timing(self.params.rate_hz)
    }

    fn max_entry_bytes(&self) -> usize {
        pose_entry_bytes()
    }

    fn decode(&mut self, d: &Datagram, arrival: Stamp, out: &mut VecDeque<(Reading, Item)>) -> Result<(), DtrackRejected> {
        let frame = dtrack::decode_frame(&d.payload)?;
        if frame.frame.is_none() && frame.bodies.is_empty() {
            return Err(DtrackRejected::NoRecords);
        }
        let Some(body) = frame.bodies.iter().find(|b| b.id == self.params.body) else {
            // The body is not in this frame's `6d` record (not calibrated or not sent).
            return Ok(());
        };
        let ts_ns = frame
            .timestamp_s
            .filter(|t| t.is_finite() && *t >= 0.0 && *t < 1e7)
            .map(|t| (t * 1e9).round() as i64);
        let s = body.to_pose_sample(Stamp(0));
        let reading = Reading {
            arrival,
            device_time: ts_ns.map_or(DeviceTime::None, |t| DeviceTime::Ticks(t as u64)),
            truth: None,
        };
        let pose = PoseMsg {
            quality: s.quality,
            world_t_local: s.world_t_local,
        };
        out.push_back((reading, (pose, ts_ns)));
        Ok(())
    }

    fn stamp(&mut self, reading: &Reading, item: &Item) -> Option<Stamp> {
        Some(match item.1 {
            Some(ts) => self.by_clock.stamp_ns(ts, reading.arrival),
            None => self.by_arrival.stamp(reading.arrival),
        })
    }

    fn encode(&mut self, item: &Item, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        Ok(encode(&Message::Pose(item.0), meta, out)?)
    }
}
