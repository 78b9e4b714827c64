//! `sick_cola`: a SICK laser scanner of today (LMS1xx, LMS5xx, TiM, LMS4000, MRS single layer)
//! speaking CoLa-B or CoLa-A over TCP, one `1 x N` polar range image per `LMDscandata` scan,
//! live or replayed.
//!
//! Parameters (all optional but one source):
//! - **Live**: `connect` (`host` or `host:port`; the port defaults to 2112 for CoLa-B, 2111 for
//!   CoLa-A), `cola` (`"b"`, default, or `"a"`), `rssi` (ask the scanner for the `RSSI1`
//!   channel too; default false), `login` (send `SetAccessMode`, default true),
//!   `connect_timeout_ms` (2000), `reply_timeout_ms` (3000), `stall_timeout_ms` (no byte for
//!   this long is a dead connection; 5000, as a scanner spinning up is silent for seconds),
//!   `reconnect_min_ms` / `reconnect_max_ms` (the backoff after a failure, doubling from 100
//!   to 5000).
//! - **Replay**: `capture` (a pcap / pcapng, whose TCP streams from port 2111 / 2112 or `port`
//!   are reassembled, or a file of the scanner's bytes) and `replay` (`timed`, default, or
//!   `fast`). A capture is paced by its capture times; a byte file, which has none, by the
//!   scanner's time of transmission of each scan.
//! - The image: `values`, `angle_start_deg`, `step_deg` (default: those of the first scan,
//!   read at creation: from the file, or live from a first connection), `name`, `rate_hz`
//!   (nominal, default 50), `latency_ns` (network latency floor, 0).
//!
//! The live session is the one SICK's drivers run: `sMN SetAccessMode 03 F4724744` (the
//! authorised client's password), `sWN LMDscandatacfg` (distance channel 1, RSSI on request,
//! no encoder, position, name, comment or time), `sMN LMCstartmeas`, `sMN Run`, `sEN LMDscandata
//! 1`, each waiting for its answer (an `sFA` error answer fails the session). A dropped,
//! refused or silent connection is closed and re-opened with the backoff, the session run
//! again; [`SickColaStats`] counts it all.
//!
//! Each scan's first `DIST` channel becomes the image: value × scale + offset (mm) in metres,
//! values below 16 (the listing's codes for no echo and dazzling) NaN, the angles from the
//! telegram (a scan whose channel has another count or angles than described is rejected).
//! The wire format's range image has no intensity channel, so RSSI is decoded and counted but
//! not published. A scan with the scan counter and time of the previous one (a repeat) is
//! counted as a duplicate and dropped; a jump of the scan counter counts the scans in between
//! as lost (also across reconnections).
//!
//! Stamping (unsynced, with a clock): the scanner's time of transmission (µs, 32 bits,
//! unwrapped) and the arrival feed a [`ClockStamper`] (hull estimator) whose estimate, minus
//! the scan's own transmission delay (transmission minus `time_since_startup_us`), is the
//! stamp of the scan's start.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use syncscan_core::wire::{encode_range_image_with, Meta};
use syncscan_core::{Pose, RangeModel, SensorInfo, Stamp};
use syncscan_sync::{ClockStamper, HullEstimator, TickRate, Unwrapper};

use crate::bridge::driver::{
    positive, range_entry_bytes, range_sensor_info, DeviceTime, Driver, DriverArgs, DriverEntry, DriverError, Reading,
    StampMethod, Timing,
};
use crate::bridge::udp_driver::{ReplayMode, WarnLimiter};
use crate::decode::capture::{is_capture, read_tcp_streams};
use crate::decode::sick_cola::{frame, ColaDecoder, Encoding, Event, ScanData};
use syncscan_core::Clock;

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "sick_cola",
    summary: "SICK CoLa-A / CoLa-B scanners over TCP (live session or capture): polar 1 x N range images",
    create,
};

/// Distance values below this are the listing's codes (no echo, dazzled), not distances.
pub const FIRST_VALID_DISTANCE: u16 = 16;

