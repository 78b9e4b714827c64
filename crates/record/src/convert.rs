//! [`Logger`]: turns syncscan wire entries into Foxglove well-known messages on the channels of
//! one Foxglove [`Context`], whose sinks (an MCAP file, a WebSocket server) receive them.
//!
//! Channels for a topic `T` (created when the capture attaches, from the stream's kind, or at
//! its first entry of a kind):
//! - `syncscan/T`: the entry's wire bytes unchanged (message encoding [`WIRE_ENCODING`], schema
//!   [`WIRE_SCHEMA_NAME`] whose data is [`WIRE_SCHEMA_TEXT`]), so that a replay republishes
//!   exactly what was recorded. Its channel metadata carries `syncscan.topic`,
//!   `syncscan.slots` and `syncscan.capacity` of the Multi-Buffer; `syncscan/T.info` (the
//!   sensor description) is latched.
//! - `/T`: range images as `foxglove.PointCloud` in the sensor frame (`frame_id` = the sensor
//!   name; needs the stream's [`SensorInfo`]), poses as `foxglove.PoseInFrame` in `world`,
//!   images as `foxglove.RawImage` in the sensor frame, point batches (fused points) as
//!   `foxglove.PointCloud` in `world`.
//! - `/T/range`: range images as a `32FC1` `foxglove.RawImage` (metres, NaN = invalid).
//! - `/tf` ([`TF_TOPIC`]): poses as `foxglove.FrameTransforms`, `world -> <local>`, the local
//!   frame named after the pose sensor (`tracker`).
//! - `/tf_static` ([`TF_STATIC_TOPIC`], latched): one `foxglove.FrameTransforms` with
//!   `<local> -> <sensor>` = `local_T_sensor` for every range and image sensor, written once
//!   when the capture has every description (again only if a description changes). The local
//!   frame is [`LoggerOptions::local_frame`], else the pose sensor's name (`world` without one).
//!   So `world_T_sensor(t) = world_T_local(t) * local_T_sensor`, the fused pose, is what a
//!   viewer with display frame `world` composes.
//! - `/T` for mesh deltas (`MeshChunk` messages): `foxglove.SceneUpdate` in `world`, one
//!   entity per chunk (id `chunk X,Y,Z`, one `TriangleListPrimitive` with vertex colours) that
//!   each delta replaces, and a `SceneEntityDeletion` for a chunk that lost its surface: the
//!   model grows on screen live and in a replay.
//!
//! **Time.** Every timestamp written for viewers is Unix-epoch nanoseconds: message
//! `timestamp` fields are the acquisition stamp plus the wall-clock offset (the Unix time of
//! the run's global time 0, [`LoggerOptions::wall_clock_offset_ns`]); log and publish times are
//! the arrival at the recorder, made non-decreasing. The raw wire bytes keep the global-clock
//! stamps (a replay publishes them unchanged). Foxglove timestamps are unsigned: a time before
//! the epoch is written as 0.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use foxglove::bytes::Bytes;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{
    scene_entity_deletion, Color, FrameTransform, FrameTransforms, PackedElementField, Point3, PointCloud,
    Pose as FxPose, PoseInFrame, Quaternion, RawImage, SceneEntity, SceneEntityDeletion, SceneUpdate, Timestamp,
    TriangleListPrimitive, Vector3,
};
use foxglove::{Channel, ChannelBuilder, ChannelId, Context, PartialMetadata, RawChannel, Schema};
use syncscan_core::wire::{self, MeshChunkView, Message};
use syncscan_core::{range, PixelFormat, Pose, SensorInfo, SensorKind, SensorModel, Stamp};

use crate::RecordError;

