//! Writing ROS 2 bags: a syncscan MCAP recording (one file or its split parts) as a rosbag2
//! directory that `ros2 bag play`, RViz, Foxglove, `rosbags` and `mcap-ros2-support` read.
//!
//! # Input
//! The raw channels `syncscan/<topic>` (message encoding `syncscan-wire-v1`) of the recording:
//! every Multi-Buffer entry unchanged as a `syncscan_core::wire` message, and each stream's
//! `SensorInfo` on `<topic>.info` (or on the stream itself). The Foxglove channels beside them
//! are read only for the entries the recorder stored once (images, range images, mesh deltas:
//! the rest of their bytes; see `syncscan_record::entries`). Several files (`recording.mcap`, `recording_1.mcap`, ...) are read in the order
//! given, as one recording.
//!
//! # Output
//! `OUT_DIR/metadata.yaml` (rosbag2 format version 9, storage `mcap`) and
//! `OUT_DIR/<name>_0.mcap` (profile `ros2`, `ros2msg` schemas with the full concatenated
//! definitions, `cdr` messages, zstd chunks; channel metadata `offered_qos_profiles` and
//! `topic_type_hash`; a `rosbag2` metadata record with the serialized metadata, as rosbag2 writes).
//!
//! A stream `P.S` (run prefix `P`, common to every recorded stream, is dropped; each dotted part
//! becomes a ROS name part, characters other than `[A-Za-z0-9_]` become `_`) gives:
//!
//! | entry | topic | type |
//! | --- | --- | --- |
//! | range image | `/S` | `sensor_msgs/PointCloud2`: the valid cells mapped to the sensor frame (x y z float32), `frame_id` the sensor |
//! | image | `/S/image`, `/S/camera_info` | `sensor_msgs/Image`, `sensor_msgs/CameraInfo` (pinhole, no distortion; only with a camera model) |
//! | pose (quality > 0) | `/S`, `/tf` | `geometry_msgs/PoseStamped` in `world`; `tf2_msgs/TFMessage` `world` → the local frame |
//! | point batch | `/S` | `sensor_msgs/PointCloud2` in `world` (x y z float32, and intensity float32 when the batch has intensities) |
//! | imu | `/S` | `sensor_msgs/Imu`, `frame_id` the sensor, every field as recorded |
//! | gnss fix | `/S` | `sensor_msgs/NavSatFix`, `frame_id` the sensor, every field as recorded |
//! | mesh chunk | `/S` | `visualization_msgs/Marker` `TRIANGLE_LIST` in `world`, ns `mesh`, `DELETE` for a removal |
//! | sensor info (range, image, imu, gnss) | `/tf_static` | `tf2_msgs/TFMessage`: every sensor's `local_T_sensor` known so far |
//!
//! A stream with entries of several of these kinds keeps `/S` for the first and gets
//! `/S/<kind>` (`range_image`, `pose`, `point_batch`, `mesh_chunk`, `imu`, `gnss_fix`) for the
//! others.
//!
//! Skipped (no ROS counterpart), counted per reason in [`ExportSummary::skipped_by_reason`]:
//! sync pulses, opaque bytes, entries that do not decode, poses of quality 0 (not valid), range
//! images of a stream without a range model or not fitting it, the sensor info of pose streams.
//! Every other entry is exactly one message on its main topic, so per-topic counts are the
//! recording's entry counts of that kind.
//!
//! # Frames
//! The local frame of a pose stream is its `SensorInfo` name (else its ROS name). `/tf` carries
//! each pose stream's `world_T_local` (parent `world`). `/tf_static` carries each range and image
//! sensor's `local_T_sensor` with the local frame of *the* pose stream as parent: the one named
//! by [`ExportOptions::pose_stream`], else the recording's only pose stream; with none (or several
//! and none named) the parent is `world`. Sensor frames are the sensors' `SensorInfo` names.
//!
//! # Time
//! ROS times are Unix epoch. The bag's log (receive) times are the recording's log times, which
//! are the entries' arrival at the recorder (wall clock). `header.stamp` is the entry's global
//! stamp plus the recording's wall-clock offset: the MCAP metadata record `syncscan` key
//! `wall_clock_offset_ns` when the recording has one, else the smallest `log_time - stamp` over
//! the recording's data entries (arrival is never before acquisition, so this is the wall clock
//! of global time 0 within the recorder's smallest latency; stamps keep their exact spacing).
//! `/tf_static` messages are stamped with their log time.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use syncscan_core::wire::{self, AlignedBuf, GnssFixMsg, ImuMsg, MeshChunkView, Message, MsgType};
use syncscan_core::{
    range, CameraModel, ImageView, PixelFormat, PointBatchView, Pose as CorePose, SensorInfo, SensorKind, SensorModel,
};
use syncscan_rosmsg::{
    defs, CameraInfo, ColorRgba, Encoding, Header, Image, Imu, Marker, MsgWriter, NavSatFix, NavSatStatus, Point,
    PointCloud2, PointField, Pose, PoseStamped, Quaternion, RegionOfInterest, RosMessage, TfMessage, Time, Transform,
    TransformStamped, Vector3,
};

mod read;

/// The message encoding of the raw wire channels (`syncscan_record::WIRE_ENCODING`).
pub const WIRE_ENCODING: &str = "syncscan-wire-v1";
/// The prefix of the raw wire channels (`syncscan_record::WIRE_CHANNEL_PREFIX`).
pub const WIRE_CHANNEL_PREFIX: &str = "syncscan/";
/// The MCAP metadata record that may carry the recording's wall-clock offset.
pub const OFFSET_METADATA: &str = "syncscan";
/// Its key: Unix-epoch nanoseconds of global time 0 (`unix = stamp + offset`).
pub const OFFSET_KEY: &str = "wall_clock_offset_ns";
/// The world frame.
pub const WORLD_FRAME: &str = "world";
/// The rosbag2 metadata format version written.
pub const ROSBAG2_VERSION: u32 = 9;
/// The marker namespace of mesh chunks.
pub const MESH_NS: &str = "mesh";

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    /// No recording was given.
    #[error("no recording given")]
    NoInput,
    /// A file could not be read or written.
    #[error("{path}: {detail}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        detail: String,
    },
    /// A recording is not a readable MCAP file.
    #[error("{path}: not a readable MCAP recording: {detail}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP reader's message.
        detail: String,
    },
    /// The recordings hold no `syncscan/<topic>` wire channel.
    #[error("{paths}: no {WIRE_CHANNEL_PREFIX}<topic> channel ({WIRE_ENCODING}): not a syncscan recording")]
    NotARecording {
        /// The files, comma-separated.
        paths: String,
    },
    /// The output directory exists and is not empty.
    #[error("{path}: exists and is not empty (a rosbag2 directory is written into a new or empty directory)")]
    OutDirNotEmpty {
        /// The directory.
        path: PathBuf,
    },
    /// [`ExportOptions::pose_stream`] names no pose stream of the recording.
    #[error("pose stream {name:?} is not in the recording (its pose streams: {available})")]
    UnknownPoseStream {
        /// The name given.
        name: String,
        /// The pose streams found.
        available: String,
    },
    /// Writing the MCAP storage file failed.
    #[error("{path}: writing MCAP: {detail}")]
    Write {
        /// The storage file.
        path: PathBuf,
        /// The writer's message.
        detail: String,
    },
    /// A built-in message definition is missing (a bug).
    #[error("message definition: {0}")]
    Definition(#[from] syncscan_rosmsg::DefError),
}

