//! `velodyne` (alias `vlp16`): a Velodyne VLP-16, Puck LITE, Puck Hi-Res, VLP-32C or HDL-32E, one
//! range image per scan, live or replayed, with GPS-disciplined time from its position packets.
//!
//! Parameters: the source keys of [`crate::bridge::udp_driver`] (`{"bind": "0.0.0.0:2368"}`
//! live), plus
//! - `model`: `VLP16`, `PuckLITE`, `PuckHiRes`, `VLP32C` or `HDL32E`, overriding the packets'
//!   product byte (early VLP-16 firmware sends the HDL-32E code). Without it the model is that of
//!   the capture's first data packet, or live the VLP-16, and packets of another product are
//!   rejected;
//! - `position_bind`: live, a second UDP address for the position packets (`0.0.0.0:8308`);
//!   position packets arriving on the data socket, or in a capture, are read too;
//! - `columns` (azimuth bins per scan, default 1800: 0.2 degrees), `cut_angle_deg` (split scans
//!   at this azimuth instead of after each full turn), `name`, `rate_hz` (nominal, 10),
//!   `latency_ns` (packet time to arrival floor) and `stamping` (`device_clock_pps`, the
//!   default, or `unsynced_clock`).
//!
//! Each scan (the decoder's rule: [`crate::decode::velodyne`]) is binned into a `rings x
//! columns` image of ranges in metres (NaN = no return): row 0 is the highest laser (rings
//! from the top), column `j` the azimuths `[j, j + 1) * 360 / columns` degrees, after the
//! laser's azimuth offset; the last return of a bin wins, and in dual-return mode only the
//! strongest returns are used. The `RayTable` holds the bin centres in ROS axes (x forward, y
//! left, z up), so a cell's direction is off by at most half a bin.
//!
//! Stamping (`device_clock_pps`): every data packet's timestamp (microseconds past the hour) goes
//! through a [`PpsStamper`]: while the last position packet reported the PPS locked, the
//! timestamp is UTC and the stamp is that instant on the global clock (the hour from the host's
//! wall clock, or from the capture's clock in a replay); otherwise a hull clock estimator maps the
//! device clock, as `unsynced_clock` always does. A scan is stamped at the middle of its packets'
//! timestamps.

use std::collections::VecDeque;
use std::net::UdpSocket;

use syncscan_core::wire::{encode_range_image_with, Meta};
use syncscan_core::{Pose, RangeModel, RayTable, SensorInfo, Stamp};
use syncscan_sync::{ClockEstimator, HullEstimator, PpsStamp, PpsStamper};

use crate::bridge::driver::{positive, range_entry_bytes, range_sensor_info, DeviceTime, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing};
use crate::bridge::udp_driver::{split_params, DatagramDevice, SourceParams, UdpDriver};
use crate::decode::capture::{read_capture, CaptureError, Datagram};
use crate::decode::velodyne::{
    DataPacket, DecoderConfig, Event, Geometry, Model, PositionPacket, PpsStatus, ReturnKind, ReturnMode, VelodyneDecoder, VelodyneError,
    PACKET_SIZE, POSITION_PACKET_SIZE,
};

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "velodyne",
    summary: "Velodyne VLP-16 / Puck / VLP-32C / HDL-32E (live UDP or capture): rings x N range images per scan, GPS-disciplined time",
    create,
};

/// The same driver under its former name (stream name `vlp16` by default).
pub const VLP16_ALIAS: DriverEntry = DriverEntry {
    name: "vlp16",
    summary: "alias of `velodyne` (default stream name vlp16)",
    create: create_vlp16,
};

