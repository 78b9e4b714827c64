//! `bridge ros out`: local Multi-Buffer streams as ROS 2 topics of one node.
//!
//! One thread per stream reads its buffer (a fifo reader, every entry, or for `latest` streams
//! a latest reader, the newest entry), maps each entry with [`map::StreamMapper`] and publishes
//! the messages through the node's publishers, declared on the first message of each ROS topic:
//!
//! - the stream's own topics: reliable, keep last 10, congestion control `Block` (large clouds
//!   and images are not dropped); for `latest` streams best effort, keep last 5, `Drop`;
//! - `/tf` (shared by the pose streams): reliable, keep last 100;
//! - `/tf_static` (shared): reliable, transient local, keep last 1, through zenoh-ext's advanced
//!   publisher with a cache, so a late joiner gets the newest message (which lists every
//!   sensor's mounting known so far). The parent frame is the local frame of *the* pose stream
//!   when exactly one bridged stream is a pose stream, else `world`.
//!
//! `header.stamp` is the entry's global stamp plus the run's epoch ([`RosOutOptions::epoch_ns`])
//! when given, else plus the bridge's wall-clock offset: the smallest
//! `arrival (Unix clock) - stamp` met so far (arrival is never before acquisition, so the offset
//! settles within the smallest latency and stamps keep their spacing once it has).

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, AlignedBuf};
use syncscan_core::SensorKind;
use syncscan_shm::{
    Entry, FifoOptions, FifoReader, LatestReader, ReaderOpenError, ReaderOptions, RecvError, SegmentOpenError,
    TrustUids,
};
use zenoh::Session;

use crate::map::{self, Converted, StaticFrames, StreamMapper, WORLD_FRAME};
use crate::names::QosProfile;
use crate::node::{unix_now_ns, NodeOptions, RosError, RosNode, RosPublisher};
use crate::workers::{lock, Workers};

const POLL: Duration = Duration::from_millis(100);
/// How long a stream thread keeps polling its busy fifo input after an entry before it sleeps on
/// the futex (a paced or idle input is not polled; as `bridge out`).
const SPIN: Duration = Duration::from_micros(50);
/// Spin-loop hints between two polls while spinning.
const SPIN_HINTS: u32 = 64;

/// One stream to publish.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutStream {
    /// The Multi-Buffer topic.
    pub topic: String,
    /// Its ROS name (fully qualified, or relative to the node's namespace).
    pub ros_name: String,
    /// Read the newest entry only, publish best effort.
    pub latest: bool,
}

impl OutStream {
    /// Parses `TOPIC[:ROS_NAME]` (the ROS name defaults to `rosbag export`'s name of `TOPIC`).
    pub fn parse(spec: &str, latest: bool) -> OutStream {
        match spec.split_once(':') {
            Some((t, r)) if !r.is_empty() => OutStream {
                topic: t.into(),
                ros_name: r.into(),
                latest,
            },
            _ => {
                let t = spec.trim_end_matches(':');
                OutStream {
                    topic: t.into(),
                    ros_name: map::default_ros_name(t),
                    latest,
                }
            }
        }
    }
}

/// One published ROS topic, as `bridge ros out --json` reports it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TopicReport {
    /// The Multi-Buffer topic it comes from (the first one, for `/tf` and `/tf_static`).
    pub topic: String,
    /// The fully qualified ROS topic.
    pub ros_name: String,
    /// The ROS 2 type.
    #[serde(rename = "type")]
    pub msg_type: String,
    /// The Zenoh data key.
    pub key: String,
    /// Messages published.
    pub published: u64,
}

/// Per-stream counters.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct StreamReport {
    /// The Multi-Buffer topic.
    pub topic: String,
    /// Its ROS name.
    pub ros_name: String,
    /// Attached to its buffer now.
    pub attached: bool,
    /// Entries read.
    pub entries: u64,
    /// Entries that did not decode as wire messages.
    pub invalid: u64,
    /// Entries with no ROS counterpart, per reason.
    pub skipped: BTreeMap<String, u64>,
    /// Entries the local reader lost (fifo spill bound exceeded).
    pub local_dropped: u64,
    /// Publications that failed.
    pub errors: u64,
    /// The last error.
    pub last_error: Option<String>,
}

