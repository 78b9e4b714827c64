//! The message types, each readable and writable in both serializations.
//!
//! Field names follow ROS 2 (`CameraInfo::k`, not ROS 1's `K`; the layout is the same). Strings
//! and the big byte arrays (`PointCloud2::data`, `Image::data`, `VelodynePacket::data`) are
//! [`Cow`]s borrowed from the payload when decoded, so decoding them copies nothing; messages
//! built for encoding may own them. `std_msgs/Header::seq` exists in ROS 1 only (0 in ROS 2).

use std::borrow::Cow;

use crate::codec::{Encoding, MsgReader, MsgWriter};
use crate::DecodeError;

/// A message type: its ROS 2 name and how it is read and written.
pub trait RosMessage<'a>: Sized {
    /// The ROS 2 type name (`sensor_msgs/msg/LaserScan`).
    const TYPE: &'static str;

    /// Reads the fields at the reader's position.
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError>;

    /// Writes the fields.
    fn write(&self, w: &mut MsgWriter);

    /// Decodes a whole payload (CDR with its encapsulation header, or ROS 1).
    fn decode(payload: &'a [u8], encoding: Encoding) -> Result<Self, DecodeError> {
        let mut r = MsgReader::new(payload, encoding)?;
        Self::read(&mut r)
    }

    /// Encodes into a new payload (CDR little-endian with its header, or ROS 1).
    fn encode(&self, encoding: Encoding) -> Vec<u8> {
        let mut w = MsgWriter::new(encoding);
        self.write(&mut w);
        w.finish()
    }
}

fn read_str<'a>(r: &mut MsgReader<'a>) -> Result<Cow<'a, str>, DecodeError> {
    Ok(Cow::Borrowed(r.string()?))
}

/// `builtin_interfaces/Time` (ROS 1 `time`): seconds and nanoseconds.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Time {
    /// Seconds (ROS 2 `int32`, ROS 1 `uint32`: both fit).
    pub sec: i64,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch.
    pub fn as_nanos(&self) -> i64 {
        self.sec
            .saturating_mul(1_000_000_000)
            .saturating_add(self.nanosec as i64)
    }

    /// The time of `ns` nanoseconds since the epoch.
    pub fn from_nanos(ns: i64) -> Time {
        Time {
            sec: ns.div_euclid(1_000_000_000),
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }
}

impl<'a> RosMessage<'a> for Time {
    const TYPE: &'static str = "builtin_interfaces/msg/Time";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        let sec = match r.encoding() {
            Encoding::Ros1 => r.u32()? as i64,
            Encoding::Cdr => r.i32()? as i64,
        };
        Ok(Time { sec, nanosec: r.u32()? })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.u32(self.sec as u32);
        w.u32(self.nanosec);
    }
}

/// `builtin_interfaces/Duration` (ROS 1 `duration`).
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

impl<'a> RosMessage<'a> for Duration {
    const TYPE: &'static str = "builtin_interfaces/msg/Duration";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Duration {
            sec: r.i32()?,
            nanosec: r.u32()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header<'a> {
    /// ROS 1 only: the sequence number (0 in ROS 2).
    pub seq: u32,
    /// When the data was acquired.
    pub stamp: Time,
    /// The data's frame.
    pub frame_id: Cow<'a, str>,
}

