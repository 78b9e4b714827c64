//! What every real-device driver shares: a datagram source (a bound UDP socket, or a pcap /
//! pcapng capture replayed with its original timing or as fast as possible), a
//! [`DatagramDevice`] per protocol, and [`UdpDriver`], the [`Driver`] joining the two.
//!
//! A device file (`drivers/ouster.rs`, ...) implements only [`DatagramDevice`]: decode a
//! datagram that arrived at a global time into completed items (a scan, a pose), stamp them,
//! encode them. [`UdpDriver`] does the rest the same way for every device:
//! - **Source parameters** (`bind`, `multicast`, `interface`, `capture`, `replay`), split off
//!   the driver's JSON parameters by [`split_params`], so a configuration is one flat object:
//!   `{"bind": "0.0.0.0:7502", "metadata": "os1.json"}` or
//!   `{"capture": "scan.pcap", "replay": "fast", "metadata": "os1.json"}`.
//! - **Arrival times.** Live: the global clock when `recv` returned. Replay: the capture time
//!   relative to the first datagram (global time 0 is the first datagram), waited for on the
//!   run's clock (`"timed"`) or not at all (`"fast"`).
//! - **Bad input.** A datagram the device rejects is counted ([`Driver::rejected`]) and logged
//!   with `tracing::warn!` at most once per second (with the number suppressed); the driver
//!   goes on with the next datagram. Transient socket errors (ICMP port unreachable, EINTR) are
//!   logged the same way; only an unusable socket ends the stream with an error.
//! - **End of run.** Live sockets wait in 100 ms steps and return `Ok(None)` once the run's
//!   end or stop flag is reached ([`Driver::bound_run`]); a capture ends after its last
//!   datagram, when the device flushes what it still holds ([`DatagramDevice::finish`]).

use std::collections::VecDeque;
use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use syncscan_core::wire::Meta;
use syncscan_core::{SensorInfo, Stamp};

use super::driver::{Driver, DriverArgs, DriverError, Reading, Timing};
use crate::decode::capture::{is_capture, read_capture, CaptureError, Datagram};
use crate::decode::udp::MAX_DATAGRAM;
use syncscan_core::Clock;

/// How a capture is replayed.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplayMode {
    /// With the capture's inter-packet timing, on the run's clock.
    #[default]
    Timed,
    /// As fast as possible (arrival times are still the capture's).
    Fast,
}

/// Where a real driver's datagrams come from (the source keys of its parameters).
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SourceParams {
    /// Live: the UDP address to bind (`0.0.0.0:7502`; port 0 picks a free port).
    pub bind: Option<String>,
    /// Live: an IPv4 multicast group to join after binding (NatNet: `239.255.42.99`).
    pub multicast: Option<String>,
    /// Live: the interface address for the multicast group (default `0.0.0.0`).
    pub interface: Option<String>,
    /// Live: the socket's receive buffer, bytes (best effort: the kernel caps it at
    /// `net.core.rmem_max`); default 4 MiB, a second of Ouster data.
    pub recv_buffer_bytes: Option<usize>,
    /// Replay: a pcap / pcapng file (any other file is one raw datagram).
    pub capture: Option<String>,
    /// Replay: `timed` (default) or `fast`.
    pub replay: ReplayMode,
}

/// The keys [`split_params`] takes for the [`SourceParams`].
pub const SOURCE_KEYS: [&str; 6] = [
    "bind",
    "multicast",
    "interface",
    "recv_buffer_bytes",
    "capture",
    "replay",
];

/// Splits a real driver's parameters into the source's and the device's own (`T`). Both reject
/// unknown fields with an error naming the driver; `null` gives the defaults.
pub fn split_params<T: serde::de::DeserializeOwned + Default>(
    args: &DriverArgs<'_>,
    driver: &str,
) -> Result<(SourceParams, T), DriverError> {
    let bad = |detail: String| DriverError::Config {
        driver: driver.to_string(),
        detail,
    };
    let mut device = match args.params {
        serde_json::Value::Null => serde_json::Map::new(),
        serde_json::Value::Object(m) => m.clone(),
        other => return Err(bad(format!("parameters must be a JSON object, not {other}"))),
    };
    let mut source = serde_json::Map::new();
    for k in SOURCE_KEYS {
        if let Some(v) = device.remove(k) {
            source.insert(k.to_string(), v);
        }
    }
    let source: SourceParams = serde_json::from_value(source.into()).map_err(|e| bad(e.to_string()))?;
    let device: T = serde_json::from_value(device.into()).map_err(|e| bad(e.to_string()))?;
    Ok((source, device))
}