/// Configuration of a [`RosBridgeOut`].
#[derive(Debug, Clone, Default)]
pub struct RosOutOptions {
    /// The node.
    pub node: NodeOptions,
    /// The streams.
    pub streams: Vec<OutStream>,
    /// Extra owners of buffers to trust.
    pub trust: TrustUids,
    /// Unix ns of global time 0, when known (a pipeline run's epoch); else the offset is
    /// estimated from arrivals (see the module docs).
    pub epoch_ns: Option<i64>,
}

#[derive(Default)]
struct StreamLive {
    attached: AtomicBool,
    entries: AtomicU64,
    invalid: AtomicU64,
    local_dropped: AtomicU64,
    errors: AtomicU64,
    skipped: Mutex<BTreeMap<String, u64>>,
    last_error: Mutex<Option<String>>,
}

struct Shared {
    node: RosNode,
    pubs: Mutex<Vec<(String, Arc<RosPublisher>)>>,
    statics: Mutex<(StaticFrames, BTreeMap<String, String>)>,
    offset: AtomicI64,
    epoch_ns: Option<i64>,
    stop: AtomicBool,
}

impl Shared {
    /// The publisher of `ros_topic`, declared on first use.
    fn publisher(
        &self,
        source: &str,
        ros_topic: &str,
        ros_type: &str,
        latest: bool,
    ) -> Result<Arc<RosPublisher>, RosError> {
        let mut pubs = lock(&self.pubs);
        if let Some((_, p)) = pubs.iter().find(|(_, p)| p.topic() == ros_topic) {
            return Ok(Arc::clone(p));
        }
        let qos = match ros_topic {
            map::TF_STATIC => QosProfile::transient_local(1),
            map::TF => QosProfile::reliable(100),
            _ if latest => QosProfile::sensor_data(5),
            _ => QosProfile::reliable(10),
        };
        let p = Arc::new(self.node.publisher(ros_topic, ros_type, qos)?);
        pubs.push((source.to_string(), Arc::clone(&p)));
        Ok(p)
    }

    /// The Unix time of global stamp `stamp_ns`.
    fn unix_of(&self, stamp_ns: i64) -> i64 {
        if let Some(e) = self.epoch_ns {
            return stamp_ns.saturating_add(e);
        }
        let d = unix_now_ns().saturating_sub(stamp_ns);
        let prev = self.offset.fetch_min(d, Relaxed);
        stamp_ns.saturating_add(prev.min(d))
    }
}

/// A running `bridge ros out`.
pub struct RosBridgeOut {
    shared: Arc<Shared>,
    streams: Vec<(OutStream, Arc<StreamLive>)>,
    workers: Workers,
}

impl std::fmt::Debug for RosBridgeOut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosBridgeOut").field("node", &self.shared.node).finish()
    }
}

impl RosBridgeOut {
    /// Declares the node on `session` and starts one thread per stream (a stream whose
    /// buffer does not exist yet is attached when it appears).
    pub fn start(session: Session, opts: RosOutOptions) -> Result<RosBridgeOut, RosError> {
        let node = RosNode::new(session, &opts.node)?;
        for s in &opts.streams {
            crate::names::check_ros_name(&node.qualify(&s.ros_name))?;
        }
        let shared = Arc::new(Shared {
            node,
            pubs: Mutex::new(Vec::new()),
            statics: Mutex::new((StaticFrames::new(WORLD_FRAME), BTreeMap::new())),
            offset: AtomicI64::new(i64::MAX),
            epoch_ns: opts.epoch_ns,
            stop: AtomicBool::new(false),
        });
        let mut streams = Vec::new();
        let mut workers = Workers::default();
        for s in opts.streams {
            let live = Arc::new(StreamLive::default());
            let (sh, lv, spec, trust) = (Arc::clone(&shared), Arc::clone(&live), s.clone(), opts.trust);
            workers.spawn(format!("ros-out-{}", s.topic), &s.topic, move || {
                run_stream(&sh, &lv, &spec, trust)
            })?;
            streams.push((s, live));
        }
        Ok(RosBridgeOut {
            shared,
            streams,
            workers,
        })
    }

    /// The node.
    pub fn node(&self) -> &RosNode {
        &self.shared.node
    }

    /// Every ROS topic published so far.
    pub fn topics(&self) -> Vec<TopicReport> {
        let mut v: Vec<TopicReport> = lock(&self.shared.pubs)
            .iter()
            .map(|(src, p)| TopicReport {
                topic: src.clone(),
                ros_name: p.topic().into(),
                msg_type: p.ros_type().into(),
                key: p.key().into(),
                published: p.published(),
            })
            .collect();
        v.sort_by(|a, b| a.ros_name.cmp(&b.ros_name));
        v
    }

