//! [`Logger`]: turns syncscan wire entries into Foxglove well-known messages on the channels of
//! one Foxglove [`Context`], whose sinks (an MCAP file, a WebSocket server) receive them.
//!
//! Channels for a topic `T` (created when its first entry of a kind arrives):
//! - `syncscan/T`: the entry's wire bytes unchanged (message encoding [`WIRE_ENCODING`], no
//!   schema), so that a replay republishes exactly what was recorded. Its channel metadata
//!   carries `syncscan.topic`, `syncscan.slots` and `syncscan.capacity` of the Multi-Buffer.
//! - `/T`: range images as `foxglove.PointCloud` in the sensor frame (`frame_id` = the sensor
//!   name; needs the stream's [`SensorInfo`]), poses as `foxglove.PoseInFrame` in `world`,
//!   images as `foxglove.RawImage`, point batches as `foxglove.PointCloud` in `world`.
//! - `/T/range`: range images as a `32FC1` `foxglove.RawImage` (metres, NaN = invalid).
//! - `/tf`: poses as `foxglove.FrameTransform` (parent `world`, child = the sensor name).
//! - `/T` for mesh deltas (`MeshChunk` messages): `foxglove.SceneUpdate` in `world`, one
//!   entity per chunk (id `chunk X,Y,Z`, one `TriangleListPrimitive` with vertex colours) that
//!   each delta replaces, and a `SceneEntityDeletion` for a chunk that lost its surface: the
//!   model grows on screen live and in a replay.
//!
//! Foxglove timestamps are unsigned: an acquisition stamp before the epoch is written as 0.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use foxglove::bytes::Bytes;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{
    scene_entity_deletion, Color, FrameTransform, PackedElementField, Point3, PointCloud, Pose as FxPose, PoseInFrame,
    Quaternion, RawImage, SceneEntity, SceneEntityDeletion, SceneUpdate, Timestamp, TriangleListPrimitive, Vector3,
};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel};
use syncscan_core::wire::{self, MeshChunkView, Message};
use syncscan_core::{range, PixelFormat, Pose, SensorInfo, SensorModel, Stamp};

use crate::RecordError;

/// The message encoding of the `syncscan/<topic>` channels: the syncscan wire format, version 1.
pub const WIRE_ENCODING: &str = "syncscan-wire-v1";
/// The prefix of the raw wire channels.
pub const WIRE_CHANNEL_PREFIX: &str = "syncscan/";
/// The frame of world points and of the parent of every pose.
pub const WORLD_FRAME: &str = "world";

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

/// Converts syncscan wire entries to Foxglove messages and logs them into one [`Context`].
///
/// Thread-safe: capture threads share one logger. Every entry is logged on `syncscan/<topic>`
/// unchanged; decodable entries are also converted (see the module docs).
pub struct Logger {
    ctx: Arc<Context>,
    topics: Mutex<HashMap<String, Arc<TopicChannels>>>,
    tf: OnceLock<Channel<FrameTransform>>,
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Logger").field("topics", &self.topic_names()).finish()
    }
}

impl Logger {
    /// A logger on a fresh, private Foxglove context (add sinks to [`Logger::context`]).
    pub fn new() -> Logger {
        Logger::with_context(Context::new())
    }

    /// A logger on the given context.
    pub fn with_context(ctx: Arc<Context>) -> Logger {
        Logger {
            ctx,
            topics: Mutex::new(HashMap::new()),
            tf: OnceLock::new(),
        }
    }

    /// The Foxglove context the channels live in.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Declares `topic` with the shape of its Multi-Buffer (kept for replay). Logging to an
    /// undeclared topic declares it with a default shape.
    pub fn declare(&self, topic: &str, shape: BufferShape) -> Result<(), RecordError> {
        self.channels(topic, shape).map(|_| ())
    }

