//! `ouster`: an Ouster lidar (legacy and RNG19 dual-return profiles), one range image per
//! scan, live or replayed.
//!
//! Parameters: the source keys of [`crate::bridge::udp_driver`] (`{"bind": "0.0.0.0:7502"}`
//! live), plus `metadata` (required: the sensor's metadata JSON), `name`, `rate_hz` (nominal,
//! 10), `latency_ns` (column timestamp to arrival floor) and `partial_scans` (publish scans
//! with missing columns, default false: only complete scans are published, the others are
//! counted in [`Driver::rejected`](crate::bridge::Driver::rejected) and logged).
//!
//! Each scan is the first return as a `beams x columns` range image in metres, staggered (row =
//! beam, column = measurement id), NaN where there is no return, with the sensor's
//! `RangeModel::RayTable` from the beam intrinsics in the stream's `SensorInfo`. A scan is
//! published as soon as its last column arrives (not when the next frame starts).
//!
//! Stamping (unsynced, with a clock): every lidar packet's last column timestamp (the sensor's
//! ns clock) and its arrival feed a [`ClockStamper`] (hull estimator); a scan is stamped at
//! the middle of its column timestamps, mapped by that estimator.

use std::collections::VecDeque;

use syncscan_core::wire::{encode_range_image_with, Meta};
use syncscan_core::{Pose, RangeModel, SensorInfo, Stamp};
use syncscan_sync::{ClockEstimator, ClockStamper, HullEstimator};

use crate::bridge::driver::{positive, range_entry_bytes, range_sensor_info, DeviceTime, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing};
use crate::bridge::udp_driver::{split_params, DatagramDevice, UdpDriver};
use crate::decode::capture::Datagram;
use crate::decode::ouster::{OusterError, OusterMeta, Packet, Scan, ScanBatcher};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "ouster",
    summary: "Ouster lidar (live UDP or capture, with its metadata JSON): range images per scan with a RayTable",
    create,
};

/// Device parameters (`metadata` is required).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Path of the sensor's metadata JSON.
    pub metadata: String,
    /// Nominal scan rate, Hz.
    pub rate_hz: f64,
    /// Latency floor from a column's timestamp to the packet's arrival, ns.
    pub latency_ns: i64,
    /// Whether scans with missing columns are published.
    pub partial_scans: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "ouster".into(),
            metadata: String::new(),
            rate_hz: 10.0,
            latency_ns: 0,
            partial_scans: false,
        }
    }
}

struct Ouster {
    id: u32,
    params: Params,
    batcher: ScanBatcher,
    model: RangeModel,
    stamper: ClockStamper<HullEstimator>,
    /// Frame id of the scan in progress and which of its columns arrived.
    frame: Option<u16>,
    seen: Vec<bool>,
    seen_count: usize,
    /// Arrival of the last lidar packet.
    last_arrival: Stamp,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    let (source, params): (_, Params) = split_params(args, ENTRY.name)?;
    let bad = |detail: String| DriverError::Config {
        driver: ENTRY.name.into(),
        detail,
    };
    if params.metadata.is_empty() {
        return Err(bad("needs `metadata`: the path of the sensor's metadata JSON".into()));
    }
    if !positive(params.rate_hz) || params.latency_ns < 0 {
        return Err(bad("rate_hz must be positive and latency_ns >= 0".into()));
    }
    let text = std::fs::read_to_string(&params.metadata).map_err(|e| DriverError::Io {
        driver: ENTRY.name.into(),
        source: std::io::Error::new(e.kind(), format!("reading metadata {}: {e}", params.metadata)),
    })?;
    let meta = OusterMeta::from_json(&text).map_err(|e| bad(format!("metadata {}: {e}", params.metadata)))?;
    let model = meta.range_model();
    let columns = meta.columns_per_frame;
    let device = Ouster {
        id: args.id,
        stamper: ClockStamper::new(HullEstimator::default(), params.latency_ns),
        params,
        batcher: ScanBatcher::new(meta),
        model,
        frame: None,
        seen: vec![false; columns],
        seen_count: 0,
        last_arrival: Stamp(0),
    };
    UdpDriver::boxed(ENTRY.name, &source, device)
}