/// Options of [`export`].
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// The pose stream whose local frame every sensor is mounted on (its ROS name without `/`,
    /// its recorded topic, or its sensor name); default: the recording's only pose stream.
    pub pose_stream: Option<String>,
    /// zstd-compressed chunks (default true).
    pub compress: bool,
    /// Stem of the storage file (`<name>_0.mcap`); default: the output directory's name.
    pub name: Option<String>,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            pose_stream: None,
            compress: true,
            name: None,
        }
    }
}

/// One topic of the exported bag.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ExportedTopic {
    /// The ROS topic.
    pub topic: String,
    /// The ROS 2 type (`sensor_msgs/msg/PointCloud2`).
    #[serde(rename = "type")]
    pub msgtype: String,
    /// Messages written.
    pub messages: u64,
    /// The recorded stream it comes from (empty for `/tf` and `/tf_static`).
    pub stream: String,
}

/// How header stamps were put on the Unix epoch.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeSource {
    /// The recording's `syncscan` / `wall_clock_offset_ns` metadata.
    Metadata,
    /// The smallest `log_time - stamp` of the recording.
    LogTime,
}

/// What [`export`] wrote.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ExportSummary {
    /// The rosbag2 directory.
    pub out_dir: PathBuf,
    /// Its MCAP storage file.
    pub storage_file: PathBuf,
    /// Per topic, sorted by topic.
    pub topics: Vec<ExportedTopic>,
    /// Raw entries read.
    pub entries: u64,
    /// Raw entries with no ROS counterpart.
    pub skipped: u64,
    /// `skipped` per reason (`sync_pulse`, `bytes`, `undecodable`, `pose_not_valid`,
    /// `range_without_model`, `range_not_fitting_model`, `pose_sensor_info`).
    pub skipped_by_reason: BTreeMap<String, u64>,
    /// Messages written in all.
    pub messages: u64,
    /// First log time, Unix ns.
    pub start_ns: u64,
    /// Last minus first log time, ns.
    pub duration_ns: u64,
    /// Added to global stamps to get Unix time, ns.
    pub time_offset_ns: i64,
    /// Where the offset comes from.
    pub time_source: TimeSource,
    /// The frame `/tf_static` mounts sensors on.
    pub sensor_parent_frame: String,
}

/// One raw wire entry of a recording.
struct Entry<'a> {
    topic: &'a str,
    log_time: u64,
    data: &'a [u8],
}

fn io_err(path: &Path, e: std::io::Error) -> ExportError {
    ExportError::Io {
        path: path.to_path_buf(),
        detail: e.to_string(),
    }
}

fn wire_topic(ch: &mcap::records::Channel) -> Option<String> {
    wire_topic_of(&ch.message_encoding, &ch.metadata, &ch.topic)
}

/// The recorded topic of a channel with this encoding, metadata and MCAP topic (`None`: not a
/// wire channel).
fn wire_topic_of(encoding: &str, metadata: &BTreeMap<String, String>, topic: &str) -> Option<String> {
    if encoding != WIRE_ENCODING {
        return None;
    }
    metadata
        .get("syncscan.topic")
        .cloned()
        .or_else(|| topic.strip_prefix(WIRE_CHANNEL_PREFIX).map(str::to_owned))
}

/// Calls `f` with every wire entry of the file `path`, in file order, then returns the file's
/// `syncscan` metadata offset if it has one. The file is streamed: each chunk is decompressed
/// once, on a reader thread ahead of `f` ([`read`]). The `mcap` crate can panic on some malformed
/// inputs: the reader thread's panic is an error (the panic message silenced while reading).
fn for_each_entry(
    path: &Path,
    f: &mut dyn FnMut(Entry<'_>) -> Result<(), ExportError>,
) -> Result<Option<i64>, ExportError> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let result = (|| {
        let mut blocks = read::Blocks::open(path)?;
        let mut topics: HashMap<u16, Option<String>> = HashMap::new();
        // The recorder stores an image, range image or mesh delta once: the raw channel keeps
        // its first bytes, the Foxglove message beside it the rest; `Entries` rebuilds it.
        let mut channels: HashMap<u16, Arc<mcap::Channel<'static>>> = HashMap::new();
        let mut entries = syncscan_record::Entries::new();
        let mut offset = None;
        while let Some(block) = blocks.next_block() {
            let block = block?;
            for item in read::items(path, &block) {
                match item? {
                    read::Item::Channel(c) => {
                        topics.insert(c.id, wire_topic(&c));
                        channels.insert(
                            c.id,
                            Arc::new(mcap::Channel {
                                id: c.id,
                                topic: c.topic.clone(),
                                schema: None,
                                message_encoding: c.message_encoding.clone(),
                                metadata: c.metadata.clone(),
                            }),
                        );
                    }
                    read::Item::Metadata(m) => {
                        if m.name == OFFSET_METADATA {
                            offset = m.metadata.get(OFFSET_KEY).and_then(|v| v.trim().parse::<i64>().ok());
                        }
                    }
                    read::Item::Message {
                        channel,
                        log_time,
                        data,
                    } => match (topics.get(&channel), channels.get(&channel)) {
                        (Some(wire), Some(ch)) if wire.is_some() || entries.pending() > 0 => {
                            // Owned: an entry stored once outlives the block (its first bytes are
                            // small; only its Foxglove message is copied once).
                            let m = mcap::Message {
                                channel: ch.clone(),
                                sequence: 0,
                                log_time,
                                publish_time: log_time,
                                data: Cow::Owned(data.to_vec()),
                            };
                            let e = entries.push(m).map_err(|e| ExportError::Mcap {
                                path: path.to_path_buf(),
                                detail: e.to_string(),
                            })?;
                            if let Some(e) = e {
                                f(Entry {
                                    topic: &e.topic,
                                    log_time: e.log_time,
                                    data: &e.data,
                                })?;
                            }
                        }
                        (Some(_), _) => {}
                        _ => {
                            return Err(ExportError::Mcap {
                                path: path.to_path_buf(),
                                detail: format!(
                                "record {}: a message on channel {channel}, which no channel record before it defines",
                                block.index
                            ),
                            })
                        }
                    },
                }
            }
            blocks.recycle(block);
        }
        Ok(offset)
    })();
    std::panic::set_hook(hook);
    result
}

/// The stream an entry's topic belongs to, and whether it is the stream's `.info` companion.
fn stream_of(topic: &str) -> (&str, bool) {
    match topic.strip_suffix(".info") {
        Some(s) => (s, true),
        None => (topic, false),
    }
}

/// What the first pass learns about one stream.
#[derive(Clone, Default, PartialEq)]
struct StreamScan {
    /// Convertible kinds, in order of first appearance.
    kinds: Vec<MsgType>,
    first_info: Option<SensorInfo>,
    has_pose: bool,
}

/// The ROS name of stream `stream` (without a run prefix): `/` then each dotted part,
/// characters other than `[A-Za-z0-9_]` as `_`, a leading digit prefixed with `_` (`/_` for
/// an empty name). Also the live bridge's default name (`bridge ros out`, `[[ros]]`).
pub fn default_ros_name(stream: &str) -> String {
    let mut name = String::new();
    for part in stream.split(['.', '/']).filter(|p| !p.is_empty()) {
        name.push('/');
        if part.starts_with(|c: char| c.is_ascii_digit()) {
            name.push('_');
        }
        name.extend(
            part.chars()
                .map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }),
        );
    }
    if name.is_empty() {
        name.push_str("/_");
    }
    name
}

