//! The application processes of a pipeline (`syncscan node ...`) and what they share: the global
//! clock of a run, input statistics (entries, drops, latency from acquisition to consumption)
//! and the JSON stats file every node rewrites for the supervisor.
//!
//! Each node is a function taking its arguments and a [`NodeCtx`] (topic prefix, clock, stop
//! flag, stats file). `syncscan node X` calls it in its own process with the stop flag set by
//! SIGTERM/SIGINT; `syncscan run --in-process` calls it in a thread with the supervisor's flag.
//! On stop a node drains what it has, flushes its outputs and drops its readers.

pub mod augment;
pub mod bridge;
pub mod explore;
pub mod explore_loop;
pub mod invocation;
pub mod recognize;
pub mod surface;
pub mod view;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use syncscan_core::wire::{self, Message};
use syncscan_core::{Clock, SensorInfo, Stamp};
use syncscan_shm::{LatestReader, ReaderOptions};

/// Why a node failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NodeError {
    /// A Multi-Buffer could not be opened, read or written.
    #[error("{topic}: {detail}")]
    Buffer {
        /// The topic.
        topic: String,
        /// What failed.
        detail: String,
    },
    /// A stream is not what the node expects.
    #[error("{topic}: {detail}")]
    Stream {
        /// The topic.
        topic: String,
        /// What is wrong.
        detail: String,
    },
    /// The node's arguments are unusable.
    #[error("{0}")]
    Config(String),
    /// An output file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The application failed.
    #[error("{0}")]
    App(String),
    /// The pipeline's simulated world could not be built.
    #[error(transparent)]
    World(#[from] crate::config::SimWorldError),
}

/// What every node gets from its caller.
#[derive(Clone, Debug)]
pub struct NodeCtx {
    /// Topic prefix of the run (`<prefix>.<stream>`).
    pub prefix: String,
    /// The run's clock (real time from the run's epoch, shared by every component).
    pub clock: Clock,
    /// Set to stop the node.
    pub stop: Arc<AtomicBool>,
    /// Where to rewrite the stats JSON (about once a second and at exit).
    pub stats: Option<PathBuf>,
    /// How long to wait for input buffers to appear.
    pub wait: Duration,
}

impl NodeCtx {
    /// The topic of stream `name`.
    pub fn topic(&self, name: &str) -> String {
        format!("{}.{name}", self.prefix)
    }

    /// Whether the node was asked to stop.
    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Waits for `topic`'s segment, giving up on stop or after [`NodeCtx::wait`].
    pub fn wait_for(&self, topic: &str) -> Result<(), NodeError> {
        let deadline = Instant::now() + self.wait;
        loop {
            match syncscan_shm::wait_for_segment(topic, Duration::from_millis(100)) {
                Ok(()) => return Ok(()),
                Err(e) => {
                    if self.stopped() || Instant::now() >= deadline {
                        return Err(NodeError::Buffer {
                            topic: topic.into(),
                            detail: format!("not there after {:.1} s: {e}", self.wait.as_secs_f64()),
                        });
                    }
                }
            }
        }
    }

    /// Reads the stream's [`SensorInfo`] from its companion buffer `<topic>.info`.
    pub fn sensor_info(&self, stream: &str) -> Result<SensorInfo, NodeError> {
        let topic = syncscan_core::info_topic(&self.topic(stream));
        self.wait_for(&topic)?;
        let err = |detail: String| NodeError::Buffer {
            topic: topic.clone(),
            detail,
        };
        let mut r = LatestReader::open(&topic, ReaderOptions::default()).map_err(|e| err(e.to_string()))?;
        let lease = match r.latest().map_err(|e| err(e.to_string()))? {
            Some(l) => l,
            None => r
                .wait_newer(self.wait)
                .map_err(|e| err(e.to_string()))?
                .ok_or_else(|| err("no sensor description published".into()))?,
        };
        let aligned = wire::AlignedBuf::from_bytes(lease.bytes());
        match wire::decode(aligned.as_slice()) {
            Ok((_, Message::SensorInfo(info))) => Ok(info.into_owned()),
            Ok((h, _)) => Err(err(format!("expected a sensor description, got {}", h.msg_type.name()))),
            Err(e) => Err(err(e.to_string())),
        }
    }
}

