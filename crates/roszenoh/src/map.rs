//! syncscan wire entries as ROS 2 messages: the mapping of `syncscan rosbag export`
//! (`crates/rosbag/src/export.rs`), applied one live entry at a time.
//!
//! | entry of stream `S` | topic | type |
//! | --- | --- | --- |
//! | range image | `/S` | `sensor_msgs/PointCloud2`: the valid cells in the sensor frame (x y z float32), `frame_id` the sensor |
//! | image | `/S/image`, `/S/camera_info` | `sensor_msgs/Image`, `sensor_msgs/CameraInfo` (pinhole, no distortion; only with a camera model) |
//! | pose (quality > 0) | `/S`, `/tf` | `geometry_msgs/PoseStamped` in `world`; `tf2_msgs/TFMessage` `world` → the local frame |
//! | point batch | `/S` | `sensor_msgs/PointCloud2` in `world` |
//! | mesh chunk | `/S` | `visualization_msgs/Marker` `TRIANGLE_LIST` in `world`, ns `mesh`, `DELETE` for a removal |
//! | sensor info (range, image) | `/tf_static` | `tf2_msgs/TFMessage`: every sensor's `local_T_sensor` known so far ([`StaticFrames`]) |
//!
//! Entries without a ROS counterpart (sync pulses, opaque bytes, invalid poses, range images
//! without a fitting model) are [`Skip`]ped with a reason the caller counts.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};

use syncscan_core::wire::Message;
use syncscan_core::{range, PixelFormat, Pose as CorePose, SensorInfo, SensorKind, SensorModel};
use syncscan_rosmsg::{
    CameraInfo, ColorRgba, Encoding, Header, Image, Marker, MsgWriter, Point, PointCloud2, PointField, Pose,
    PoseStamped, Quaternion, RegionOfInterest, RosMessage, TfMessage, Time, Transform, TransformStamped, Vector3,
};

/// The world frame.
pub const WORLD_FRAME: &str = "world";
/// The marker namespace of mesh chunks.
pub const MESH_NS: &str = "mesh";
/// The topic of every pose's transform.
pub const TF: &str = "/tf";
/// The topic of the sensors' mounting transforms.
pub const TF_STATIC: &str = "/tf_static";

/// Why an entry gives no ROS message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skip {
    /// A sync pulse.
    SyncPulse,
    /// Opaque bytes.
    Bytes,
    /// A pose of quality 0 (not valid).
    PoseNotValid,
    /// A range image before (or without) a range model.
    RangeWithoutModel,
    /// A range image that does not fit its model.
    RangeNotFittingModel,
    /// The sensor info of a pose stream (no static transform).
    PoseSensorInfo,
    /// A message type this mapping does not know.
    UnknownKind,
}

impl Skip {
    /// The reason's name in statistics.
    pub fn name(self) -> &'static str {
        match self {
            Skip::SyncPulse => "sync_pulse",
            Skip::Bytes => "bytes",
            Skip::PoseNotValid => "pose_not_valid",
            Skip::RangeWithoutModel => "range_without_model",
            Skip::RangeNotFittingModel => "range_not_fitting_model",
            Skip::PoseSensorInfo => "pose_sensor_info",
            Skip::UnknownKind => "unknown_kind",
        }
    }
}

/// One ROS message made from an entry.
#[derive(Clone, Debug, PartialEq)]
pub struct RosOut {
    /// Fully qualified topic.
    pub topic: String,
    /// ROS 2 type name.
    pub msg_type: &'static str,
    /// CDR payload with its 4-byte encapsulation header.
    pub cdr: Vec<u8>,
}

/// What one entry gave.
#[derive(Clone, Debug, PartialEq)]
pub enum Converted {
    /// These messages.
    Messages(Vec<RosOut>),
    /// The stream's sensor description, mounted as `frame` at `local_t_sensor` (publish it with
    /// [`StaticFrames`] on `/tf_static`).
    Static {
        /// The sensor frame.
        frame: String,
        /// Its transform in the pose stream's local frame.
        local_t_sensor: CorePose,
    },
    /// Nothing, for this reason.
    Skipped(Skip),
}

