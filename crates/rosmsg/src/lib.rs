//! ROS messages without ROS: typed structs of the common sensor, geometry and tf messages,
//! read and written in ROS 2 CDR and ROS 1 serialization, their built-in ROS 2 definitions and
//! RIHS01 type hashes.
//!
//! - [`codec`]: [`MsgReader`] / [`MsgWriter`], the two serializations behind one cursor.
//! - [`msgs`]: the message structs, each a [`RosMessage`] (decode and encode in either
//!   serialization; big byte arrays and strings borrowed from the payload).
//! - [`viz`]: `visualization_msgs/Marker` (Jazzy) and the types it refers to, for exports.
//! - [`defs`]: the `.msg` text of every supported type, a `.msg` parser, the concatenated
//!   definition of MCAP `ros2msg` schemas and the RIHS01 hash of REP 2011.
//! - [`AnyMessage`]: decode a payload by its type name (ROS 1 `sensor_msgs/LaserScan` and ROS 2
//!   `sensor_msgs/msg/LaserScan` spellings both accepted).
//!
//! Pure bytes in, values out: no I/O. Nothing here panics on any input; every error names the
//! byte offset. Used by `syncscan-rosbag` (bags) and meant for live ROS 2 topics as well.
#![warn(missing_docs)]

pub mod codec;
pub mod defs;
pub mod msgs;
pub mod viz;

pub use codec::{Encoding, MsgReader, MsgWriter};
pub use msgs::*;
pub use viz::{ColorRgba, CompressedImage, Marker, MeshFile, UvCoordinate};

/// Why a payload could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The payload ends before a value its lengths announce.
    #[error("payload too short at byte {offset}: {what} needs {needed} bytes, {available} left")]
    Short {
        /// Byte offset in the payload.
        offset: usize,
        /// Bytes needed.
        needed: usize,
        /// Bytes left.
        available: usize,
        /// What was being read.
        what: &'static str,
    },
    /// The CDR encapsulation header is not plain CDR (XCDR2 and parameter lists are not read).
    #[error("unsupported CDR encapsulation {0:02x?} (plain CDR 00 00 / 00 01 expected)")]
    Encapsulation([u8; 2]),
    /// A CDR string does not end with its NUL.
    #[error("string at byte {offset} is not NUL-terminated")]
    StringNotTerminated {
        /// Byte offset of the string's length.
        offset: usize,
    },
    /// A string is not UTF-8.
    #[error("string at byte {offset} is not UTF-8")]
    Utf8 {
        /// Byte offset of the string's length.
        offset: usize,
    },
}

/// A `.msg` definition that could not be parsed or resolved.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("message definition of {type_name} line {line}: {detail}")]
pub struct DefError {
    /// The type whose definition failed.
    pub type_name: String,
    /// 1-based line (0: the type as a whole).
    pub line: usize,
    /// What is wrong.
    pub detail: String,
}

/// The ROS 2 spelling of a type name: `sensor_msgs/LaserScan` and `sensor_msgs/msg/LaserScan`
/// both give `sensor_msgs/msg/LaserScan`; ROS 1 `Header` gives `std_msgs/msg/Header`.
pub fn normalize_type(name: &str) -> String {
    let name = name.trim();
    if name == "Header" {
        return "std_msgs/msg/Header".into();
    }
    let mut parts = name.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some(t), None, None) => format!("{pkg}/msg/{t}"),
        _ => name.to_string(),
    }
}

/// The ROS 1 spelling of a type name (`sensor_msgs/LaserScan`).
pub fn ros1_type(name: &str) -> String {
    normalize_type(name).replacen("/msg/", "/", 1)
}

