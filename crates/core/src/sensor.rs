//! [`SensorInfo`]: what a stream's consumers must know about the sensor behind it.

use crate::geometry::Pose;
use crate::range::RangeModel;
use crate::time::SyncKind;

/// What a sensor measures.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum SensorKind {
    /// Range images (stripe profiler, scanner, lidar, ToF, stereo).
    Range = 1,
    /// Poses `world_T_local` (tracker, robot).
    Pose = 2,
    /// Camera images.
    Image = 3,
    /// Inertial measurements (orientation, angular velocity, linear acceleration).
    Imu = 4,
    /// Satellite navigation fixes (latitude, longitude, altitude).
    Gnss = 5,
}

impl SensorKind {
    /// The wire code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The kind of a wire code.
    pub const fn from_code(c: u8) -> Option<SensorKind> {
        match c {
            1 => Some(SensorKind::Range),
            2 => Some(SensorKind::Pose),
            3 => Some(SensorKind::Image),
            4 => Some(SensorKind::Imu),
            5 => Some(SensorKind::Gnss),
            _ => None,
        }
    }

    /// The kind named `range`, `pose`, `image`, `imu` or `gnss` ([`SensorKind::name`]).
    pub fn from_name(name: &str) -> Option<SensorKind> {
        match name {
            "range" => Some(SensorKind::Range),
            "pose" => Some(SensorKind::Pose),
            "image" => Some(SensorKind::Image),
            "imu" => Some(SensorKind::Imu),
            "gnss" => Some(SensorKind::Gnss),
            _ => None,
        }
    }

    /// `range`, `pose`, `image`, `imu` or `gnss`.
    pub const fn name(self) -> &'static str {
        match self {
            SensorKind::Range => "range",
            SensorKind::Pose => "pose",
            SensorKind::Image => "image",
            SensorKind::Imu => "imu",
            SensorKind::Gnss => "gnss",
        }
    }
}

/// Pinhole intrinsics of a camera (pixels); lens distortion is assumed removed by the driver.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraModel {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl CameraModel {
    /// Projects a point in the camera frame (z forward) to pixel coordinates, if in front.
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64)> {
        if p[2] <= 0.0 {
            return None;
        }
        Some((self.fx * p[0] / p[2] + self.cx, self.fy * p[1] / p[2] + self.cy))
    }
}

/// The measurement model of a sensor.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum SensorModel {
    /// No model (pose sensors).
    None,
    /// A range sensor's grid and ray model.
    Range {
        /// Rows.
        nu: u32,
        /// Columns.
        nv: u32,
        /// How cells map to rays.
        model: RangeModel,
    },
    /// A camera's intrinsics.
    Camera(CameraModel),
}

/// The suffix of a stream's companion topic that holds its [`SensorInfo`].
pub const INFO_SUFFIX: &str = ".info";

/// The companion topic holding the [`SensorInfo`] of the stream on `topic` (`<topic>.info`).
pub fn info_topic(topic: &str) -> String {
    format!("{topic}{INFO_SUFFIX}")
}

/// The stream whose [`SensorInfo`] `topic` holds, if `topic` is a companion `.info` topic.
pub fn info_parent(topic: &str) -> Option<&str> {
    topic.strip_suffix(INFO_SUFFIX).filter(|p| !p.is_empty())
}

/// Everything a consumer must know about the sensor behind a stream.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorInfo {
    /// Unique id of the sensor in the pipeline (the wire header's `sensor_id`).
    pub id: u32,
    /// Human-readable name (`lsp`, `tracker`, ...), at most 255 bytes of UTF-8.
    pub name: String,
    /// What it measures.
    pub kind: SensorKind,
    /// How it is tied to the global clock.
    pub sync: SyncKind,
    /// Calibrated constant latency in nanoseconds, subtracted by the protocol bridge.
    pub latency_ns: i64,
    /// The calibrated transform from the sensor frame to the pose sensor's local frame.
    pub local_t_sensor: Pose,
    /// The measurement model.
    pub model: SensorModel,
}
