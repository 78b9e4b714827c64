//! `natnet`: an OptiTrack Motive server (NatNet 3+), one rigid body per stream, live or replayed.
//!
//! Parameters: the source keys of [`crate::bridge::udp_driver`] (live NatNet data is usually
//! `{"bind": "0.0.0.0:1511", "multicast": "239.255.42.99"}`), plus `rigid_body` (the streaming
//! id to publish; default: the first body of each frame), `name`, `rate_hz` (nominal, 120),
//! `latency_ns` (the network's latency floor, 0) and `clock_hz` (Motive's high-resolution
//! clock; by default taken from the server info the server sends on connect).
//!
//! A stream carries one body, so several bodies are several drivers (distinct `name`s). With
//! `multicast` the drivers bind with `SO_REUSEADDR` and may all listen on the same port.
//!
//! Stamping (unsynced, with a clock): each frame carries the server's camera mid-exposure and
//! transmit times in clock ticks. The transmit tick and the arrival feed a [`ClockStamper`]
//! (hull estimator), which maps it to global time; the stamp is that minus the frame's own
//! exposure-to-transmit latency. Until the clock rate is known the frame's software timestamp
//! (seconds) is the device clock instead, so its stamps carry Motive's processing latency.

use std::collections::VecDeque;

use syncscan_core::wire::{encode, Message, Meta, PoseMsg};
use syncscan_core::{SensorInfo, Stamp};
use syncscan_sync::{ClockStamper, HullEstimator};

use crate::bridge::driver::{
    non_negative, positive, DeviceTime, DriverArgs, DriverEntry, DriverError, Reading, Timing,
};
use crate::bridge::udp_driver::{pose_entry_bytes, split_params, ticks_to_ns, tracker_info, tracker_timing, DatagramDevice, UdpDriver};
use crate::decode::capture::Datagram;
use crate::decode::natnet::{self, NatNetDecoder};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "natnet",
    summary: "OptiTrack NatNet 3+ (live UDP or capture): one rigid body's poses, stamped by the server clock",
    create,
};

/// Device parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Streaming id of the rigid body to publish (`None`: the first body of each frame).
    pub rigid_body: Option<i32>,
    /// Nominal frame rate, Hz.
    pub rate_hz: f64,
    /// Latency floor of the network path, ns.
    pub latency_ns: i64,
    /// Motive's clock rate, ticks per second (`None`: from the server info).
    pub clock_hz: Option<u64>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "natnet".into(),
            rigid_body: None,
            rate_hz: 120.0,
            latency_ns: 0,
            clock_hz: None,
        }
    }
}

/// One body's pose of one frame and the frame's server times.
struct Item {
    pose: PoseMsg,
    timing: natnet::Timing,
}

struct NatNet {
    id: u32,
    params: Params,
    decoder: NatNetDecoder,
    clock_hz: Option<u64>,
    by_ticks: ClockStamper<HullEstimator>,
    by_software: ClockStamper<HullEstimator>,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    let (source, params): (_, Params) = split_params(args, ENTRY.name)?;
    if !positive(params.rate_hz) || !non_negative(params.latency_ns as f64) || params.clock_hz == Some(0) {
        return Err(DriverError::Config {
            driver: ENTRY.name.into(),
            detail: "rate_hz must be positive, latency_ns >= 0 and clock_hz (if given) positive".into(),
        });
    }
    let device = NatNet {
        id: args.id,
        clock_hz: params.clock_hz,
        by_ticks: ClockStamper::new(HullEstimator::default(), params.latency_ns),
        by_software: ClockStamper::new(HullEstimator::default(), params.latency_ns),
        params,
        decoder: NatNetDecoder::default(),
    };
    UdpDriver::boxed(ENTRY.name, &source, device)
}

impl DatagramDevice for NatNet {
    type Error = natnet::NatNetError;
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

    fn decode(&mut self, d: &Datagram, arrival: Stamp, out: &mut VecDeque<(Reading, Item)>) -> Result<(), natnet::NatNetError> {
        match self.decoder.decode(&d.payload)? {
            natnet::Message::ServerInfo(info) if self.params.clock_hz.is_none() && info.clock_frequency_hz > 0 => {
                self.clock_hz = Some(info.clock_frequency_hz);
            }
            natnet::Message::FrameOfData(frame) => {
                let body = match self.params.rigid_body {
                    Some(id) => frame.rigid_bodies.iter().find(|b| b.id == id),
                    None => frame.rigid_bodies.first(),
                };
                // A frame without the body (not yet defined, or a skeleton-only frame) is normal.
                if let Some(b) = body {
                    let s = b.to_pose_sample(Stamp(0));
                    let reading = Reading {
                        arrival,
                        device_time: DeviceTime::Ticks(frame.timing.transmit),
                        truth: None,
                    };
                    let pose = PoseMsg {
                        quality: s.quality,
                        world_t_local: s.world_t_local,
                    };
                    out.push_back((reading, Item { pose, timing: frame.timing }));
                }
            }
            // Model definitions, echo replies and the client's own requests carry no pose.
            _ => {}
        }
        Ok(())
    }

    fn stamp(&mut self, reading: &Reading, item: &Item) -> Option<Stamp> {
        let t = &item.timing;
        let exposure = self.clock_hz.and_then(|hz| {
            if t.transmit == 0 || t.camera_mid_exposure == 0 || t.transmit < t.camera_mid_exposure {
                return None;
            }
            Some((ticks_to_ns(t.transmit, hz)?, ticks_to_ns(t.transmit - t.camera_mid_exposure, hz)?))
        });
        match exposure {
            Some((transmit_ns, latency_ns)) => {
                let sent = self.by_ticks.stamp_ns(transmit_ns, reading.arrival);
                Some(sent - latency_ns)
            }
            None if t.timestamp_s.is_finite() && t.timestamp_s >= 0.0 => {
                Some(self.by_software.stamp_ns((t.timestamp_s * 1e9) as i64, reading.arrival))
            }
            None => Some(reading.arrival - self.params.latency_ns),
        }
    }

    fn encode(&mut self, item: &Item, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        Ok(encode(&Message::Pose(item.pose), meta, out)?)
    }
}