    /// Per-stream counters, in the order given.
    pub fn streams(&self) -> Vec<StreamReport> {
        self.streams
            .iter()
            .map(|(s, l)| StreamReport {
                topic: s.topic.clone(),
                ros_name: self.shared.node.qualify(&s.ros_name),
                attached: l.attached.load(Relaxed),
                entries: l.entries.load(Relaxed),
                invalid: l.invalid.load(Relaxed),
                skipped: lock(&l.skipped).clone(),
                local_dropped: l.local_dropped.load(Relaxed),
                errors: l.errors.load(Relaxed),
                last_error: lock(&l.last_error).clone(),
            })
            .collect()
    }

    /// Stops the threads and undeclares everything.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.workers.stop(&self.shared.stop);
    }
}

impl Drop for RosBridgeOut {
    fn drop(&mut self) {
        self.stop();
    }
}

enum Source {
    Fifo(FifoReader),
    Latest(LatestReader),
}

fn open(spec: &OutStream, trust: &TrustUids) -> Result<Source, ReaderOpenError> {
    Ok(if spec.latest {
        Source::Latest(LatestReader::open(
            &spec.topic,
            ReaderOptions {
                trust: *trust,
                ..ReaderOptions::default()
            },
        )?)
    } else {
        Source::Fifo(FifoReader::open(
            &spec.topic,
            FifoOptions {
                trust: *trust,
                ..FifoOptions::default()
            },
        )?)
    })
}

