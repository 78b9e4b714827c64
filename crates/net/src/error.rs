//! Typed errors of the bridges: configuration (fails once, when a bridge is built) and runtime
//! (Zenoh or the local Multi-Buffer refused something).

use std::path::PathBuf;

/// The boxed error type Zenoh returns.
pub type ZenohError = zenoh::Error;

/// A [`crate::NetConfig`], topic list or key space is invalid; nothing was started.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The Zenoh configuration file could not be read or parsed.
    #[error("zenoh config file {path}: {source}")]
    ConfigFile {
        /// The file given.
        path: PathBuf,
        /// What Zenoh said.
        #[source]
        source: ZenohError,
    },
    /// An endpoint is not a valid Zenoh locator (`tcp/127.0.0.1:7447`, `unixsock-stream/PATH`, ...).
    #[error("invalid endpoint {endpoint:?}: {reason}")]
    BadEndpoint {
        /// The endpoint given.
        endpoint: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A setting could not be applied on top of the configuration file.
    #[error("zenoh config key {key}: {source}")]
    Setting {
        /// The configuration key (`listen/endpoints`, ...).
        key: &'static str,
        /// What Zenoh said.
        #[source]
        source: ZenohError,
    },
    /// A topic specification (`NAME[:fifo|:latest]`) is invalid.
    #[error("invalid topic {spec:?}: {reason}")]
    BadTopic {
        /// The specification given.
        spec: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The key-space prefix is not a valid Zenoh key expression without wildcards.
    #[error("invalid key prefix {prefix:?}: {reason}")]
    BadPrefix {
        /// The prefix given.
        prefix: String,
        /// Why it is invalid.
        reason: String,
    },
    /// No topic was given.
    #[error("no topics given")]
    NoTopics,
}

/// Starting or running a bridge failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NetError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Zenoh refused an operation (opening the session, declaring an entity, ...).
    #[error("zenoh: {op}: {source}")]
    Zenoh {
        /// What was being done (`open session`, `declare publisher on syncscan/scan`, ...).
        op: String,
        /// What Zenoh said.
        #[source]
        source: ZenohError,
    },
    /// A thread could not be spawned.
    #[error("spawn thread {name}: {source}")]
    Spawn {
        /// The thread's name.
        name: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

impl NetError {
    pub(crate) fn zenoh(op: impl Into<String>, source: ZenohError) -> NetError {
        NetError::Zenoh { op: op.into(), source }
    }
}

/// Why a sample on the key space was not written into the local Multi-Buffer. Counted per
/// topic in [`crate::InCounters`]; the bridge never stops for one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Reject {
    /// The bytes are not one valid syncscan wire message (foreign publisher, corruption).
    #[error("not a syncscan message: {0}")]
    Malformed(#[from] syncscan_core::wire::DecodeError),
    /// The sample holds a valid message followed by trailing bytes, or is shorter than the
    /// message it declares.
    #[error("sample of {sample} B holds a message of {message} B")]
    Length {
        /// Sample length.
        sample: usize,
        /// Encoded length of the message it starts with.
        message: usize,
    },
    /// The message is larger than the local buffer's slot capacity.
    #[error("message of {len} B exceeds the local slot capacity of {capacity} B")]
    TooLarge {
        /// Message length.
        len: usize,
        /// Slot capacity of the local buffer.
        capacity: usize,
    },
}