/// The ROS name of each stream (see the module docs).
fn ros_names(streams: &[&str]) -> HashMap<String, String> {
    let first = |s: &str| s.split_once('.').map(|(a, _)| a.to_string());
    let prefix = match streams.first().and_then(|s| first(s)) {
        Some(p) if streams.iter().all(|s| first(s).as_deref() == Some(p.as_str())) => Some(p),
        _ => None,
    };
    let mut used: HashMap<String, usize> = HashMap::new();
    let mut out = HashMap::new();
    for s in streams {
        let rest = match &prefix {
            Some(p) => &s[p.len() + 1..],
            None => s,
        };
        let mut name = default_ros_name(rest);
        let n = used.entry(name.clone()).or_insert(0);
        *n += 1;
        if *n > 1 {
            let _ = write!(name, "_{n}");
        }
        out.insert(s.to_string(), name);
    }
    out
}

/// A rosbag2 QoS profile (the fields `ros2 bag record` stores).
struct Qos {
    depth: u32,
    transient_local: bool,
}

impl Qos {
    fn for_topic(topic: &str) -> Qos {
        match topic {
            "/tf_static" => Qos {
                depth: 1,
                transient_local: true,
            },
            "/tf" => Qos {
                depth: 100,
                transient_local: false,
            },
            _ => Qos {
                depth: 10,
                transient_local: false,
            },
        }
    }

    /// The profile list as rosbag2 format version 9 writes it, each line indented by `indent`.
    fn yaml(&self, indent: &str) -> String {
        // RMW_DURATION_INFINITE, as rosbag2 writes it.
        let dur = |name: &str| format!("{indent}  {name}:\n{indent}    sec: 9223372036\n{indent}    nsec: 854775807\n");
        let mut s = String::new();
        let _ = writeln!(s, "{indent}- history: keep_last");
        let _ = writeln!(s, "{indent}  depth: {}", self.depth);
        let _ = writeln!(s, "{indent}  reliability: reliable");
        let _ = writeln!(
            s,
            "{indent}  durability: {}",
            if self.transient_local {
                "transient_local"
            } else {
                "volatile"
            }
        );
        s.push_str(&dur("deadline"));
        s.push_str(&dur("lifespan"));
        let _ = writeln!(s, "{indent}  liveliness: automatic");
        s.push_str(&dur("liveliness_lease_duration"));
        let _ = writeln!(s, "{indent}  avoid_ros_namespace_conventions: false");
        s
    }
}

/// One output channel.
struct OutTopic {
    topic: String,
    msgtype: &'static str,
    stream: String,
    messages: u64,
}

/// The output file's writer.
type McapOut = mcap::Writer<BufWriter<std::fs::File>>;

/// What the converter hands the writer thread.
enum WriteCmd {
    /// Register the next channel (its index is the number registered before it).
    Channel {
        msgtype: &'static str,
        definition: String,
        topic: String,
        metadata: BTreeMap<String, String>,
    },
    /// A message of channel `index` (the header's `channel_id` is set by the thread).
    Message {
        index: usize,
        header: mcap::records::MessageHeader,
        data: Vec<u8>,
    },
}

/// Messages queued for the writer thread.
const WRITE_AHEAD: usize = 32;

/// The writer thread: registers schemas and channels and writes messages (chunking and zstd
/// compression happen here, beside the conversion); returns the writer to be finished.
fn write_thread(mut w: McapOut, rx: std::sync::mpsc::Receiver<WriteCmd>) -> Result<McapOut, mcap::McapError> {
    let mut schemas: HashMap<&'static str, u16> = HashMap::new();
    let mut channels: Vec<u16> = Vec::new();
    for cmd in rx {
        match cmd {
            WriteCmd::Channel {
                msgtype,
                definition,
                topic,
                metadata,
            } => {
                let schema = match schemas.get(msgtype) {
                    Some(&id) => id,
                    None => {
                        let id = w.add_schema(msgtype, "ros2msg", definition.as_bytes())?;
                        schemas.insert(msgtype, id);
                        id
                    }
                };
                channels.push(w.add_channel(schema, &topic, "cdr", &metadata)?);
            }
            WriteCmd::Message {
                index,
                mut header,
                data,
            } => {
                header.channel_id = channels[index];
                w.write_to_known_channel(&header, &data)?;
            }
        }
    }
    Ok(w)
}

/// The bag being written: topics and counts here, the MCAP writer on its own thread.
struct BagWriter {
    path: PathBuf,
    tx: Option<std::sync::mpsc::SyncSender<WriteCmd>>,
    thread: Option<std::thread::JoinHandle<Result<McapOut, mcap::McapError>>>,
    topics: Vec<OutTopic>,
    by_name: HashMap<String, usize>,
    first_log: u64,
    last_log: u64,
}

impl BagWriter {
    fn new(path: PathBuf, w: McapOut) -> Result<BagWriter, ExportError> {
        let (tx, rx) = std::sync::mpsc::sync_channel(WRITE_AHEAD);
        let thread = std::thread::Builder::new()
            .name("export write".into())
            .spawn(move || write_thread(w, rx))
            .map_err(|e| io_err(&path, e))?;
        Ok(BagWriter {
            path,
            tx: Some(tx),
            thread: Some(thread),
            topics: Vec::new(),
            by_name: HashMap::new(),
            first_log: u64::MAX,
            last_log: 0,
        })
    }

    /// Stops the writer thread and returns its writer, or why it failed.
    fn join(&mut self) -> Result<McapOut, ExportError> {
        self.tx = None;
        let werr = |detail: String| ExportError::Write {
            path: self.path.clone(),
            detail,
        };
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(Ok(w))) => Ok(w),
            Some(Ok(Err(e))) => Err(werr(e.to_string())),
            Some(Err(_)) => Err(werr("the writer thread panicked".into())),
            None => Err(werr("the writer was already stopped".into())),
        }
    }

    fn send(&mut self, cmd: WriteCmd) -> Result<(), ExportError> {
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(cmd).is_ok());
        if sent {
            return Ok(());
        }
        // The thread stopped: its error.
        Err(match self.join() {
            Ok(_) => ExportError::Write {
                path: self.path.clone(),
                detail: "the writer thread stopped early".into(),
            },
            Err(e) => e,
        })
    }

    fn topic_index(&mut self, topic: &str, msgtype: &'static str, stream: &str) -> Result<usize, ExportError> {
        if let Some(&i) = self.by_name.get(topic) {
            return Ok(i);
        }
        let definition = defs::full_definition(msgtype)?;
        let hash = defs::rihs01(msgtype)?;
        let mut metadata = BTreeMap::new();
        metadata.insert(
            "offered_qos_profiles".to_string(),
            Qos::for_topic(topic).yaml("").trim_end().to_string(),
        );
        metadata.insert("topic_type_hash".to_string(), hash);
        self.send(WriteCmd::Channel {
            msgtype,
            definition,
            topic: topic.to_string(),
            metadata,
        })?;
        self.topics.push(OutTopic {
            topic: topic.to_string(),
            msgtype,
            stream: stream.to_string(),
            messages: 0,
        });
        self.by_name.insert(topic.to_string(), self.topics.len() - 1);
        Ok(self.topics.len() - 1)
    }

    fn write(
        &mut self,
        topic: &str,
        msgtype: &'static str,
        stream: &str,
        log_time: u64,
        data: Vec<u8>,
    ) -> Result<(), ExportError> {
        let index = self.topic_index(topic, msgtype, stream)?;
        let t = &mut self.topics[index];
        let header = mcap::records::MessageHeader {
            channel_id: 0,
            sequence: t.messages as u32,
            log_time,
            publish_time: log_time,
        };
        t.messages += 1;
        self.first_log = self.first_log.min(log_time);
        self.last_log = self.last_log.max(log_time);
        self.send(WriteCmd::Message { index, header, data })
    }

    fn count(&self) -> u64 {
        self.topics.iter().map(|t| t.messages).sum()
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.join();
        }
    }
}