/// Which CoLa dialect the live session speaks.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, serde::Deserialize)]
pub enum Cola {
    /// CoLa-A (ASCII), port 2111.
    #[serde(rename = "a")]
    A,
    /// CoLa-B (binary), port 2112.
    #[default]
    #[serde(rename = "b")]
    B,
}

impl Cola {
    fn encoding(self) -> Encoding {
        match self {
            Cola::A => Encoding::ColaA,
            Cola::B => Encoding::ColaB,
        }
    }

    fn default_port(self) -> u16 {
        match self {
            Cola::A => 2111,
            Cola::B => 2112,
        }
    }
}

/// The driver's parameters (see the module docs).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name.
    pub name: String,
    /// Live: the scanner, `host` or `host:port`.
    pub connect: Option<String>,
    /// Live: CoLa-B (`"b"`) or CoLa-A (`"a"`).
    pub cola: Cola,
    /// Live: also request the RSSI1 channel.
    pub rssi: bool,
    /// Live: log in as authorised client first.
    pub login: bool,
    /// Live: TCP connect timeout, ms.
    pub connect_timeout_ms: u64,
    /// Live: how long to wait for each answer of the session, ms.
    pub reply_timeout_ms: u64,
    /// Live: a connection silent this long is closed and re-opened, ms.
    pub stall_timeout_ms: u64,
    /// Live: first reconnection delay, ms (doubles up to `reconnect_max_ms`).
    pub reconnect_min_ms: u64,
    /// Live: longest reconnection delay, ms.
    pub reconnect_max_ms: u64,
    /// Replay: a pcap / pcapng capture or a file of the scanner's bytes.
    pub capture: Option<String>,
    /// Replay: `timed` or `fast`.
    pub replay: ReplayMode,
    /// Replay of a capture: the scanner's TCP port (default: 2111 and 2112).
    pub port: Option<u16>,
    /// Values per scan (default: from the first scan).
    pub values: Option<u32>,
    /// Angle of the first value, degrees (default: from the first scan).
    pub angle_start_deg: Option<f64>,
    /// Angle between values, degrees (default: from the first scan).
    pub step_deg: Option<f64>,
    /// Nominal scan rate, Hz.
    pub rate_hz: f64,
    /// Latency floor of the network path, ns.
    pub latency_ns: i64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "sick_cola".into(),
            connect: None,
            cola: Cola::B,
            rssi: false,
            login: true,
            connect_timeout_ms: 2000,
            reply_timeout_ms: 3000,
            stall_timeout_ms: 5000,
            reconnect_min_ms: 100,
            reconnect_max_ms: 5000,
            capture: None,
            replay: ReplayMode::Timed,
            port: None,
            values: None,
            angle_start_deg: None,
            step_deg: None,
            rate_hz: 50.0,
            latency_ns: 0,
        }
    }
}

/// What the driver counted (see [`SickColaDriver::stats`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SickColaStats {
    /// Scans decoded (before duplicate and geometry checks).
    pub scans: u64,
    /// Scans queued for publishing.
    pub queued: u64,
    /// Repeated scans dropped.
    pub duplicates: u64,
    /// Scans missing by the scan counter.
    pub lost: u64,
    /// Scans carrying an RSSI channel (not published: see the module docs).
    pub with_rssi: u64,
    /// Sessions started (connections that answered the whole session).
    pub sessions: u64,
    /// Connections lost after a session had started (closed, reset or silent).
    pub disconnects: u64,
    /// Connection or session attempts that failed.
    pub failed_attempts: u64,
    /// Other telegrams received (answers, events).
    pub other_telegrams: u64,
}

/// The image layout: the first distance channel's count and angles (1/10000 degree).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
struct Geometry {
    values: u32,
    start: i32,
    step: u16,
}

impl Geometry {
    fn of(scan: &ScanData) -> Option<Geometry> {
        let c = scan.channels.iter().find(|c| c.is_distance())?;
        Some(Geometry {
            values: c.values.len() as u32,
            start: c.start_angle,
            step: c.step,
        })
    }
}