    /// Sets the [`SensorInfo`] of `topic` (range images need it to become point clouds).
    pub fn set_info(&self, topic: &str, info: SensorInfo) -> Result<(), RecordError> {
        let ch = self.channels(topic, BufferShape::default())?;
        *ch.info.lock().unwrap_or_else(|p| p.into_inner()) = Some(info);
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

    /// Logs one wire entry of `topic` that arrived at `log_time_ns` (nanoseconds since the
    /// Unix epoch). A `SensorInfo` entry also becomes the info of `topic` and, for a topic
    /// named `T.info`, of `T`.
    pub fn log(&self, topic: &str, bytes: &[u8], log_time_ns: u64) -> Result<(), RecordError> {
        let ch = self.channels(topic, BufferShape::default())?;
        let meta = PartialMetadata::with_log_time(log_time_ns);
        ch.raw.log_with_meta(bytes, meta);
        let mut undecodable = 0;
        let mut without_info = 0;
        match wire::decode(bytes) {
            Ok((header, msg)) => {
                let stamp = timestamp(header.meta.stamp);
                match msg {
                    Message::SensorInfo(info) => {
                        let info = info.into_owned();
                        if let Some(parent) = syncscan_core::info_parent(topic) {
                            self.set_info(parent, info.clone())?;
                        }
                        *ch.info.lock().unwrap_or_else(|p| p.into_inner()) = Some(info);
                    }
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
                        let rc = ch
                            .range_image
                            .get_or_init(|| self.typed(&format!("/{}/range", topic.trim_start_matches('/'))));
                        rc.log_with_meta(&img, meta);
                        match info.as_ref().map(|i| &i.model) {
                            Some(SensorModel::Range { model, .. }) => {
                                let mut scratch = ch.scratch.lock().unwrap_or_else(|p| p.into_inner());
                                scratch.clear();
                                scratch.resize(view.data().len(), [0.0; 3]);
                                match range::map_to_sensor(model, view, &mut scratch) {
                                    Ok(n) => {
                                        let cloud = point_cloud(stamp, frame, None, &scratch[..n]);
                                        ch.cloud
                                            .get_or_init(|| self.typed(&main_name(topic)))
                                            .log_with_meta(&cloud, meta);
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
                        let tf = FrameTransform {
                            timestamp: Some(stamp),
                            parent_frame_id: WORLD_FRAME.into(),
                            child_frame_id: child,
                            translation: Some(translation),
                            rotation: Some(rotation),
                        };
                        self.tf.get_or_init(|| self.typed("/tf")).log_with_meta(&tf, meta);
                        let pif = PoseInFrame {
                            timestamp: Some(stamp),
                            frame_id: WORLD_FRAME.into(),
                            pose: Some(FxPose {
                                position: Some(translation),
                                orientation: Some(rotation),
                            }),
                        };
                        ch.pose
                            .get_or_init(|| self.typed(&main_name(topic)))
                            .log_with_meta(&pif, meta);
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
                        ch.image
                            .get_or_init(|| self.typed(&main_name(topic)))
                            .log_with_meta(&img, meta);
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
                        ch.cloud
                            .get_or_init(|| self.typed(&main_name(topic)))
                            .log_with_meta(&cloud, meta);
                    }
                    Message::MeshChunk(chunk) => {
                        ch.scene
                            .get_or_init(|| self.typed(&main_name(topic)))
                            .log_with_meta(&scene_update(stamp, &chunk), meta);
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
        let mut s = ch.stats.lock().unwrap_or_else(|p| p.into_inner());
        s.entries += 1;
        s.bytes += bytes.len() as u64;
        s.undecodable += undecodable;
        s.without_info += without_info;
        Ok(())
    }

    fn lock_topics(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<TopicChannels>>> {
        self.topics.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn typed<T: foxglove::Encode>(&self, name: &str) -> Channel<T> {
        ChannelBuilder::new(name).context(&self.ctx).build::<T>()
    }

    fn channels(&self, topic: &str, shape: BufferShape) -> Result<Arc<TopicChannels>, RecordError> {
        let mut topics = self.lock_topics();
        if let Some(ch) = topics.get(topic) {
            return Ok(ch.clone());
        }
        let mut b = ChannelBuilder::new(format!("{WIRE_CHANNEL_PREFIX}{topic}"))
            .context(&self.ctx)
            .message_encoding(WIRE_ENCODING)
            .add_metadata("syncscan.topic", topic);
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

fn main_name(topic: &str) -> String {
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