impl<'a> RosMessage<'a> for Header<'a> {
    const TYPE: &'static str = "std_msgs/msg/Header";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        let seq = if r.encoding() == Encoding::Ros1 { r.u32()? } else { 0 };
        Ok(Header {
            seq,
            stamp: Time::read(r)?,
            frame_id: read_str(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        if w.encoding() == Encoding::Ros1 {
            w.u32(self.seq);
        }
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
}

macro_rules! xyz_type {
    ($(#[$doc:meta])* $name:ident, $ty:literal, [$($f:ident),+]) => {
        $(#[$doc])*
        #[derive(Copy, Clone, Debug, Default, PartialEq)]
        pub struct $name {
            $(
                #[doc = concat!("The `", stringify!($f), "` component.")]
                pub $f: f64,
            )+
        }
        impl<'a> RosMessage<'a> for $name {
            const TYPE: &'static str = $ty;
            fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
                Ok($name { $($f: r.f64()?),+ })
            }
            fn write(&self, w: &mut MsgWriter) {
                $(w.f64(self.$f);)+
            }
        }
    };
}

xyz_type!(
    /// `geometry_msgs/Vector3`.
    Vector3, "geometry_msgs/msg/Vector3", [x, y, z]
);
xyz_type!(
    /// `geometry_msgs/Point`.
    Point, "geometry_msgs/msg/Point", [x, y, z]
);
xyz_type!(
    /// `geometry_msgs/Quaternion` (x, y, z, w).
    Quaternion, "geometry_msgs/msg/Quaternion", [x, y, z, w]
);

/// `geometry_msgs/Pose`.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl<'a> RosMessage<'a> for Pose {
    const TYPE: &'static str = "geometry_msgs/msg/Pose";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Pose {
            position: Point::read(r)?,
            orientation: Quaternion::read(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseStamped<'a> {
    /// Stamp and frame.
    pub header: Header<'a>,
    /// The pose in `header.frame_id`.
    pub pose: Pose,
}

impl<'a> RosMessage<'a> for PoseStamped<'a> {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(PoseStamped {
            header: Header::read(r)?,
            pose: Pose::read(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
}

/// `geometry_msgs/Transform`.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl<'a> RosMessage<'a> for Transform {
    const TYPE: &'static str = "geometry_msgs/msg/Transform";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Transform {
            translation: Vector3::read(r)?,
            rotation: Quaternion::read(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.translation.write(w);
        self.rotation.write(w);
    }
}

/// `geometry_msgs/TransformStamped`: `header.frame_id` is the parent, `child_frame_id` the
/// child; the transform maps child coordinates to parent coordinates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransformStamped<'a> {
    /// Stamp and parent frame.
    pub header: Header<'a>,
    /// The child frame.
    pub child_frame_id: Cow<'a, str>,
    /// `parent_T_child`.
    pub transform: Transform,
}

impl<'a> RosMessage<'a> for TransformStamped<'a> {
    const TYPE: &'static str = "geometry_msgs/msg/TransformStamped";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(TransformStamped {
            header: Header::read(r)?,
            child_frame_id: read_str(r)?,
            transform: Transform::read(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.transform.write(w);
    }
}

/// `tf2_msgs/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TfMessage<'a> {
    /// The transforms.
    pub transforms: Vec<TransformStamped<'a>>,
}

impl<'a> RosMessage<'a> for TfMessage<'a> {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        // A TransformStamped takes at least 4 + 8 + 4 + 4 + 56 bytes.
        let n = r.seq_len(76)?;
        let transforms = (0..n).map(|_| TransformStamped::read(r)).collect::<Result<_, _>>()?;
        Ok(TfMessage { transforms })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.write(w);
        }
    }
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6 x 6 covariance (x, y, z, rotation about x, y, z).
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

impl<'a> RosMessage<'a> for PoseWithCovariance {
    const TYPE: &'static str = "geometry_msgs/msg/PoseWithCovariance";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(PoseWithCovariance {
            pose: Pose::read(r)?,
            covariance: r.f64_fixed()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.pose.write(w);
        w.f64_array(&self.covariance);
    }
}

/// `geometry_msgs/Twist`.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

impl<'a> RosMessage<'a> for Twist {
    const TYPE: &'static str = "geometry_msgs/msg/Twist";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Twist {
            linear: Vector3::read(r)?,
            angular: Vector3::read(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.linear.write(w);
        self.angular.write(w);
    }
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6 x 6 covariance.
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

impl<'a> RosMessage<'a> for TwistWithCovariance {
    const TYPE: &'static str = "geometry_msgs/msg/TwistWithCovariance";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(TwistWithCovariance {
            twist: Twist::read(r)?,
            covariance: r.f64_fixed()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.twist.write(w);
        w.f64_array(&self.covariance);
    }
}

/// `nav_msgs/Odometry`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Odometry<'a> {
    /// Stamp and the pose's frame.
    pub header: Header<'a>,
    /// The frame the twist is in (the body).
    pub child_frame_id: Cow<'a, str>,
    /// `header.frame_id`'s pose of the child.
    pub pose: PoseWithCovariance,
    /// The velocity in the child frame.
    pub twist: TwistWithCovariance,
}