/// One published scan until it is encoded.
struct Item {
    ranges: Vec<f32>,
    /// Scanner clock at the scan's start and at its transmission, µs.
    start_us: u32,
    transmit_us: u32,
}

enum Source {
    Live {
        addr: String,
        conn: Option<TcpStream>,
        backoff: Duration,
        next_attempt: Instant,
        last_byte: Instant,
    },
    Replay {
        chunks: Chunks,
        mode: ReplayMode,
        t0: Option<i64>,
        last: i64,
    },
}

/// The `sick_cola` driver. Built by the registry; public so tests and tools can read its
/// [`SickColaStats`].
pub struct SickColaDriver {
    id: u32,
    params: Params,
    geometry: Geometry,
    source: Source,
    decoder: ColaDecoder,
    stamper: ClockStamper<HullEstimator>,
    queue: VecDeque<(Reading, Item)>,
    pending: Option<Item>,
    last_scan: Option<(u16, u32)>,
    stats: SickColaStats,
    rejected: u64,
    warn: WarnLimiter,
    end: Option<Stamp>,
    stop: Option<Arc<AtomicBool>>,
    finished: bool,
    buf: Vec<u8>,
}

const POLL: Duration = Duration::from_millis(100);

fn config(detail: impl Into<String>) -> DriverError {
    DriverError::Config {
        driver: ENTRY.name.into(),
        detail: detail.into(),
    }
}

fn io(what: String, e: std::io::Error) -> DriverError {
    DriverError::Io {
        driver: ENTRY.name.into(),
        source: std::io::Error::new(e.kind(), format!("{what}: {e}")),
    }
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let params: Params = args.params(ENTRY.name)?;
    Ok(Box::new(SickColaDriver::new(args.id, params)?))
}

/// A replay's bytes in arrival order, each chunk with its capture time (ns), if known.
type Chunks = VecDeque<(Vec<u8>, Option<i64>)>;

/// The chunks of a replay: `(bytes, capture time ns)`.
fn replay_chunks(path: &str, port: Option<u16>) -> Result<Chunks, DriverError> {
    let bytes = std::fs::read(path).map_err(|e| io(format!("reading capture {path}"), e))?;
    if is_capture(&bytes) {
        let (streams, _) = read_tcp_streams(&bytes).map_err(|e| config(format!("capture {path}: {e}")))?;
        let ports: Vec<u16> = port.map_or(vec![2111, 2112], |p| vec![p]);
        let s = streams
            .into_iter()
            .find(|s| s.src.is_some_and(|a| ports.contains(&a.port())))
            .ok_or_else(|| config(format!("capture {path}: no TCP stream from port(s) {ports:?} (set `port`)")))?;
        let mut chunks = VecDeque::new();
        for (k, &(off, t)) in s.segments.iter().enumerate() {
            let end = s.segments.get(k + 1).map_or(s.data.len(), |&(o, _)| o);
            chunks.push_back((s.data[off..end].to_vec(), Some(t)));
        }
        return Ok(chunks);
    }
    // A byte file: one chunk per telegram, timed by the scans' time of transmission.
    let mut d = ColaDecoder::new();
    d.push(&bytes);
    d.end_of_stream();
    let mut chunks = VecDeque::new();
    let mut from = 0usize;
    let mut first: Option<u32> = None;
    let mut unwrapped = 0i64;
    let mut prev: Option<u32> = None;
    while let Some(r) = d.next_event() {
        let time = match &r {
            Ok(Event::Scan { scan, .. }) => {
                let t = scan.time_of_transmission_us;
                first.get_or_insert(t);
                if let Some(p) = prev {
                    unwrapped += i64::from(t.wrapping_sub(p) as i32);
                }
                prev = Some(t);
                Some(unwrapped * 1000)
            }
            _ => None,
        };
        let to = d.framer().position() as usize;
        if to > from {
            chunks.push_back((bytes[from..to].to_vec(), time));
            from = to;
        }
    }
    if from < bytes.len() {
        chunks.push_back((bytes[from..].to_vec(), None));
    }
    Ok(chunks)
}