/// The topics (and types) a stream of `kind` publishes under ROS name `base`.
pub fn topics_of(base: &str, kind: SensorKind) -> Vec<(String, &'static str)> {
    match kind {
        SensorKind::Range => vec![(base.into(), PointCloud2::TYPE)],
        SensorKind::Pose => vec![(base.into(), PoseStamped::TYPE), (TF.into(), TfMessage::TYPE)],
        SensorKind::Image => vec![
            (format!("{base}/image"), Image::TYPE),
            (format!("{base}/camera_info"), CameraInfo::TYPE),
        ],
        // IMU and GNSS entries are written to bags (`rosbag export`) but not yet published live:
        // the live mapping skips them.
        SensorKind::Imu | SensorKind::Gnss => Vec::new(),
    }
}

/// The ROS name `rosbag export` gives stream `stream` (without a run prefix): `/` then each
/// dotted part, characters other than `[A-Za-z0-9_]` as `_`, a leading digit prefixed with `_`.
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

fn header(stamp: Time, frame: &str) -> Header<'_> {
    Header {
        seq: 0,
        stamp,
        frame_id: Cow::Borrowed(frame),
    }
}

fn transform(p: &CorePose) -> Transform {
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

fn pose(p: &CorePose) -> Pose {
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

fn encoding_of(f: PixelFormat) -> &'static str {
    match f {
        PixelFormat::Mono8 => "mono8",
        PixelFormat::Mono16 => "mono16",
        PixelFormat::Rgb8 => "rgb8",
        PixelFormat::Bgr8 => "bgr8",
    }
}

/// Encodes `m` as CDR (little endian, with the encapsulation header).
pub fn encode<'a, M: RosMessage<'a>>(m: &M, cap: usize) -> Vec<u8> {
    let mut w = MsgWriter::with_capacity(Encoding::Cdr, cap);
    m.write(&mut w);
    w.finish()
}

fn xyz_fields() -> Vec<PointField<'static>> {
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

fn cloud_bytes(stamp: Time, frame: &str, points: &[[f32; 3]]) -> Vec<u8> {
    let n = points.len() as u32;
    let msg = PointCloud2 {
        header: header(stamp, frame),
        height: 1,
        width: n,
        fields: xyz_fields(),
        is_bigendian: false,
        point_step: 12,
        row_step: 12 * n,
        data: Cow::Borrowed(bytemuck::cast_slice(points)),
        is_dense: true,
    };
    encode(&msg, points.len() * 12 + 256)
}

/// The mapping state of one stream.
#[derive(Debug)]
pub struct StreamMapper {
    ros_name: String,
    info: Option<SensorInfo>,
    scratch: Vec<[f32; 3]>,
    far_ids: HashMap<[i32; 3], i32>,
}

impl StreamMapper {
    /// A stream published under the ROS name `ros_name` (a fully qualified name).
    pub fn new(ros_name: &str) -> StreamMapper {
        StreamMapper {
            ros_name: ros_name.into(),
            info: None,
            scratch: Vec::new(),
            far_ids: HashMap::new(),
        }
    }

    /// The ROS name.
    pub fn ros_name(&self) -> &str {
        &self.ros_name
    }

    /// The stream's sensor description, once seen.
    pub fn info(&self) -> Option<&SensorInfo> {
        self.info.as_ref()
    }

    /// The frame of the stream: its sensor name, else its ROS name without the leading `/`
    /// (inner `/` as `_`).
    pub fn frame(&self) -> String {
        self.info
            .as_ref()
            .map(|i| i.name.clone())
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| self.ros_name.trim_start_matches('/').replace('/', "_"))
    }

    /// The marker id of a mesh chunk, as `rosbag export` gives it.
    fn mesh_id(&mut self, key: [i32; 3]) -> i32 {
        if key.iter().all(|c| (-512..512).contains(c)) {
            let [x, y, z] = key.map(|c| c + 512);
            return (x << 20) | (y << 10) | z;
        }
        let n = self.far_ids.len() as i32;
        *self.far_ids.entry(key).or_insert((1 << 30) + n)
    }

    /// Converts one decoded entry stamped `unix_ns` (its global stamp on the Unix clock).
    pub fn convert(&mut self, msg: &Message<'_>, unix_ns: i64) -> Converted {
        let stamp = Time::from_nanos(unix_ns);
        let frame = self.frame();
        let base = self.ros_name.clone();
        let one = |topic: String, msg_type, cdr| Converted::Messages(vec![RosOut { topic, msg_type, cdr }]);
        match msg {
            Message::SensorInfo(info) => {
                let info = info.clone().into_owned();
                let is_pose = info.kind == SensorKind::Pose;
                let local_t_sensor = info.local_t_sensor;
                self.info = Some(info);
                if is_pose {
                    return Converted::Skipped(Skip::PoseSensorInfo);
                }
                Converted::Static {
                    frame: self.frame(),
                    local_t_sensor,
                }
            }
            Message::RangeImage(view) => {
                let Some(SensorModel::Range { nu, nv, model }) = self.info.as_ref().map(|i| &i.model) else {
                    return Converted::Skipped(Skip::RangeWithoutModel);
                };
                if (*nu, *nv) != (view.nu(), view.nv()) {
                    return Converted::Skipped(Skip::RangeNotFittingModel);
                }
                let model = model.clone();
                self.scratch.clear();
                self.scratch.resize(view.data().len(), [0.0; 3]);
                match range::map_to_sensor(&model, *view, &mut self.scratch) {
                    Ok(n) => one(base, PointCloud2::TYPE, cloud_bytes(stamp, &frame, &self.scratch[..n])),
                    Err(_) => Converted::Skipped(Skip::RangeNotFittingModel),
                }
            }
            Message::Pose(p) => {
                if p.quality <= 0.0 || p.quality.is_nan() {
                    return Converted::Skipped(Skip::PoseNotValid);
                }
                let ps = PoseStamped {
                    header: header(stamp, WORLD_FRAME),
                    pose: pose(&p.world_t_local),
                };
                let tf = TfMessage {
                    transforms: vec![TransformStamped {
                        header: header(stamp, WORLD_FRAME),
                        child_frame_id: Cow::Borrowed(&frame),
                        transform: transform(&p.world_t_local),
                    }],
                };
                Converted::Messages(vec![
                    RosOut {
                        topic: base,
                        msg_type: PoseStamped::TYPE,
                        cdr: encode(&ps, 128),
                    },
                    RosOut {
                        topic: TF.into(),
                        msg_type: TfMessage::TYPE,
                        cdr: encode(&tf, 160),
                    },
                ])
            }
            Message::Image(img) => {
                let m = Image {
                    header: header(stamp, &frame),
                    height: img.height,
                    width: img.width,
                    encoding: Cow::Borrowed(encoding_of(img.format)),
                    is_bigendian: 0,
                    step: img.stride,
                    data: Cow::Borrowed(img.data),
                };
                let mut out = vec![RosOut {
                    topic: format!("{base}/image"),
                    msg_type: Image::TYPE,
                    cdr: encode(&m, img.data.len() + 128),
                }];
                if let Some(SensorModel::Camera(c)) = self.info.as_ref().map(|i| &i.model) {
                    let ci = CameraInfo {
                        header: header(stamp, &frame),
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
                    };
                    out.push(RosOut {
                        topic: format!("{base}/camera_info"),
                        msg_type: CameraInfo::TYPE,
                        cdr: encode(&ci, 512),
                    });
                }
                Converted::Messages(out)
            }
            Message::PointBatch(b) => one(base, PointCloud2::TYPE, cloud_bytes(stamp, WORLD_FRAME, b.points)),
            Message::MeshChunk(c) => {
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
                let m = Marker {
                    header: header(stamp, WORLD_FRAME),
                    ns: Cow::Borrowed(MESH_NS),
                    id: self.mesh_id(c.key),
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
                };
                let cap = 40 * 3 * c.triangles.len() + 512;
                one(base, Marker::TYPE, encode(&m, cap))
            }
            Message::SyncPulse(_) => Converted::Skipped(Skip::SyncPulse),
            Message::Bytes(_) => Converted::Skipped(Skip::Bytes),
            _ => Converted::Skipped(Skip::UnknownKind),
        }
    }
}

