//! `vlp16`: a Velodyne VLP-16, one range image per revolution, live or replayed.
//!
//! Parameters: the source keys of [`crate::bridge::udp_driver`] (`{"bind": "0.0.0.0:2368"}`
//! live), plus `columns` (azimuth bins per revolution, default 1800: 0.2 degrees, the
//! firing step at 10 Hz), `name`, `rate_hz` (nominal, 10) and `latency_ns` (packet timestamp
//! to arrival floor).
//!
//! A stream needs one fixed model, but a revolution's firing azimuths differ from one
//! revolution to the next, so each revolution is binned into a `16 x columns` image: row =
//! laser id (the decoder's order, elevations `-15, 1, -13, ..., 15` degrees), column `j` = the
//! azimuths `[j, j + 1) * 360 / columns` degrees; a firing lands in the bin of its azimuth (the
//! last firing of a bin wins). The `RayTable` holds the bin centres, so a cell's direction is
//! off by at most half a bin (0.1 degree by default). A revolution is published when the
//! azimuth wraps, and at the end of a capture. In dual-return mode the two blocks of a pair
//! share their azimuths, so the later block of each pair fills the bins.
//!
//! Stamping (unsynced, with a clock): each packet's timestamp (microseconds past the hour,
//! unwrapped across hours) and its arrival feed a [`ClockStamper`] (hull estimator); a
//! revolution is stamped at the middle of its packets' timestamps.

use std::collections::VecDeque;

use syncscan_core::wire::{encode_range_image_with, Meta};
use syncscan_core::{Pose, RangeModel, RayTable, SensorInfo, Stamp};
use syncscan_sync::{ClockEstimator, ClockStamper, HullEstimator};

use crate::bridge::driver::{positive, range_entry_bytes, range_sensor_info, DeviceTime, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing};
use crate::bridge::udp_driver::{split_params, DatagramDevice, UdpDriver};
use crate::decode::capture::Datagram;
use crate::decode::vlp16::{Packet, DISTANCE_UNIT_M, LASERS, LASER_ELEVATION_DEG};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "vlp16",
    summary: "Velodyne VLP-16 (live UDP or capture): 16 x N range images per revolution, azimuth-binned",
    create,
};

/// Microseconds in the hour the VLP-16 timestamp wraps at.
const HOUR_US: i64 = 3_600_000_000;

/// Device parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Azimuth bins per revolution.
    pub columns: u32,
    /// Nominal revolution rate, Hz.
    pub rate_hz: f64,
    /// Latency floor from a packet's timestamp to its arrival, ns.
    pub latency_ns: i64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "vlp16".into(),
            columns: 1800,
            rate_hz: 10.0,
            latency_ns: 0,
        }
    }
}

/// One revolution: `16 x columns` distances (metres, NaN = none) and its device time span.
struct Revolution {
    cells: Vec<f32>,
    first_ns: i64,
    last_ns: i64,
    packets: usize,
}

struct Vlp16 {
    id: u32,
    params: Params,
    model: RangeModel,
    stamper: ClockStamper<HullEstimator>,
    current: Option<Revolution>,
    last_azimuth: Option<f64>,
    /// Hour unwrapping of the packet timestamps.
    hour_base_us: i64,
    last_us: Option<i64>,
    last_arrival: Stamp,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    let (source, params): (_, Params) = split_params(args, ENTRY.name)?;
    if params.columns == 0 || params.columns > 36_000 || !positive(params.rate_hz) || params.latency_ns < 0 {
        return Err(DriverError::Config {
            driver: ENTRY.name.into(),
            detail: "columns must be 1..=36000, rate_hz positive and latency_ns >= 0".into(),
        });
    }
    let device = Vlp16 {
        id: args.id,
        model: ray_table(params.columns),
        stamper: ClockStamper::new(HullEstimator::default(), params.latency_ns),
        params,
        current: None,
        last_azimuth: None,
        hour_base_us: 0,
        last_us: None,
        last_arrival: Stamp(0),
    };
    UdpDriver::boxed(ENTRY.name, &source, device)
}