impl Ouster {
    fn emit(&mut self, scan: Scan, arrival: Stamp, out: &mut VecDeque<(Reading, Scan)>) -> Result<(), OusterRejected> {
        if !scan.complete() && !self.params.partial_scans {
            return Err(OusterRejected::PartialScan {
                frame_id: scan.frame_id,
                received: scan.columns_received,
                columns: scan.columns,
            });
        }
        let (lo, hi) = scan
            .timestamp
            .iter()
            .filter(|&&t| t != 0)
            .fold((u64::MAX, 0), |(lo, hi), &t| (lo.min(t), hi.max(t)));
        let mid = if lo <= hi { lo + (hi - lo) / 2 } else { 0 };
        let reading = Reading {
            arrival,
            device_time: DeviceTime::Ticks(mid),
            truth: None,
        };
        out.push_back((reading, scan));
        Ok(())
    }
}

/// Why the Ouster device rejected a datagram.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OusterRejected {
    /// It is not a lidar packet of the sensor's metadata.
    #[error(transparent)]
    Packet(#[from] OusterError),
    /// It completed a scan with missing columns, and partial scans are not published.
    #[error("scan of frame {frame_id} has {received} of {columns} columns (set partial_scans to publish such scans)")]
    PartialScan {
        /// The scan's frame id.
        frame_id: u16,
        /// Columns received.
        received: usize,
        /// Columns of a whole scan.
        columns: usize,
    },
}

impl DatagramDevice for Ouster {
    type Error = OusterRejected;
    type Item = Scan;

    fn describe(&self) -> SensorInfo {
        let m = self.batcher.meta();
        let (nu, nv) = (m.pixels_per_column as u32, m.columns_per_frame as u32);
        let method = StampMethod::UnsyncedClock;
        range_sensor_info(self.id, &self.params.name, method, self.params.latency_ns, Pose::identity(), nu, nv, &self.model)
    }

    fn timing(&self) -> Timing {
        Timing {
            nominal_hz: self.params.rate_hz,
            method: StampMethod::UnsyncedClock,
        }
    }

    fn max_entry_bytes(&self) -> usize {
        let m = self.batcher.meta();
        range_entry_bytes(m.pixels_per_column * m.columns_per_frame)
    }

    fn decode(&mut self, d: &Datagram, arrival: Stamp, out: &mut VecDeque<(Reading, Scan)>) -> Result<(), OusterRejected> {
        // In a capture, packets to other ports (the IMU's) are not lidar packets.
        if d.dst_port().is_some_and(|p| p != self.batcher.meta().udp_port_lidar) {
            return Ok(());
        }
        let (fid, last_ts, ids) = {
            let p = Packet::parse(&d.payload, self.batcher.meta())?;
            let cols: Vec<_> = (0..p.columns()).map(|c| p.column(c)).filter(|c| c.valid()).collect();
            let last_ts = cols.iter().map(|c| c.timestamp).max();
            (p.frame_id(), last_ts, cols.iter().map(|c| usize::from(c.measurement_id)).collect::<Vec<_>>())
        };
        self.last_arrival = arrival;
        if let Some(ts) = last_ts.and_then(|t| i64::try_from(t).ok()) {
            self.stamper.stamp_ns(ts, arrival);
        }
        let mut result = Ok(());
        if self.frame != Some(fid) {
            self.frame = Some(fid);
            self.seen.fill(false);
            self.seen_count = 0;
        }
        let done = self.batcher.push(&d.payload, None)?;
        if let Some(prev) = done {
            result = self.emit(prev, arrival, out);
        }
        for m in ids {
            if let Some(s) = self.seen.get_mut(m) {
                if !*s {
                    *s = true;
                    self.seen_count += 1;
                }
            }
        }
        if self.seen_count == self.seen.len() {
            if let Some(scan) = self.batcher.finish() {
                let r = self.emit(scan, arrival, out);
                result = result.and(r);
            }
            self.frame = None;
        }
        result
    }

    fn finish(&mut self, out: &mut VecDeque<(Reading, Scan)>) {
        if let Some(scan) = self.batcher.finish() {
            if let Err(why) = self.emit(scan, self.last_arrival, out) {
                tracing::warn!(driver = ENTRY.name, "at the end of the input: {why}");
            }
        }
    }

    fn stamp(&mut self, reading: &Reading, _scan: &Scan) -> Option<Stamp> {
        let DeviceTime::Ticks(mid) = reading.device_time else {
            return None;
        };
        let e = self.stamper.estimator().estimate(i64::try_from(mid).ok()?)?;
        Some(e.min(reading.arrival - self.params.latency_ns))
    }

    fn encode(&mut self, scan: &Scan, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        Ok(encode_range_image_with(
            meta,
            scan.beams as u32,
            scan.columns as u32,
            out,
            |cells| {
                for (c, &r) in cells.iter_mut().zip(&scan.range) {
                    if r != 0 {
                        *c = r as f32 * 1e-3;
                    }
                }
            },
        )?)
    }
}