fn run_stream(sh: &Shared, live: &StreamLive, spec: &OutStream, trust: TrustUids) {
    let ros_name = sh.node.qualify(&spec.ros_name);
    let mut mapper = StreamMapper::new(&ros_name);
    let mut aligned = AlignedBuf::zeroed(0);
    let mut dropped_before = 0;
    let mut warned: HashMap<&'static str, u64> = HashMap::new();
    let fail = |live: &StreamLive, e: String| {
        live.errors.fetch_add(1, Relaxed);
        *lock(&live.last_error) = Some(e);
    };
    while !sh.stop.load(Relaxed) {
        let mut src = match open(spec, &trust) {
            Ok(s) => s,
            Err(ReaderOpenError::Open(
                SegmentOpenError::DoesNotExist { .. } | SegmentOpenError::NotInitialized { .. },
            )) => {
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            Err(e) => {
                fail(live, format!("open local buffer {}: {e}", spec.topic));
                std::thread::sleep(Duration::from_millis(500));
                continue;
            }
        };
        live.attached.store(true, Relaxed);
        // The stream's sensor description from its companion topic (written before the first
        // entry, so a fifo reader opened later would not see it in the stream itself).
        let info = syncscan_core::info_topic(&spec.topic);
        let opts = ReaderOptions {
            trust,
            ..ReaderOptions::default()
        };
        if let Ok(mut r) = LatestReader::open(&info, opts) {
            if let Ok(Some(l)) = r.wait_newer(Duration::ZERO) {
                handle(sh, live, spec, &mut mapper, &mut aligned, l.bytes(), &mut warned);
            }
        }
        // Whether the input is busy: its last entry came within `SPIN` of the one before.
        let mut last: Option<Instant> = None;
        let mut busy = false;
        while !sh.stop.load(Relaxed) {
            let r = match &mut src {
                Source::Fifo(r) => next_fifo(r, if busy { SPIN } else { Duration::ZERO }).map(|o| {
                    o.map(|e| {
                        busy = last.is_some_and(|t| t.elapsed() <= SPIN);
                        handle(sh, live, spec, &mut mapper, &mut aligned, e.bytes(), &mut warned);
                        last = Some(Instant::now());
                    })
                }),
                Source::Latest(r) => r
                    .wait_newer(POLL)
                    .map(|o| o.map(|l| handle(sh, live, spec, &mut mapper, &mut aligned, l.bytes(), &mut warned))),
            };
            match r {
                Ok(Some(())) => {}
                Ok(None) => busy = false,
                Err(RecvError::WriterDead { .. } | RecvError::WriterClosed { .. }) => {
                    std::thread::sleep(Duration::from_millis(50));
                    break;
                }
                Err(e) => {
                    fail(live, format!("read local buffer {}: {e}", spec.topic));
                    break;
                }
            }
            if let Source::Fifo(r) = &src {
                live.local_dropped.store(dropped_before + r.dropped(), Relaxed);
            }
        }
        if let Source::Fifo(r) = &src {
            dropped_before += r.dropped();
        }
        live.attached.store(false, Relaxed);
    }
}

/// The next entry of a fifo input: polled (busy, with spin-loop hints) for up to `spin` first,
/// then waited for on the futex for up to [`POLL`]. An entry that comes within `spin` is taken
/// without a wake-up, and the producer's publish makes no `FUTEX_WAKE` call (`bridge out`'s
/// rule, `syncscan_net::DEFAULT_SPIN`).
fn next_fifo(r: &mut FifoReader, spin: Duration) -> Result<Option<Entry>, RecvError> {
    if !spin.is_zero() {
        let until = Instant::now() + spin;
        loop {
            if let Some(e) = r.try_next()? {
                return Ok(Some(e));
            }
            if Instant::now() >= until {
                break;
            }
            for _ in 0..SPIN_HINTS {
                std::hint::spin_loop();
            }
        }
    }
    r.next_timeout(POLL)
}

fn handle(
    sh: &Shared,
    live: &StreamLive,
    spec: &OutStream,
    mapper: &mut StreamMapper,
    aligned: &mut AlignedBuf,
    bytes: &[u8],
    warned: &mut HashMap<&'static str, u64>,
) {
    live.entries.fetch_add(1, Relaxed);
    let bytes = if (bytes.as_ptr() as usize) % 8 == 0 {
        bytes
    } else {
        *aligned = AlignedBuf::from_bytes(bytes);
        aligned.as_slice()
    };
    let (h, msg) = match wire::decode(bytes) {
        Ok(x) => x,
        Err(e) => {
            live.invalid.fetch_add(1, Relaxed);
            *lock(&live.last_error) = Some(format!("entry does not decode: {e}"));
            return;
        }
    };
    let unix = sh.unix_of(h.meta.stamp.nanos());
    let source = spec.topic.as_str();
    match mapper.convert(&msg, unix) {
        Converted::Messages(out) => {
            for m in out {
                let r = sh
                    .publisher(source, &m.topic, m.msg_type, spec.latest)
                    .and_then(|p| p.put(m.cdr));
                if let Err(e) = r {
                    live.errors.fetch_add(1, Relaxed);
                    let n = warned.entry("publish").or_insert(0);
                    if n.is_power_of_two() || *n == 0 {
                        tracing::warn!(topic = source, error = %e, count = *n + 1, "bridge ros out cannot publish");
                    }
                    *n += 1;
                    *lock(&live.last_error) = Some(e.to_string());
                }
            }
        }
        Converted::Static { frame, local_t_sensor } => {
            // Built and put under the lock: two streams' descriptions arriving together must
            // reach `/tf_static` in the order they were merged, or the newest message (the one
            // a late joiner gets) could be the smaller.
            let mut st = lock(&sh.statics);
            let (frames, poses) = &mut *st;
            let parent = if poses.len() == 1 {
                poses.values().next().cloned().unwrap_or_else(|| WORLD_FRAME.into())
            } else {
                WORLD_FRAME.into()
            };
            frames.set_parent(&parent);
            frames.set(&frame, local_t_sensor);
            let doc = frames.message(unix);
            let r = sh
                .publisher(
                    source,
                    map::TF_STATIC,
                    <syncscan_rosmsg::TfMessage<'_> as syncscan_rosmsg::RosMessage<'_>>::TYPE,
                    false,
                )
                .and_then(|p| p.put(doc));
            drop(st);
            if let Err(e) = r {
                live.errors.fetch_add(1, Relaxed);
                *lock(&live.last_error) = Some(e.to_string());
            }
        }
        Converted::Skipped(why) => {
            if why == map::Skip::PoseSensorInfo {
                if let Some(i) = mapper.info().filter(|i| i.kind == SensorKind::Pose) {
                    let frame = if i.name.is_empty() {
                        mapper.frame()
                    } else {
                        i.name.clone()
                    };
                    lock(&sh.statics).1.insert(spec.topic.clone(), frame);
                }
            }
            *lock(&live.skipped).entry(why.name().to_string()).or_insert(0) += 1;
        }
    }
}