fn ros_time(ns: i64) -> Time {
    Time::from_nanos(ns)
}

// Message builders: one syncscan entry as the ROS message `export` writes, shared with the live
// bridge (`syncscan-roszenoh`'s `map`, `bridge ros out`), so a bag and a live topic carry the same
// messages.

/// A header stamped `stamp` in `frame` (`seq` 0: ROS 2 has none).
pub fn header(stamp: Time, frame: &str) -> Header<'_> {
    Header {
        seq: 0,
        stamp,
        frame_id: Cow::Borrowed(frame),
    }
}

/// A syncscan pose as a ROS transform (translation, unit quaternion).
pub fn transform(p: &CorePose) -> Transform {
    let t = p.translation();
    let q = p.rotation();
    Transform {
        translation: Vector3 { x: t.x, y: t.y, z: t.z },
        rotation: Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    }
}

/// A syncscan pose as a ROS pose.
pub fn pose(p: &CorePose) -> Pose {
    let t = transform(p);
    Pose {
        position: Point {
            x: t.translation.x,
            y: t.translation.y,
            z: t.translation.z,
        },
        orientation: t.rotation,
    }
}

/// The `sensor_msgs/Image` encoding of a pixel format.
pub fn encoding_of(f: PixelFormat) -> &'static str {
    match f {
        PixelFormat::Mono8 => "mono8",
        PixelFormat::Mono16 => "mono16",
        PixelFormat::Rgb8 => "rgb8",
        PixelFormat::Bgr8 => "bgr8",
    }
}

/// The fields of an `x y z` float32 cloud.
pub fn xyz_fields() -> Vec<PointField<'static>> {
    ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(i, n)| PointField {
            name: Cow::Borrowed(n),
            offset: 4 * i as u32,
            datatype: PointField::FLOAT32,
            count: 1,
        })
        .collect()
}

/// The fields of an `x y z intensity` float32 cloud.
pub fn xyzi_fields() -> Vec<PointField<'static>> {
    let mut f = xyz_fields();
    f.push(PointField {
        name: Cow::Borrowed("intensity"),
        offset: 12,
        datatype: PointField::FLOAT32,
        count: 1,
    });
    f
}

/// A cloud of points with one intensity each (`points.len() == intensity.len()`), as CDR.
pub fn cloud_bytes_i(stamp: Time, frame: &str, points: &[[f32; 3]], intensity: &[f32]) -> Vec<u8> {
    let n = points.len() as u32;
    let mut data = Vec::with_capacity(16 * points.len());
    for (p, i) in points.iter().zip(intensity) {
        for v in [p[0], p[1], p[2], *i] {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    let msg = PointCloud2 {
        header: header(stamp, frame),
        height: 1,
        width: n,
        fields: xyzi_fields(),
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * n,
        data: Cow::Owned(data),
        is_dense: true,
    };
    encode(&msg, points.len() * 16 + 320)
}

/// `m` as CDR (little endian, with the 4-byte encapsulation header); `cap` is a size hint.
pub fn encode<'a, M: RosMessage<'a>>(m: &M, cap: usize) -> Vec<u8> {
    let mut w = MsgWriter::with_capacity(Encoding::Cdr, cap);
    m.write(&mut w);
    w.finish()
}

/// A cloud of `x y z` float32 points (`fields`: [`xyz_fields`]), as CDR.
pub fn cloud_bytes(stamp: Time, frame: &str, points: &[[f32; 3]], fields: &[PointField<'static>]) -> Vec<u8> {
    let n = points.len() as u32;
    let msg = PointCloud2 {
        header: header(stamp, frame),
        height: 1,
        width: n,
        fields: fields.to_vec(),
        is_bigendian: false,
        point_step: 12,
        row_step: 12 * n,
        data: Cow::Borrowed(bytemuck::cast_slice(points)),
        is_dense: true,
    };
    encode(&msg, points.len() * 12 + 256)
}

/// The marker id of a mesh chunk: the key packed into 30 bits when every coordinate is in
/// `[-512, 511]`, else `2^30 + n` for the `n`-th such chunk met (collision-free either way).
#[derive(Debug, Default)]
pub struct MeshIds {
    far: HashMap<[i32; 3], i32>,
}

impl MeshIds {
    /// The id of chunk `key`.
    pub fn id(&mut self, key: [i32; 3]) -> i32 {
        if key.iter().all(|c| (-512..512).contains(c)) {
            let [x, y, z] = key.map(|c| c + 512);
            return (x << 20) | (y << 10) | z;
        }
        let n = self.far.len() as i32;
        *self.far.entry(key).or_insert((1 << 30) + n)
    }
}

/// The marker id [`export`] gives the mesh chunk `key` when every coordinate is in
/// `[-512, 511]` (for readers of the bag): `((x + 512) << 20) | ((y + 512) << 10) | (z + 512)`.
pub fn mesh_marker_id(key: [i32; 3]) -> Option<i32> {
    key.iter()
        .all(|c| (-512..512).contains(c))
        .then(|| MeshIds { far: HashMap::new() }.id(key))
}

/// A point batch as a cloud in `frame`: `x y z`, plus `intensity` when the batch has one per
/// point.
pub fn point_batch_cloud(stamp: Time, frame: &str, b: &PointBatchView<'_>) -> Vec<u8> {
    if !b.intensity.is_empty() && b.intensity.len() == b.points.len() {
        cloud_bytes_i(stamp, frame, b.points, b.intensity)
    } else {
        cloud_bytes(stamp, frame, b.points, &xyz_fields())
    }
}

/// An image entry as `sensor_msgs/Image`.
pub fn image_msg<'a>(stamp: Time, frame: &'a str, img: &ImageView<'a>) -> Image<'a> {
    Image {
        header: header(stamp, frame),
        height: img.height,
        width: img.width,
        encoding: Cow::Borrowed(encoding_of(img.format)),
        is_bigendian: 0,
        step: img.stride,
        data: Cow::Borrowed(img.data),
    }
}

/// A camera model as `sensor_msgs/CameraInfo` (pinhole, `plumb_bob` with no distortion).
pub fn camera_info<'a>(stamp: Time, frame: &'a str, c: &CameraModel) -> CameraInfo<'a> {
    CameraInfo {
        header: header(stamp, frame),
        height: c.height,
        width: c.width,
        distortion_model: Cow::Borrowed("plumb_bob"),
        d: vec![0.0; 5],
        k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    }
}

/// An IMU entry as `sensor_msgs/Imu`, every field as recorded.
pub fn imu_msg<'a>(stamp: Time, frame: &'a str, m: &ImuMsg) -> Imu<'a> {
    let [qx, qy, qz, qw] = m.orientation_xyzw;
    let v = |a: [f64; 3]| Vector3 {
        x: a[0],
        y: a[1],
        z: a[2],
    };
    Imu {
        header: header(stamp, frame),
        orientation: Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        },
        orientation_covariance: m.orientation_covariance,
        angular_velocity: v(m.angular_velocity),
        angular_velocity_covariance: m.angular_velocity_covariance,
        linear_acceleration: v(m.linear_acceleration),
        linear_acceleration_covariance: m.linear_acceleration_covariance,
    }
}