/// The rays of the bin centres (Velodyne frame: `x = cos(w) sin(a)`, `y = cos(w) cos(a)`,
/// `z = sin(w)`, as the decoder's model).
fn ray_table(columns: u32) -> RangeModel {
    let n = columns as usize;
    let mut dirs = Vec::with_capacity(LASERS * n);
    for elev in LASER_ELEVATION_DEG {
        let (sw, cw) = elev.to_radians().sin_cos();
        for j in 0..n {
            let az = (j as f64 + 0.5) * 360.0 / n as f64;
            let (sa, ca) = az.to_radians().sin_cos();
            dirs.push([(cw * sa) as f32, (cw * ca) as f32, sw as f32]);
        }
    }
    RangeModel::RayTable(RayTable {
        origins: vec![[0.0; 3]; LASERS * n],
        dirs,
        z_depth: false,
    })
}

impl Vlp16 {
    fn emit(&mut self, out: &mut VecDeque<(Reading, Revolution)>) {
        if let Some(rev) = self.current.take() {
            let mid = rev.first_ns + (rev.last_ns - rev.first_ns) / 2;
            let reading = Reading {
                arrival: self.last_arrival,
                device_time: DeviceTime::Ticks(mid.max(0) as u64),
                truth: None,
            };
            out.push_back((reading, rev));
        }
    }

    /// The packet timestamp in ns, unwrapped across the hourly wrap.
    fn device_ns(&mut self, us: u32) -> i64 {
        let us = i64::from(us);
        if let Some(last) = self.last_us {
            if us + HOUR_US / 2 < last {
                self.hour_base_us += HOUR_US;
            }
        }
        self.last_us = Some(us);
        (self.hour_base_us + us) * 1_000
    }
}

impl DatagramDevice for Vlp16 {
    type Item = Revolution;

    fn describe(&self) -> SensorInfo {
        let (nu, nv) = (LASERS as u32, self.params.columns);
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
        range_entry_bytes(LASERS * self.params.columns as usize)
    }

    fn decode(&mut self, d: &Datagram, arrival: Stamp, out: &mut VecDeque<(Reading, Revolution)>) -> Result<(), String> {
        let p = Packet::parse(&d.payload).map_err(|e| e.to_string())?;
        let ns = self.device_ns(p.timestamp_us());
        self.stamper.stamp_ns(ns, arrival);
        let n = self.params.columns as usize;
        for (f, az) in p.firing_azimuths_deg().iter().enumerate() {
            let az = az.rem_euclid(360.0);
            // The azimuth wrapped (dropped by more than half a turn; smaller steps back are
            // jitter): the revolution is complete (this may be mid-packet).
            if self.last_azimuth.is_some_and(|last| az + 180.0 < last) {
                self.emit(out);
            }
            self.last_azimuth = Some(az);
            self.last_arrival = arrival;
            let rev = self.current.get_or_insert_with(|| Revolution {
                cells: vec![f32::NAN; LASERS * n],
                first_ns: ns,
                last_ns: ns,
                packets: 0,
            });
            if rev.last_ns != ns || rev.packets == 0 {
                rev.packets += 1;
            }
            rev.last_ns = ns;
            let j = ((az / 360.0 * n as f64) as usize).min(n - 1);
            let (block, half) = (f / 2, f % 2);
            for laser in 0..LASERS {
                let (dist, _) = p.channel(block, half * LASERS + laser);
                if dist != 0 {
                    rev.cells[laser * n + j] = (f64::from(dist) * DISTANCE_UNIT_M) as f32;
                }
            }
        }
        Ok(())
    }

    fn finish(&mut self, out: &mut VecDeque<(Reading, Revolution)>) {
        self.emit(out);
    }

    fn stamp(&mut self, reading: &Reading, _rev: &Revolution) -> Option<Stamp> {
        let DeviceTime::Ticks(mid) = reading.device_time else {
            return None;
        };
        let e = self.stamper.estimator().estimate(i64::try_from(mid).ok()?)?;
        Some(e.min(reading.arrival - self.params.latency_ns))
    }

    fn encode(&mut self, rev: &Revolution, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        Ok(encode_range_image_with(
            meta,
            LASERS as u32,
            self.params.columns,
            out,
            |cells| cells.copy_from_slice(&rev.cells),
        )?)
    }
}
