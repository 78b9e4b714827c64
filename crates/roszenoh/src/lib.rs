//! syncscan streams as live ROS 2 topics over rmw_zenoh, and ROS 2 topics as syncscan streams,
//! with no ROS installation: the protocol of ROS 2's `rmw_zenoh` middleware (its
//! `docs/design.md`) spoken on a Zenoh session.
//!
//! - [`names`]: data key expressions, liveliness tokens (node, publisher, subscription), the
//!   compact QoS string, the entity GID; and their parsers (malformed input is an error).
//! - [`attachment`]: the 33-byte attachment of every sample (sequence number, source
//!   timestamp, publisher GID).
//! - [`map`]: syncscan wire entries as ROS 2 messages, the mapping of `syncscan rosbag export`.
//! - [`bridge_in`]: ROS 2 topics written into Multi-Buffer streams with their `SensorInfo`
//!   (`syncscan bridge ros in`), type discovered from the graph, bad samples counted.
//! - [`bridge_out`]: local Multi-Buffer streams published as the topics of one node
//!   (`syncscan bridge ros out`).
//! - [`node`]: a ROS 2 node on a Zenoh session ([`RosNode`]): its tokens, publishers (an
//!   advanced publisher with a cache for transient-local topics such as `/tf_static`),
//!   subscriptions and a view of the graph.
//!
//! Payloads are CDR with the 4-byte encapsulation header, encoded and decoded by
//! `syncscan-rosmsg` (whose definitions give the RIHS01 type hashes of the keys).
#![warn(missing_docs)]

pub mod attachment;
pub mod bridge_in;
pub mod bridge_out;
pub mod map;
pub mod names;
pub mod node;
mod workers;

pub use attachment::{Attachment, AttachmentError};
pub use bridge_in::{InReport, InTopic, RosBridgeIn, RosInOptions};
pub use bridge_out::{OutStream, RosBridgeOut, RosOutOptions, StreamReport, TopicReport};
pub use names::{Entity, EntityKind, NameError, QosProfile};
pub use node::{unix_now_ns, Graph, NodeOptions, RosError, RosNode, RosPublisher, RosSubscription};

/// The Zenoh crate this one is built on (to open sessions of the same version).
pub use zenoh;
