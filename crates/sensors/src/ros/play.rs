//! Bags as sensors: [`Player`] plays the mapped topics of a bag into Multi-Buffer streams, each
//! with its [`SensorInfo`] in the companion buffer `<topic>.info` (as the protocol bridge does),
//! paced by record time (`rate`) or as fast as possible.
//!
//! A stream's model comes from its first message (a scan's angles, a depth image's
//! `CameraInfo`), so [`Player::open`] reads ahead until every mapped topic has shown one; what it
//! read is kept (up to 256 MiB) and playing goes on with the same pass, so a bag is read once. Stamps
//! are `header.stamp` through a [`ClockStamper`] against the record time (default: a bag
//! recorded with a skewed clock is corrected), or taken as is (`header` / `record`). Messages
//! that cannot be decoded, converted or published are counted as `skipped` (the first few are
//! logged); `Imu` and `NavSatFix` become streams of typed `imu` / `gnss` entries; types without
//! a mapping are listed as skipped streams, never fatal.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use syncscan_core::wire::{
    encode, encode_image_with, encode_point_batch_with, encode_range_image_with, AlignedBuf, EncodeError, GnssFixMsg,
    ImuMsg, Message, Meta, PoseMsg,
};
use syncscan_core::{PointBatchView, Pose, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_rosbag::msg::{normalize_type, AnyMessage, PointCloud2};
use syncscan_rosbag::{Bag, BagError, RawMessage};
use syncscan_sync::{ClockStamper, HullEstimator};

use super::map;

/// How stamps are made.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum StampMode {
    /// `header.stamp` mapped to the record clock by a [`ClockStamper`] (hull estimator).
    Clock,
    /// `header.stamp` as is.
    Header,
    /// The bag's record time as is.
    Record,
}

impl std::str::FromStr for StampMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "clock" => Ok(StampMode::Clock),
            "header" => Ok(StampMode::Header),
            "record" => Ok(StampMode::Record),
            o => Err(format!("stamps {o:?}: clock, header or record")),
        }
    }
}

/// Where entries go.
#[derive(Clone, Debug, PartialEq)]
pub enum PlaySink {
    /// Multi-Buffers `<prefix>.<stream>` (+ `.info`) with this many slots.
    Shm {
        /// Topic prefix.
        prefix: String,
        /// Slots per buffer.
        slots: u32,
    },
    /// Process memory: every encoded entry is kept in [`StreamReport::kept`] (tests).
    Memory,
}

/// What to play and how.
#[derive(Clone, Debug)]
pub struct PlayOptions {
    /// `(topic, stream)` pairs; empty: every topic of a mapped type, streams named after them.
    pub topics: Vec<(String, String)>,
    /// Record-time speed-up (1.0: real time); `None`: as fast as possible.
    pub rate: Option<f64>,
    /// How stamps are made.
    pub stamps: StampMode,
    /// `/tf` chains: the parent frame (the pose stream's world).
    pub parent: Option<String>,
    /// `/tf` chains: the child frame.
    pub child: Option<String>,
    /// Azimuth bins of a Velodyne revolution.
    pub velodyne_columns: u32,
    /// First sensor id; streams are numbered from it.
    pub first_id: u32,
    /// Where entries go.
    pub sink: PlaySink,
    /// Payload bytes [`Player::open`] keeps of what it reads ahead for the streams' first
    /// messages, so playing continues that pass (default 256 MiB). A bag that needs more before
    /// every stream has shown a model is read again from the start to play.
    pub read_ahead_bytes: usize,
}

impl Default for PlayOptions {
    fn default() -> Self {
        PlayOptions {
            topics: Vec::new(),
            rate: Some(1.0),
            stamps: StampMode::Clock,
            parent: None,
            child: None,
            velodyne_columns: 1800,
            first_id: 1,
            sink: PlaySink::Shm {
                prefix: "bag".into(),
                slots: 16,
            },
            read_ahead_bytes: READ_AHEAD_KEEP,
        }
    }
}

/// Why playing failed (before any message: a topic not in the bag, a stream that could not be
/// created). Errors of the bag during play end it and are returned with the report.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlayError {
    /// The bag could not be read.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The options are wrong.
    #[error("rosbag play: {0}")]
    Config(String),
    /// A Multi-Buffer could not be created or written.
    #[error("stream {stream:?}: Multi-Buffer {topic:?}: {detail}")]
    Buffer {
        /// The stream.
        stream: String,
        /// Its topic.
        topic: String,
        /// What failed.
        detail: String,
    },
}