/// A decoded message of one of the supported types.
// Odometry's two covariances make it the largest variant; boxing it would cost an allocation per
// decoded message, for a value that lives on the stack for one message.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum AnyMessage<'a> {
    /// `std_msgs/Header`.
    Header(Header<'a>),
    /// `sensor_msgs/LaserScan`.
    LaserScan(LaserScan<'a>),
    /// `sensor_msgs/PointCloud2`.
    PointCloud2(PointCloud2<'a>),
    /// `sensor_msgs/Image`.
    Image(Image<'a>),
    /// `sensor_msgs/CameraInfo`.
    CameraInfo(CameraInfo<'a>),
    /// `sensor_msgs/Imu`.
    Imu(Imu<'a>),
    /// `sensor_msgs/NavSatFix`.
    NavSatFix(NavSatFix<'a>),
    /// `geometry_msgs/PoseStamped`.
    PoseStamped(PoseStamped<'a>),
    /// `geometry_msgs/TransformStamped`.
    TransformStamped(TransformStamped<'a>),
    /// `nav_msgs/Odometry`.
    Odometry(Odometry<'a>),
    /// `tf2_msgs/TFMessage`.
    TfMessage(TfMessage<'a>),
    /// `velodyne_msgs/VelodyneScan`.
    VelodyneScan(VelodyneScan<'a>),
}

/// The ROS 2 names of the types [`AnyMessage`] decodes.
pub const SUPPORTED_TYPES: &[&str] = &[
    Header::TYPE,
    LaserScan::TYPE,
    PointCloud2::TYPE,
    Image::TYPE,
    CameraInfo::TYPE,
    Imu::TYPE,
    NavSatFix::TYPE,
    PoseStamped::TYPE,
    TransformStamped::TYPE,
    Odometry::TYPE,
    TfMessage::TYPE,
    VelodyneScan::TYPE,
];

/// Whether [`AnyMessage::decode`] knows `type_name` (either spelling).
pub fn is_supported(type_name: &str) -> bool {
    let t = normalize_type(type_name);
    SUPPORTED_TYPES.contains(&t.as_str())
}

impl<'a> AnyMessage<'a> {
    /// Decodes `payload` of type `type_name` (either spelling); `Ok(None)` for a type not in
    /// [`SUPPORTED_TYPES`].
    pub fn decode(
        type_name: &str,
        payload: &'a [u8],
        encoding: Encoding,
    ) -> Result<Option<AnyMessage<'a>>, DecodeError> {
        let t = normalize_type(type_name);
        let p = payload;
        let e = encoding;
        Ok(Some(match t.as_str() {
            Header::TYPE => AnyMessage::Header(Header::decode(p, e)?),
            LaserScan::TYPE => AnyMessage::LaserScan(LaserScan::decode(p, e)?),
            PointCloud2::TYPE => AnyMessage::PointCloud2(PointCloud2::decode(p, e)?),
            Image::TYPE => AnyMessage::Image(Image::decode(p, e)?),
            CameraInfo::TYPE => AnyMessage::CameraInfo(CameraInfo::decode(p, e)?),
            Imu::TYPE => AnyMessage::Imu(Imu::decode(p, e)?),
            NavSatFix::TYPE => AnyMessage::NavSatFix(NavSatFix::decode(p, e)?),
            PoseStamped::TYPE => AnyMessage::PoseStamped(PoseStamped::decode(p, e)?),
            TransformStamped::TYPE => AnyMessage::TransformStamped(TransformStamped::decode(p, e)?),
            Odometry::TYPE => AnyMessage::Odometry(Odometry::decode(p, e)?),
            TfMessage::TYPE => AnyMessage::TfMessage(TfMessage::decode(p, e)?),
            VelodyneScan::TYPE => AnyMessage::VelodyneScan(VelodyneScan::decode(p, e)?),
            _ => return Ok(None),
        }))
    }

    /// The message's header, for the types that have one.
    pub fn header(&self) -> Option<&Header<'a>> {
        match self {
            AnyMessage::Header(h) => Some(h),
            AnyMessage::LaserScan(m) => Some(&m.header),
            AnyMessage::PointCloud2(m) => Some(&m.header),
            AnyMessage::Image(m) => Some(&m.header),
            AnyMessage::CameraInfo(m) => Some(&m.header),
            AnyMessage::Imu(m) => Some(&m.header),
            AnyMessage::NavSatFix(m) => Some(&m.header),
            AnyMessage::PoseStamped(m) => Some(&m.header),
            AnyMessage::TransformStamped(m) => Some(&m.header),
            AnyMessage::Odometry(m) => Some(&m.header),
            AnyMessage::VelodyneScan(m) => Some(&m.header),
            AnyMessage::TfMessage(_) => None,
        }
    }

    /// The ROS 2 type name.
    pub fn type_name(&self) -> &'static str {
        match self {
            AnyMessage::Header(_) => Header::TYPE,
            AnyMessage::LaserScan(_) => LaserScan::TYPE,
            AnyMessage::PointCloud2(_) => PointCloud2::TYPE,
            AnyMessage::Image(_) => Image::TYPE,
            AnyMessage::CameraInfo(_) => CameraInfo::TYPE,
            AnyMessage::Imu(_) => Imu::TYPE,
            AnyMessage::NavSatFix(_) => NavSatFix::TYPE,
            AnyMessage::PoseStamped(_) => PoseStamped::TYPE,
            AnyMessage::TransformStamped(_) => TransformStamped::TYPE,
            AnyMessage::Odometry(_) => Odometry::TYPE,
            AnyMessage::TfMessage(_) => TfMessage::TYPE,
            AnyMessage::VelodyneScan(_) => VelodyneScan::TYPE,
        }
    }
}