impl<'a> RosMessage<'a> for Odometry<'a> {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Odometry {
            header: Header::read(r)?,
            child_frame_id: read_str(r)?,
            pose: PoseWithCovariance::read(r)?,
            twist: TwistWithCovariance::read(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        self.twist.write(w);
    }
}

/// `sensor_msgs/LaserScan`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LaserScan<'a> {
    /// Stamp (of the first ray) and frame.
    pub header: Header<'a>,
    /// Angle of the first range, rad.
    pub angle_min: f32,
    /// Angle of the last range, rad.
    pub angle_max: f32,
    /// Angle between ranges, rad.
    pub angle_increment: f32,
    /// Time between ranges, s.
    pub time_increment: f32,
    /// Time between scans, s.
    pub scan_time: f32,
    /// Smallest valid range, m.
    pub range_min: f32,
    /// Largest valid range, m.
    pub range_max: f32,
    /// Ranges, m (outside `[range_min, range_max]` means no return).
    pub ranges: Vec<f32>,
    /// Intensities (device units), empty or one per range.
    pub intensities: Vec<f32>,
}

impl<'a> RosMessage<'a> for LaserScan<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/LaserScan";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(LaserScan {
            header: Header::read(r)?,
            angle_min: r.f32()?,
            angle_max: r.f32()?,
            angle_increment: r.f32()?,
            time_increment: r.f32()?,
            scan_time: r.f32()?,
            range_min: r.f32()?,
            range_max: r.f32()?,
            ranges: r.f32_seq()?,
            intensities: r.f32_seq()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        for v in [
            self.angle_min,
            self.angle_max,
            self.angle_increment,
            self.time_increment,
            self.scan_time,
            self.range_min,
            self.range_max,
        ] {
            w.f32(v);
        }
        w.f32_seq(&self.ranges);
        w.f32_seq(&self.intensities);
    }
}

/// `sensor_msgs/PointField`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointField<'a> {
    /// Field name (`x`, `intensity`, ...).
    pub name: Cow<'a, str>,
    /// Byte offset in the point.
    pub offset: u32,
    /// One of the `PointField::*` datatype codes (1 `INT8` ... 8 `FLOAT64`).
    pub datatype: u8,
    /// Elements.
    pub count: u32,
}

impl PointField<'_> {
    /// `INT8`.
    pub const INT8: u8 = 1;
    /// `UINT8`.
    pub const UINT8: u8 = 2;
    /// `INT16`.
    pub const INT16: u8 = 3;
    /// `UINT16`.
    pub const UINT16: u8 = 4;
    /// `INT32`.
    pub const INT32: u8 = 5;
    /// `UINT32`.
    pub const UINT32: u8 = 6;
    /// `FLOAT32`.
    pub const FLOAT32: u8 = 7;
    /// `FLOAT64`.
    pub const FLOAT64: u8 = 8;

    /// Bytes of one element of `datatype`, or `None` for an unknown code.
    pub fn datatype_size(datatype: u8) -> Option<usize> {
        match datatype {
            1 | 2 => Some(1),
            3 | 4 => Some(2),
            5..=7 => Some(4),
            8 => Some(8),
            _ => None,
        }
    }
}

impl<'a> RosMessage<'a> for PointField<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/PointField";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(PointField {
            name: read_str(r)?,
            offset: r.u32()?,
            datatype: r.u8()?,
            count: r.u32()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.string(&self.name);
        w.u32(self.offset);
        w.u8(self.datatype);
        w.u32(self.count);
    }
}

/// `sensor_msgs/PointCloud2`; `data` is borrowed from the payload when decoded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud2<'a> {
    /// Stamp and frame.
    pub header: Header<'a>,
    /// Rows (1 for an unordered cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The point layout.
    pub fields: Vec<PointField<'a>>,
    /// Byte order of `data`.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// `row_step * height` bytes.
    pub data: Cow<'a, [u8]>,
    /// No invalid points.
    pub is_dense: bool,
}