/// One real protocol: datagrams in, stamped and encoded items out. See the module docs.
pub trait DatagramDevice: Send {
    /// What a completed reading carries until it is encoded (a scan, a pose).
    type Item: Send;

    /// Why a datagram is rejected: the decoder's error, or what the device itself found wrong.
    type Error: std::error::Error + Send + Sync + 'static;

    /// The stream's sensor description.
    fn describe(&self) -> SensorInfo;

    /// The nominal rate and the stamping method.
    fn timing(&self) -> Timing;

    /// The largest encoded entry, bytes.
    fn max_entry_bytes(&self) -> usize;

    /// Decodes one datagram that arrived at global time `arrival`, appending every item it
    /// completed with its reading. An `Err` (what was wrong, for the log) rejects the datagram;
    /// items appended before the error are still published.
    fn decode(
        &mut self,
        datagram: &Datagram,
        arrival: Stamp,
        out: &mut VecDeque<(Reading, Self::Item)>,
    ) -> Result<(), Self::Error>;

    /// Appends what is still in progress at the end of a capture or run.
    fn finish(&mut self, out: &mut VecDeque<(Reading, Self::Item)>) {
        let _ = out;
    }

    /// The global acquisition stamp of an item, or `None` when it cannot be stamped.
    fn stamp(&mut self, reading: &Reading, item: &Self::Item) -> Option<Stamp>;

    /// Encodes an item with `meta` into `out`; returns the bytes written.
    fn encode(&mut self, item: &Self::Item, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError>;
}

/// Logs a repeated warning at most once per interval, counting what it suppressed.
#[derive(Debug)]
pub struct WarnLimiter {
    interval: Duration,
    last: Option<Instant>,
    suppressed: u64,
}

impl WarnLimiter {
    /// At most one warning per `interval`.
    pub fn new(interval: Duration) -> WarnLimiter {
        WarnLimiter {
            interval,
            last: None,
            suppressed: 0,
        }
    }