/// The message encoding of the `syncscan/<topic>` channels: the syncscan wire format, version 1.
pub const WIRE_ENCODING: &str = "syncscan-wire-v1";
/// The schema name of the `syncscan/<topic>` channels (schema encoding [`WIRE_ENCODING`]).
pub const WIRE_SCHEMA_NAME: &str = "syncscan.wire.v1";
/// The schema data of the `syncscan/<topic>` channels: the wire format's description (its
/// authoritative definition is `syncscan_core::wire`). A decoder is `syncscan.mcap.DecoderFactory`.
pub const WIRE_SCHEMA_TEXT: &str = "\
syncscan wire format, version 1 (syncscan_core::wire). Every message is little-endian and 8-byte \
aligned: a 48-byte header, then a typed payload, the total padded to a multiple of 8.
header: 0 magic \"SSCN\" (4) | 4 version u16 = 1 | 6 type u16 (1 SensorInfo, 2 RangeImage, 3 Pose, \
4 Image, 5 PointBatch, 6 SyncPulse, 7 Bytes, 8 MeshChunk) | 8 sensor id u32 | 12 sync kind u8 \
(1 h-synced, 2 s-synced, 3 unsynced) | 13 flags u8 | 14 reserved u16 | 16 sequence u64 | 24 stamp \
i64 ns of the run's global clock (Unix epoch ns = stamp + the MCAP metadata syncscan/wall_clock_offset_ns) \
| 32 payload length u64 | 40 reserved u32 | 44 CRC-32 (IEEE) of bytes 0..44.
RangeImage: nu u32, nv u32, nu*nv f32 distances (metres, row-major, NaN invalid).
Pose: quality f32, reserved u32, world_T_local as 16 f64 (row-major 4x4).
Image: width, height, stride, format u32 (1 mono8, 2 mono16, 3 rgb8, 4 bgr8), stride*height bytes.
PointBatch: count u32, reserved u32, origin 3 f64, count x 3 f32 (world frame).
SyncPulse: index u64, global time i64.
Bytes: opaque.
MeshChunk: key 3 i32, flags u32, V u32, T u32, V u64 weld keys, V x 3 f32 positions, T x 3 u32 \
triangles, V x 3 u8 colours (V = T = 0 removes the chunk).
SensorInfo: a 224-byte fixed part, the name padded to 8, ray tables (see syncscan_core::wire::sensor_info).
";
/// The prefix of the raw wire channels.
pub const WIRE_CHANNEL_PREFIX: &str = "syncscan/";
/// The frame of world points and of the parent of every pose.
pub const WORLD_FRAME: &str = "world";
/// The channel of the dynamic transforms (`foxglove.FrameTransforms`): `world -> <local>` per
/// pose stream, the local frame named after the pose sensor.
pub const TF_TOPIC: &str = "/tf";
/// The channel of the static transforms (`foxglove.FrameTransforms`, latched): `<local> ->
/// <sensor>` for every range and image sensor, its `local_T_sensor`.
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// The MCAP metadata record (and its key) that ties the run's global time 0 to the wall clock:
/// `wall_clock_offset_ns` is the Unix-epoch ns of global time 0.
pub const METADATA_NAME: &str = "syncscan";
/// The key of the wall-clock offset in the [`METADATA_NAME`] metadata record.
pub const OFFSET_KEY: &str = "wall_clock_offset_ns";

/// Per-topic counters of a [`Logger`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TopicStats {
    /// Entries logged (each also on its raw wire channel).
    pub entries: u64,
    /// Wire bytes logged.
    pub bytes: u64,
    /// Entries whose wire header or payload did not decode: logged raw only.
    pub undecodable: u64,
    /// Range images logged before the stream's [`SensorInfo`] was known: no point cloud.
    pub without_info: u64,
}

/// How a topic's Multi-Buffer was shaped, kept in the raw channel's metadata for replay.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct BufferShape {
    /// Slots of the ring.
    pub slots: u32,
    /// Slot capacity in bytes.
    pub capacity: u64,
}

/// How a [`Logger`] places messages in time and space.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LoggerOptions {
    /// Unix-epoch nanoseconds of the run's global time 0, added to every acquisition stamp
    /// written for viewers (message `timestamp` fields). `None`: taken from the first stamped
    /// data entry, as its arrival minus its stamp (the recording's metadata says which).
    pub wall_clock_offset_ns: Option<i64>,
    /// The local frame every range and image sensor is mounted on (`/tf_static`). `None`: the
    /// name of the recording's pose sensor (the first by topic if there are several), or
    /// `world` when there is none.
    pub local_frame: Option<String>,
    /// Keep every entry whole on its raw channel. By default (`false`) an entry whose
    /// payload a Foxglove message beside it carries losslessly (images, range images, mesh
    /// deltas) is stored once: the raw channel keeps the entry's first bytes only (see
    /// [`PAYLOAD_KEY`]), and [`crate::entries::Entries`] rebuilds the entry from the two. A
    /// live view serving the raw channels ([`crate::LiveOptions::raw`]) needs whole entries.
    pub whole_raw: bool,
    /// Write range-image point clouds with full `f32` precision. By default (`false`) their
    /// coordinates are rounded to multiples of [`CLOUD_QUANTUM_M`] (at most 0.12 mm off): the
    /// clouds are for viewers, the range image itself is kept exactly, and the rounded clouds
    /// compress 2.4 times better.
    pub exact_clouds: bool,
}

