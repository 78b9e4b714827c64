//! Argument types of every subcommand; each flag is documented once, here.

use clap::{Parser, Subcommand};

/// syncscan: multi-sensor 3D acquisition and fusion on one global clock.
#[derive(Debug, Parser)]
#[command(name = "syncscan", version, about, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print what this build of syncscan contains (crates, wire format version).
    Info(crate::commands::info::Args),
    /// Publish synthetic entries (sequence number + checksum) on a Multi-Buffer topic.
    Pub(crate::commands::pubsub::PubArgs),
    /// Read a topic with a reader pattern, verifying checksums and counting gaps.
    Echo(crate::commands::pubsub::EchoArgs),
    /// Measure a topic's publish rate.
    Hz(crate::commands::pubsub::HzArgs),
    /// List the Multi-Buffers of this machine: writer, slots, entries, rate, readers.
    Topics(crate::commands::topics::TopicsArgs),
    /// Remove Multi-Buffers whose writer and readers are all dead.
    Clean(crate::commands::topics::CleanArgs),
    /// Benchmarks against named peers (`bench ipc`), run by the `syncscan-bench` binary.
    Bench(crate::commands::bench::Args),
    /// Remote channels over Zenoh: `bridge out` publishes local Multi-Buffers, `bridge in`
    /// writes them into Multi-Buffers of the same names on another machine.
    Bridge(crate::commands::bridge::Args),
    /// Run simulations faster than real time (`sim sync`: the sync bridge and one device of each
    /// sync kind).
    Sim(crate::commands::sim::Args),
    /// Global synchronization tools (`sync estimate`: correct a device's timestamp log).
    Sync(crate::commands::sync::Args),
    /// Decode real device packets (NatNet, Ouster, VLP-16, DTrack, SICK LMS) from a capture.
    Decode(crate::commands::decode::Args),
    /// Replay a recorded data set through the fusion pipeline (`replay tum DIR`), or an MCAP
    /// recording into Multi-Buffers with its original timing (`replay mcap FILE --rate X`).
    Replay(crate::commands::replay::Args),
    /// Record Multi-Buffer topics to MCAP with the Foxglove schemas (`--live`: also serve them
    /// over the Foxglove WebSocket protocol).
    Record(crate::commands::record::Args),
    /// Score results against ground truth (`eval surface`: a mesh against a built-in scene).
    Eval(crate::commands::eval::Args),
    /// Work-cell exploration in simulation: occupancy map and next-best-view planning against
    /// random views, reading the newest range frame from a Multi-Buffer (latest pattern).
    Explore(crate::commands::explore::Args),
    /// Object recognition in simulation: bottles and glasses on a table, located in the robot
    /// frame and scored against the ground truth.
    Recognize(crate::commands::recognize::Args),
    /// Run one real device driver of the protocol bridge (natnet, ouster, vlp16, dtrack,
    /// sick_lms) live on a UDP socket or from a capture, into a Multi-Buffer.
    Drive(crate::commands::drive::Args),
    /// The simulated 3D-Modeller end to end (bridge, surface, viewer, exploration, recording,
    /// report): writes DIR/model.ply, DIR/recording.mcap, DIR/report.html and a summary.
    Demo(crate::commands::demo::Args),
    /// Run a pipeline file (sensors, buffers, apps and their patterns, outputs) supervised.
    Run(crate::commands::run::Args),
    /// One component of a pipeline as its own process (bridge, surface, explore, recognize,
    /// view); started by `syncscan run`.
    Node(crate::commands::node::Args),
    /// A syncscan recording as a ROS 2 bag directory (metadata.yaml + MCAP, ros2msg / cdr):
    /// point clouds, images, tf, poses, the mesh as markers. (Temporary name of `rosbag export`.)
    RosbagExport(crate::commands::rosbag_export::Args),
}
