//! The protocol bridge's host: one process hosting drivers, one thread and one Multi-Buffer per
//! stream.
//!
//! [`ProtocolBridge::run`] starts a thread per stream. Each thread opens its driver, then loops
//! `read` → `stamp` → loan a slot of the stream's buffer → `encode` in place → publish, and
//! keeps the stream's statistics: entries, the rate of the published stamps, the stamp errors
//! against the simulation's truth (after a warm-up) and the thread's CPU time. Streams share
//! nothing at run time (a simulated world is read-only), so one slow stream never delays
//! another.
//!
//! Where entries go is a [`SinkConfig`]: shared memory (`<prefix>.<stream>`, with the stream's
//! [`SensorInfo`] in the one-slot companion buffer `<prefix>.<stream>.info`, since a
//! Multi-Buffer has no metadata block of its own), or process memory for tests.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use syncscan_core::wire::{encode, AlignedBuf, Message, Meta};
use syncscan_core::{SensorInfo, SensorKind, Stamp};
use syncscan_sync::ErrorStats;

use super::driver::{thread_cpu_ns, Driver, DriverArgs, DriverError, StampMethod};
use super::drivers;
use crate::sim::{Pace, SimWorld};
use syncscan_core::Clock;

/// Why the bridge failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// A driver failed.
    #[error("stream {stream:?}: {source}")]
    Driver {
        /// The stream.
        stream: String,
        /// The driver's error.
        #[source]
        source: DriverError,
    },
    /// A Multi-Buffer could not be created or written.
    #[error("stream {stream:?}: Multi-Buffer {topic:?}: {detail}")]
    Buffer {
        /// The stream.
        stream: String,
        /// The buffer's topic.
        topic: String,
        /// What failed.
        detail: String,
    },
    /// Two streams have the same name.
    #[error("two streams are named {0:?}")]
    DuplicateStream(String),
    /// A stream thread panicked.
    #[error("stream {0:?}: its thread panicked")]
    Panicked(String),
    /// The run's configuration is wrong.
    #[error("bridge configuration: {0}")]
    Config(String),
}

/// Where entries go.
#[derive(Clone, Debug, PartialEq)]
pub enum SinkConfig {
    /// Shared-memory Multi-Buffers `<prefix>.<stream>` (and `<prefix>.<stream>.info`).
    Shm {
        /// Topic prefix.
        prefix: String,
        /// Slots per buffer.
        slots: u32,
    },
    /// Process memory: the last `keep` encoded entries of each stream are returned in its
    /// [`StreamReport::kept`].
    Memory {
        /// Entries kept per stream.
        keep: usize,
    },
}

/// How long and how fast to run.
#[derive(Clone, Debug)]
pub struct RunConfig {
    /// Virtual or real time.
    pub pace: Pace,
    /// Stop at this global time, ns.
    pub duration_ns: i64,
    /// Readings acquired before this global time are published but left out of the stamp error
    /// statistics (estimators converging).
    pub warmup_ns: i64,
    /// Where entries go.
    pub sink: SinkConfig,
}

/// One stream's results.
#[derive(Clone, Debug)]
pub struct StreamReport {
    /// Stream name (the [`SensorInfo`] name).
    pub stream: String,
    /// The buffer's topic (empty for memory sinks).
    pub topic: String,
    /// What it carries.
    pub kind: SensorKind,
    /// How it is stamped.
    pub method: StampMethod,
    /// Nominal rate, Hz.
    pub nominal_hz: f64,
    /// Measured rate: published entries per second of stamp time.
    pub rate_hz: f64,
    /// Entries published.
    pub entries: u64,
    /// Readings that could not be stamped (dropped).
    pub unstamped: u64,
    /// Input the driver rejected (malformed or foreign datagrams; see [`Driver::rejected`]).
    pub rejected: u64,
    /// Stamp errors (stamp minus truth) after the warm-up.
    pub stamp_err: ErrorStats,
    /// CPU time of the stream's thread, ns.
    pub cpu_ns: i64,
    /// CPU time per run time, percent of one core.
    pub cpu_percent: f64,
    /// Entries kept by a memory sink (oldest first).
    pub kept: Vec<AlignedBuf>,
    /// The stream's sensor description.
    pub info: SensorInfo,
}

/// One stream to host: a topic name and its driver.
pub struct Stream {
    /// Stream name, used in topics (`[A-Za-z0-9_.-]`).
    pub name: String,
    /// The driver.
    pub driver: Box<dyn Driver>,
}

/// A set of streams, run together.
#[derive(Default)]
pub struct ProtocolBridge {
    streams: Vec<Stream>,
}

/// The registry drivers that make up the simulated 3D-Modeller, in `sim sensors` order.
pub const SIM_MODELLER: &[&str] = &[
    "sim_lsp",
    "sim_lrs",
    "sim_stereo",
    "sim_tof",
    "sim_rgb",
    "sim_tracker",
    "sim_robot",
];