/// One stream's results (`rosbag play --json`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct StreamReport {
    /// The bag topic (`/tf` chains: `/tf`).
    pub topic: String,
    /// The stream name (empty for skipped topics).
    pub stream: String,
    /// The ROS type.
    #[serde(rename = "type")]
    pub msgtype: String,
    /// `range`, `pose`, `image`, `imu`, `gnss` or `skipped`.
    pub kind: &'static str,
    /// Messages of the topic in the bag (played part).
    pub messages: u64,
    /// Entries published.
    pub published: u64,
    /// Messages not published (decode or conversion errors, no slot, not stampable yet).
    pub skipped: u64,
    /// Points published (point batches) or cells with a valid range (range images).
    pub points: u64,
    /// Why a topic is not played, or the first error of a played one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// The Multi-Buffer topic (empty for memory sinks and skipped topics).
    #[serde(skip)]
    pub buffer: String,
    /// The stream's sensor description (skipped topics: none).
    #[serde(skip)]
    pub info: Option<SensorInfo>,
    /// The largest entry of the stream, bytes (its Multi-Buffer's slot capacity; 0 for skipped
    /// topics).
    #[serde(skip)]
    pub capacity: usize,
    /// Memory sink: every entry, in order.
    #[serde(skip)]
    pub kept: Vec<AlignedBuf>,
}

#[derive(Clone, Debug)]
enum Conv {
    Scan {
        n: u32,
    },
    Cloud,
    Depth {
        w: u32,
        h: u32,
    },
    Color {
        format: syncscan_core::PixelFormat,
        w: u32,
        h: u32,
    },
    Velodyne {
        columns: u32,
    },
    Pose,
    Tf {
        parent: String,
        child: String,
    },
    Imu,
    Gnss,
}

enum Out {
    Shm {
        writer: syncscan_shm::Writer,
        _info: syncscan_shm::Writer,
    },
    Memory,
}

struct Stream {
    report: StreamReport,
    conv: Conv,
    info: SensorInfo,
    capacity: usize,
    out: Out,
    seq: u64,
    stamper: ClockStamper<HullEstimator>,
    logged: u32,
}

/// A bag opened for playing.
pub struct Player<'b> {
    bag: &'b Bag,
    streams: Vec<Stream>,
    skipped: Vec<StreamReport>,
    /// Connection index -> stream index.
    by_conn: HashMap<usize, usize>,
    /// `/tf_static` and `/tf` connections feed the tree.
    tf_conns: Vec<usize>,
    tf: map::TfTree,
    opts: PlayOptions,
    converted: Converted,
    /// The read-ahead's messages and the rest of its pass.
    ahead: Ahead<'b>,
}

fn stream_name(topic: &str) -> String {
    let s: String = topic
        .trim_matches('/')
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "root".into()
    } else {
        s
    }
}

fn kind_name(k: SensorKind) -> &'static str {
    k.name()
}

/// The messages of a bag as one pass: what [`first_messages`] read ahead, then the rest of the
/// same iteration, so a bag is read (and, for MCAP, parsed and sorted) once, not once for the
/// read-ahead and again for playing.
type BagIter<'b> = Box<dyn Iterator<Item = Result<RawMessage, BagError>> + 'b>;

/// What the read-ahead left for playing.
enum Ahead<'b> {
    /// Nothing read yet (or the read-ahead gave up keeping what it read): play from the start.
    Fresh,
    /// The messages read ahead, in order, then the rest of that iteration (`None`: it ended).
    Read(
        std::collections::VecDeque<Result<RawMessage, BagError>>,
        Option<BagIter<'b>>,
    ),
}

/// Payload bytes the read-ahead keeps for playing by default ([`PlayOptions::read_ahead_bytes`]);
/// past this it drops them and playing reads the bag again from the start (a topic whose first
/// message comes late in a big bag).
pub const READ_AHEAD_KEEP: usize = 256 << 20;