fn cola_payload(encoding: Encoding, ascii: &str, binary: &[u8]) -> Vec<u8> {
    match encoding {
        Encoding::ColaA => frame(encoding, ascii.as_bytes()),
        Encoding::ColaB => frame(encoding, binary),
    }
}

/// The session's commands: `(framed command, expected answer kind, answer name)`.
fn session(p: &Params) -> Vec<(Vec<u8>, &'static str, &'static str)> {
    let e = p.cola.encoding();
    let mut out = Vec::new();
    if p.login {
        let mut b = b"sMN SetAccessMode ".to_vec();
        b.extend_from_slice(&[0x03, 0xF4, 0x72, 0x47, 0x44]);
        out.push((
            cola_payload(e, "sMN SetAccessMode 03 F4724744", &b),
            "sAN",
            "SetAccessMode",
        ));
    }
    // Output channel 1, RSSI (16-bit), no unit, no encoder, position, name, comment or time,
    // every scan.
    let rssi = u8::from(p.rssi);
    let mut b = b"sWN LMDscandatacfg ".to_vec();
    b.extend_from_slice(&[0x01, 0x00, rssi, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01]);
    out.push((
        cola_payload(e, &format!("sWN LMDscandatacfg 01 00 {rssi} 1 0 00 00 0 0 0 0 +1"), &b),
        "sWA",
        "LMDscandatacfg",
    ));
    out.push((cola_payload(e, "sMN LMCstartmeas", b"sMN LMCstartmeas"), "sAN", "LMCstartmeas"));
    out.push((cola_payload(e, "sMN Run", b"sMN Run"), "sAN", "Run"));
    out.push((
        cola_payload(e, "sEN LMDscandata 1", b"sEN LMDscandata \x01"),
        "sEA",
        "LMDscandata",
    ));
    out
}

impl SickColaDriver {
    /// A driver for `params` with sensor id `id`: opens the capture, or for a live scanner
    /// without the image layout given connects once to read it from the first scan.
    pub fn new(id: u32, params: Params) -> Result<SickColaDriver, DriverError> {
        if !positive(params.rate_hz)
            || params.latency_ns < 0
            || params.reconnect_min_ms == 0
            || params.reconnect_max_ms < params.reconnect_min_ms
            || params.stall_timeout_ms == 0
            || params.reply_timeout_ms == 0
            || params.connect_timeout_ms == 0
            || params.values == Some(0)
            || params.angle_start_deg.is_some_and(|a| !a.is_finite())
            || params.step_deg.is_some_and(|a| !a.is_finite())
        {
            return Err(config(
                "rate_hz must be positive, latency_ns >= 0, the timeouts and reconnect_min_ms positive, \
                 reconnect_max_ms >= reconnect_min_ms, values positive and the angles finite",
            ));
        }
        let source = match (&params.connect, &params.capture) {
            (Some(_), Some(_)) => return Err(config("give either `connect` (live) or `capture` (replay), not both")),
            (None, None) => {
                return Err(config(
                    "needs `connect` (the scanner, host[:port]) or `capture` (a pcap / pcapng or a byte file)",
                ))
            }
            (Some(a), None) => {
                if params.port.is_some() {
                    return Err(config("`port` applies to captures; give the port in `connect`"));
                }
                let addr = if a.rsplit_once(':').is_some_and(|(_, p)| p.parse::<u16>().is_ok()) {
                    a.clone()
                } else {
                    format!("{a}:{}", params.cola.default_port())
                };
                Source::Live {
                    addr,
                    conn: None,
                    backoff: Duration::from_millis(params.reconnect_min_ms),
                    next_attempt: Instant::now(),
                    last_byte: Instant::now(),
                }
            }
            (None, Some(path)) => Source::Replay {
                chunks: replay_chunks(path, params.port)?,
                mode: params.replay,
                t0: None,
                last: 0,
            },
        };
        let stamper = ClockStamper::new(HullEstimator::default(), params.latency_ns).with_ticks(
            TickRate::hz(1_000_000).map_err(|e| config(e.to_string()))?,
            Some(Unwrapper::new(32).map_err(|e| config(e.to_string()))?),
        );
        let mut d = SickColaDriver {
            id,
            geometry: Geometry {
                values: 1,
                start: 0,
                step: 0,
            },
            source,
            decoder: ColaDecoder::new(),
            stamper,
            queue: VecDeque::new(),
            pending: None,
            last_scan: None,
            stats: SickColaStats::default(),
            rejected: 0,
            warn: WarnLimiter::new(Duration::from_secs(1)),
            end: None,
            stop: None,
            finished: false,
            buf: vec![0; 64 * 1024],
            params,
        };
        d.geometry = match (d.params.values, d.params.angle_start_deg, d.params.step_deg) {
            (Some(values), Some(a), Some(s)) => Geometry {
                values,
                start: (a * 10_000.0).round() as i32,
                step: (s * 10_000.0).round().clamp(0.0, f64::from(u16::MAX)) as u16,
            },
            (None, None, None) => {
                let g = d.probe_geometry()?;
                // What the probe received is not part of the run.
                d.queue.clear();
                d.last_scan = None;
                d.stats = SickColaStats::default();
                d.decoder.reset();
                g
            }
            _ => return Err(config("give all of `values`, `angle_start_deg` and `step_deg`, or none")),
        };
        Ok(d)
    }

