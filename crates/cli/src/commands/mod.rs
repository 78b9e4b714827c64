//! One module per subcommand: a little glue over library calls.

pub mod bench;
pub mod bridge;
pub mod bridge_ros;
pub mod decode;
pub mod decode_sick_cola;
pub mod demo;
pub mod drive;
pub mod eval;
pub mod explore;
pub mod info;
pub mod node;
pub mod pubsub;
pub mod readers;
pub mod recognize;
pub mod record;
pub mod replay;
pub mod replay_mcap;
pub mod rosbag;
pub mod rosbag_export;
pub mod run;
pub mod sim;
pub mod sim_sensors;
pub mod sync;
pub mod topics;