/// Device parameters (all optional).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// The model, overriding the packets' product byte.
    pub model: Option<String>,
    /// Live: the UDP address of the position packets.
    pub position_bind: Option<String>,
    /// Azimuth bins per scan.
    pub columns: u32,
    /// Split scans at this azimuth, degrees.
    pub cut_angle_deg: Option<f64>,
    /// Nominal scan rate, Hz.
    pub rate_hz: f64,
    /// Latency floor from a packet's timestamp to its arrival, ns.
    pub latency_ns: i64,
    /// `device_clock_pps` or `unsynced_clock`.
    pub stamping: StampMethod,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "velodyne".into(),
            model: None,
            position_bind: None,
            columns: 1800,
            cut_angle_deg: None,
            rate_hz: 10.0,
            latency_ns: 0,
            stamping: StampMethod::DeviceClockPps,
        }
    }
}

/// One scan binned: `rings x columns` distances (metres, NaN = none) and its stamps.
struct Revolution {
    cells: Vec<f32>,
    first: PpsStamp,
    last: PpsStamp,
}

struct Velodyne {
    id: u32,
    params: Params,
    geom: Geometry,
    model: RangeModel,
    decoder: VelodyneDecoder,
    stamper: PpsStamper<HullEstimator>,
    position: Option<UdpSocket>,
    current: Option<Revolution>,
    current_packets: usize,
    last_arrival: Stamp,
    events: Vec<Event>,
    pos_buf: Vec<u8>,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    create_named(args, ENTRY.name, "velodyne")
}

fn create_vlp16(args: &DriverArgs<'_>) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    create_named(args, VLP16_ALIAS.name, "vlp16")
}

/// The product byte of the first data packet of the capture `path`, if any.
fn capture_model(source: &SourceParams) -> Option<Model> {
    let bytes = std::fs::read(source.capture.as_ref()?).ok()?;
    let datagrams = match read_capture(&bytes) {
        Ok((d, _)) => d,
        Err(CaptureError::Damaged { datagrams, .. }) => datagrams,
        Err(_) => vec![Datagram::raw(bytes)],
    };
    datagrams
        .iter()
        .filter(|d| d.payload.len() >= PACKET_SIZE)
        .find_map(|d| DataPacket::parse(&d.payload).ok())
        .and_then(|p| Model::from_product_id(p.product_id()))
}

fn create_named(args: &DriverArgs<'_>, driver: &'static str, default_name: &str) -> Result<Box<dyn crate::bridge::Driver>, DriverError> {
    let (source, mut params): (_, Params) = split_params(args, driver)?;
    let bad = |detail: String| DriverError::Config {
        driver: driver.into(),
        detail,
    };
    if args.params.get("name").is_none() {
        params.name = default_name.into();
    }
    if params.columns == 0 || params.columns > 36_000 || !positive(params.rate_hz) || params.latency_ns < 0 {
        return Err(bad("columns must be 1..=36000, rate_hz positive and latency_ns >= 0".into()));
    }
    if !matches!(params.stamping, StampMethod::DeviceClockPps | StampMethod::UnsyncedClock) {
        return Err(bad(format!(
            "stamping must be device_clock_pps or unsynced_clock, not {}",
            params.stamping.name()
        )));
    }
    if params.cut_angle_deg.is_some_and(|a| !a.is_finite() || !(0.0..360.0).contains(&a)) {
        return Err(bad("cut_angle_deg must be in [0, 360)".into()));
    }
    let explicit = match &params.model {
        Some(m) => Some(Model::parse(m).ok_or_else(|| {
            bad(format!(
                "model {m:?} is none of {}",
                Model::ALL.map(Model::name).join(", ")
            ))
        })?),
        None => None,
    };
    let model = explicit.or_else(|| capture_model(&source)).unwrap_or(Model::Vlp16);
    let position = match &params.position_bind {
        Some(addr) => {
            if source.capture.is_some() {
                return Err(bad("`position_bind` only applies with `bind` (a capture holds its position packets)".into()));
            }
            let io = |e: std::io::Error| DriverError::Io {
                driver: driver.into(),
                source: std::io::Error::new(e.kind(), format!("binding the position socket {addr}: {e}")),
            };
            let s = UdpSocket::bind(addr).map_err(io)?;
            s.set_nonblocking(true).map_err(io)?;
            Some(s)
        }
        None => None,
    };
    let geom = Geometry::new(model);
    // Without an explicit model the decoder checks every packet's product byte against the
    // first; seed it with the expected model by decoding as that model only when explicit.
    let decoder = VelodyneDecoder::new(DecoderConfig {
        model: explicit,
        cut_angle_deg: params.cut_angle_deg,
    });
    let device = Velodyne {
        id: args.id,
        model: ray_table(&geom, params.columns),
        geom,
        decoder,
        stamper: PpsStamper::new(HullEstimator::default(), params.latency_ns),
        position,
        params,
        current: None,
        current_packets: 0,
        last_arrival: Stamp(0),
        events: Vec::new(),
        pos_buf: vec![0; 2048],
    };
    UdpDriver::boxed(driver, &source, device)
}