    /// Logs `what` for `driver` now, or counts it if a warning was logged less than an
    /// interval ago; returns whether it was logged.
    pub fn warn(&mut self, driver: &str, total: u64, what: &str) -> bool {
        let now = Instant::now();
        if self.last.is_some_and(|t| now.duration_since(t) < self.interval) {
            self.suppressed += 1;
            return false;
        }
        tracing::warn!(
            driver,
            rejected_total = total,
            suppressed_since_last = self.suppressed,
            "{what}"
        );
        self.last = Some(now);
        self.suppressed = 0;
        true
    }
}

/// A datagram source: a live socket or a capture.
#[derive(Debug)]
enum Source {
    Live {
        socket: UdpSocket,
        buf: Vec<u8>,
    },
    Replay {
        datagrams: VecDeque<Datagram>,
        mode: ReplayMode,
        t0: Option<i64>,
        last: i64,
    },
}

/// How long a live socket waits before checking the run's end and stop flag.
const POLL: Duration = Duration::from_millis(100);

/// Opens the source described by `p` (binding the socket or reading the whole capture).
fn open_source(p: &SourceParams, driver: &str) -> Result<Source, DriverError> {
    let bad = |detail: String| DriverError::Config {
        driver: driver.to_string(),
        detail,
    };
    let io = |what: String, e: std::io::Error| DriverError::Io {
        driver: driver.to_string(),
        source: std::io::Error::new(e.kind(), format!("{what}: {e}")),
    };
    match (&p.bind, &p.capture) {
        (Some(_), Some(_)) => Err(bad("give either `bind` (live) or `capture` (replay), not both".into())),
        (None, None) => Err(bad(
            "needs `bind` (a UDP address to listen on, e.g. 0.0.0.0:7502) or `capture` (a pcap / pcapng file)".into(),
        )),
        (Some(addr), None) => {
            let group = match &p.multicast {
                Some(g) => Some(
                    g.parse::<Ipv4Addr>()
                        .map_err(|e| bad(format!("multicast group {g:?}: {e}")))?,
                ),
                None if p.interface.is_some() => return Err(bad("`interface` only applies with `multicast`".into())),
                None => None,
            };
            // Several drivers (one per NatNet rigid body) may share a multicast port.
            let socket = bind_udp(addr, group.is_some(), p.recv_buffer_bytes.unwrap_or(4 << 20))
                .map_err(|e| io(format!("binding {addr}"), e))?;
            if let Some(g) = group {
                let iface: Ipv4Addr = match &p.interface {
                    Some(i) => i.parse().map_err(|e| bad(format!("interface {i:?}: {e}")))?,
                    None => Ipv4Addr::UNSPECIFIED,
                };
                socket
                    .join_multicast_v4(&g, &iface)
                    .map_err(|e| io(format!("joining multicast group {g} on {iface}"), e))?;
            }
            // Best effort: without it, datagrams are stamped when read.
            if let Err(e) = crate::decode::udp::enable_kernel_timestamps(&socket) {
                tracing::warn!(driver, error = %e, "no kernel receive timestamps: datagrams are stamped when read");
            }
            socket
                .set_read_timeout(Some(POLL))
                .map_err(|e| io("setting the socket's read timeout".into(), e))?;
            Ok(Source::Live {
                socket,
                buf: vec![0; MAX_DATAGRAM],
            })
        }
        (None, Some(path)) => {
            if p.multicast.is_some() || p.interface.is_some() || p.recv_buffer_bytes.is_some() {
                return Err(bad(
                    "`multicast`, `interface` and `recv_buffer_bytes` only apply with `bind`".into(),
                ));
            }
            let bytes = std::fs::read(path).map_err(|e| io(format!("reading capture {path}"), e))?;
            let datagrams = if is_capture(&bytes) {
                match read_capture(&bytes) {
                    Ok((d, _)) => d,
                    // A truncated capture still replays what was read before the damage.
                    Err(CaptureError::Damaged { datagrams, source, .. }) => {
                        tracing::warn!(
                            driver,
                            "capture {path} is damaged after {} datagrams: {source}",
                            datagrams.len()
                        );
                        datagrams
                    }
                    Err(e) => return Err(bad(format!("capture {path}: {e}"))),
                }
            } else {
                vec![Datagram::raw(bytes)]
            };
            Ok(Source::Replay {
                datagrams: datagrams.into(),
                mode: p.replay,
                t0: None,
                last: 0,
            })
        }
    }
}

/// Binds a UDP socket to the first address of `addr` that binds, with `SO_REUSEADDR` when
/// `reuse` and a receive buffer of `recv_buffer` bytes (best effort).
fn bind_udp(addr: &str, reuse: bool, recv_buffer: usize) -> std::io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let mut last = std::io::Error::new(std::io::ErrorKind::InvalidInput, "no address to bind");
    for a in addr.to_socket_addrs()? {
        let s = Socket::new(Domain::for_address(a), Type::DGRAM, Some(Protocol::UDP))?;
        if reuse {
            s.set_reuse_address(true)?;
        }
        // The kernel caps the size; a smaller buffer only means less slack for bursts.
        let _ = s.set_recv_buffer_size(recv_buffer);
        match s.bind(&a.into()) {
            Ok(()) => return Ok(s.into()),
            Err(e) => last = e,
        }
    }
    Err(last)
}

/// The [`Driver`] of a [`DatagramDevice`] fed from a socket or a capture.
pub struct UdpDriver<D: DatagramDevice> {
    name: &'static str,
    device: D,
    source: Source,
    queue: VecDeque<(Reading, D::Item)>,
    pending: Option<D::Item>,
    rejected: u64,
    warn: WarnLimiter,
    end: Option<Stamp>,
    stop: Option<Arc<AtomicBool>>,
    finished: bool,
}

