//! syncscan wire entries as ROS 2 messages: the mapping of `syncscan rosbag export`
//! (`crates/rosbag/src/export.rs`), applied one live entry at a time.
//!
//! | entry of stream `S` | topic | type |
//! | --- | --- | --- |
//! | range image | `/S` | `sensor_msgs/PointCloud2`: the valid cells in the sensor frame (x y z float32), `frame_id` the sensor |
//! | image | `/S/image`, `/S/camera_info` | `sensor_msgs/Image`, `sensor_msgs/CameraInfo` (pinhole, no distortion; only with a camera model) |
//! | pose (quality > 0) | `/S`, `/tf` | `geometry_msgs/PoseStamped` in `world`; `tf2_msgs/TFMessage` `world` → the local frame |
//! | point batch | `/S` | `sensor_msgs/PointCloud2` in `world` (x y z float32, and intensity float32 when the batch has intensities) |
//! | imu | `/S` | `sensor_msgs/Imu`, `frame_id` the sensor, every field as recorded |
//! | gnss fix | `/S` | `sensor_msgs/NavSatFix`, `frame_id` the sensor, every field as recorded |
//! | mesh chunk | `/S` | `visualization_msgs/Marker` `TRIANGLE_LIST` in `world`, ns `mesh`, `DELETE` for a removal |
//! | sensor info (range, image, imu, gnss) | `/tf_static` | `tf2_msgs/TFMessage`: every sensor's `local_T_sensor` known so far ([`StaticFrames`]) |
//!
//! The messages are built by `syncscan_rosbag::export`'s builders, so a live topic carries what
//! the bag would.
//!
//! Entries without a ROS counterpart (sync pulses, opaque bytes, invalid poses, range images
//! without a fitting model) are [`Skip`]ped with a reason the caller counts.

use std::borrow::Cow;
use std::collections::BTreeMap;

use syncscan_core::wire::Message;
use syncscan_core::{range, Pose as CorePose, SensorInfo, SensorKind, SensorModel};
pub use syncscan_rosbag::export::encode;
use syncscan_rosbag::export::{
    camera_info, cloud_bytes, header, image_msg, imu_msg, mesh_marker, mesh_marker_cap, nav_sat_fix_msg,
    point_batch_cloud, pose, transform, xyz_fields, MeshIds,
};
use syncscan_rosmsg::{
    CameraInfo, Image, Imu, Marker, NavSatFix, PointCloud2, PoseStamped, RosMessage, TfMessage, Time, TransformStamped,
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
        SensorKind::Imu => vec![(base.into(), Imu::TYPE)],
        SensorKind::Gnss => vec![(base.into(), NavSatFix::TYPE)],
    }
}

/// The ROS name `rosbag export` gives stream `stream` (without a run prefix).
pub use syncscan_rosbag::export::default_ros_name;

/// The mapping state of one stream.
#[derive(Debug)]
pub struct StreamMapper {
    ros_name: String,
    info: Option<SensorInfo>,
    scratch: Vec<[f32; 3]>,
    mesh_ids: MeshIds,
}

impl StreamMapper {
    /// A stream published under the ROS name `ros_name` (a fully qualified name).
    pub fn new(ros_name: &str) -> StreamMapper {
        StreamMapper {
            ros_name: ros_name.into(),
            info: None,
            scratch: Vec::new(),
            mesh_ids: MeshIds::default(),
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
                    Ok(n) => one(
                        base,
                        PointCloud2::TYPE,
                        cloud_bytes(stamp, &frame, &self.scratch[..n], &xyz_fields()),
                    ),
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
                let m = image_msg(stamp, &frame, img);
                let mut out = vec![RosOut {
                    topic: format!("{base}/image"),
                    msg_type: Image::TYPE,
                    cdr: encode(&m, img.data.len() + 128),
                }];
                if let Some(SensorModel::Camera(c)) = self.info.as_ref().map(|i| &i.model) {
                    out.push(RosOut {
                        topic: format!("{base}/camera_info"),
                        msg_type: CameraInfo::TYPE,
                        cdr: encode(&camera_info(stamp, &frame, c), 512),
                    });
                }
                Converted::Messages(out)
            }
            Message::PointBatch(b) => one(base, PointCloud2::TYPE, point_batch_cloud(stamp, WORLD_FRAME, b)),
            Message::MeshChunk(c) => {
                let m = mesh_marker(stamp, self.mesh_ids.id(c.key), c);
                one(base, Marker::TYPE, encode(&m, mesh_marker_cap(c)))
            }
            Message::Imu(m) => one(base, Imu::TYPE, encode(&imu_msg(stamp, &frame, m), 384)),
            Message::GnssFix(g) => one(base, NavSatFix::TYPE, encode(&nav_sat_fix_msg(stamp, &frame, g), 192)),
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
    use syncscan_rosmsg::{AnyMessage, Encoding};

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