    /// What the driver counted so far.
    pub fn stats(&self) -> &SickColaStats {
        &self.stats
    }

    /// The first scan's layout: from the replay's bytes, or live from a first session.
    fn probe_geometry(&mut self) -> Result<Geometry, DriverError> {
        let none = || config("no scan with a distance channel to take the image layout from; set `values`, `angle_start_deg` and `step_deg`");
        match &self.source {
            Source::Replay { chunks, .. } => {
                let mut d = ColaDecoder::new();
                for (c, _) in chunks {
                    d.push(c);
                    while let Some(r) = d.next_event() {
                        if let Ok(Event::Scan { scan, .. }) = r {
                            if let Some(g) = Geometry::of(scan) {
                                return Ok(g);
                            }
                        }
                    }
                }
                Err(none())
            }
            Source::Live { addr, .. } => {
                let addr = addr.clone();
                let mut conn = self.start_session(&addr)?;
                let deadline = Instant::now() + Duration::from_millis(self.params.reply_timeout_ms.max(2000));
                let mut d = ColaDecoder::new();
                while Instant::now() < deadline {
                    match conn.read(&mut self.buf) {
                        Ok(0) => break,
                        Ok(n) => d.push(&self.buf[..n]),
                        Err(e) if is_timeout(&e) => continue,
                        Err(e) => return Err(io(format!("reading from {addr}"), e)),
                    }
                    while let Some(r) = d.next_event() {
                        if let Ok(Event::Scan { scan, .. }) = r {
                            if let Some(g) = Geometry::of(scan) {
                                return Ok(g);
                            }
                        }
                    }
                }
                Err(none())
            }
        }
    }