/// The grid a range-image point cloud's coordinates are rounded to (2^-12 m, 0.244 mm)
/// unless [`LoggerOptions::exact_clouds`] is set.
pub const CLOUD_QUANTUM_M: f32 = 1.0 / 4096.0;

/// The metadata key of a raw `syncscan/<topic>` channel whose entries may be stored once
/// ([`LoggerOptions::whole_raw`] off); its value is [`PAYLOAD_FOXGLOVE`].
///
/// On such a channel, a message shorter than its wire header says (48 bytes plus the
/// header's payload length, padding aside) is the entry's first bytes; the rest of its payload
/// is the next message of the Foxglove channel named by its type:
/// - `Image`: the first 48 bytes; the payload (width, height, stride, format, pixels) is the
///   `foxglove.RawImage` on `/<topic>`;
/// - `RangeImage`: the first 48 bytes; `nu`, `nv` and the distances are the `32FC1`
///   `foxglove.RawImage` on `/<topic>/range` (`height` = nu, `width` = nv);
/// - `MeshChunk` (not a removal): the first 48 + 24 + 8 V bytes (key, flags, counts, weld
///   keys); positions, triangles and colours are the `foxglove.SceneUpdate` on `/<topic>`.
pub const PAYLOAD_KEY: &str = "syncscan.payload";
/// The value of [`PAYLOAD_KEY`].
pub const PAYLOAD_FOXGLOVE: &str = "foxglove";

struct TopicChannels {
    raw: Arc<RawChannel>,
    info: Mutex<Option<SensorInfo>>,
    cloud: OnceLock<Channel<PointCloud>>,
    range_image: OnceLock<Channel<RawImage>>,
    image: OnceLock<Channel<RawImage>>,
    pose: OnceLock<Channel<PoseInFrame>>,
    scene: OnceLock<Channel<SceneUpdate>>,
    stats: Mutex<TopicStats>,
    scratch: Mutex<Vec<[f32; 3]>>,
}

/// The newest message of a latched channel, re-sent to a live client that subscribes later.
#[derive(Clone)]
pub(crate) struct Latched {
    pub(crate) channel: Arc<RawChannel>,
    pub(crate) bytes: Vec<u8>,
    pub(crate) log_time: u64,
}

/// One converted message, logged under the write-order lock.
type Pending<'a> = Box<dyn FnOnce(PartialMetadata) + 'a>;

/// Converts syncscan wire entries to Foxglove messages and logs them into one [`Context`].
///
/// Thread-safe: capture threads share one logger. Every entry is logged on `syncscan/<topic>`
/// unchanged; decodable entries are also converted (see the module docs). Log times are made
/// non-decreasing across all channels (an entry that arrives while another thread logs a later
/// one gets that one's log time), so every MCAP chunk is in log-time order.
pub struct Logger {
    ctx: Arc<Context>,
    options: LoggerOptions,
    topics: Mutex<HashMap<String, Arc<TopicChannels>>>,
    tf: OnceLock<Channel<FrameTransforms>>,
    tf_static: OnceLock<Arc<RawChannel>>,
    offset: OnceLock<i64>,
    /// The write-order lock: the newest log time written.
    order: Mutex<u64>,
    /// Newest message per latched channel (the `.info` wire channels and `/tf_static`).
    latched: Mutex<HashMap<ChannelId, Latched>>,
    /// While set, changed sensor descriptions do not republish the static transforms (a
    /// capture attaching logs every description first, then the transforms once).
    hold_statics: AtomicBool,
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Logger").field("topics", &self.topic_names()).finish()
    }
}

impl Logger {
    /// A logger on a fresh, private Foxglove context (add sinks to [`Logger::context`]).
    pub fn new() -> Logger {
        Logger::with_options(Context::new(), LoggerOptions::default())
    }

    /// A logger on a fresh, private Foxglove context with `options`.
    pub fn configured(options: LoggerOptions) -> Logger {
        Logger::with_options(Context::new(), options)
    }

    /// A logger on the given context.
    pub fn with_context(ctx: Arc<Context>) -> Logger {
        Logger::with_options(ctx, LoggerOptions::default())
    }

    /// A logger on the given context with `options`.
    pub fn with_options(ctx: Arc<Context>, options: LoggerOptions) -> Logger {
        let offset = OnceLock::new();
        if let Some(o) = options.wall_clock_offset_ns {
            let _ = offset.set(o);
        }
        Logger {
            ctx,
            options,
            topics: Mutex::new(HashMap::new()),
            tf: OnceLock::new(),
            tf_static: OnceLock::new(),
            offset,
            order: Mutex::new(0),
            latched: Mutex::new(HashMap::new()),
            hold_statics: AtomicBool::new(false),
        }
    }