/// The image row of each laser id: rings from the top.
fn rows(geom: &Geometry) -> Vec<usize> {
    let n = geom.rings().len();
    geom.rings().iter().map(|&r| n - 1 - usize::from(r)).collect()
}

/// The rays of the bin centres (ROS axes: `x = cos(w) cos(a)`, `y = -cos(w) sin(a)`,
/// `z = sin(w)`, `a` clockwise from forward).
fn ray_table(geom: &Geometry, columns: u32) -> RangeModel {
    let n = columns as usize;
    let lasers = geom.rings().len();
    let row = rows(geom);
    let mut dirs = vec![[0f32; 3]; lasers * n];
    for (laser, &r) in row.iter().enumerate() {
        let w = f64::from(geom.model().elevations_deg()[laser]).to_radians();
        for j in 0..n {
            let a = ((j as f64 + 0.5) * 360.0 / n as f64).to_radians();
            dirs[r * n + j] = [(w.cos() * a.cos()) as f32, (-w.cos() * a.sin()) as f32, w.sin() as f32];
        }
    }
    RangeModel::RayTable(RayTable {
        origins: vec![[0.0; 3]; lasers * n],
        dirs,
        z_depth: false,
    })
}

fn now_utc_ns() -> i64 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    i64::try_from(now.as_nanos()).unwrap_or(i64::MAX)
}

impl Velodyne {
    fn lasers(&self) -> usize {
        self.geom.rings().len()
    }

    fn emit(&mut self, out: &mut VecDeque<(Reading, Revolution)>) {
        self.current_packets = 0;
        if let Some(rev) = self.current.take() {
            let mid = rev.first.device_ns + (rev.last.device_ns - rev.first.device_ns) / 2;
            let reading = Reading {
                arrival: self.last_arrival,
                device_time: DeviceTime::Ticks(mid.max(0) as u64),
                truth: None,
            };
            out.push_back((reading, rev));
        }
    }

    fn position(&mut self, p: &PositionPacket) {
        self.stamper.set_pps_locked(p.pps == PpsStatus::Locked);
    }

    /// Reads the position packets waiting on the position socket (bad ones are logged).
    fn drain_position_socket(&mut self) {
        let Some(sock) = &self.position else { return };
        let mut got = Vec::new();
        while let Ok(n) = sock.recv(&mut self.pos_buf) {
            got.push(PositionPacket::parse(&self.pos_buf[..n], None));
        }
        for p in got {
            match p {
                Ok(p) => self.position(&p),
                Err(e) => tracing::warn!(driver = ENTRY.name, "position packet rejected: {e}"),
            }
        }
    }

    fn bin(&mut self, p: &DataPacket<'_>, st: PpsStamp) {
        let n = self.params.columns as usize;
        let cells = self.lasers() * n;
        let rev = self.current.get_or_insert_with(|| Revolution {
            cells: vec![f32::NAN; cells],
            first: st,
            last: st,
        });
        rev.last = st;
        let row = rows(&self.geom);
        let offsets = self.geom.model().azimuth_offsets_deg();
        let dual = p.return_mode() == ReturnMode::Dual;
        let geom = &self.geom;
        p.for_each_return(geom, |r| {
            if dual && r.kind == ReturnKind::Last {
                return;
            }
            let l = usize::from(r.laser);
            let az = (f64::from(r.azimuth) / 100.0 - f64::from(offsets[l])).rem_euclid(360.0);
            let j = ((az / 360.0 * n as f64) as usize).min(n - 1);
            rev.cells[row[l] * n + j] = geom.range_m(r.distance);
        });
    }
}

