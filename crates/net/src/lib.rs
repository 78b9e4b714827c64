//! syncscan-net: remote channels. Local Multi-Buffers are bridged to another machine over
//! [Zenoh](https://zenoh.io) (the protocol ROS 2 ships as `rmw_zenoh`), so that remote
//! applications read them with the same three patterns and the same code as local ones.
//!
//! # Brief overview
//! - [`BridgeOut`] (made by [`BridgeOutOptions::start`]) attaches to local buffers and puts each
//!   entry on the key `syncscan/<topic>`, zero-copy from shared memory into Zenoh.
//! - [`BridgeIn`] (made by [`BridgeInOptions::start`]) subscribes to those keys on the remote
//!   machine and writes each sample into a local buffer of the same name (or with a prefix),
//!   validating it as a syncscan wire message first: malformed or foreign samples are counted
//!   ([`InCounters::rejected`]) and dropped, never written, never a crash.
//! - [`TopicSpec`] names a topic and its [`Qos`]: `fifo` topics are sent reliably with
//!   congestion control `Block` (nothing lost while the link holds; the sender's fifo reader
//!   spills up to its bound and counts losses beyond it); `latest` topics are best-effort,
//!   express, congestion control `Drop` and read with a latest reader, so stale entries are
//!   skipped instead of queued and latency stays bounded under congestion.
//! - [`NetConfig`] says how a bridge joins Zenoh: mode, explicit `listen`/`connect` endpoints
//!   (`tcp/…`, `udp/…`, `tls/…`, `unixsock-stream/…`), multicast scouting (off by default), and
//!   an optional Zenoh configuration file passed through for TLS and access control.
//! - Late joiners: `bridge out` answers `syncscan/<topic>/@info` with the [`StreamDesc`] (layout
//!   of the source buffer) and the stream's last `SensorInfo` message; `bridge in` writes that
//!   `SensorInfo` into the local buffer before any data. Reconnection needs no action: Zenoh
//!   retries the connect endpoints forever, a liveliness token tells `bridge in` that `bridge
//!   out` came back, and the wire sequence numbers count the gap ([`InCounters::gaps`]).
//!
//! Only this crate knows Zenoh; samples on the key space are the core wire format
//! ([`syncscan_core::wire`]): one message per sample, or, for small entries of fifo topics
//! that were already waiting together, several whole messages back to back in one sample
//! (wire messages are self-delimiting and 8-byte padded), which divides Zenoh's per-sample
//! cost under a stream of small entries without waiting for anything.
//!
//! # Example
//! ```no_run
//! use syncscan_net::{parse_topics, BridgeInOptions, BridgeOutOptions, NetConfig};
//! use std::time::Duration;
//!
//! // Machine A: publish the local buffers `scan` (every entry) and `pose` (newest only).
//! let out = BridgeOutOptions::new(
//!     NetConfig::new().listen("tcp/0.0.0.0:7447"),
//!     parse_topics("scan:fifo,pose:latest")?,
//! )
//! .start()?;
//!
//! // Machine B: the same buffers appear locally; open them with FifoReader / LatestReader.
//! let bridge = BridgeInOptions::new(
//!     NetConfig::new().connect("tcp/machine-a:7447"),
//!     parse_topics("scan:fifo,pose:latest")?,
//! )
//! .start()?;
//! bridge.wait_ready(Duration::from_secs(5));
//! println!("{:?}", bridge.stats());
//! # drop(out);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//! Runnable programs: `examples/bridge_pair.rs` (both sides and a producer and consumer in one
//! process over a unix socket) and `examples/tls-acl.json5` (a configuration file).
//!
//! # TLS and access control
//! Pass a Zenoh JSON5 configuration file with [`NetConfig::config_file`] (`--config FILE` on the
//! command line). Its `transport/link/tls` section configures TLS for `tls/…` endpoints, and
//! its `access_control` section Zenoh's ACL; syncscan only overrides `mode`, the endpoints
//! given on the command line, and multicast scouting. For example, the listening side:
//! ```json5
//! {
//!   transport: { link: { tls: {
//!     listen_private_key: "/etc/syncscan/server.key",
//!     listen_certificate: "/etc/syncscan/server.crt",
//!     root_ca_certificate: "/etc/syncscan/ca.crt",   // to check client certificates
//!     enable_mtls: true,                              // clients must present one
//!   } } },
//!   access_control: {
//!     enabled: true,
//!     default_permission: "deny",
//!     rules: [{ id: "streams", permission: "allow", flows: ["egress", "ingress"],
//!               messages: ["put", "declare_subscriber", "query", "reply",
//!                          "declare_queryable", "liveliness_token",
//!                          "declare_liveliness_subscriber", "liveliness_query"],
//!               key_exprs: ["syncscan/**"] }],
//!     subjects: [{ id: "cell", cert_common_names: ["cell-pc"] }],
//!     policies: [{ rules: ["streams"], subjects: ["cell"] }],
//!   },
//! }
//! ```
//! and `syncscan bridge out --listen tls/0.0.0.0:7447 --config server.json5 --topics scan`;
//! the connecting side sets `root_ca_certificate` (and, for mTLS, `connect_private_key` and
//! `connect_certificate`) and runs `syncscan bridge in --connect tls/machine-a:7447 --config
//! client.json5 --topics scan`.
//!
//! # Design
//! See the private modules `out` and `inbound` (module docs in the source) for
//! the per-entry paths, and [`keys`] for the key space.
#![deny(missing_docs)]

mod config;
mod error;
mod inbound;
pub mod keys;
mod out;
mod stats;

pub use config::{Mode, NetConfig};
pub use error::{ConfigError, NetError, Reject, ZenohError};
pub use inbound::{BridgeIn, BridgeInOptions, DEFAULT_MAX_SEGMENT_BYTES};
pub use keys::{parse_topics, KeySpace, Qos, TopicSpec};
pub use out::{BridgeOut, BridgeOutOptions, StreamDesc, DEFAULT_SPIN};
pub use stats::{InCounters, OutCounters};

/// Checks that `bytes` is exactly one valid syncscan wire message (what `bridge in` requires of
/// every message of a sample); `bytes` must be 8-byte aligned, as Multi-Buffer slots are.
pub fn validate_message(bytes: &[u8]) -> Result<syncscan_core::wire::Header, Reject> {
    inbound::validate(bytes)
}
