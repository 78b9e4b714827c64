//! ROS data as syncscan sensors: [`map`] converts decoded ROS messages (`syncscan-rosmsg`) to
//! range images, point batches, images and poses; [`play`] plays a bag (`syncscan-rosbag`) into
//! Multi-Buffer streams with their `SensorInfo` (`syncscan rosbag play`, the `rosbag` driver).

pub mod map;
pub mod play;

pub use play::{
    Converted, PlayEntry, PlayError, PlayOptions, PlaySink, Player, StampMode, StreamReport, READ_AHEAD_KEEP,
};