/// Installs SIGINT and SIGTERM handlers that set a flag (for `syncscan node ...`).
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [libc::SIGINT, libc::SIGTERM] {
        signal_flag(sig, &stop)?;
    }
    Ok(stop)
}

fn signal_flag(sig: i32, flag: &Arc<AtomicBool>) -> std::io::Result<()> {
    signal_hook::flag::register(sig, Arc::clone(flag)).map(|_| ())
}

/// Most latency samples kept per stream (the percentiles use them all; older series points are
/// thinned).
const MAX_SAMPLES: usize = 200_000;

/// Statistics of one input of a node.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct InputStats {
    /// The coupling pattern (`fifo`, `latest`, `sync`).
    pub pattern: String,
    /// Entries consumed.
    pub entries: u64,
    /// Entries lost by the reader (fifo spill bound, sync misses); latest readers skip by
    /// design and count nothing here.
    pub drops: u64,
    /// Latency from acquisition (the stamp) to consumption, ns: median.
    pub latency_p50_ns: Option<i64>,
    /// 99th percentile.
    pub latency_p99_ns: Option<i64>,
    /// Largest.
    pub latency_max_ns: Option<i64>,
    /// (global seconds of consumption, latency ms), at most one point per 50 ms; in long runs
    /// at most [`MAX_SERIES`] points (the spacing doubles each time the series fills up).
    pub latency_series: Vec<(f64, f64)>,
    #[serde(skip)]
    samples: Vec<i64>,
    #[serde(skip)]
    last_series_ns: Option<i64>,
    #[serde(skip)]
    series_step_ns: i64,
}

/// Most points of a latency series (its memory and the stats file stay bounded in long runs).
pub const MAX_SERIES: usize = 4000;

impl InputStats {
    /// Empty statistics for an input read with `pattern`.
    pub fn new(pattern: &str) -> InputStats {
        InputStats {
            pattern: pattern.into(),
            ..Default::default()
        }
    }

    /// Counts one entry of acquisition stamp `stamp` consumed at global time `now`.
    pub fn consumed(&mut self, stamp: Stamp, now: Stamp) {
        self.entries += 1;
        let lat = now.0 - stamp.0;
        if self.samples.len() < MAX_SAMPLES {
            self.samples.push(lat);
        }
        let step = self.series_step_ns.max(50_000_000);
        if self.last_series_ns.is_none_or(|t| now.0 - t >= step) {
            self.last_series_ns = Some(now.0);
            self.latency_series.push((now.0 as f64 * 1e-9, lat as f64 * 1e-6));
            if self.latency_series.len() >= MAX_SERIES {
                // Keep every other point, and from now on half as many.
                let mut k = 0;
                self.latency_series.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.series_step_ns = 2 * step;
            }
        }
    }

    /// Recomputes the percentiles from the samples.
    pub fn finish(&mut self) {
        if self.samples.is_empty() {
            return;
        }
        let mut s = self.samples.clone();
        s.sort_unstable();
        let at = |q: f64| s[((s.len() as f64 * q).ceil() as usize).clamp(1, s.len()) - 1];
        self.latency_p50_ns = Some(at(0.5));
        self.latency_p99_ns = Some(at(0.99));
        self.latency_max_ns = s.last().copied();
    }
}

/// The stats document of a node, rewritten about once a second and at exit.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct NodeReport {
    /// The node kind (`surface`, `view`, ...).
    pub node: String,
    /// Its process id.
    pub pid: u32,
    /// Whether the node has finished (the last write).
    pub finished: bool,
    /// Seconds the node ran.
    pub seconds: f64,
    /// Per input stream name.
    pub inputs: BTreeMap<String, InputStats>,
    /// Node-specific figures.
    pub extra: serde_json::Value,
}

impl NodeReport {
    /// An empty report of `node`.
    pub fn new(node: &str) -> NodeReport {
        NodeReport {
            node: node.into(),
            pid: std::process::id(),
            extra: serde_json::Value::Null,
            ..Default::default()
        }
    }
}

