//! The error types of recording, live view and replay.

use std::path::PathBuf;

/// Why a recording, a live view or its capture could not be started or finished.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The output file could not be created or written.
    #[error("cannot write the recording {path}: {source}")]
    Io {
        /// The output path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The Foxglove SDK refused an operation (channel, MCAP sink or WebSocket server).
    #[error("foxglove: {0}")]
    Foxglove(#[from] foxglove::FoxgloveError),
    /// A topic's Multi-Buffer did not appear in time or failed its header check.
    #[error("topic {topic}: {source}")]
    Segment {
        /// The topic.
        topic: String,
        /// The cause.
        source: syncscan_shm::SegmentOpenError,
    },
    /// Attaching a reader to a topic failed.
    #[error("topic {topic}: {source}")]
    Reader {
        /// The topic.
        topic: String,
        /// The cause.
        source: syncscan_shm::ReaderOpenError,
    },
    /// No topic was given.
    #[error("no topics to record")]
    NoTopics,
    /// A capture thread could not be spawned.
    #[error("cannot spawn a capture thread: {0}")]
    Spawn(std::io::Error),
    /// The WebSocket server address is not `host:port`.
    #[error("bad live view address {0:?}: expected host:port")]
    BadAddress(String),
    /// The live view could not listen on its address.
    #[error("cannot serve the live view on {addr}: {source}")]
    Bind {
        /// The address.
        addr: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// Why a replay could not be started or went wrong.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReplayError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The recording.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a valid MCAP file (truncated, corrupt or another format).
    #[error("{path} is not a valid MCAP recording: {source}")]
    Mcap {
        /// The recording.
        path: PathBuf,
        /// What the MCAP reader found.
        source: mcap::McapError,
    },
    /// The MCAP reader gave up on the file (it panicked on malformed input; caught here).
    #[error("{path} is not a valid MCAP recording: the MCAP reader failed on malformed data ({detail})")]
    Corrupt {
        /// The recording.
        path: PathBuf,
        /// The reader's message.
        detail: String,
    },
    /// The file is valid MCAP but has no `syncscan/<topic>` channel to replay.
    #[error("{path} has no syncscan wire channels (message encoding {encoding:?}) to replay")]
    NothingToReplay {
        /// The recording.
        path: PathBuf,
        /// The encoding looked for.
        encoding: &'static str,
    },
    /// The rate is not a positive finite number.
    #[error("bad replay rate {0}: must be positive and finite")]
    BadRate(f64),
    /// A Multi-Buffer for a replayed topic could not be created.
    #[error("topic {topic}: {source}")]
    Writer {
        /// The topic.
        topic: String,
        /// The cause.
        source: syncscan_shm::WriterOpenError,
    },
    /// Publishing an entry failed.
    #[error("topic {topic}: {source}")]
    Publish {
        /// The topic.
        topic: String,
        /// The cause.
        source: syncscan_shm::PublishError,
    },
}