/// Reads ahead for the first decoded message of each wanted connection, keeping what it read
/// (up to `keep_bytes` payload bytes) so playing continues the same pass.
fn first_messages<'b>(bag: &'b Bag, wanted: &[usize], keep_bytes: usize) -> (HashMap<usize, RawMessage>, Ahead<'b>) {
    let mut found = HashMap::new();
    if wanted.is_empty() {
        return (found, Ahead::Fresh);
    }
    let mut it = bag.messages();
    let mut kept = std::collections::VecDeque::new();
    let mut bytes = 0usize;
    let mut keep = true;
    let mut ended = true;
    for m in it.by_ref() {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                if keep {
                    kept.push_back(Err(e));
                }
                break;
            }
        };
        let first = wanted.contains(&m.conn) && !found.contains_key(&m.conn) && bag.decode(&m).ok().flatten().is_some();
        if first {
            found.insert(m.conn, m.clone());
        }
        if keep {
            bytes = bytes.saturating_add(m.data.bytes().len());
            if bytes > keep_bytes {
                keep = false;
                kept.clear();
            } else {
                kept.push_back(Ok(m));
            }
        }
        if first && found.len() == wanted.len() {
            ended = false;
            break;
        }
    }
    let ahead = if keep {
        Ahead::Read(kept, (!ended).then_some(it))
    } else {
        Ahead::Fresh
    };
    (found, ahead)
}