/// The sensors' mounting transforms known so far, published whole on `/tf_static` (transient
/// local, depth 1: a late joiner gets the newest, complete message).
#[derive(Debug, Clone)]
pub struct StaticFrames {
    parent: String,
    frames: BTreeMap<String, CorePose>,
}

impl StaticFrames {
    /// Sensors mounted on `parent` (the pose stream's local frame, or [`WORLD_FRAME`]).
    pub fn new(parent: &str) -> StaticFrames {
        StaticFrames {
            parent: parent.into(),
            frames: BTreeMap::new(),
        }
    }

    /// Mounts the sensors on `parent` from now on.
    pub fn set_parent(&mut self, parent: &str) {
        if self.parent != parent {
            self.parent = parent.into();
        }
    }

    /// Adds or replaces `frame`; returns whether anything changed.
    pub fn set(&mut self, frame: &str, local_t_sensor: CorePose) -> bool {
        self.frames.insert(frame.into(), local_t_sensor) != Some(local_t_sensor)
    }

    /// The `tf2_msgs/TFMessage` of every frame, stamped `unix_ns`.
    pub fn message(&self, unix_ns: i64) -> Vec<u8> {
        let t = Time::from_nanos(unix_ns);
        let msg = TfMessage {
            transforms: self
                .frames
                .iter()
                .map(|(child, p)| TransformStamped {
                    header: header(t, &self.parent),
                    child_frame_id: Cow::Borrowed(child),
                    transform: transform(p),
                })
                .collect(),
        };
        encode(&msg, 128 + 96 * self.frames.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_core::wire::{self, Meta};
    use syncscan_core::{Stamp, SyncKind};
    use syncscan_rosmsg::AnyMessage;

    fn pose_entry(q: f32) -> wire::AlignedBuf {
        let meta = Meta {
            sensor_id: 1,
            sequence: 0,
            stamp: Stamp::from_nanos(5),
            sync: SyncKind::HSynced,
        };
        let p = wire::PoseMsg {
            quality: q,
            world_t_local: CorePose::new(
                nalgebra::Vector3::new(1.0, 2.0, 3.0),
                nalgebra::UnitQuaternion::identity(),
            ),
        };
        wire::encode_to_buf(&Message::Pose(p), &meta).unwrap()
    }

    #[test]
    fn pose_gives_pose_stamped_and_tf() {
        let buf = pose_entry(1.0);
        let (_, msg) = wire::decode(buf.as_slice()).unwrap();
        let mut m = StreamMapper::new("/tracker");
        let Converted::Messages(out) = m.convert(&msg, 1_700_000_000_000_000_123) else {
            panic!("no messages");
        };
        assert_eq!(out.len(), 2);
        assert_eq!(
            (out[0].topic.as_str(), out[0].msg_type),
            ("/tracker", PoseStamped::TYPE)
        );
        assert_eq!(&out[0].cdr[..4], &[0, 1, 0, 0]);
        let Some(AnyMessage::PoseStamped(ps)) =
            AnyMessage::decode(out[0].msg_type, &out[0].cdr, Encoding::Cdr).unwrap()
        else {
            panic!("not a pose");
        };
        assert_eq!(ps.header.stamp.as_nanos(), 1_700_000_000_000_000_123);
        assert_eq!(
            (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z),
            (1.0, 2.0, 3.0)
        );
        assert_eq!(out[1].topic, TF);
        let bad = pose_entry(0.0);
        let (_, msg) = wire::decode(bad.as_slice()).unwrap();
        assert_eq!(m.convert(&msg, 0), Converted::Skipped(Skip::PoseNotValid));
    }

    #[test]
    fn names_follow_rosbag_export() {
        assert_eq!(default_ros_name("lsp"), "/lsp");
        assert_eq!(default_ros_name("cell.3d-cam"), "/cell/_3d_cam");
        assert_eq!(default_ros_name(""), "/_");
        let t = topics_of("/cam", SensorKind::Image);
        assert_eq!(t[0].0, "/cam/image");
        assert_eq!(t[1].0, "/cam/camera_info");
    }
}