    /// Connects to `addr` and runs the session; the connection is ready for the scan stream.
    /// Scans arriving during the session (a scanner already streaming) are decoded and queued.
    fn start_session(&mut self, addr: &str) -> Result<TcpStream, DriverError> {
        let timeout = Duration::from_millis(self.params.connect_timeout_ms);
        let mut last = std::io::Error::new(std::io::ErrorKind::InvalidInput, "no address");
        let mut conn = None;
        for a in addr.to_socket_addrs().map_err(|e| io(format!("resolving {addr}"), e))? {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(c) => {
                    conn = Some(c);
                    break;
                }
                Err(e) => last = e,
            }
        }
        let mut conn = conn.ok_or_else(|| io(format!("connecting to {addr}"), last))?;
        let _ = conn.set_nodelay(true);
        conn.set_read_timeout(Some(POLL))
            .map_err(|e| io("setting the read timeout".into(), e))?;
        self.decoder.reset();
        for (cmd, kind, name) in session(&self.params) {
            conn.write_all(&cmd)
                .map_err(|e| io(format!("sending {kind:?} {name} to {addr}"), e))?;
            let deadline = Instant::now() + Duration::from_millis(self.params.reply_timeout_ms);
            'answer: loop {
                if Instant::now() > deadline {
                    return Err(io(
                        addr.to_string(),
                        std::io::Error::new(
                            std::io::ErrorKind::TimedOut,
                            format!("no {kind} {name} answer within {} ms", self.params.reply_timeout_ms),
                        ),
                    ));
                }
                match conn.read(&mut self.buf) {
                    Ok(0) => {
                        return Err(io(
                            addr.to_string(),
                            std::io::Error::new(
                                std::io::ErrorKind::ConnectionAborted,
                                format!("closed while waiting for {kind} {name}"),
                            ),
                        ))
                    }
                    Ok(n) => {
                        let bytes = self.buf[..n].to_vec();
                        let answer = self.process(&bytes, None, Some((kind, name)));
                        match answer {
                            Some(Ok(())) => break 'answer,
                            Some(Err(code)) => {
                                return Err(io(
                                    addr.to_string(),
                                    std::io::Error::other(format!("the scanner refused {name}: sFA {code}")),
                                ))
                            }
                            None => {}
                        }
                    }
                    Err(e) if is_timeout(&e) => {}
                    Err(e) => return Err(io(format!("reading from {addr}"), e)),
                }
            }
        }
        Ok(conn)
    }

    fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed))
    }

    fn reject(&mut self, what: &str) {
        self.rejected += 1;
        self.warn.warn(ENTRY.name, self.rejected, what);
    }

    /// Decodes stream bytes, queueing the scans (stamped later; `arrival` `None` during the
    /// session, when the reading's arrival is taken from `clock_now`). With `answer`, returns
    /// whether that answer came (`Ok`), an error answer came (`Err` with its code), or neither.
    fn process(&mut self, bytes: &[u8], arrival: Option<Stamp>, answer: Option<(&str, &str)>) -> Option<Result<(), String>> {
        self.decoder.push(bytes);
        let mut result = None;
        let mut problems: Vec<String> = Vec::new();
        let arrival = arrival.unwrap_or(Stamp(0));
        while let Some(r) = self.decoder.next_event() {
            match r {
                Ok(Event::Scan { scan, .. }) => {
                    let s = &mut self.stats;
                    s.scans += 1;
                    if scan.channels.iter().any(|c| c.is_rssi()) {
                        s.with_rssi += 1;
                    }
                    let key = (scan.scan_counter, scan.time_since_startup_us);
                    if self.last_scan == Some(key) {
                        s.duplicates += 1;
                        continue;
                    }
                    if let Some((last, _)) = self.last_scan {
                        let gap = scan.scan_counter.wrapping_sub(last);
                        // A jump back or by more than half the counter is a restart, not loss.
                        if (2..0x8000).contains(&gap) {
                            s.lost += u64::from(gap - 1);
                        }
                    }
                    self.last_scan = Some(key);
                    let Some(c) = scan.channels.iter().find(|c| c.is_distance()) else {
                        problems.push("a scan without a distance channel (check LMDscandatacfg)".into());
                        continue;
                    };
                    let g = Geometry {
                        values: c.values.len() as u32,
                        start: c.start_angle,
                        step: c.step,
                    };
                    if g != self.geometry {
                        problems.push(format!(
                            "scan {} has {} values from {} deg in {} deg steps; the stream is {} values from {} deg in {} deg steps",
                            scan.scan_counter,
                            g.values,
                            f64::from(g.start) / 1e4,
                            f64::from(g.step) / 1e4,
                            self.geometry.values,
                            f64::from(self.geometry.start) / 1e4,
                            f64::from(self.geometry.step) / 1e4
                        ));
                        continue;
                    }
                    let (scale, offset) = (c.scale(), c.offset());
                    let ranges = c
                        .values
                        .iter()
                        .map(|&v| {
                            if v < FIRST_VALID_DISTANCE {
                                f32::NAN
                            } else {
                                (f32::from(v) * scale + offset) * 1e-3
                            }
                        })
                        .collect();
                    let reading = Reading {
                        arrival,
                        device_time: DeviceTime::Ticks(u64::from(scan.time_of_transmission_us)),
                        truth: None,
                    };
                    self.stats.queued += 1;
                    self.queue.push_back((
                        reading,
                        Item {
                            ranges,
                            start_us: scan.time_since_startup_us,
                            transmit_us: scan.time_of_transmission_us,
                        },
                    ));
                }
                Ok(Event::Telegram(t)) => {
                    self.stats.other_telegrams += 1;
                    if let Some((kind, name)) = answer {
                        if t.kind == kind && t.name == name {
                            result = Some(Ok(()));
                        } else if t.kind == "sFA" && result.is_none() {
                            let code: String = t
                                .name
                                .chars()
                                .chain(t.args.iter().map(|&b| b as char))
                                .filter(|c| c.is_ascii_graphic())
                                .take(16)
                                .collect();
                            result = Some(Err(if code.is_empty() {
                                format!("{:02x?}", &t.args[..t.args.len().min(4)])
                            } else {
                                code
                            }));
                        }
                    }
                }
                Err(e) => problems.push(e.to_string()),
            }
        }
        for p in problems {
            self.reject(&p);
        }
        result
    }

    /// The next chunk of live bytes (reconnecting as needed) or of the replay, and its arrival.
    fn next_bytes(&mut self, clock: &mut Clock) -> Result<Option<(Vec<u8>, Stamp)>, DriverError> {
        loop {
            if self.stopped() {
                return Ok(None);
            }
            if self.end.is_some_and(|end| clock.now() > end) && matches!(self.source, Source::Live { .. }) {
                return Ok(None);
            }
            match &mut self.source {
                Source::Live {
                    addr,
                    conn,
                    backoff,
                    next_attempt,
                    last_byte,
                } => {
                    let Some(c) = conn else {
                        let now = Instant::now();
                        if now < *next_attempt {
                            std::thread::sleep((*next_attempt - now).min(POLL));
                            continue;
                        }
                        let addr = addr.clone();
                        match self.start_session(&addr) {
                            Ok(c) => {
                                self.stats.sessions += 1;
                                if let Source::Live {
                                    conn,
                                    backoff,
                                    last_byte,
                                    ..
                                } = &mut self.source
                                {
                                    *conn = Some(c);
                                    *backoff = Duration::from_millis(self.params.reconnect_min_ms);
                                    *last_byte = Instant::now();
                                }
                                // Scans that came with the session's answers.
                                if !self.queue.is_empty() {
                                    let now = clock.now();
                                    for (r, _) in self.queue.iter_mut() {
                                        r.arrival = now;
                                    }
                                    return Ok(Some((Vec::new(), now)));
                                }
                            }
                            Err(e) => {
                                self.stats.failed_attempts += 1;
                                let total = self.stats.failed_attempts;
                                self.warn.warn(ENTRY.name, total, &format!("{e} (retrying)"));
                                let max = Duration::from_millis(self.params.reconnect_max_ms);
                                if let Source::Live {
                                    backoff, next_attempt, ..
                                } = &mut self.source
                                {
                                    *next_attempt = Instant::now() + *backoff;
                                    *backoff = (*backoff * 2).min(max);
                                }
                            }
                        }
                        continue;
                    };
                    let dropped = match c.read(&mut self.buf) {
                        Ok(0) => Some("the scanner closed the connection".to_string()),
                        Ok(n) => {
                            *last_byte = Instant::now();
                            return Ok(Some((self.buf[..n].to_vec(), clock.now())));
                        }
                        Err(e) if is_timeout(&e) => {
                            (last_byte.elapsed() > Duration::from_millis(self.params.stall_timeout_ms))
                                .then(|| format!("no data for {} ms", self.params.stall_timeout_ms))
                        }
                        Err(e) => Some(format!("reading: {e}")),
                    };
                    if let Some(why) = dropped {
                        *conn = None;
                        *next_attempt = Instant::now() + *backoff;
                        let what = format!("connection to {addr} lost: {why}; reconnecting");
                        self.stats.disconnects += 1;
                        self.decoder.reset();
                        let total = self.stats.disconnects;
                        self.warn.warn(ENTRY.name, total, &what);
                    }
                }
                Source::Replay {
                    chunks,
                    mode,
                    t0,
                    last,
                } => {
                    let Some((bytes, time)) = chunks.pop_front() else {
                        return Ok(None);
                    };
                    let rel = match time {
                        Some(t) => {
                            let t0 = *t0.get_or_insert(t);
                            t.saturating_sub(t0).max(*last)
                        }
                        None => *last,
                    };
                    *last = rel;
                    let arrival = match *mode {
                        ReplayMode::Fast => Stamp(rel),
                        ReplayMode::Timed => {
                            let target = Stamp(rel);
                            loop {
                                let now = clock.now();
                                if now >= target || self.stopped() {
                                    // The capture's time of arrival, however late this thread woke.
                                    break clock.wait_for_arrival(target);
                                }
                                clock.wait_until(Stamp(target.0.min(now.0.saturating_add(POLL.as_nanos() as i64))));
                            }
                        }
                    };
                    return Ok(Some((bytes, arrival)));
                }
            }
        }
    }
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
    )
}