impl ProtocolBridge {
    /// An empty bridge.
    pub fn new() -> ProtocolBridge {
        ProtocolBridge::default()
    }

    /// Adds a stream; its name is the driver's [`SensorInfo`] name.
    pub fn add(&mut self, driver: Box<dyn Driver>) -> Result<(), BridgeError> {
        let name = driver.describe().name;
        if self.streams.iter().any(|s| s.name == name) {
            return Err(BridgeError::DuplicateStream(name));
        }
        self.streams.push(Stream { name, driver });
        Ok(())
    }

    /// Adds the registry driver `driver` with `params`, sensor id = its position + 1.
    pub fn add_from_registry(
        &mut self,
        driver: &str,
        params: &serde_json::Value,
        world: Option<&Arc<SimWorld>>,
    ) -> Result<(), BridgeError> {
        let id = self.streams.len() as u32 + 1;
        let d = drivers::create(
            driver,
            &DriverArgs {
                id,
                params,
                world,
                prefix: None,
            },
        )
        .map_err(|source| BridgeError::Driver {
            stream: driver.to_string(),
            source,
        })?;
        self.add(d)
    }

    /// The simulated 3D-Modeller: every driver of [`SIM_MODELLER`] with default parameters.
    pub fn sim_modeller(world: &Arc<SimWorld>) -> Result<ProtocolBridge, BridgeError> {
        let mut b = ProtocolBridge::new();
        for d in SIM_MODELLER {
            b.add_from_registry(d, &serde_json::Value::Null, Some(world))?;
        }
        Ok(b)
    }

    /// The streams' names.
    pub fn stream_names(&self) -> Vec<String> {
        self.streams.iter().map(|s| s.name.clone()).collect()
    }

    /// Each stream's name and the address its driver is bound to (network drivers; `None` for
    /// the others), in the order they were added.
    pub fn local_addrs(&self) -> Vec<(String, Option<std::net::SocketAddr>)> {
        self.streams
            .iter()
            .map(|s| (s.name.clone(), s.driver.local_addr()))
            .collect()
    }

    /// Runs every stream until `cfg.duration_ns` of global time, one thread each, and returns
    /// their reports in the order they were added.
    pub fn run(self, cfg: &RunConfig) -> Result<Vec<StreamReport>, BridgeError> {
        self.run_until(cfg, Arc::new(AtomicBool::new(false)))
    }

    /// [`ProtocolBridge::run`] that also ends, with the reports so far, once `stop` is set (a
    /// signal handler's flag); the bridge sets it itself when a stream fails.
    pub fn run_until(self, cfg: &RunConfig, stop: Arc<AtomicBool>) -> Result<Vec<StreamReport>, BridgeError> {
        if cfg.duration_ns <= 0 {
            return Err(BridgeError::Config("duration must be positive".into()));
        }
        let handles: Vec<_> = self
            .streams
            .into_iter()
            .map(|s| {
                let cfg = cfg.clone();
                let stop = stop.clone();
                let name = s.name.clone();
                let h = std::thread::Builder::new()
                    .name(format!("bridge-{name}"))
                    .spawn(move || run_stream(s, &cfg, &stop));
                (name, h)
            })
            .collect();
        let mut out = Vec::new();
        let mut first_err = None;
        for (name, h) in handles {
            let res = match h {
                Ok(h) => h.join().unwrap_or_else(|_| Err(BridgeError::Panicked(name.clone()))),
                Err(e) => Err(BridgeError::Config(format!("cannot spawn a thread for {name}: {e}"))),
            };
            match res {
                Ok(r) => out.push(r),
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    first_err.get_or_insert(e);
                }
            }
        }
        match first_err {
            Some(e) => Err(e),
            None => Ok(out),
        }
    }
}

/// Where one stream's entries go.
enum Sink {
    Shm {
        writer: syncscan_shm::Writer,
        // Kept open so readers can find the stream's SensorInfo.
        _info: syncscan_shm::Writer,
    },
    Memory {
        keep: usize,
        kept: std::collections::VecDeque<AlignedBuf>,
        scratch: AlignedBuf,
    },
}

