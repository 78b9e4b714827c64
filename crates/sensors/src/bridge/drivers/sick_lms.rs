//! `sick_lms`: a SICK LMS2xx laser scanner behind a serial-to-UDP bridge, one polar range
//! image per measured-values telegram, live or replayed.
//!
//! Parameters: the source keys of [`crate::bridge::udp_driver`], plus the scanner's
//! configuration, which the telegrams do not carry: `values` (per scan, default 361),
//! `angle_start_deg` (of the first value, default 0) and `resolution_deg` (default 0.5): the
//! LMS2xx's 180 degree field at 0.5 degree. Also `name`, `rate_hz` (nominal, 37.5: 75 Hz
//! mirror, interlaced half-degree scans) and `latency_ns` (acquisition to arrival floor; the
//! serial transfer of a 361-value telegram at 500 kBd alone takes about 15 ms).
//!
//! Telegrams may span datagrams (the decoder's framer resynchronizes on bad bytes). Each
//! measured-values reply (`0xB0`) becomes a `1 x values` range image in metres with the
//! `RangeModel::Polar` of the configured angles (sensor frame: angle 0 along x, towards y). A
//! value of 0 or at least 8183 (the LMS's codes for no echo, dazzling and other errors) is
//! NaN. A reply with another number of values, and any framing or CRC error, is a rejected
//! datagram; other telegrams (acknowledgements, status) are skipped.
//!
//! Stamping (unsynced, no clock): arrival minus latency, smoothed at the nominal rate
//! ([`ArrivalStamper`]).

use std::collections::VecDeque;

use syncscan_core::wire::{encode_range_image_with, Meta};
use syncscan_core::{Pose, RangeModel, SensorInfo, SensorKind, SensorModel, Stamp};
use syncscan_sync::{ArrivalStamper, Method};

use crate::bridge::driver::{positive, DeviceTime, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing};
use crate::bridge::udp_driver::{split_params, DatagramDevice, UdpDriver};
use crate::decode::capture::Datagram;
use crate::decode::sick::{self, CMD_MEASURED_VALUES};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sick_lms",
    summary: "SICK LMS2xx telegrams over UDP (live or capture): polar 1 x N range images",
    create,
};

/// The lowest raw 13-bit value that is an error code, not a distance.
pub const FIRST_ERROR_CODE: u16 = 8183;

/// Device parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Values per scan.
    pub values: u32,
    /// Angle of the first value, degrees.
    pub angle_start_deg: f64,
    /// Angle between values, degrees.
    pub resolution_deg: f64,
    /// Nominal scan rate, Hz.
    pub rate_hz: f64,
    /// Latency floor from acquisition to arrival, ns.
    pub latency_ns: i64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "sick_lms".into(),
            values: 361,
            angle_start_deg: 0.0,
            resolution_deg: 0.5,
            rate_hz: 37.5,
            latency_ns: 0,
        }
    }
}

struct SickLms {
    id: u32,
    params: Params,
    framer: sick::Framer,
    stamper: ArrivalStamper,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    let (source, params): (_, Params) = split_params(args, ENTRY.name)?;
    if params.values == 0
        || params.values as usize > sick::MAX_TELEGRAM / 2
        || !params.angle_start_deg.is_finite()
        || !positive(params.resolution_deg)
        || !positive(params.rate_hz)
        || params.latency_ns < 0
    {
        return Err(DriverError::Config {
            driver: ENTRY.name.into(),
            detail: format!(
                "values must be 1..={}, angle_start_deg finite, resolution_deg and rate_hz positive, latency_ns >= 0",
                sick::MAX_TELEGRAM / 2
            ),
        });
    }
    let device = SickLms {
        id: args.id,
        stamper: ArrivalStamper::new(params.latency_ns).with_nominal_rate(params.rate_hz, Method::Hull),
        params,
        framer: sick::Framer::new(),
    };
    UdpDriver::boxed(ENTRY.name, &source, device)
}

/// Why the SICK LMS device rejected a datagram.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SickRejected {
    /// A telegram in it is malformed.
    #[error(transparent)]
    Telegram(#[from] sick::SickError),
    /// Bytes of it lie outside any telegram.
    #[error("{0} bytes outside any SICK telegram")]
    OutsideTelegrams(usize),
    /// A measured values reply has another number of values than configured.
    #[error("measured values reply has {got} values, the driver is configured for {configured} (set `values`)")]
    ValueCount {
        /// Values in the reply.
        got: usize,
        /// The driver's `values`.
        configured: u32,
    },
}

impl DatagramDevice for SickLms {
    type Error = SickRejected;
    type Item = Vec<f32>;

    fn describe(&self) -> SensorInfo {
        SensorInfo {
            id: self.id,
            name: self.params.name.clone(),
            kind: SensorKind::Range,
            sync: StampMethod::UnsyncedArrival.sync_kind(),
            latency_ns: self.params.latency_ns,
            local_t_sensor: Pose::identity(),
            model: SensorModel::Range {
                nu: 1,
                nv: self.params.values,
                model: RangeModel::Polar {
                    angle0: self.params.angle_start_deg.to_radians(),
                    step: self.params.resolution_deg.to_radians(),
                },
            },
        }
    }

    fn timing(&self) -> Timing {
        Timing {
            nominal_hz: self.params.rate_hz,
            method: StampMethod::UnsyncedArrival,
        }
    }

    fn max_entry_bytes(&self) -> usize {
        64 + 8 + 4 * self.params.values as usize
    }

    fn decode(&mut self, d: &Datagram, arrival: Stamp, out: &mut VecDeque<(Reading, Vec<f32>)>) -> Result<(), SickRejected> {
        let skipped = self.framer.skipped();
        let mut first_err = None;
        let mut telegrams = Vec::new();
        for r in self.framer.push(&d.payload) {
            match r {
                Ok(t) => telegrams.push(t),
                Err(e) => {
                    first_err.get_or_insert(SickRejected::Telegram(e));
                }
            }
        }
        let dropped = self.framer.skipped() - skipped;
        if dropped > 0 && first_err.is_none() {
            first_err = Some(SickRejected::OutsideTelegrams(dropped));
        }
        for t in telegrams {
            if t.command != CMD_MEASURED_VALUES {
                continue;
            }
            let scan = match t.measured_values() {
                Ok(s) => s,
                Err(e) => {
                    first_err.get_or_insert(SickRejected::Telegram(e));
                    continue;
                }
            };
            if scan.raw.len() != self.params.values as usize {
                first_err.get_or_insert(SickRejected::ValueCount {
                    got: scan.raw.len(),
                    configured: self.params.values,
                });
                continue;
            }
            let ranges = scan
                .raw
                .iter()
                .zip(&scan.ranges_mm)
                .map(|(&raw, &mm)| {
                    let v = raw & 0x1fff;
                    if v == 0 || v >= FIRST_ERROR_CODE {
                        f32::NAN
                    } else {
                        mm as f32 * 1e-3
                    }
                })
                .collect();
            let reading = Reading {
                arrival,
                device_time: DeviceTime::None,
                truth: None,
            };
            out.push_back((reading, ranges));
        }
        first_err.map_or(Ok(()), Err)
    }

    fn stamp(&mut self, reading: &Reading, _ranges: &Vec<f32>) -> Option<Stamp> {
        Some(self.stamper.stamp(reading.arrival))
    }

    fn encode(&mut self, ranges: &Vec<f32>, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        Ok(encode_range_image_with(meta, 1, self.params.values, out, |cells| {
            cells.copy_from_slice(ranges)
        })?)
    }
}