/// Why the Velodyne device rejected a datagram.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VelodyneRejected {
    /// It is not a Velodyne data or position packet.
    #[error(transparent)]
    Packet(#[from] VelodyneError),
    /// It is a data packet of another model than the stream's.
    #[error("a {found} packet (product id {product_id:#04x}) in a {configured} stream: set `model` to decode it as {found}")]
    WrongModel {
        /// The packet's model.
        found: Model,
        /// The packet's product id.
        product_id: u8,
        /// The stream's model.
        configured: Model,
    },
}

impl DatagramDevice for Velodyne {
    type Error = VelodyneRejected;
    type Item = Revolution;

    fn describe(&self) -> SensorInfo {
        let (nu, nv) = (self.lasers() as u32, self.params.columns);
        range_sensor_info(self.id, &self.params.name, self.params.stamping, self.params.latency_ns, Pose::identity(), nu, nv, &self.model)
    }

    fn timing(&self) -> Timing {
        Timing {
            nominal_hz: self.params.rate_hz,
            method: self.params.stamping,
        }
    }

    fn max_entry_bytes(&self) -> usize {
        range_entry_bytes(self.lasers() * self.params.columns as usize)
    }

    fn decode(&mut self, d: &Datagram, arrival: Stamp, out: &mut VecDeque<(Reading, Revolution)>) -> Result<(), VelodyneRejected> {
        self.drain_position_socket();
        if d.payload.len() == POSITION_PACKET_SIZE {
            let p = PositionPacket::parse(&d.payload, d.capture_time_ns)?;
            self.position(&p);
            return Ok(());
        }
        let (p, model) = self.decoder.check(&d.payload)?;
        if model != self.geom.model() {
            return Err(VelodyneRejected::WrongModel {
                found: model,
                product_id: p.product_id(),
                configured: self.geom.model(),
            });
        }
        let host = d.capture_time_ns.unwrap_or_else(now_utc_ns);
        let st = self.stamper.stamp(p.timestamp_us(), arrival, host);
        let before = self.current_packets;
        self.events.clear();
        self.decoder.push(&d.payload, d.capture_time_ns, &mut self.events)?;
        let ended = self.events.iter().find_map(|e| match e {
            Event::Scan(s) => Some(s.packets),
            Event::Position(_) => None,
        });
        if ended == Some(before) {
            // A gap: the scan ended before this packet.
            self.emit(out);
        }
        self.last_arrival = arrival;
        self.bin(&p, st);
        self.current_packets += 1;
        if ended == Some(before + 1) {
            self.emit(out);
        }
        Ok(())
    }

    fn finish(&mut self, out: &mut VecDeque<(Reading, Revolution)>) {
        self.emit(out);
    }

    fn stamp(&mut self, reading: &Reading, rev: &Revolution) -> Option<Stamp> {
        if self.params.stamping == StampMethod::DeviceClockPps && rev.first.from_gps && rev.last.from_gps {
            return Some(Stamp(rev.first.stamp.0 + (rev.last.stamp.0 - rev.first.stamp.0) / 2));
        }
        let DeviceTime::Ticks(mid) = reading.device_time else {
            return None;
        };
        let e = self.stamper.fallback().estimator().estimate(i64::try_from(mid).ok()?)?;
        Some(e.min(reading.arrival - self.params.latency_ns))
    }

    fn encode(&mut self, rev: &Revolution, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        Ok(encode_range_image_with(
            meta,
            self.lasers() as u32,
            self.params.columns,
            out,
            |cells| cells.copy_from_slice(&rev.cells),
        )?)
    }
}