fn open_sink(
    cfg: &SinkConfig,
    stream: &str,
    info: &SensorInfo,
    capacity: usize,
) -> Result<(Sink, String), BridgeError> {
    match cfg {
        SinkConfig::Memory { keep } => Ok((
            Sink::Memory {
                keep: *keep,
                kept: Default::default(),
                scratch: AlignedBuf::zeroed(capacity),
            },
            String::new(),
        )),
        SinkConfig::Shm { prefix, slots } => {
            let topic = format!("{prefix}.{stream}");
            let err = |topic: &str, detail: String| BridgeError::Buffer {
                stream: stream.into(),
                topic: topic.into(),
                detail,
            };
            let msg = Message::SensorInfo(std::borrow::Cow::Borrowed(info));
            let info_topic = syncscan_core::info_topic(&topic);
            let mut info_writer = syncscan_shm::WriterOptions::new(&info_topic)
                .slots(2)
                .capacity(msg.encoded_len().max(64))
                .create()
                .map_err(|e| err(&info_topic, e.to_string()))?;
            let meta = Meta {
                sensor_id: info.id,
                sequence: 0,
                stamp: Stamp(0),
                sync: info.sync,
            };
            {
                let mut loan = info_writer.loan().map_err(|e| err(&info_topic, e.to_string()))?;
                let n = encode(&msg, &meta, loan.buf_mut()).map_err(|e| err(&info_topic, e.to_string()))?;
                loan.publish(n, Stamp(0)).map_err(|e| err(&info_topic, e.to_string()))?;
            }
            let writer = syncscan_shm::WriterOptions::new(&topic)
                .slots(*slots)
                .capacity(capacity)
                .create()
                .map_err(|e| err(&topic, e.to_string()))?;
            Ok((
                Sink::Shm {
                    writer,
                    _info: info_writer,
                },
                topic,
            ))
        }
    }
}

fn run_stream(mut s: Stream, cfg: &RunConfig, stop: &Arc<AtomicBool>) -> Result<StreamReport, BridgeError> {
    let cpu0 = thread_cpu_ns();
    let wall0 = std::time::Instant::now();
    let info = s.driver.describe();
    let timing = s.driver.timing();
    let capacity = s.driver.max_entry_bytes().next_multiple_of(8);
    let drv_err = |source: DriverError| BridgeError::Driver {
        stream: s.name.clone(),
        source,
    };
    let (mut sink, topic) = open_sink(&cfg.sink, &s.name, &info, capacity)?;
    let mut clock = Clock::new(cfg.pace);
    s.driver.bound_run(Stamp(cfg.duration_ns), stop);
    s.driver.open(&mut clock).map_err(drv_err)?;
    let (mut entries, mut unstamped) = (0u64, 0u64);
    let (mut first, mut last) = (None::<Stamp>, None::<Stamp>);
    let mut errors: Vec<i64> = Vec::new();
    let end = Stamp(cfg.duration_ns);
    while !stop.load(Ordering::Relaxed) {
        let Some(reading) = s.driver.read(&mut clock).map_err(drv_err)? else {
            break;
        };
        if reading.arrival > end {
            break;
        }
        let Some(stamp) = s.driver.stamp(&reading) else {
            unstamped += 1;
            continue;
        };
        let meta = Meta {
            sensor_id: info.id,
            sequence: entries,
            stamp,
            sync: info.sync,
        };
        match &mut sink {
            Sink::Shm { writer, .. } => {
                let berr = |d: String| BridgeError::Buffer {
                    stream: s.name.clone(),
                    topic: topic.clone(),
                    detail: d,
                };
                let mut loan = writer.loan().map_err(|e| berr(e.to_string()))?;
                let n = s.driver.encode(&meta, loan.buf_mut()).map_err(drv_err)?;
                loan.publish(n, stamp).map_err(|e| berr(e.to_string()))?;
            }
            Sink::Memory { keep, kept, scratch } => {
                let n = s.driver.encode(&meta, scratch.as_mut_slice()).map_err(drv_err)?;
                if *keep > 0 {
                    if kept.len() == *keep {
                        kept.pop_front();
                    }
                    kept.push_back(AlignedBuf::from_bytes(&scratch.as_slice()[..n]));
                }
            }
        }
        entries += 1;
        first.get_or_insert(stamp);
        last = Some(stamp);
        if let Some(truth) = reading.truth {
            if truth.0 >= cfg.warmup_ns {
                errors.push(stamp - truth);
            }
        }
    }
    let cpu_ns = thread_cpu_ns() - cpu0;
    let run_ns = match cfg.pace {
        Pace::Virtual => cfg.duration_ns as f64,
        Pace::RealTime { .. } => wall0.elapsed().as_nanos() as f64,
    };
    let rate_hz = match (first, last) {
        (Some(a), Some(b)) if b > a && entries > 1 => (entries - 1) as f64 / ((b - a) as f64 * 1e-9),
        _ => 0.0,
    };
    Ok(StreamReport {
        stream: s.name.clone(),
        topic,
        kind: info.kind,
        method: timing.method,
        nominal_hz: timing.nominal_hz,
        rate_hz,
        entries,
        unstamped,
        rejected: s.driver.rejected(),
        stamp_err: ErrorStats::of(errors),
        cpu_ns,
        cpu_percent: 100.0 * cpu_ns as f64 / run_ns.max(1.0),
        kept: match sink {
            Sink::Memory { kept, .. } => kept.into(),
            Sink::Shm { .. } => Vec::new(),
        },
        info,
    })
}