/// A GNSS fix entry as `sensor_msgs/NavSatFix`, every field as recorded.
pub fn nav_sat_fix_msg<'a>(stamp: Time, frame: &'a str, g: &GnssFixMsg) -> NavSatFix<'a> {
    NavSatFix {
        header: header(stamp, frame),
        status: NavSatStatus {
            status: g.status,
            service: g.service,
        },
        latitude: g.latitude_deg,
        longitude: g.longitude_deg,
        altitude: g.altitude_m,
        position_covariance: g.position_covariance,
        position_covariance_type: g.covariance_type,
    }
}

/// A mesh chunk as a `visualization_msgs/Marker` `TRIANGLE_LIST` in `world`, ns [`MESH_NS`],
/// `DELETE` for a removal (a triangle corner without a position or colour is left out).
pub fn mesh_marker(stamp: Time, id: i32, c: &MeshChunkView<'_>) -> Marker<'static> {
    let removal = c.is_removal();
    let mut points = Vec::with_capacity(3 * c.triangles.len());
    let mut colors = Vec::with_capacity(3 * c.triangles.len());
    for t in c.triangles {
        for &i in t {
            // The wire decoder checked every index against the positions.
            let (Some(p), Some(col)) = (c.positions.get(i as usize), c.colors.get(i as usize)) else {
                continue;
            };
            points.push(Point {
                x: f64::from(p[0]),
                y: f64::from(p[1]),
                z: f64::from(p[2]),
            });
            colors.push(ColorRgba {
                r: f32::from(col[0]) / 255.0,
                g: f32::from(col[1]) / 255.0,
                b: f32::from(col[2]) / 255.0,
                a: 1.0,
            });
        }
    }
    Marker {
        header: header(stamp, WORLD_FRAME),
        ns: Cow::Borrowed(MESH_NS),
        id,
        marker_type: Marker::TRIANGLE_LIST,
        action: if removal { Marker::DELETE } else { Marker::ADD },
        pose: Pose {
            orientation: Quaternion {
                w: 1.0,
                ..Default::default()
            },
            ..Default::default()
        },
        scale: Vector3 { x: 1.0, y: 1.0, z: 1.0 },
        color: ColorRgba {
            r: 1.0,
            g: 1.0,
            b: 1.0,
            a: 1.0,
        },
        points,
        colors,
        ..Default::default()
    }
}

/// The CDR size hint of a mesh chunk's marker.
pub fn mesh_marker_cap(c: &MeshChunkView<'_>) -> usize {
    40 * 3 * c.triangles.len() + 512
}

fn sanitize_file_stem(s: &str) -> String {
    let t: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if t.is_empty() {
        "rosbag2".into()
    } else {
        t
    }
}

/// What the first pass learns: everything [`convert`] decides before its first message.
#[derive(Default)]
struct Facts {
    scans: BTreeMap<String, StreamScan>,
    /// Streams in order of first appearance.
    order: Vec<String>,
    /// Wire entries.
    total: u64,
    /// The smallest `log_time - stamp` of the data entries.
    min_offset: Option<i64>,
    /// The `syncscan` metadata offset.
    meta_offset: Option<i64>,
}

impl Facts {
    /// Learns from one entry (entries are seen in file order).
    fn see(&mut self, e: &Entry<'_>) {
        self.total += 1;
        let (stream, _) = stream_of(e.topic);
        let s = match self.scans.entry(stream.to_string()) {
            std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
            std::collections::btree_map::Entry::Vacant(v) => {
                self.order.push(stream.to_string());
                v.insert(StreamScan::default())
            }
        };
        let Ok(h) = wire::decode_header(e.data) else {
            return;
        };
        match h.msg_type {
            MsgType::SensorInfo if s.first_info.is_none() => {
                let buf = AlignedBuf::from_bytes(e.data);
                if let Ok((_, Message::SensorInfo(info))) = wire::decode(buf.as_slice()) {
                    s.first_info = Some(info.into_owned());
                }
            }
            k @ (MsgType::RangeImage
            | MsgType::Pose
            | MsgType::Image
            | MsgType::PointBatch
            | MsgType::MeshChunk
            | MsgType::Imu
            | MsgType::GnssFix) => {
                if !s.kinds.contains(&k) {
                    s.kinds.push(k);
                }
                s.has_pose |= k == MsgType::Pose;
                let d = (e.log_time as i64).saturating_sub(h.meta.stamp.nanos());
                self.min_offset = Some(self.min_offset.map_or(d, |m| m.min(d)));
            }
            _ => {}
        }
    }

    /// Learns a file's metadata offset (a later file's replaces an earlier one's).
    fn see_offset(&mut self, offset: Option<i64>) {
        if offset.is_some() {
            self.meta_offset = offset;
        }
    }

    /// The facts of files read one after the other.
    fn joined(parts: Vec<Facts>) -> Facts {
        let mut all = Facts::default();
        for p in parts {
            for name in p.order {
                let Some(s) = p.scans.get(&name) else { continue };
                match all.scans.get_mut(&name) {
                    Some(a) => {
                        for k in &s.kinds {
                            if !a.kinds.contains(k) {
                                a.kinds.push(*k);
                            }
                        }
                        if a.first_info.is_none() {
                            a.first_info = s.first_info.clone();
                        }
                        a.has_pose |= s.has_pose;
                    }
                    None => {
                        all.scans.insert(name.clone(), s.clone());
                        all.order.push(name);
                    }
                }
            }
            all.total += p.total;
            all.min_offset = match (all.min_offset, p.min_offset) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            all.see_offset(p.meta_offset);
        }
        all
    }

    /// Whether a conversion by `other` is the one by these facts: the same streams in the same
    /// order, with the same kinds, first sensor infos and pose-ness, and the same time offset.
    fn decides_as(&self, other: &Facts) -> bool {
        self.order == other.order
            && self.scans == other.scans
            && self.meta_offset == other.meta_offset
            && (self.meta_offset.is_some() || self.min_offset == other.min_offset)
    }
}

/// Pass 1 over every entry of `inputs`.
fn scan_all(inputs: &[PathBuf]) -> Result<Facts, ExportError> {
    let mut facts = Facts::default();
    for path in inputs {
        let off = for_each_entry(path, &mut |e| {
            facts.see(&e);
            Ok(())
        })?;
        facts.see_offset(off);
    }
    Ok(facts)
}

/// Pass 1 without reading every chunk: when `path` has a summary (channels, statistics, chunk
/// indexes) and a `syncscan` metadata record with the wall-clock offset, the facts of the
/// chunks holding each wire channel's first messages, which give every stream in order of first
/// appearance and, as a rule, its kinds and first sensor info (`None`: read every entry).
/// [`export`] checks the prediction against every entry while converting, and converts again
/// when a later entry changes a decision.
fn predict(path: &Path) -> Result<Option<Facts>, ExportError> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let Some((mut file, summary)) = file_summary(path)? else {
        return Ok(None);
    };
    let Some(stats) = summary.stats.as_ref() else {
        return Ok(None);
    };
    let mut read_record = |offset: u64, length: u64| -> Option<Vec<u8>> {
        let n = usize::try_from(length)
            .ok()
            .filter(|&n| (9..=read::RECORD_LIMIT).contains(&n))?;
        let mut buf = vec![0u8; n];
        file.seek(SeekFrom::Start(offset)).ok()?;
        file.read_exact(&mut buf).ok()?;
        Some(buf)
    };
    let mut facts = Facts::default();
    let mut metas: Vec<&mcap::records::MetadataIndex> = summary
        .metadata_indexes
        .iter()
        .filter(|m| m.name == OFFSET_METADATA)
        .collect();
    metas.sort_by_key(|m| m.offset);
    for m in metas {
        let Some(rec) = read_record(m.offset, m.length) else {
            return Ok(None);
        };
        let Ok(mcap::records::Record::Metadata(md)) = mcap::parse_record(rec[0], &rec[9..]) else {
            return Ok(None);
        };
        facts.meta_offset = md.metadata.get(OFFSET_KEY).and_then(|v| v.trim().parse::<i64>().ok());
    }
    if facts.meta_offset.is_none() {
        return Ok(None);
    }
    let topics: HashMap<u16, String> = summary
        .channels
        .iter()
        .filter_map(|(id, ch)| wire_topic_of(&ch.message_encoding, &ch.metadata, &ch.topic).map(|t| (*id, t)))
        .collect();
    let mut chunks: Vec<&mcap::records::ChunkIndex> = summary.chunk_indexes.iter().collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    // The first chunk of each wire channel with messages.
    let mut wanted = std::collections::BTreeSet::new();
    for id in topics.keys() {
        if stats.channel_message_counts.get(id).copied().unwrap_or(0) == 0 {
            continue;
        }
        match chunks.iter().position(|c| c.message_index_offsets.contains_key(id)) {
            Some(i) => {
                wanted.insert(i);
            }
            // Messages outside chunks.
            None => return Ok(None),
        }
    }
    let mut zstd = None;
    for i in wanted {
        let c = chunks[i];
        let Some(rec) = read_record(c.chunk_start_offset, c.chunk_length) else {
            return Ok(None);
        };
        let mut block = read::Block {
            records: Vec::new(),
            index: 0,
        };
        if rec[0] != mcap::records::op::CHUNK
            || read::decompress(rec[0], &rec[9..], &mut block.records, &mut zstd).is_err()
        {
            return Ok(None);
        }
        for item in read::items(path, &block) {
            if let read::Item::Message {
                channel,
                log_time,
                data,
            } = item?
            {
                if let Some(topic) = topics.get(&channel) {
                    facts.see(&Entry { topic, log_time, data });
                }
            }
        }
    }
    facts.total = topics
        .keys()
        .map(|id| stats.channel_message_counts.get(id).copied().unwrap_or(0))
        .sum();
    Ok(Some(facts))
}