impl Driver for SickColaDriver {
    fn describe(&self) -> SensorInfo {
        range_sensor_info(
            self.id,
            &self.params.name,
            StampMethod::UnsyncedClock,
            self.params.latency_ns,
            Pose::identity(),
            1,
            self.geometry.values,
            &RangeModel::Polar {
                angle0: (f64::from(self.geometry.start) / 1e4).to_radians(),
                step: (f64::from(self.geometry.step) / 1e4).to_radians(),
            },
        )
    }

    fn timing(&self) -> Timing {
        Timing {
            nominal_hz: self.params.rate_hz,
            method: StampMethod::UnsyncedClock,
        }
    }

    fn max_entry_bytes(&self) -> usize {
        range_entry_bytes(self.geometry.values as usize)
    }

    fn open(&mut self, _clock: &mut Clock) -> Result<(), DriverError> {
        Ok(())
    }

    fn read(&mut self, clock: &mut Clock) -> Result<Option<Reading>, DriverError> {
        loop {
            if let Some((reading, item)) = self.queue.pop_front() {
                self.pending = Some(item);
                return Ok(Some(reading));
            }
            if self.finished {
                return Ok(None);
            }
            match self.next_bytes(clock)? {
                Some((bytes, arrival)) => {
                    self.process(&bytes, Some(arrival), None);
                }
                None => {
                    self.decoder.end_of_stream();
                    let now = clock.now();
                    self.process(&[], Some(now), None);
                    self.finished = true;
                }
            }
        }
    }

