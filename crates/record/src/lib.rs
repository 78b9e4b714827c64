//! syncscan-record: recordings of Multi-Buffer topics in MCAP with the Foxglove well-known
//! schemas, replay of them into Multi-Buffers with the original timing, and a Foxglove
//! WebSocket live view.
//!
//! # Brief overview
//! - [`Logger`] ([`convert`]) turns syncscan wire entries into Foxglove messages on the channels
//!   of one Foxglove context: range images become `foxglove.PointCloud` in the sensor frame
//!   (through the stream's [`SensorInfo`](syncscan_core::SensorInfo) `RangeModel`) and a `32FC1`
//!   `foxglove.RawImage`; poses become `foxglove.FrameTransform` (on `/tf`, parent `world`) and
//!   `foxglove.PoseInFrame`; images `foxglove.RawImage`; point batches `foxglove.PointCloud` in
//!   `world`; mesh deltas `foxglove.SceneUpdate` (one entity per chunk, deleted when the chunk
//!   loses its surface). Every entry is also kept unchanged on `syncscan/<topic>` (encoding
//!   [`WIRE_ENCODING`]), which is what a replay publishes.
//! - [`Recorder`] puts an MCAP file sink on a logger. Feed it in-process with
//!   [`Recorder::log`], or from Multi-Buffers with [`Recorder::capture`] (a [`Capture`]: one
//!   `fifo` reader thread per topic). [`Recorder::finish`] returns a [`RecordSummary`].
//! - [`LiveView`] puts a Foxglove WebSocket server on a logger: [`LiveView::serve`] streams
//!   topics to Foxglove or Lichtblick at `ws://host:port`.
//! - [`split`]: a recording may be a set of parts (`recording.mcap`, `recording_1.mcap`, ...:
//!   a restarted recorder continues into the next); [`recover`] rewrites a torn part (a recorder
//!   killed mid-chunk) into a valid MCAP with every complete message.
//! - [`Replayer`] republishes a recording's wire channels into Multi-Buffers, entry for entry,
//!   with the recorded inter-arrival times divided by [`ReplayOptions::rate`]. A corrupt file
//!   is refused with [`ReplayError::Mcap`] before anything is published.
//!
//! # Example
//! ```
//! use syncscan_core::{wire, Stamp, SyncKind};
//! use syncscan_record::{Recorder, ReplayOptions, Replayer};
//! # let dir = std::env::temp_dir().join(format!("syncscan-record-doc-{}", std::process::id()));
//! # std::fs::create_dir_all(&dir)?;
//! let path = dir.join("demo.mcap");
//!
//! // Record two opaque entries logged in-process, 20 ms apart.
//! let rec = Recorder::create(&path)?;
//! for (i, t) in [(0u64, 1_000_000_000u64), (1, 1_020_000_000)] {
//!     let meta = wire::Meta { sensor_id: 1, sequence: i, stamp: Stamp(t as i64), sync: SyncKind::HSynced };
//!     let buf = wire::encode_to_buf(&wire::Message::Bytes(b"hello"), &meta)?;
//!     rec.log("doc.stream", buf.as_slice(), t)?;
//! }
//! let summary = rec.finish()?;
//! assert_eq!(summary.topics[0].stats.entries, 2);
//!
//! // Open it for replay (this creates the Multi-Buffer), attach readers, then run.
//! # let options = ReplayOptions { topic_prefix: format!("doc{}.", std::process::id()), ..Default::default() };
//! let replayer = Replayer::open(&path, &options)?;
//! assert_eq!(replayer.topics()[0].entries, 2);
//! assert_eq!(replayer.recorded_span().as_millis(), 20);
//! # drop(replayer); std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//! See `examples/record_replay.rs` for a writer, a recording and a replay in one program.
//!
//! # Design
//! The log time of a captured entry is its arrival at the recorder (wall clock), not its
//! acquisition stamp: replay reproduces the arrival timing the consumers saw, and the stamps
//! travel unchanged inside the wire bytes. Log times are made non-decreasing across channels
//! (one lock orders the writes), so every chunk is in log-time order. Chunks are zstd-compressed
//! by default ([`Compression`]). Message timestamps for viewers are Unix-epoch ns (the stamp
//! plus the run's wall-clock offset, also in the MCAP metadata record `syncscan`).
#![deny(missing_docs)]

pub mod capture;
pub mod check;
pub mod convert;
pub mod entries;
mod error;
pub mod front;
mod live;
mod recorder;
pub mod replay;
pub mod split;

pub use capture::{unix_nanos_now, Capture, CaptureOptions, CaptureStats, CommitPoints};
pub use convert::{
    BufferShape, Logger, LoggerOptions, TopicStats, CLOUD_QUANTUM_M, METADATA_NAME, OFFSET_KEY, PAYLOAD_FOXGLOVE,
    PAYLOAD_KEY, TF_STATIC_TOPIC, TF_TOPIC, WIRE_CHANNEL_PREFIX, WIRE_ENCODING, WIRE_SCHEMA_NAME, WIRE_SCHEMA_TEXT,
    WORLD_FRAME,
};
pub use entries::{Entries, EntryError, WireEntry};
pub use error::{RecordError, ReplayError};
pub use live::{LiveOptions, LiveView};
pub use recorder::{Compression, PendingCommit, RecordSummary, Recorder, RecorderOptions, TopicSummary};
pub use replay::{
    recorded_wall_clock_offset, replay, OffsetSource, ReplayOptions, ReplaySummary, ReplayedTopic, Replayer,
};
pub use split::{recover, RecoverError, Recovered};