impl<'a> RosMessage<'a> for PointCloud2<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/PointCloud2";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        let header = Header::read(r)?;
        let height = r.u32()?;
        let width = r.u32()?;
        let n = r.seq_len(13)?;
        let fields = (0..n).map(|_| PointField::read(r)).collect::<Result<_, _>>()?;
        Ok(PointCloud2 {
            header,
            height,
            width,
            fields,
            is_bigendian: r.bool()?,
            point_step: r.u32()?,
            row_step: r.u32()?,
            data: Cow::Borrowed(r.byte_seq()?),
            is_dense: r.bool()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.seq_len(self.fields.len());
        for f in &self.fields {
            f.write(w);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.byte_seq(&self.data);
        w.bool(self.is_dense);
    }
}

/// `sensor_msgs/Image`; `data` is borrowed from the payload when decoded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Image<'a> {
    /// Stamp and the camera's optical frame.
    pub header: Header<'a>,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `mono8`, `mono16`, `16UC1`, `32FC1`, ...).
    pub encoding: Cow<'a, str>,
    /// Byte order of multi-byte pixels (0 little-endian).
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step * height` bytes.
    pub data: Cow<'a, [u8]>,
}

impl<'a> RosMessage<'a> for Image<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Image {
            header: Header::read(r)?,
            height: r.u32()?,
            width: r.u32()?,
            encoding: read_str(r)?,
            is_bigendian: r.u8()?,
            step: r.u32()?,
            data: Cow::Borrowed(r.byte_seq()?),
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.byte_seq(&self.data);
    }
}

/// `sensor_msgs/RegionOfInterest`.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows (0: the full image).
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether the ROI is of the rectified image.
    pub do_rectify: bool,
}

impl<'a> RosMessage<'a> for RegionOfInterest {
    const TYPE: &'static str = "sensor_msgs/msg/RegionOfInterest";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(RegionOfInterest {
            x_offset: r.u32()?,
            y_offset: r.u32()?,
            height: r.u32()?,
            width: r.u32()?,
            do_rectify: r.bool()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.u32(self.x_offset);
        w.u32(self.y_offset);
        w.u32(self.height);
        w.u32(self.width);
        w.bool(self.do_rectify);
    }
}

/// `sensor_msgs/CameraInfo` (ROS 1's `D`, `K`, `R`, `P` are `d`, `k`, `r`, `p`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraInfo<'a> {
    /// Stamp and optical frame.
    pub header: Header<'a>,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, `equidistant`, ...
    pub distortion_model: Cow<'a, str>,
    /// Distortion parameters.
    pub d: Vec<f64>,
    /// Row-major intrinsics `[fx 0 cx; 0 fy cy; 0 0 1]`.
    pub k: [f64; 9],
    /// Rectification rotation.
    pub r: [f64; 9],
    /// Row-major 3 x 4 projection of the rectified image.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

impl<'a> RosMessage<'a> for CameraInfo<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(CameraInfo {
            header: Header::read(r)?,
            height: r.u32()?,
            width: r.u32()?,
            distortion_model: read_str(r)?,
            d: r.f64_seq()?,
            k: r.f64_fixed()?,
            r: r.f64_fixed()?,
            p: r.f64_fixed()?,
            binning_x: r.u32()?,
            binning_y: r.u32()?,
            roi: RegionOfInterest::read(r)?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64_seq(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        self.roi.write(w);
    }
}

/// `sensor_msgs/Imu`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Imu<'a> {
    /// Stamp and frame.
    pub header: Header<'a>,
    /// Orientation.
    pub orientation: Quaternion,
    /// Row-major 3 x 3 (element 0 = -1: no orientation estimate).
    pub orientation_covariance: [f64; 9],
    /// rad/s.
    pub angular_velocity: Vector3,
    /// Row-major 3 x 3.
    pub angular_velocity_covariance: [f64; 9],
    /// m/s^2.
    pub linear_acceleration: Vector3,
    /// Row-major 3 x 3.
    pub linear_acceleration_covariance: [f64; 9],
}

impl<'a> RosMessage<'a> for Imu<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/Imu";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Imu {
            header: Header::read(r)?,
            orientation: Quaternion::read(r)?,
            orientation_covariance: r.f64_fixed()?,
            angular_velocity: Vector3::read(r)?,
            angular_velocity_covariance: r.f64_fixed()?,
            linear_acceleration: Vector3::read(r)?,
            linear_acceleration_covariance: r.f64_fixed()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        self.orientation.write(w);
        w.f64_array(&self.orientation_covariance);
        self.angular_velocity.write(w);
        w.f64_array(&self.angular_velocity_covariance);
        self.linear_acceleration.write(w);
        w.f64_array(&self.linear_acceleration_covariance);
    }
}

/// `sensor_msgs/NavSatStatus`.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct NavSatStatus {
    /// -1 no fix, 0 fix, 1 SBAS fix, 2 GBAS fix.
    pub status: i8,
    /// Bit mask of GNSS services (1 GPS, 2 GLONASS, 4 COMPASS, 8 GALILEO).
    pub service: u16,
}

impl<'a> RosMessage<'a> for NavSatStatus {
    const TYPE: &'static str = "sensor_msgs/msg/NavSatStatus";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(NavSatStatus {
            status: r.i8()?,
            service: r.u16()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.i8(self.status);
        w.u16(self.service);
    }
}

/// `sensor_msgs/NavSatFix`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NavSatFix<'a> {
    /// Stamp and the antenna's frame.
    pub header: Header<'a>,
    /// Fix status.
    pub status: NavSatStatus,
    /// Degrees north.
    pub latitude: f64,
    /// Degrees east.
    pub longitude: f64,
    /// Metres above the WGS 84 ellipsoid.
    pub altitude: f64,
    /// Row-major 3 x 3 in east-north-up, m^2.
    pub position_covariance: [f64; 9],
    /// 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    pub position_covariance_type: u8,
}

impl<'a> RosMessage<'a> for NavSatFix<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/NavSatFix";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(NavSatFix {
            header: Header::read(r)?,
            status: NavSatStatus::read(r)?,
            latitude: r.f64()?,
            longitude: r.f64()?,
            altitude: r.f64()?,
            position_covariance: r.f64_fixed()?,
            position_covariance_type: r.u8()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        self.status.write(w);
        w.f64(self.latitude);
        w.f64(self.longitude);
        w.f64(self.altitude);
        w.f64_array(&self.position_covariance);
        w.u8(self.position_covariance_type);
    }
}

/// The bytes of one Velodyne UDP data packet.
pub const VELODYNE_PACKET_BYTES: usize = 1206;

/// `velodyne_msgs/VelodynePacket`: one raw data packet; `data` is borrowed when decoded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VelodynePacket<'a> {
    /// When the packet arrived at the driver.
    pub stamp: Time,
    /// The packet's [`VELODYNE_PACKET_BYTES`] bytes.
    pub data: Cow<'a, [u8]>,
}

impl<'a> RosMessage<'a> for VelodynePacket<'a> {
    const TYPE: &'static str = "velodyne_msgs/msg/VelodynePacket";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(VelodynePacket {
            stamp: Time::read(r)?,
            data: Cow::Borrowed(r.bytes(VELODYNE_PACKET_BYTES)?),
        })
    }
    /// Writes the packet; data shorter than [`VELODYNE_PACKET_BYTES`] is zero-padded, longer
    /// data cut (the field is a fixed array).
    fn write(&self, w: &mut MsgWriter) {
        self.stamp.write(w);
        let n = self.data.len().min(VELODYNE_PACKET_BYTES);
        w.bytes(&self.data[..n]);
        w.bytes(&[0u8; VELODYNE_PACKET_BYTES][..VELODYNE_PACKET_BYTES - n]);
    }
}

/// `velodyne_msgs/VelodyneScan`: the packets of one revolution.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VelodyneScan<'a> {
    /// Stamp (of the last packet, as the ROS driver sets it) and frame.
    pub header: Header<'a>,
    /// The packets.
    pub packets: Vec<VelodynePacket<'a>>,
}

impl<'a> RosMessage<'a> for VelodyneScan<'a> {
    const TYPE: &'static str = "velodyne_msgs/msg/VelodyneScan";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        let header = Header::read(r)?;
        let n = r.seq_len(8 + VELODYNE_PACKET_BYTES)?;
        let packets = (0..n).map(|_| VelodynePacket::read(r)).collect::<Result<_, _>>()?;
        Ok(VelodyneScan { header, packets })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.seq_len(self.packets.len());
        for p in &self.packets {
            p.write(w);
        }
    }
}