    /// Holds back the static transforms while sensor descriptions are logged
    /// ([`Logger::release_statics`] then publishes them once).
    pub fn hold_statics(&self) {
        self.hold_statics.store(true, Ordering::Relaxed);
    }

    /// Publishes the static transforms of every description known so far, and from now on
    /// again whenever a description changes.
    pub fn release_statics(&self) -> Result<(), RecordError> {
        self.hold_statics.store(false, Ordering::Relaxed);
        self.publish_static_transforms(None)
    }

    /// The Foxglove context the channels live in.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The Unix-epoch ns of global time 0, once known (given, or taken from the first stamped
    /// data entry), and whether it was given.
    pub fn wall_clock_offset_ns(&self) -> Option<(i64, bool)> {
        self.offset
            .get()
            .map(|o| (*o, self.options.wall_clock_offset_ns.is_some()))
    }

    /// Declares `topic` with the shape of its Multi-Buffer (kept for replay). Logging to an
    /// undeclared topic declares it with a default shape.
    pub fn declare(&self, topic: &str, shape: BufferShape) -> Result<(), RecordError> {
        self.channels(topic, shape).map(|_| ())
    }

    /// Creates the Foxglove channels `topic` will use, so that a live client sees them
    /// advertised before the first entry: from the stream's [`SensorInfo`] when it is known, or
    /// from the name (`*.mesh`: `foxglove.SceneUpdate`, `*.points`: `foxglove.PointCloud`).
    pub fn advertise(&self, topic: &str) -> Result<(), RecordError> {
        let ch = self.channels(topic, BufferShape::default())?;
        let kind = ch
            .info
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map(|i| i.kind);
        match kind {
            Some(SensorKind::Range) => {
                ch.cloud.get_or_init(|| self.typed(&main_name(topic)));
                ch.range_image.get_or_init(|| self.typed(&range_name(topic)));
            }
            Some(SensorKind::Pose) => {
                self.tf_channel();
                ch.pose.get_or_init(|| self.typed(&main_name(topic)));
            }
            Some(SensorKind::Image) => {
                ch.image.get_or_init(|| self.typed(&main_name(topic)));
            }
            None if topic.ends_with(".mesh") => {
                ch.scene.get_or_init(|| self.typed(&main_name(topic)));
            }
            None if topic.ends_with(".points") => {
                ch.cloud.get_or_init(|| self.typed(&main_name(topic)));
            }
            // Inertial and satellite fixes have no Foxglove channel (kept raw).
            Some(SensorKind::Imu | SensorKind::Gnss) | None => {}
        }
        self.tf_static_channel()?;
        Ok(())
    }

    /// Sets the [`SensorInfo`] of `topic` (range images need it to become point clouds) and
    /// republishes the static transforms.
    pub fn set_info(&self, topic: &str, info: SensorInfo) -> Result<(), RecordError> {
        let ch = self.channels(topic, BufferShape::default())?;
        let changed = {
            let mut slot = ch.info.lock().unwrap_or_else(|p| p.into_inner());
            let changed = slot.as_ref() != Some(&info);
            *slot = Some(info);
            changed
        };
        if changed {
            self.publish_static_transforms(None)?;
        }
        Ok(())
    }