impl<D: DatagramDevice + 'static> UdpDriver<D> {
    /// Opens the source of `source` for the registry driver `name` and wraps `device`.
    pub fn new(name: &'static str, source: &SourceParams, device: D) -> Result<UdpDriver<D>, DriverError> {
        Ok(UdpDriver {
            name,
            device,
            source: open_source(source, name)?,
            queue: VecDeque::new(),
            pending: None,
            rejected: 0,
            warn: WarnLimiter::new(Duration::from_secs(1)),
            end: None,
            stop: None,
            finished: false,
        })
    }

    /// [`UdpDriver::new`], boxed for a registry constructor.
    pub fn boxed(name: &'static str, source: &SourceParams, device: D) -> Result<Box<dyn Driver>, DriverError> {
        Ok(Box::new(UdpDriver::new(name, source, device)?))
    }

    fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed))
    }

    /// The next datagram and its arrival time; `None` at the end of the capture or the run.
    fn next_datagram(&mut self, clock: &mut Clock) -> Result<Option<(Datagram, Stamp)>, DriverError> {
        loop {
            if self.stopped() {
                return Ok(None);
            }
            match &mut self.source {
                Source::Live { socket, buf } => match crate::decode::udp::recv_stamped(socket, buf) {
                    // A live socket receives only what was sent to its port: the destination
                    // port filters of capture replay (Ouster IMU packets) do not apply.
                    Ok((n, from, age)) => {
                        let d = Datagram {
                            capture_time_ns: None,
                            src: Some(from),
                            dst: None,
                            payload: buf[..n].to_vec(),
                        };
                        // The kernel's receive time: a bridge thread that reads late (a loaded
                        // machine) would otherwise stamp arrival-based devices late, and match
                        // readings to the wrong pulse or clock sample.
                        let now = clock.now();
                        return Ok(Some((d, Stamp(now.0.saturating_sub(age.unwrap_or(0))))));
                    }
                    Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                        if self.end.is_some_and(|end| clock.now() > end) {
                            return Ok(None);
                        }
                    }
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::Interrupted
                                | std::io::ErrorKind::ConnectionRefused
                                | std::io::ErrorKind::ConnectionReset
                        ) =>
                    {
                        self.warn
                            .warn(self.name, self.rejected, &format!("UDP receive: {e} (going on)"));
                    }
                    Err(e) => {
                        return Err(DriverError::Io {
                            driver: self.name.to_string(),
                            source: e,
                        })
                    }
                },
                Source::Replay {
                    datagrams,
                    mode,
                    t0,
                    last,
                } => {
                    let Some(d) = datagrams.pop_front() else {
                        return Ok(None);
                    };
                    // Datagrams without a capture time (pcapng simple packets, a raw file) come
                    // right after the previous one.
                    let rel = match d.capture_time_ns {
                        Some(t) => {
                            let t0 = *t0.get_or_insert(t);
                            t.saturating_sub(t0).max(*last)
                        }
                        None => *last,
                    };
                    *last = rel;
                    let mode = *mode;
                    let arrival = match mode {
                        ReplayMode::Fast => Stamp(rel),
                        ReplayMode::Timed => {
                            // Wait in steps so that a stop request is seen during long gaps.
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
                    return Ok(Some((d, arrival)));
                }
            }
        }
    }
}