    fn stamp(&mut self, reading: &Reading) -> Option<Stamp> {
        let item = self.pending.as_ref()?;
        let sent = self.stamper.stamp_ticks(u64::from(item.transmit_us), reading.arrival);
        let delay_us = i64::from(item.transmit_us.wrapping_sub(item.start_us) as i32);
        Some(sent - delay_us * 1000)
    }

    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let item = self
            .pending
            .take()
            .ok_or_else(|| DriverError::NoReading(ENTRY.name.to_string()))?;
        Ok(encode_range_image_with(meta, 1, self.geometry.values, out, |cells| {
            cells.copy_from_slice(&item.ranges)
        })?)
    }

    fn bound_run(&mut self, end: Stamp, stop: &Arc<AtomicBool>) {
        self.end = Some(end);
        self.stop = Some(stop.clone());
    }

    fn local_addr(&self) -> Option<SocketAddr> {
        match &self.source {
            Source::Live { conn: Some(c), .. } => c.peer_addr().ok(),
            _ => None,
        }
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }
}

impl Drop for SickColaDriver {
    fn drop(&mut self) {
        if self.stats.sessions > 0 || self.stats.scans > 0 {
            tracing::info!(driver = ENTRY.name, stats = ?self.stats, rejected = self.rejected, "sick_cola counts");
        }
    }
}