/// Writes `value` as JSON to `path` atomically (a temporary file, then a rename).
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> Result<(), NodeError> {
    let io = |source| NodeError::Io {
        path: path.to_owned(),
        source,
    };
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    let text = serde_json::to_vec_pretty(value).map_err(|e| io(std::io::Error::other(e)))?;
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Writes bytes to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), NodeError> {
    let io = |source| NodeError::Io {
        path: path.to_owned(),
        source,
    };
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Rewrites a node's stats file at most once per second (and always when `force`).
#[derive(Debug)]
pub struct StatsWriter {
    path: Option<PathBuf>,
    last: Option<Instant>,
    start: Instant,
}

impl StatsWriter {
    /// A writer to `path` (none: nothing is written).
    pub fn new(path: Option<PathBuf>) -> StatsWriter {
        StatsWriter {
            path,
            last: None,
            start: Instant::now(),
        }
    }

    /// Whether the next [`maybe_write`](Self::maybe_write) without `force` writes (a second has
    /// passed): callers skip assembling the report otherwise.
    pub fn due(&self) -> bool {
        self.last.is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
    }

    /// Writes `report` (with percentiles recomputed) if a second has passed or `force` (the final
    /// write: marks the report finished).
    pub fn maybe_write(&mut self, report: &mut NodeReport, force: bool) -> Result<(), NodeError> {
        let due = force || self.last.is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
        if !due {
            return Ok(());
        }
        self.last = Some(Instant::now());
        report.finished = force;
        report.seconds = self.start.elapsed().as_secs_f64();
        for s in report.inputs.values_mut() {
            s.finish();
        }
        match &self.path {
            Some(p) => write_json_atomic(p, report),
            None => Ok(()),
        }
    }
}

/// Entry bytes that are 8-aligned, borrowed or copied (see [`aligned`]).
#[derive(Debug)]
pub enum Aligned<'a> {
    /// The bytes were aligned.
    Borrowed(&'a [u8]),
    /// An aligned copy.
    Owned(wire::AlignedBuf),
}

impl Aligned<'_> {
    /// The aligned bytes.
    pub fn bytes(&self) -> &[u8] {
        match self {
            Aligned::Borrowed(b) => b,
            Aligned::Owned(b) => b.as_slice(),
        }
    }
}

/// `bytes`, copied into an 8-aligned buffer if they are not aligned (spilled fifo entries live
/// in private memory), so that they can be decoded.
pub fn aligned(bytes: &[u8]) -> Aligned<'_> {
    if bytes.as_ptr().align_offset(wire::ALIGN) == 0 {
        Aligned::Borrowed(bytes)
    } else {
        Aligned::Owned(wire::AlignedBuf::from_bytes(bytes))
    }
}

/// Whether a receive error means the writer is gone for good (closed) rather than dead (a
/// restarted writer takes the segment over).
pub fn is_closed(e: &syncscan_shm::RecvError) -> bool {
    matches!(e, syncscan_shm::RecvError::WriterClosed { .. })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_percentiles_and_series() {
        let mut s = InputStats::new("fifo");
        // 100 entries consumed 10 ms apart, latencies 1..=100 ms.
        for k in 1..=100i64 {
            let now = Stamp(k * 10_000_000);
            s.consumed(Stamp(now.0 - k * 1_000_000), now);
        }
        s.finish();
        assert_eq!(s.entries, 100);
        assert_eq!(s.latency_p50_ns, Some(50_000_000));
        assert_eq!(s.latency_p99_ns, Some(99_000_000));
        assert_eq!(s.latency_max_ns, Some(100_000_000));
        // At most one series point per 50 ms.
        assert_eq!(s.latency_series.len(), 20);
        assert_eq!(s.latency_series[0], (0.01, 1.0));
        let empty = {
            let mut e = InputStats::new("latest");
            e.finish();
            e
        };
        assert_eq!(empty.latency_p50_ns, None);
    }

    #[test]
    fn stats_files_are_rewritten_whole() {
        let path = std::env::temp_dir().join(format!("syncscan-node-stats-{}.json", std::process::id()));
        let mut w = StatsWriter::new(Some(path.clone()));
        let mut r = NodeReport::new("view");
        r.inputs.insert("lsp".into(), InputStats::new("latest"));
        w.maybe_write(&mut r, false).unwrap();
        let back: NodeReport = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert!(!back.finished && back.inputs.contains_key("lsp"));
        w.maybe_write(&mut r, true).unwrap();
        let back: NodeReport = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert!(back.finished);
        std::fs::remove_file(&path).unwrap();
    }
}