    /// Topics logged or declared so far, sorted.
    pub fn topic_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.lock_topics().keys().cloned().collect();
        v.sort();
        v
    }

    /// The counters of `topic`, if it is known.
    pub fn stats(&self, topic: &str) -> Option<TopicStats> {
        let ch = self.lock_topics().get(topic).cloned()?;
        let s = ch.stats.lock().unwrap_or_else(|p| p.into_inner()).clone();
        Some(s)
    }

    /// The newest message of every latched channel (`/tf_static` and the `.info` wire
    /// channels), for a live client that subscribes late.
    pub(crate) fn latched(&self, id: ChannelId) -> Option<Latched> {
        self.latched.lock().unwrap_or_else(|p| p.into_inner()).get(&id).cloned()
    }

    /// The mounting of every range and image sensor: `(local frame, sensor name,
    /// local_T_sensor)`, sorted by sensor name.
    pub fn static_transforms(&self) -> Vec<(String, String, Pose)> {
        let topics: Vec<(String, Arc<TopicChannels>)> = {
            let mut v: Vec<_> = self.lock_topics().iter().map(|(k, v)| (k.clone(), v.clone())).collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        };
        let infos: Vec<SensorInfo> = topics
            .iter()
            .filter(|(t, _)| syncscan_core::info_parent(t).is_none())
            .filter_map(|(_, ch)| ch.info.lock().unwrap_or_else(|p| p.into_inner()).clone())
            .collect();
        let local = self.options.local_frame.clone().unwrap_or_else(|| {
            infos
                .iter()
                .find(|i| i.kind == SensorKind::Pose)
                .map_or_else(|| WORLD_FRAME.to_owned(), |i| i.name.clone())
        });
        let mut out: BTreeMap<String, (String, String, Pose)> = BTreeMap::new();
        for i in infos.iter().filter(|i| i.kind != SensorKind::Pose) {
            out.insert(i.name.clone(), (local.clone(), i.name.clone(), i.local_t_sensor));
        }
        out.into_values().collect()
    }

    /// Runs `f` while no entry is being logged: every message of an entry (its raw and
    /// Foxglove messages) is logged before `f` or after it, never some on each side.
    pub(crate) fn between_entries<R>(&self, f: impl FnOnce() -> R) -> R {
        let _order = self.order.lock().unwrap_or_else(|p| p.into_inner());
        f()
    }

    /// Logs the static transforms (`foxglove.FrameTransforms` on [`TF_STATIC_TOPIC`], stamped
    /// at global time 0) and keeps them for late subscribers.
    fn publish_static_transforms(&self, log_time: Option<u64>) -> Result<(), RecordError> {
        if self.hold_statics.load(Ordering::Relaxed) {
            return Ok(());
        }
        let mounts = self.static_transforms();
        if mounts.is_empty() {
            return Ok(());
        }
        let stamp = self.timestamp(Stamp(0));
        let msg = FrameTransforms {
            transforms: mounts
                .into_iter()
                .map(|(parent, child, pose)| {
                    let (translation, rotation) = vec_quat(&pose);
                    FrameTransform {
                        timestamp: Some(stamp),
                        parent_frame_id: parent,
                        child_frame_id: child,
                        translation: Some(translation),
                        rotation: Some(rotation),
                    }
                })
                .collect(),
        };
        let mut bytes = Vec::new();
        if let Err(e) = foxglove::Encode::encode(&msg, &mut bytes) {
            // Encoding into a growable buffer does not fail; say so if it ever does.
            tracing::warn!(error = %e, "cannot encode the static transforms");
            return Ok(());
        }
        let ch = self.tf_static_channel()?;
        let mut order = self.order.lock().unwrap_or_else(|p| p.into_inner());
        let t = (*order).max(log_time.unwrap_or_else(crate::capture::unix_nanos_now));
        *order = t;
        ch.log_with_meta(&bytes, PartialMetadata::with_log_time(t));
        self.latched.lock().unwrap_or_else(|p| p.into_inner()).insert(
            ch.id(),
            Latched {
                channel: ch.clone(),
                bytes,
                log_time: t,
            },
        );
        Ok(())
    }

    /// Logs one wire entry of `topic` that arrived at `log_time_ns` (nanoseconds since the
    /// Unix epoch). A `SensorInfo` entry also becomes the info of `topic` and, for a topic
    /// named `T.info`, of `T` (and the static transforms are republished).
    pub fn log(&self, topic: &str, bytes: &[u8], log_time_ns: u64) -> Result<(), RecordError> {
        let ch = self.channels(topic, BufferShape::default())?;
        let mut undecodable = 0;
        let mut without_info = 0;
        let mut pending: Vec<Pending<'_>> = Vec::new();
        let mut new_info = None;
        // What the raw channel keeps: the whole entry, or its first bytes when a Foxglove
        // message logged with it carries the rest losslessly (see [`PAYLOAD_KEY`]).
        let mut stored = bytes.len();
        let once = !self.options.whole_raw;
        match wire::decode(bytes) {
            Ok((header, msg)) => {
                if !matches!(msg, Message::SensorInfo(_)) {
                    // The first stamped data entry fixes the offset when none was given.
                    self.offset
                        .get_or_init(|| log_time_ns as i64 - header.meta.stamp.nanos());
                }
                let stamp = self.timestamp(header.meta.stamp);
                match msg {
                    Message::SensorInfo(info) => new_info = Some(info.into_owned()),
                    Message::RangeImage(view) => {
                        let info = ch.info.lock().unwrap_or_else(|p| p.into_inner()).clone();
                        let frame = info.as_ref().map_or_else(|| topic.to_owned(), |i| i.name.clone());
                        let data: Vec<u8> = view.data().iter().flat_map(|d| d.to_le_bytes()).collect();
                        let img = RawImage {
                            timestamp: Some(stamp),
                            frame_id: frame.clone(),
                            width: view.nv(),
                            height: view.nu(),
                            encoding: "32FC1".into(),
                            step: view.nv() * 4,
                            data: Bytes::from(data),
                        };
                        let rc = ch.range_image.get_or_init(|| self.typed(&range_name(topic)));
                        pending.push(Box::new(move |m| rc.log_with_meta(&img, m)));
                        if once {
                            stored = wire::HEADER_LEN;
                        }
                        match info.as_ref().map(|i| &i.model) {
                            Some(SensorModel::Range { model, .. }) => {
                                let mut scratch = ch.scratch.lock().unwrap_or_else(|p| p.into_inner());
                                scratch.clear();
                                scratch.resize(view.data().len(), [0.0; 3]);
                                match range::map_to_sensor(model, view, &mut scratch) {
                                    Ok(n) => {
                                        if !self.options.exact_clouds {
                                            quantise(&mut scratch[..n]);
                                        }
                                        let cloud = point_cloud(stamp, frame, None, &scratch[..n]);
                                        let cc = ch.cloud.get_or_init(|| self.typed(&main_name(topic)));
                                        pending.push(Box::new(move |m| cc.log_with_meta(&cloud, m)));
                                    }
                                    Err(e) => {
                                        tracing::debug!(topic, error = %e, "range image does not fit its model");
                                        undecodable = 1;
                                    }
                                }
                            }
                            _ => without_info = 1,
                        }
                    }
                    Message::Pose(p) => {
                        let info = ch.info.lock().unwrap_or_else(|p| p.into_inner()).clone();
                        let child = info.map_or_else(|| topic.to_owned(), |i| i.name);
                        let (translation, rotation) = vec_quat(&p.world_t_local);
                        let tf = FrameTransforms {
                            transforms: vec![FrameTransform {
                                timestamp: Some(stamp),
                                parent_frame_id: WORLD_FRAME.into(),
                                child_frame_id: child,
                                translation: Some(translation),
                                rotation: Some(rotation),
                            }],
                        };
                        let tc = self.tf_channel();
                        pending.push(Box::new(move |m| tc.log_with_meta(&tf, m)));
                        let pif = PoseInFrame {
                            timestamp: Some(stamp),
                            frame_id: WORLD_FRAME.into(),
                            pose: Some(FxPose {
                                position: Some(translation),
                                orientation: Some(rotation),
                            }),
                        };
                        let pc = ch.pose.get_or_init(|| self.typed(&main_name(topic)));
                        pending.push(Box::new(move |m| pc.log_with_meta(&pif, m)));
                    }
                    Message::Image(view) => {
                        let info = ch.info.lock().unwrap_or_else(|p| p.into_inner()).clone();
                        let img = RawImage {
                            timestamp: Some(stamp),
                            frame_id: info.map_or_else(|| topic.to_owned(), |i| i.name),
                            width: view.width,
                            height: view.height,
                            encoding: pixel_encoding(view.format).into(),
                            step: view.stride,
                            data: Bytes::copy_from_slice(view.data),
                        };
                        let ic = ch.image.get_or_init(|| self.typed(&main_name(topic)));
                        pending.push(Box::new(move |m| ic.log_with_meta(&img, m)));
                        if once {
                            stored = wire::HEADER_LEN;
                        }
                    }
                    Message::PointBatch(batch) => {
                        let origin = FxPose {
                            position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
                            orientation: Some(Quaternion {
                                x: 0.0,
                                y: 0.0,
                                z: 0.0,
                                w: 1.0,
                            }),
                        };
                        let cloud = point_cloud(stamp, WORLD_FRAME.into(), Some(origin), batch.points);
                        let cc = ch.cloud.get_or_init(|| self.typed(&main_name(topic)));
                        pending.push(Box::new(move |m| cc.log_with_meta(&cloud, m)));
                    }
                    Message::MeshChunk(chunk) => {
                        if once && !chunk.is_removal() {
                            stored = wire::HEADER_LEN + MESH_FIXED + 8 * chunk.weld_keys.len();
                        }
                        let update = scene_update(stamp, &chunk);
                        let sc = ch.scene.get_or_init(|| self.typed(&main_name(topic)));
                        pending.push(Box::new(move |m| sc.log_with_meta(&update, m)));
                    }
                    // Sync pulses, opaque bytes and future kinds are kept raw only.
                    _ => {}
                }
            }
            Err(e) => {
                tracing::debug!(topic, error = %e, "entry does not decode; recorded raw only");
                undecodable = 1;
            }
        }
        let logged_at = {
            let mut order = self.order.lock().unwrap_or_else(|p| p.into_inner());
            let t = (*order).max(log_time_ns);
            *order = t;
            let meta = PartialMetadata::with_log_time(t);
            ch.raw.log_with_meta(&bytes[..stored.min(bytes.len())], meta);
            for p in pending {
                p(meta);
            }
            t
        };
        if let Some(info) = new_info {
            if syncscan_core::info_parent(topic).is_some() {
                self.latched.lock().unwrap_or_else(|p| p.into_inner()).insert(
                    ch.raw.id(),
                    Latched {
                        channel: ch.raw.clone(),
                        bytes: bytes.to_vec(),
                        log_time: logged_at,
                    },
                );
            }
            let mut changed = false;
            if let Some(parent) = syncscan_core::info_parent(topic) {
                let pc = self.channels(parent, BufferShape::default())?;
                let mut slot = pc.info.lock().unwrap_or_else(|p| p.into_inner());
                changed |= slot.as_ref() != Some(&info);
                *slot = Some(info.clone());
            }
            {
                let mut slot = ch.info.lock().unwrap_or_else(|p| p.into_inner());
                changed |= slot.as_ref() != Some(&info);
                *slot = Some(info);
            }
            if changed {
                self.publish_static_transforms(Some(logged_at))?;
            }
        }
        let mut s = ch.stats.lock().unwrap_or_else(|p| p.into_inner());
        s.entries += 1;
        s.bytes += bytes.len() as u64;
        s.undecodable += undecodable;
        s.without_info += without_info;
        Ok(())
    }

    /// A Foxglove timestamp (Unix epoch) of a global-clock stamp: the stamp plus the wall-clock
    /// offset (0 while it is not known), clamped to the unsigned range Foxglove represents.
    pub fn timestamp(&self, stamp: Stamp) -> Timestamp {
        let offset = self.offset.get().copied().unwrap_or(0);
        timestamp(Stamp(stamp.nanos().saturating_add(offset)))
    }

    fn lock_topics(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<TopicChannels>>> {
        self.topics.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn typed<T: foxglove::Encode>(&self, name: &str) -> Channel<T> {
        ChannelBuilder::new(name).context(&self.ctx).build::<T>()
    }

    fn tf_channel(&self) -> &Channel<FrameTransforms> {
        self.tf.get_or_init(|| self.typed(TF_TOPIC))
    }

    fn tf_static_channel(&self) -> Result<&Arc<RawChannel>, RecordError> {
        if let Some(c) = self.tf_static.get() {
            return Ok(c);
        }
        // A raw channel with the FrameTransforms schema, so that its encoded bytes can be kept
        // and re-sent to late subscribers.
        let schema = <FrameTransforms as foxglove::Encode>::get_schema();
        let c = ChannelBuilder::new(TF_STATIC_TOPIC)
            .context(&self.ctx)
            .message_encoding(<FrameTransforms as foxglove::Encode>::get_message_encoding())
            .schema(schema)
            .add_metadata("latched", "true")
            .build_raw()?;
        Ok(self.tf_static.get_or_init(|| c))
    }

    fn channels(&self, topic: &str, shape: BufferShape) -> Result<Arc<TopicChannels>, RecordError> {
        let mut topics = self.lock_topics();
        if let Some(ch) = topics.get(topic) {
            return Ok(ch.clone());
        }
        let mut b = ChannelBuilder::new(format!("{WIRE_CHANNEL_PREFIX}{topic}"))
            .context(&self.ctx)
            .message_encoding(WIRE_ENCODING)
            .schema(Schema::new(
                WIRE_SCHEMA_NAME,
                WIRE_ENCODING,
                WIRE_SCHEMA_TEXT.as_bytes(),
            ))
            .add_metadata("syncscan.topic", topic);
        if syncscan_core::info_parent(topic).is_some() {
            b = b.add_metadata("latched", "true");
        } else if !self.options.whole_raw {
            b = b.add_metadata(PAYLOAD_KEY, PAYLOAD_FOXGLOVE);
        }
        if shape.slots > 0 {
            b = b.add_metadata("syncscan.slots", &shape.slots.to_string());
        }
        if shape.capacity > 0 {
            b = b.add_metadata("syncscan.capacity", &shape.capacity.to_string());
        }
        let ch = Arc::new(TopicChannels {
            raw: b.build_raw()?,
            info: Mutex::new(None),
            cloud: OnceLock::new(),
            range_image: OnceLock::new(),
            image: OnceLock::new(),
            pose: OnceLock::new(),
            scene: OnceLock::new(),
            stats: Mutex::new(TopicStats::default()),
            scratch: Mutex::new(Vec::new()),
        });
        topics.insert(topic.to_owned(), ch.clone());
        Ok(ch)
    }
}

impl Default for Logger {
    fn default() -> Self {
        Logger::new()
    }
}

/// The fixed part of a `MeshChunk` payload (key, flags, vertex and triangle counts).
pub(crate) const MESH_FIXED: usize = 24;

/// Rounds every coordinate to a multiple of [`CLOUD_QUANTUM_M`] (exact in `f32` below 2048 m;
/// farther ones are kept as they are).
fn quantise(points: &mut [[f32; 3]]) {
    for c in points.iter_mut().flatten() {
        let q = (*c / CLOUD_QUANTUM_M).round() * CLOUD_QUANTUM_M;
        if q.is_finite() && c.abs() < 2048.0 {
            *c = q;
        }
    }
}

pub(crate) fn range_name(topic: &str) -> String {
    format!("/{}/range", topic.trim_start_matches('/'))
}

pub(crate) fn main_name(topic: &str) -> String {
    format!("/{}", topic.trim_start_matches('/'))
}

/// A Foxglove timestamp of a stamp (clamped to the unsigned range Foxglove can represent).
pub fn timestamp(stamp: Stamp) -> Timestamp {
    let ns = stamp.nanos().max(0) as u64;
    let sec = (ns / 1_000_000_000).min(u32::MAX as u64) as u32;
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

fn vec_quat(p: &Pose) -> (Vector3, Quaternion) {
    let t = p.translation();
    let q = p.rotation();
    (
        Vector3 { x: t.x, y: t.y, z: t.z },
        Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    )
}

/// The pixel format of a `foxglove.RawImage` encoding the logger writes (`mono8`, `mono16`,
/// `rgb8`, `bgr8`).
pub(crate) fn pixel_format_of(encoding: &str) -> Option<PixelFormat> {
    [
        PixelFormat::Mono8,
        PixelFormat::Mono16,
        PixelFormat::Rgb8,
        PixelFormat::Bgr8,
    ]
    .into_iter()
    .find(|f| pixel_encoding(*f) == encoding)
}

fn pixel_encoding(f: PixelFormat) -> &'static str {
    match f {
        PixelFormat::Mono8 => "mono8",
        PixelFormat::Mono16 => "mono16",
        PixelFormat::Rgb8 => "rgb8",
        PixelFormat::Bgr8 => "bgr8",
    }
}

fn point_cloud(stamp: Timestamp, frame_id: String, pose: Option<FxPose>, points: &[[f32; 3]]) -> PointCloud {
    let mut data = Vec::with_capacity(points.len() * 12);
    for p in points {
        for c in p {
            data.extend_from_slice(&c.to_le_bytes());
        }
    }
    let field = |name: &str, offset: u32| PackedElementField {
        name: name.into(),
        offset,
        r#type: NumericType::Float32 as i32,
    };
    PointCloud {
        timestamp: Some(stamp),
        frame_id,
        pose: Some(pose.unwrap_or(FxPose {
            position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }),
        })),
        point_stride: 12,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        data: Bytes::from(data),
    }
}