/// The summary section of the MCAP file `path` and the open file (`None`: it has no readable
/// summary); only the footer and the summary are read.
fn file_summary(path: &Path) -> Result<Option<(std::fs::File, mcap::Summary)>, ExportError> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read as _, Seek as _};
    let mut file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let len = file.metadata().map_err(|e| io_err(path, e))?.len();
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(read::RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        let Ok(event) = event else {
            return Ok(None);
        };
        match event {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file.read(reader.insert(n)).map_err(|e| io_err(path, e))?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(|e| io_err(path, e))?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok(reader.finish().map(|s| (file, s)))
}

/// What [`convert`] wrote.
struct Converted {
    bag: BagWriter,
    file_name: String,
    storage: PathBuf,
    skipped: BTreeMap<String, u64>,
    skipped_total: u64,
    time_offset_ns: i64,
    time_source: TimeSource,
    sensor_parent: String,
}

/// Pass 2: the output directory (checked, created), its storage file, every entry of `inputs`
/// converted as `facts` decide; `exact` learns the facts of what is read on the way.
fn convert(
    inputs: &[PathBuf],
    facts: &Facts,
    out_dir: &Path,
    options: &ExportOptions,
    exact: &mut Facts,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Converted, ExportError> {
    let Facts {
        scans,
        order,
        total,
        min_offset,
        meta_offset,
    } = facts;
    let (min_offset, meta_offset) = (*min_offset, *meta_offset);
    if order.is_empty() {
        return Err(ExportError::NotARecording {
            paths: inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    let (time_offset_ns, time_source) = match meta_offset {
        Some(o) => (o, TimeSource::Metadata),
        None => (min_offset.unwrap_or(0), TimeSource::LogTime),
    };
    let stream_refs: Vec<&str> = order.iter().map(String::as_str).collect();
    let names = ros_names(&stream_refs);
    let is_pose = |s: &StreamScan| s.has_pose || s.first_info.as_ref().is_some_and(|i| i.kind == SensorKind::Pose);
    let frame_of = |stream: &str, s: &StreamScan| -> String {
        s.first_info
            .as_ref()
            .map(|i| i.name.clone())
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| names[stream].trim_start_matches('/').replace('/', "_"))
    };
    // The pose stream sensors are mounted on.
    let pose_streams: Vec<&String> = order.iter().filter(|s| is_pose(&scans[*s])).collect();
    let mount = match &options.pose_stream {
        Some(want) => {
            let found = pose_streams.iter().find(|s| {
                let sc = &scans[**s];
                **s == want
                    || names[**s].trim_start_matches('/') == want.trim_start_matches('/')
                    || sc.first_info.as_ref().is_some_and(|i| &i.name == want)
            });
            match found {
                Some(s) => Some((*s).clone()),
                None => {
                    return Err(ExportError::UnknownPoseStream {
                        name: want.clone(),
                        available: if pose_streams.is_empty() {
                            "none".into()
                        } else {
                            pose_streams
                                .iter()
                                .map(|s| names[*s].trim_start_matches('/'))
                                .collect::<Vec<_>>()
                                .join(", ")
                        },
                    })
                }
            }
        }
        None if pose_streams.len() == 1 => Some(pose_streams[0].clone()),
        None => None,
    };
    let sensor_parent = mount
        .as_ref()
        .map_or_else(|| WORLD_FRAME.to_string(), |s| frame_of(s, &scans[s]));
    // The topic of each (stream, kind).
    let mut kind_topic: HashMap<(String, MsgType), String> = HashMap::new();
    for s in order {
        let base = &names[s];
        let mut first = true;
        for &k in &scans[s].kinds {
            let t = match k {
                MsgType::Image => format!("{base}/image"),
                _ if first => {
                    first = false;
                    base.clone()
                }
                _ => format!("{base}/{}", k.name()),
            };
            kind_topic.insert((s.clone(), k), t);
        }
    }

    // The output directory and writer.
    match std::fs::read_dir(out_dir) {
        Ok(mut d) => {
            if d.next().is_some() {
                return Err(ExportError::OutDirNotEmpty {
                    path: out_dir.to_path_buf(),
                });
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::create_dir_all(out_dir).map_err(|e| io_err(out_dir, e))?;
        }
        Err(e) => return Err(io_err(out_dir, e)),
    }
    let stem = sanitize_file_stem(&options.name.clone().unwrap_or_else(|| {
        out_dir
            .file_name()
            .map_or_else(|| "rosbag2".into(), |n| n.to_string_lossy().into_owned())
    }));
    let file_name = format!("{stem}_0.mcap");
    let storage = out_dir.join(&file_name);
    let file = std::fs::File::create(&storage).map_err(|e| io_err(&storage, e))?;
    let mut opts = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("syncscan-rosbag ", env!("CARGO_PKG_VERSION")));
    // zstd level 1: a third of the default level's time for a few percent more bytes (the
    // export of a recording is dominated by compressing it again).
    opts = opts
        .compression(options.compress.then_some(mcap::Compression::Zstd))
        .compression_level(1);
    let w = opts
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(|e| ExportError::Write {
            path: storage.clone(),
            detail: e.to_string(),
        })?;
    let mut bag = match BagWriter::new(storage.clone(), w) {
        Ok(b) => b,
        Err(e) => {
            let _ = std::fs::remove_file(&storage);
            return Err(e);
        }
    };

    // A kind first met in pass 2 (the file changed in between) gets its `/S/<kind>` topic.
    let topic_of = |stream: &str, k: MsgType| -> String {
        kind_topic
            .get(&(stream.to_string(), k))
            .cloned()
            .unwrap_or_else(|| format!("{}/{}", names[stream], k.name()))
    };

    // Pass 2: convert.
    let mut infos: HashMap<String, SensorInfo> = order
        .iter()
        .filter_map(|s| scans[s].first_info.clone().map(|i| (s.clone(), i)))
        .collect();
    // Static transforms known so far, by child frame.
    let mut statics: BTreeMap<String, CorePose> = BTreeMap::new();
    let mut skipped: BTreeMap<String, u64> = BTreeMap::new();
    let mut skip = |why: &str| *skipped.entry(why.to_string()).or_insert(0) += 1;
    let mut scratch: Vec<[f32; 3]> = Vec::new();
    let mut aligned: Vec<u64> = Vec::new();
    let mut mesh_ids = MeshIds::default();
    let fields = xyz_fields();
    let mut done = 0u64;
    for path in inputs {
        let r = for_each_entry(path, &mut |e| {
            exact.see(&e);
            done += 1;
            if done % 256 == 0 {
                progress(done, *total);
            }
            let (stream, _) = stream_of(e.topic);
            // Decode from an 8-aligned copy (MCAP message data has no alignment).
            aligned.clear();
            aligned.resize(e.data.len().div_ceil(8), 0);
            let buf = &mut bytemuck::cast_slice_mut::<u64, u8>(&mut aligned)[..e.data.len()];
            buf.copy_from_slice(e.data);
            let buf: &[u8] = buf;
            let Ok((h, msg)) = wire::decode(buf) else {
                skip("undecodable");
                return Ok(());
            };
            let stamp = ros_time(h.meta.stamp.nanos().saturating_add(time_offset_ns));
            let Some(scan) = scans.get(stream) else {
                return Ok(());
            };
            let frame = infos
                .get(stream)
                .map(|i| i.name.clone())
                .filter(|n| !n.is_empty())
                .unwrap_or_else(|| frame_of(stream, scan));
            match msg {
                Message::SensorInfo(info) => {
                    let info = info.into_owned();
                    if is_pose(scan) || info.kind == SensorKind::Pose {
                        skip("pose_sensor_info");
                        infos.insert(stream.to_string(), info);
                        return Ok(());
                    }
                    let name = if info.name.is_empty() {
                        frame.clone()
                    } else {
                        info.name.clone()
                    };
                    statics.insert(name, info.local_t_sensor);
                    infos.insert(stream.to_string(), info);
                    let t = Time::from_nanos(e.log_time as i64);
                    let msg = TfMessage {
                        transforms: statics
                            .iter()
                            .map(|(child, p)| TransformStamped {
                                header: header(t, &sensor_parent),
                                child_frame_id: Cow::Borrowed(child),
                                transform: transform(p),
                            })
                            .collect(),
                    };
                    bag.write("/tf_static", TfMessage::TYPE, "", e.log_time, encode(&msg, 512))?;
                }
                Message::RangeImage(view) => {
                    let topic = &topic_of(stream, MsgType::RangeImage);
                    let Some(SensorModel::Range { nu, nv, model }) = infos.get(stream).map(|i| &i.model) else {
                        skip("range_without_model");
                        return Ok(());
                    };
                    if (*nu, *nv) != (view.nu(), view.nv()) {
                        skip("range_not_fitting_model");
                        return Ok(());
                    }
                    scratch.clear();
                    scratch.resize(view.data().len(), [0.0; 3]);
                    match range::map_to_sensor(model, view, &mut scratch) {
                        Ok(n) => {
                            let bytes = cloud_bytes(stamp, &frame, &scratch[..n], &fields);
                            bag.write(topic, PointCloud2::TYPE, stream, e.log_time, bytes)?;
                        }
                        Err(_) => skip("range_not_fitting_model"),
                    }
                }
                Message::Pose(p) => {
                    if p.quality <= 0.0 || p.quality.is_nan() {
                        skip("pose_not_valid");
                        return Ok(());
                    }
                    let topic = &topic_of(stream, MsgType::Pose);
                    let ps = PoseStamped {
                        header: header(stamp, WORLD_FRAME),
                        pose: pose(&p.world_t_local),
                    };
                    bag.write(topic, PoseStamped::TYPE, stream, e.log_time, encode(&ps, 128))?;
                    let tf = TfMessage {
                        transforms: vec![TransformStamped {
                            header: header(stamp, WORLD_FRAME),
                            child_frame_id: Cow::Borrowed(&frame),
                            transform: transform(&p.world_t_local),
                        }],
                    };
                    bag.write("/tf", TfMessage::TYPE, "", e.log_time, encode(&tf, 160))?;
                }
                Message::Image(img) => {
                    let topic = &topic_of(stream, MsgType::Image);
                    let m = image_msg(stamp, &frame, &img);
                    bag.write(topic, Image::TYPE, stream, e.log_time, encode(&m, img.data.len() + 128))?;
                    if let Some(SensorModel::Camera(c)) = infos.get(stream).map(|i| &i.model) {
                        let ci = camera_info(stamp, &frame, c);
                        let base = topic.strip_suffix("/image").unwrap_or(topic);
                        bag.write(
                            &format!("{base}/camera_info"),
                            CameraInfo::TYPE,
                            stream,
                            e.log_time,
                            encode(&ci, 512),
                        )?;
                    }
                }
                Message::PointBatch(b) => {
                    let topic = &topic_of(stream, MsgType::PointBatch);
                    let bytes = point_batch_cloud(stamp, WORLD_FRAME, &b);
                    bag.write(topic, PointCloud2::TYPE, stream, e.log_time, bytes)?;
                }
                Message::MeshChunk(c) => {
                    let topic = &topic_of(stream, MsgType::MeshChunk);
                    let m = mesh_marker(stamp, mesh_ids.id(c.key), &c);
                    bag.write(topic, Marker::TYPE, stream, e.log_time, encode(&m, mesh_marker_cap(&c)))?;
                }
                Message::Imu(m) => {
                    let topic = &topic_of(stream, MsgType::Imu);
                    let msg = imu_msg(stamp, &frame, &m);
                    bag.write(topic, Imu::TYPE, stream, e.log_time, encode(&msg, 384))?;
                }
                Message::GnssFix(g) => {
                    let topic = &topic_of(stream, MsgType::GnssFix);
                    let msg = nav_sat_fix_msg(stamp, &frame, &g);
                    bag.write(topic, NavSatFix::TYPE, stream, e.log_time, encode(&msg, 192))?;
                }
                Message::SyncPulse(_) => skip("sync_pulse"),
                Message::Bytes(_) => skip("bytes"),
                _ => skip("unknown_kind"),
            }
            Ok(())
        });
        match r {
            Ok(off) => exact.see_offset(off),
            Err(e) => {
                drop(bag);
                let _ = std::fs::remove_file(&storage);
                return Err(e);
            }
        }
    }
    progress(done, *total);
    let skipped_total = skipped.values().sum();
    Ok(Converted {
        bag,
        file_name,
        storage,
        skipped,
        skipped_total,
        time_offset_ns,
        time_source,
        sensor_parent,
    })
}

/// Exports the recording `inputs` (one file, or the parts of a split recording in order) as a
/// rosbag2 directory `out_dir` (created; it must not exist or be empty). `progress` is called
/// with (entries done, entries in all) every few hundred entries and at the end.
pub fn export(
    inputs: &[PathBuf],
    out_dir: &Path,
    options: &ExportOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<ExportSummary, ExportError> {
    if inputs.is_empty() {
        return Err(ExportError::NoInput);
    }
    // Pass 1: streams, kinds, sensor descriptions, time offset, entry count. From the summary
    // and the chunks holding each channel's first messages when the files have them
    // (`predict`), else from every entry.
    let predicted = inputs
        .iter()
        .map(|p| predict(p))
        .collect::<Result<Option<Vec<Facts>>, _>>()?;
    let (facts, predicted) = match predicted {
        Some(parts) => (Facts::joined(parts), true),
        None => (scan_all(inputs)?, false),
    };
    let mut exact = Facts::default();
    let mut c = convert(inputs, &facts, out_dir, options, &mut exact, progress)?;
    if predicted && !exact.decides_as(&facts) {
        // A later entry changed a decision (a stream's kinds, its first sensor info): convert
        // again with what every entry says.
        drop(c.bag);
        let _ = std::fs::remove_file(&c.storage);
        let mut again = Facts::default();
        c = convert(inputs, &exact, out_dir, options, &mut again, progress)?;
    }
    let Converted {
        mut bag,
        file_name,
        storage,
        skipped,
        skipped_total,
        time_offset_ns,
        time_source,
        sensor_parent,
    } = c;
    let total = exact.total;

    // The summary, metadata.yaml and the storage file's own copy of it.
    let messages = bag.count();
    let (start_ns, duration_ns) = if messages == 0 {
        (0, 0)
    } else {
        (bag.first_log, bag.last_log - bag.first_log)
    };
    let mut topics: Vec<ExportedTopic> = bag
        .topics
        .iter()
        .map(|t| ExportedTopic {
            topic: t.topic.clone(),
            msgtype: t.msgtype.to_string(),
            messages: t.messages,
            stream: t.stream.clone(),
        })
        .collect();
    topics.sort_by(|a, b| a.topic.cmp(&b.topic));
    let info = metadata_body(&bag, &file_name, start_ns, duration_ns, messages, "  ")?;
    let md = mcap::records::Metadata {
        name: "rosbag2".into(),
        metadata: BTreeMap::from([(
            "serialized_metadata".to_string(),
            metadata_body(&bag, &file_name, start_ns, duration_ns, messages, "")?,
        )]),
    };
    let finish = bag.join().and_then(|mut w| {
        w.write_metadata(&md)
            .and_then(|_| w.finish().map(|_| ()))
            .map_err(|e| ExportError::Write {
                path: storage.clone(),
                detail: e.to_string(),
            })
    });
    drop(bag);
    if let Err(e) = finish {
        let _ = std::fs::remove_file(&storage);
        return Err(e);
    }
    let yaml = format!("rosbag2_bagfile_information:\n{info}");
    let meta_path = out_dir.join("metadata.yaml");
    let tmp = out_dir.join(".metadata.yaml.tmp");
    std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(yaml.as_bytes()).and_then(|_| f.sync_all()))
        .and_then(|_| std::fs::rename(&tmp, &meta_path))
        .map_err(|e| io_err(&meta_path, e))?;
    Ok(ExportSummary {
        out_dir: out_dir.to_path_buf(),
        storage_file: storage,
        topics,
        entries: total,
        skipped: skipped_total,
        skipped_by_reason: skipped,
        messages,
        start_ns,
        duration_ns,
        time_offset_ns,
        time_source,
        sensor_parent_frame: sensor_parent,
    })
}

/// The body of `rosbag2_bagfile_information` (each line indented by `ind`).
fn metadata_body(
    bag: &BagWriter,
    file_name: &str,
    start_ns: u64,
    duration_ns: u64,
    messages: u64,
    ind: &str,
) -> Result<String, ExportError> {
    let mut s = String::new();
    let _ = writeln!(s, "{ind}version: {ROSBAG2_VERSION}");
    let _ = writeln!(s, "{ind}storage_identifier: mcap");
    let _ = writeln!(s, "{ind}duration:\n{ind}  nanoseconds: {duration_ns}");
    let _ = writeln!(s, "{ind}starting_time:\n{ind}  nanoseconds_since_epoch: {start_ns}");
    let _ = writeln!(s, "{ind}message_count: {messages}");
    let mut topics: Vec<&OutTopic> = bag.topics.iter().collect();
    topics.sort_by(|a, b| a.topic.cmp(&b.topic));
    if topics.is_empty() {
        let _ = writeln!(s, "{ind}topics_with_message_count: []");
    } else {
        let _ = writeln!(s, "{ind}topics_with_message_count:");
    }
    for t in topics {
        let _ = writeln!(s, "{ind}  - topic_metadata:");
        let _ = writeln!(s, "{ind}      name: {}", t.topic);
        let _ = writeln!(s, "{ind}      type: {}", t.msgtype);
        let _ = writeln!(s, "{ind}      serialization_format: cdr");
        let _ = writeln!(s, "{ind}      offered_qos_profiles:");
        s.push_str(&Qos::for_topic(&t.topic).yaml(&format!("{ind}        ")));
        let _ = writeln!(s, "{ind}      type_description_hash: {}", defs::rihs01(t.msgtype)?);
        let _ = writeln!(s, "{ind}    message_count: {}", t.messages);
    }
    let _ = writeln!(s, "{ind}compression_format: \"\"");
    let _ = writeln!(s, "{ind}compression_mode: \"\"");
    let _ = writeln!(s, "{ind}relative_file_paths:\n{ind}  - {file_name}");
    let _ = writeln!(s, "{ind}files:");
    let _ = writeln!(s, "{ind}  - path: {file_name}");
    let _ = writeln!(
        s,
        "{ind}    starting_time:\n{ind}      nanoseconds_since_epoch: {start_ns}"
    );
    let _ = writeln!(s, "{ind}    duration:\n{ind}      nanoseconds: {duration_ns}");
    let _ = writeln!(s, "{ind}    message_count: {messages}");
    let _ = writeln!(
        s,
        "{ind}custom_data:\n{ind}  syncscan.exporter: syncscan-rosbag {}",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(s, "{ind}ros_distro: jazzy");
    Ok(s)
}

/// The parts of a split recording, in order: `path` (`recording.mcap`) and the
/// `recording_1.mcap`, `recording_2.mcap`, ... beside it that exist.
pub fn recording_parts(path: &Path) -> Vec<PathBuf> {
    let mut out = vec![path.to_path_buf()];
    let (Some(stem), Some(dir)) = (path.file_stem().and_then(|s| s.to_str()), path.parent()) else {
        return out;
    };
    for i in 1.. {
        let p = dir.join(format!("{stem}_{i}.mcap"));
        if !p.is_file() {
            break;
        }
        out.push(p);
    }
    out
}