impl<'b> Player<'b> {
    /// Maps the topics, reads each one's first message for its model and creates the streams.
    pub fn open(bag: &'b Bag, opts: PlayOptions) -> Result<Player<'b>, PlayError> {
        let conns = bag.connections();
        // Which topics, under which stream names.
        let mut wanted: Vec<(String, String)> = if opts.topics.is_empty() {
            let mut v: Vec<(String, String)> = Vec::new();
            for c in conns {
                if !v.iter().any(|(t, _)| *t == c.topic) && c.topic != "/tf_static" {
                    v.push((c.topic.clone(), stream_name(&c.topic)));
                }
            }
            v
        } else {
            for (t, _) in &opts.topics {
                if !conns.iter().any(|c| &c.topic == t) {
                    let known: Vec<&str> = conns.iter().map(|c| c.topic.as_str()).collect();
                    return Err(PlayError::Config(format!(
                        "topic {t:?} is not in the bag (topics: {})",
                        known.join(", ")
                    )));
                }
            }
            opts.topics.clone()
        };
        wanted.sort();
        let mut player = Player {
            bag,
            streams: Vec::new(),
            skipped: Vec::new(),
            by_conn: HashMap::new(),
            tf_conns: Vec::new(),
            tf: map::TfTree::new(),
            opts: opts.clone(),
            converted: Converted::default(),
            ahead: Ahead::Fresh,
        };
        // Topics of a type whose model comes from a first message.
        let ty = |ci: usize| normalize_type(&conns[ci].msgtype);
        let camera_info_for = |topic: &str| -> Option<usize> {
            let ns = topic.rsplit_once('/').map_or("", |(a, _)| a);
            conns.iter().position(|c| {
                normalize_type(&c.msgtype) == "sensor_msgs/msg/CameraInfo"
                    && c.topic.rsplit_once('/').map_or("", |(a, _)| a) == ns
            })
        };
        let mut need = Vec::new();
        for (topic, _) in &wanted {
            for (ci, c) in conns.iter().enumerate() {
                if &c.topic == topic {
                    match ty(ci).as_str() {
                        "sensor_msgs/msg/LaserScan" | "sensor_msgs/msg/PointCloud2" | "sensor_msgs/msg/Image" => {
                            need.push(ci);
                            if ty(ci) == "sensor_msgs/msg/Image" {
                                if let Some(cam) = camera_info_for(topic) {
                                    need.push(cam);
                                }
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
        need.sort_unstable();
        need.dedup();
        let (firsts, ahead) = first_messages(bag, &need, opts.read_ahead_bytes);
        player.ahead = ahead;
        let mut next_id = opts.first_id;
        for (topic, stream) in wanted {
            let cis: Vec<usize> = (0..conns.len()).filter(|&i| conns[i].topic == topic).collect();
            let ci = cis[0];
            let msgtype = conns[ci].msgtype.clone();
            let messages: u64 = cis.iter().map(|&i| conns[i].count).sum();
            let skip = |note: String| StreamReport {
                topic: topic.clone(),
                stream: String::new(),
                msgtype: msgtype.clone(),
                kind: "skipped",
                messages,
                published: 0,
                skipped: messages,
                points: 0,
                note: Some(note),
                buffer: String::new(),
                info: None,
                capacity: 0,
                kept: Vec::new(),
            };
            let first = cis.iter().find_map(|i| firsts.get(i));
            let first_msg = first.and_then(|m| bag.decode(m).ok().flatten());
            let planned: Result<(Conv, SensorKind, SensorModel, usize), String> = match ty(ci).as_str() {
                "sensor_msgs/msg/LaserScan" => match &first_msg {
                    Some(AnyMessage::LaserScan(s)) => {
                        let (nu, nv, model) = map::laser_scan_model(s);
                        Ok((
                            Conv::Scan { n: nv },
                            SensorKind::Range,
                            SensorModel::Range { nu, nv, model },
                            64 + 8 + 4 * nv as usize,
                        ))
                    }
                    _ => Err("no decodable message".into()),
                },
                "sensor_msgs/msg/PointCloud2" => match &first_msg {
                    Some(AnyMessage::PointCloud2(c)) => {
                        // Points and intensities; twice the first cloud for larger ones later.
                        let n = c.width as usize * c.height as usize;
                        Ok((
                            Conv::Cloud,
                            SensorKind::Range,
                            SensorModel::None,
                            (64 + 32 + 16 * n) * 2 + 4096,
                        ))
                    }
                    _ => Err("no decodable message".into()),
                },
                "sensor_msgs/msg/Image" => match &first_msg {
                    Some(AnyMessage::Image(img)) if map::is_depth(&img.encoding) => {
                        let cam = camera_info_for(&topic)
                            .and_then(|c| firsts.get(&c))
                            .and_then(|m| bag.decode(m).ok().flatten());
                        match cam {
                            Some(AnyMessage::CameraInfo(ci)) => match map::depth_model(&ci) {
                                Ok((nu, nv, model)) if nu == img.height && nv == img.width => Ok((
                                    Conv::Depth { w: nv, h: nu },
                                    SensorKind::Range,
                                    SensorModel::Range { nu, nv, model },
                                    64 + 8 + 4 * (nu * nv) as usize,
                                )),
                                Ok((nu, nv, _)) => Err(format!(
                                    "CameraInfo is {nv} x {nu}, the depth image {} x {}",
                                    img.width, img.height
                                )),
                                Err(e) => Err(e),
                            },
                            _ => Err("a depth image needs a CameraInfo topic in its namespace".into()),
                        }
                    }
                    Some(AnyMessage::Image(img)) => match map::pixel_format(&img.encoding) {
                        Some(format) => {
                            let (w, h) = (img.width, img.height);
                            let model = SensorModel::Camera(syncscan_core::CameraModel {
                                width: w,
                                height: h,
                                fx: 0.0,
                                fy: 0.0,
                                cx: 0.0,
                                cy: 0.0,
                            });
                            let cam = camera_info_for(&topic)
                                .and_then(|c| firsts.get(&c))
                                .and_then(|m| bag.decode(m).ok().flatten());
                            let model = match cam {
                                Some(AnyMessage::CameraInfo(ci)) => SensorModel::Camera(syncscan_core::CameraModel {
                                    width: w,
                                    height: h,
                                    fx: ci.k[0],
                                    fy: ci.k[4],
                                    cx: ci.k[2],
                                    cy: ci.k[5],
                                }),
                                _ => model,
                            };
                            Ok((
                                Conv::Color { format, w, h },
                                SensorKind::Image,
                                model,
                                64 + 16 + (w * h) as usize * format.bytes_per_pixel(),
                            ))
                        }
                        None => Err(format!(
                            "image encoding {:?} is not mapped (rgb8, bgr8, mono8, mono16, 16UC1, 32FC1)",
                            img.encoding
                        )),
                    },
                    _ => Err("no decodable message".into()),
                },
                "velodyne_msgs/msg/VelodyneScan" => {
                    let c = opts.velodyne_columns;
                    Ok((
                        Conv::Velodyne { columns: c },
                        SensorKind::Range,
                        SensorModel::Range {
                            nu: 16,
                            nv: c,
                            model: map::velodyne_model(c),
                        },
                        64 + 8 + 4 * 16 * c as usize,
                    ))
                }
                "geometry_msgs/msg/PoseStamped" | "nav_msgs/msg/Odometry" => {
                    Ok((Conv::Pose, SensorKind::Pose, SensorModel::None, 256))
                }
                "tf2_msgs/msg/TFMessage" => match (&opts.parent, &opts.child) {
                    (Some(p), Some(c)) => Ok((
                        Conv::Tf {
                            parent: p.clone(),
                            child: c.clone(),
                        },
                        SensorKind::Pose,
                        SensorModel::None,
                        256,
                    )),
                    _ => Err("a tf topic becomes a pose stream given a parent and a child frame (--parent, --child; params parent, child)".into()),
                },
                "sensor_msgs/msg/Imu" => Ok((Conv::Imu, SensorKind::Imu, SensorModel::None, 64 + 37 * 8)),
                "sensor_msgs/msg/NavSatFix" => Ok((Conv::Gnss, SensorKind::Gnss, SensorModel::None, 64 + 13 * 8)),
                _ => Err("type not mapped".into()),
            };
            let (conv, kind, model, capacity) = match planned {
                Ok(p) => p,
                Err(note) => {
                    player.skipped.push(skip(note));
                    continue;
                }
            };
            let info = SensorInfo {
                id: next_id,
                name: stream.clone(),
                kind,
                sync: SyncKind::Unsynced,
                latency_ns: 0,
                local_t_sensor: Pose::identity(),
                model,
            };
            next_id += 1;
            let capacity = capacity.next_multiple_of(8);
            let (out, buffer) = open_out(&opts.sink, &stream, &info, capacity)?;
            let si = player.streams.len();
            for &i in &cis {
                player.by_conn.insert(i, si);
            }
            if matches!(conv, Conv::Tf { .. }) {
                for (i, c) in conns.iter().enumerate() {
                    if (c.topic == "/tf_static" || c.topic == "/tf")
                        && normalize_type(&c.msgtype) == "tf2_msgs/msg/TFMessage"
                    {
                        player.tf_conns.push(i);
                    }
                }
            }
            player.streams.push(Stream {
                report: StreamReport {
                    topic: topic.clone(),
                    stream: stream.clone(),
                    msgtype,
                    kind: kind_name(kind),
                    messages,
                    published: 0,
                    skipped: 0,
                    points: 0,
                    note: None,
                    buffer,
                    info: Some(info.clone()),
                    capacity,
                    kept: Vec::new(),
                },
                conv,
                info,
                capacity,
                out,
                seq: 0,
                stamper: ClockStamper::new(HullEstimator::default(), 0),
                logged: 0,
            });
        }
        if player.streams.is_empty() && !opts.topics.is_empty() {
            let why: Vec<String> = player
                .skipped
                .iter()
                .map(|s| format!("{}: {}", s.topic, s.note.clone().unwrap_or_default()))
                .collect();
            return Err(PlayError::Config(format!(
                "no topic can be played ({})",
                why.join("; ")
            )));
        }
        Ok(player)
    }

    /// The streams to be published, as reports (before [`Player::run`]: counts 0).
    pub fn streams(&self) -> Vec<&StreamReport> {
        self.streams.iter().map(|s| &s.report).collect()
    }

    /// Plays every message; returns the per-stream reports (played streams first, then the
    /// skipped topics) and the bag error that ended playing early, if any.
    pub fn run(mut self, stop: Option<&std::sync::atomic::AtomicBool>) -> (Vec<StreamReport>, Option<BagError>) {
        let wall0 = Instant::now();
        let mut t0: Option<i64> = None;
        let rate = self.opts.rate;
        let stamps = self.opts.stamps;
        let error = self.each(
            stop,
            |s, e| {
                if let Some(rate) = rate {
                    let t0 = *t0.get_or_insert(e.log_time);
                    let due = Duration::from_nanos(((e.log_time - t0).max(0) as f64 / rate) as u64);
                    if let Some(wait) = due.checked_sub(wall0.elapsed()) {
                        std::thread::sleep(wait);
                    }
                }
                let stamp = match stamps {
                    StampMode::Record => Stamp(e.log_time),
                    StampMode::Header => Stamp(e.device_ns),
                    StampMode::Clock => s.stamper.stamp_ns(e.device_ns, Stamp(e.log_time)),
                };
                let meta = Meta {
                    sensor_id: s.info.id,
                    sequence: s.seq,
                    stamp,
                    sync: s.info.sync,
                };
                // A cloud is converted straight into the slot.
                let valid = match &mut s.out {
                    Out::Shm { writer, .. } => {
                        let mut loan = writer.loan().map_err(|e| e.to_string())?;
                        let (n, valid) = e.encode(&meta, loan.buf_mut()).map_err(|e| e.to_string())?;
                        loan.publish(n, stamp).map_err(|e| e.to_string())?;
                        valid
                    }
                    Out::Memory => {
                        let mut buf = AlignedBuf::zeroed(s.capacity);
                        let (n, valid) = e.encode(&meta, buf.as_mut_slice()).map_err(|e| e.to_string())?;
                        s.report.kept.push(AlignedBuf::from_bytes(&buf.as_slice()[..n]));
                        valid
                    }
                };
                s.seq += 1;
                s.report.published += 1;
                s.report.points += valid;
                Ok(true)
            },
            true,
        );
        let mut out: Vec<StreamReport> = self.streams.into_iter().map(|s| s.report).collect();
        out.extend(self.skipped);
        (out, error)
    }

    /// Converts every message of the mapped topics, in record-time order, and hands each
    /// convertible one to `f` (without pacing or stamping: the caller does both, as the
    /// `rosbag` driver of the protocol bridge does); `f` returns `false` to stop. Messages that
    /// fail to decode or convert are counted as skipped on their stream and logged (the first
    /// few). Returns the per-stream reports (`published` counts the entries handed to `f`) and
    /// the bag error that ended the pass early, if any.
    pub fn convert_all(
        mut self,
        stop: Option<&std::sync::atomic::AtomicBool>,
        mut f: impl FnMut(&PlayEntry<'_>) -> bool,
    ) -> (Vec<StreamReport>, Option<BagError>) {
        let error = self.each(
            stop,
            |s, e| {
                s.report.published += 1;
                s.report.points += e.data.valid;
                Ok(f(e))
            },
            false,
        );
        let mut out: Vec<StreamReport> = self.streams.into_iter().map(|s| s.report).collect();
        out.extend(self.skipped);
        (out, error)
    }

    /// The shared loop of [`Player::run`] and [`Player::convert_all`]: routes, decodes and
    /// converts each message, then calls `f`; an error of either counts the message skipped,
    /// `Ok(false)` from `f` ends the pass. `direct`: a point cloud is only checked here and
    /// converted by [`PlayEntry::encode`], into the entry's destination.
    fn each(
        &mut self,
        stop: Option<&std::sync::atomic::AtomicBool>,
        mut f: impl FnMut(&mut Stream, &PlayEntry<'_>) -> Result<bool, String>,
        direct: bool,
    ) -> Option<BagError> {
        let bag = self.bag;
        let tf_stream = self.streams.iter().position(|s| matches!(s.conv, Conv::Tf { .. }));
        let messages: BagIter<'_> = match std::mem::replace(&mut self.ahead, Ahead::Fresh) {
            Ahead::Fresh => bag.messages(),
            Ahead::Read(kept, Some(rest)) => Box::new(kept.into_iter().chain(rest)),
            Ahead::Read(kept, None) => Box::new(kept.into_iter()),
        };
        for m in messages {
            if stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
                break;
            }
            let m = match m {
                Ok(m) => m,
                Err(e) => return Some(e),
            };
            // `/tf_static` feeds the tf stream's tree without being a mapped topic.
            let si = match self.by_conn.get(&m.conn) {
                Some(&si) => si,
                None if self.tf_conns.contains(&m.conn) => match tf_stream {
                    Some(si) => si,
                    None => continue,
                },
                None => continue,
            };
            let s = &mut self.streams[si];
            let r = (|| {
                let msg = bag.decode(&m).map_err(|e| e.to_string())?.ok_or("type not decodable")?;
                let device_ns = match (&msg, msg.header().map(|h| h.stamp.as_nanos())) {
                    (_, Some(h)) => h,
                    (AnyMessage::TfMessage(tf), None) => {
                        tf.transforms.last().map_or(m.log_time, |t| t.header.stamp.as_nanos())
                    }
                    _ => m.log_time,
                };
                convert(&s.conv, &mut self.tf, &msg, &mut self.converted, direct)?;
                if self.converted.is_empty() {
                    return Ok(true);
                }
                let cloud = match (&self.converted.shape, &msg) {
                    (Shape::Cloud(_), AnyMessage::PointCloud2(c)) => Some(c),
                    _ => None,
                };
                let e = PlayEntry {
                    stream: si,
                    log_time: m.log_time,
                    device_ns,
                    index: m.index,
                    data: &self.converted,
                    cloud,
                };
                f(s, &e)
            })();
            match r {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => {
                    s.report.skipped += 1;
                    if s.report.note.is_none() {
                        s.report.note = Some(e.clone());
                    }
                    if s.logged < 5 {
                        s.logged += 1;
                        tracing::warn!("rosbag play: {} message {}: {e}", s.report.topic, m.index);
                    }
                }
            }
        }
        None
    }
}

/// One converted message, as [`Player::convert_all`] hands it out.
#[derive(Debug)]
pub struct PlayEntry<'a> {
    /// The stream's index in [`Player::streams`].
    pub stream: usize,
    /// The bag's record time, ns.
    pub log_time: i64,
    /// The message's `header.stamp` (a tf message: its last transform's), else the record
    /// time, ns.
    pub device_ns: i64,
    /// The message's position in the bag.
    pub index: u64,
    /// The converted payload.
    pub data: &'a Converted,
    /// A point cloud left to [`PlayEntry::encode`] (the conversion checked its layout).
    cloud: Option<&'a PointCloud2<'a>>,
}

impl PlayEntry<'_> {
    /// Encodes the entry with `meta` into `buf` (8-aligned; a point cloud is converted straight
    /// into it); returns the bytes written and the points or valid cells of the entry.
    pub fn encode(&self, meta: &Meta, buf: &mut [u8]) -> Result<(usize, u64), EncodeError> {
        match (&self.data.shape, self.cloud) {
            (Shape::Cloud(layout), Some(c)) => {
                let mut k = 0;
                let direct =
                    encode_point_batch_with(meta, [0.0; 3], layout.points(), layout.has_intensity(), buf, |p, i| {
                        k = layout.write(c, p, i);
                        k
                    });
                match direct {
                    Ok(n) => Ok((n, k as u64)),
                    // No room for every point of the cloud: its finite ones may fit.
                    Err(EncodeError::BufferTooSmall { .. }) => {
                        let (mut pts, mut ints) = (Vec::new(), Vec::new());
                        map::cloud_points(c, &mut pts, &mut ints).map_err(|detail| EncodeError::Unrepresentable {
                            what: "point cloud",
                            detail,
                        })?;
                        let batch = Message::PointBatch(PointBatchView {
                            origin: [0.0; 3],
                            points: &pts,
                            intensity: &ints,
                        });
                        Ok((encode(&batch, meta, buf)?, pts.len() as u64))
                    }
                    Err(e) => Err(e),
                }
            }
            _ => Ok((self.data.encode(meta, buf)?, self.data.valid)),
        }
    }
}

#[derive(Clone, Debug, Default)]
enum Shape {
    #[default]
    Nothing,
    Range(u32, u32),
    Points,
    /// A point cloud with this layout, converted at encoding ([`PlayEntry::encode`]).
    Cloud(Box<map::CloudLayout>),
    Image(u32, u32, syncscan_core::PixelFormat),
    Pose(Pose),
    // Boxed: the shape travels by value through the driver's queue.
    Imu(Box<ImuMsg>),
    Gnss(Box<GnssFixMsg>),
}

/// A message converted to syncscan data, ready to be encoded into an entry (its buffers are
/// reused from message to message; `clone_from` reuses the target's).
#[derive(Debug, Default)]
pub struct Converted {
    shape: Shape,
    cells: Vec<f32>,
    points: Vec<[f32; 3]>,
    /// Per-point intensities of a point batch (empty: the cloud has none).
    intensity: Vec<f32>,
    pixels: Vec<u8>,
    /// Points of a point batch, or cells with a valid range of a range image.
    pub valid: u64,
}

impl Clone for Converted {
    fn clone(&self) -> Self {
        let mut c = Converted::default();
        c.clone_from(self);
        c
    }

    fn clone_from(&mut self, src: &Self) {
        self.shape = src.shape.clone();
        self.valid = src.valid;
        self.cells.clone_from(&src.cells);
        self.points.clone_from(&src.points);
        self.intensity.clone_from(&src.intensity);
        self.pixels.clone_from(&src.pixels);
    }
}

impl Converted {
    /// Whether there is nothing to publish (a tf message that did not touch the chain).
    pub fn is_empty(&self) -> bool {
        matches!(self.shape, Shape::Nothing)
    }

    /// Encodes the entry with `meta` into `buf` (8-aligned); returns the bytes written.
    pub fn encode(&self, meta: &Meta, buf: &mut [u8]) -> Result<usize, EncodeError> {
        match &self.shape {
            Shape::Range(nu, nv) => encode_range_image_with(meta, *nu, *nv, buf, |c| c.copy_from_slice(&self.cells)),
            Shape::Points => encode(
                &Message::PointBatch(PointBatchView {
                    origin: [0.0; 3],
                    points: &self.points,
                    intensity: &self.intensity,
                }),
                meta,
                buf,
            ),
            Shape::Image(w, h, f) => encode_image_with(meta, *w, *h, *w * f.bytes_per_pixel() as u32, *f, buf, |d| {
                d.copy_from_slice(&self.pixels)
            }),
            Shape::Pose(p) => encode(
                &Message::Pose(PoseMsg {
                    quality: 1.0,
                    world_t_local: *p,
                }),
                meta,
                buf,
            ),
            Shape::Imu(m) => encode(&Message::Imu(**m), meta, buf),
            Shape::Gnss(g) => encode(&Message::GnssFix(**g), meta, buf),
            Shape::Cloud(_) => Err(EncodeError::Unrepresentable {
                what: "point cloud",
                detail: "converted only by PlayEntry::encode".into(),
            }),
            Shape::Nothing => Ok(0),
        }
    }
}

/// Converts one decoded message for a stream into `out` (`Shape::Nothing`: nothing to publish).
fn convert(
    conv: &Conv,
    tf: &mut map::TfTree,
    msg: &AnyMessage<'_>,
    out: &mut Converted,
    direct: bool,
) -> Result<(), String> {
    out.shape = Shape::Nothing;
    out.valid = 0;
    let (sf, sb, sp, si) = (&mut out.cells, &mut out.pixels, &mut out.points, &mut out.intensity);
    let shape = match (conv, msg) {
        (Conv::Scan { n }, AnyMessage::LaserScan(x)) => {
            if x.ranges.len() != *n as usize {
                return Err(format!("scan has {} ranges, the stream {n}", x.ranges.len()));
            }
            sf.resize(*n as usize, 0.0);
            out.valid = map::laser_scan_cells(x, sf);
            Shape::Range(1, *n)
        }
        (Conv::Cloud, AnyMessage::PointCloud2(c)) if direct => Shape::Cloud(Box::new(map::CloudLayout::new(c)?)),
        (Conv::Cloud, AnyMessage::PointCloud2(c)) => {
            sp.clear();
            si.clear();
            map::cloud_points(c, sp, si)?;
            out.valid = sp.len() as u64;
            Shape::Points
        }
        (Conv::Depth { w, h }, AnyMessage::Image(img)) => {
            sf.resize((*w * *h) as usize, 0.0);
            out.valid = map::depth_cells(img, sf)?;
            Shape::Range(*h, *w)
        }
        (Conv::Color { format, w, h }, AnyMessage::Image(img)) => {
            if img.width != *w || img.height != *h || map::pixel_format(&img.encoding) != Some(*format) {
                return Err(format!(
                    "image {} x {} {} differs from the stream's first",
                    img.width, img.height, img.encoding
                ));
            }
            sb.resize((*w * *h) as usize * format.bytes_per_pixel(), 0);
            map::image_pixels(img, *format, sb)?;
            Shape::Image(*w, *h, *format)
        }
        (Conv::Velodyne { columns }, AnyMessage::VelodyneScan(v)) => {
            sf.resize(16 * *columns as usize, 0.0);
            out.valid = map::velodyne_cells(v, *columns, sf)?;
            Shape::Range(16, *columns)
        }
        (Conv::Pose, AnyMessage::PoseStamped(p)) => Shape::Pose(map::pose(&p.pose)?),
        (Conv::Pose, AnyMessage::Odometry(o)) => Shape::Pose(map::pose(&o.pose.pose)?),
        (Conv::Imu, AnyMessage::Imu(m)) => Shape::Imu(Box::new(map::imu(m))),
        (Conv::Gnss, AnyMessage::NavSatFix(m)) => Shape::Gnss(Box::new(map::gnss_fix(m))),
        (Conv::Tf { parent, child }, AnyMessage::TfMessage(m)) => {
            let touched = tf.update(m);
            match tf.lookup(parent, child) {
                Some((p, chain)) if touched.iter().any(|t| chain.contains(t)) => Shape::Pose(p),
                _ => Shape::Nothing,
            }
        }
        (_, other) => return Err(format!("unexpected {} on the stream", other.type_name())),
    };
    out.shape = shape;
    Ok(())
}

fn open_out(sink: &PlaySink, stream: &str, info: &SensorInfo, capacity: usize) -> Result<(Out, String), PlayError> {
    match sink {
        PlaySink::Memory => Ok((Out::Memory, String::new())),
        PlaySink::Shm { prefix, slots } => {
            let topic = format!("{prefix}.{stream}");
            let err = |topic: &str, detail: String| PlayError::Buffer {
                stream: stream.into(),
                topic: topic.into(),
                detail,
            };
            let msg = Message::SensorInfo(std::borrow::Cow::Borrowed(info));
            let info_topic = format!("{topic}.info");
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
                Out::Shm {
                    writer,
                    _info: info_writer,
                },
                topic,
            ))
        }
    }
}