/// The Foxglove entity id of a mesh chunk.
pub fn chunk_entity_id(key: [i32; 3]) -> String {
    format!("chunk {},{},{}", key[0], key[1], key[2])
}

/// A mesh delta as a `foxglove.SceneUpdate`: the chunk's entity (replacing the previous one of
/// the same id), or its deletion.
pub fn scene_update(stamp: Timestamp, chunk: &MeshChunkView<'_>) -> SceneUpdate {
    let id = chunk_entity_id(chunk.key);
    if chunk.is_removal() {
        return SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: Some(stamp),
                r#type: scene_entity_deletion::Type::MatchingId as i32,
                id,
            }],
            entities: Vec::new(),
        };
    }
    let tri = TriangleListPrimitive {
        pose: Some(FxPose {
            position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }),
        }),
        points: chunk
            .positions
            .iter()
            .map(|p| Point3 {
                x: p[0] as f64,
                y: p[1] as f64,
                z: p[2] as f64,
            })
            .collect(),
        color: None,
        colors: chunk
            .colors
            .iter()
            .map(|c| Color {
                r: c[0] as f64 / 255.0,
                g: c[1] as f64 / 255.0,
                b: c[2] as f64 / 255.0,
                a: 1.0,
            })
            .collect(),
        indices: chunk.triangles.iter().flatten().copied().collect(),
    };
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(stamp),
            frame_id: WORLD_FRAME.into(),
            id,
            frame_locked: false,
            triangles: vec![tri],
            ..Default::default()
        }],
    }
}