impl<D: DatagramDevice + 'static> Driver for UdpDriver<D> {
    fn describe(&self) -> SensorInfo {
        self.device.describe()
    }

    fn timing(&self) -> Timing {
        self.device.timing()
    }

    fn max_entry_bytes(&self) -> usize {
        self.device.max_entry_bytes()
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
            match self.next_datagram(clock)? {
                Some((d, arrival)) => {
                    if let Err(why) = self.device.decode(&d, arrival, &mut self.queue) {
                        self.rejected += 1;
                        let from = d.src.map_or_else(|| "the capture".to_string(), |a| a.to_string());
                        let what = format!("datagram of {} bytes from {from} rejected: {why}", d.payload.len());
                        self.warn.warn(self.name, self.rejected, &what);
                    }
                }
                None => {
                    self.device.finish(&mut self.queue);
                    self.finished = true;
                }
            }
        }
    }

    fn stamp(&mut self, reading: &Reading) -> Option<Stamp> {
        let item = self.pending.as_ref()?;
        self.device.stamp(reading, item)
    }

    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let item = self
            .pending
            .take()
            .ok_or_else(|| DriverError::NoReading(self.name.to_string()))?;
        self.device.encode(&item, meta, out)
    }

    fn bound_run(&mut self, end: Stamp, stop: &Arc<AtomicBool>) {
        self.end = Some(end);
        self.stop = Some(stop.clone());
    }

    fn local_addr(&self) -> Option<SocketAddr> {
        match &self.source {
            Source::Live { socket, .. } => socket.local_addr().ok(),
            Source::Replay { .. } => None,
        }
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// `ticks` of a clock of `hz` in nanoseconds (`None` for a zero rate or an overflow).
pub fn ticks_to_ns(ticks: u64, hz: u64) -> Option<i64> {
    if hz == 0 {
        return None;
    }
    i64::try_from(i128::from(ticks) * 1_000_000_000 / i128::from(hz)).ok()
}

/// What a pose tracker with its own clock (NatNet, DTrack) describes: a pose sensor stamped
/// through its device clock, its local frame being the sensor frame.
pub fn tracker_info(id: u32, name: &str, latency_ns: i64) -> SensorInfo {
    super::driver::pose_sensor_info(id, name, super::driver::StampMethod::UnsyncedClock, latency_ns)
}

/// The timing of a tracker stamped through its device clock at `rate_hz`.
pub fn tracker_timing(rate_hz: f64) -> Timing {
    Timing {
        nominal_hz: rate_hz,
        method: super::driver::StampMethod::UnsyncedClock,
    }
}

pub use super::driver::pose_entry_bytes;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_split_into_source_and_device_keys() {
        #[derive(Default, serde::Deserialize, Debug, PartialEq)]
        #[serde(default, deny_unknown_fields)]
        struct Dev {
            metadata: String,
        }
        let v = serde_json::json!({"bind": "127.0.0.1:0", "metadata": "m.json", "replay": "fast"});
        let args = DriverArgs {
            id: 1,
            params: &v,
            world: None,
            prefix: None,
        };
        let (s, d): (SourceParams, Dev) = split_params(&args, "x").unwrap();
        assert_eq!(s.bind.as_deref(), Some("127.0.0.1:0"));
        assert_eq!(s.replay, ReplayMode::Fast);
        assert_eq!(d.metadata, "m.json");
        let v = serde_json::json!({"bnd": "x"});
        let args = DriverArgs {
            id: 1,
            params: &v,
            world: None,
            prefix: None,
        };
        let e = split_params::<Dev>(&args, "x").unwrap_err();
        assert!(e.to_string().contains("bnd"), "{e}");
        let v = serde_json::json!({"replay": "slow"});
        let args = DriverArgs {
            id: 1,
            params: &v,
            world: None,
            prefix: None,
        };
        assert!(split_params::<Dev>(&args, "x").is_err());
    }

    #[test]
    fn sources_need_exactly_one_of_bind_and_capture() {
        let both = SourceParams {
            bind: Some("127.0.0.1:0".into()),
            capture: Some("x.pcap".into()),
            ..Default::default()
        };
        assert!(matches!(open_source(&both, "x"), Err(DriverError::Config { .. })));
        assert!(matches!(
            open_source(&SourceParams::default(), "x"),
            Err(DriverError::Config { .. })
        ));
        let missing = SourceParams {
            capture: Some("/nonexistent/x.pcap".into()),
            ..Default::default()
        };
        let e = open_source(&missing, "x").unwrap_err();
        assert!(e.to_string().contains("/nonexistent/x.pcap"), "{e}");
        let bad_group = SourceParams {
            bind: Some("127.0.0.1:0".into()),
            multicast: Some("not-an-ip".into()),
            ..Default::default()
        };
        assert!(open_source(&bad_group, "x")
            .unwrap_err()
            .to_string()
            .contains("not-an-ip"));
    }

    #[test]
    fn warnings_are_rate_limited() {
        let mut w = WarnLimiter::new(Duration::from_secs(3600));
        assert!(w.warn("x", 1, "first"));
        assert!(!w.warn("x", 2, "second"));
        assert_eq!(w.suppressed, 1);
    }

    #[test]
    fn ticks_convert_exactly() {
        assert_eq!(ticks_to_ns(3_312_787, 3_312_787), Some(1_000_000_000));
        assert_eq!(ticks_to_ns(1, 0), None);
    }
}
