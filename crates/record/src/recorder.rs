//! [`Recorder`]: an MCAP file sink on a [`Logger`], fed in-process or by a [`Capture`].

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::{McapWriteOptions, McapWriter, McapWriterHandle};

use crate::capture::{Capture, CaptureOptions, CaptureStats};
use crate::convert::{Logger, LoggerOptions, TopicStats, METADATA_NAME, OFFSET_KEY};
use crate::live::{start_server, LiveOptions};
use crate::RecordError;

/// How MCAP chunks are compressed (`[record] compression`, `syncscan record --compression`).
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub enum Compression {
    /// zstd (default): mesh deltas and clouds compress several-fold.
    #[default]
    Zstd,
    /// No compression: the least CPU per entry, the largest files.
    None,
}

impl Compression {
    /// The names [`Compression::from_name`] accepts.
    pub const NAMES: [&'static str; 2] = ["zstd", "none"];

    /// `"zstd"` or `"none"`.
    pub fn from_name(name: &str) -> Option<Compression> {
        match name {
            "zstd" => Some(Compression::Zstd),
            "none" => Some(Compression::None),
            _ => None,
        }
    }

    /// The name (as in [`Compression::NAMES`]).
    pub fn name(self) -> &'static str {
        match self {
            Compression::Zstd => "zstd",
            Compression::None => "none",
        }
    }
}

/// Options of a [`Recorder`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecorderOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// How messages are placed in time (the wall-clock offset) and space (the local frame).
    pub logger: LoggerOptions,
    /// Options of the live view ([`Recorder::serve_live`]).
    pub live: LiveOptions,
}

/// What a finished recording holds, per topic.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicSummary {
    /// The Multi-Buffer topic.
    pub topic: String,
    /// The logger's counters.
    pub stats: TopicStats,
    /// Entries the capture's fifo reader lost (0 for entries logged in-process).
    pub dropped: u64,
}

/// A finished recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordSummary {
    /// The MCAP file.
    pub path: PathBuf,
    /// Its size in bytes.
    pub file_bytes: u64,
    /// Per topic, sorted by topic.
    pub topics: Vec<TopicSummary>,
}

/// Writes an MCAP recording of syncscan entries with the Foxglove well-known schemas.
///
/// Two ways to feed it:
/// - in-process: call [`Recorder::log`] with each entry's wire bytes (from any thread);
/// - from Multi-Buffers: [`Recorder::capture`] starts a [`Capture`] of topics.
///
/// [`Recorder::serve_live`] also serves the same channels to Foxglove over WebSocket.
/// [`Recorder::finish`] stops the capture, closes the file and returns a [`RecordSummary`].
pub struct Recorder {
    path: PathBuf,
    logger: Arc<Logger>,
    mcap: Option<McapWriterHandle<BufWriter<File>>>,
    capture: Option<Capture>,
    live: Option<crate::live::LiveServer>,
    live_options: LiveOptions,
    offset_written: bool,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("logger", &self.logger)
            .finish()
    }
}

impl Recorder {
    /// Creates (or truncates) `path` and starts an MCAP recording with zstd-compressed chunks
    /// (mesh deltas and clouds compress several-fold; a reader decompresses transparently).
    pub fn create(path: impl AsRef<Path>) -> Result<Recorder, RecordError> {
        Recorder::create_with(path, &RecorderOptions::default())
    }

    /// [`Recorder::create`] with options. With a given wall-clock offset the MCAP metadata
    /// record `syncscan` (`wall_clock_offset_ns`, `wall_clock_source` = `run`) is written at
    /// once; otherwise at [`Recorder::finish`], with the offset taken from the first entry
    /// (`wall_clock_source` = `first_entry`).
    pub fn create_with(path: impl AsRef<Path>, options: &RecorderOptions) -> Result<Recorder, RecordError> {
        let path = path.as_ref().to_owned();
        let io = |source| RecordError::Io {
            path: path.clone(),
            source,
        };
        let file = File::create(&path).map_err(io)?;
        let logger = Arc::new(Logger::with_options(foxglove::Context::new(), options.logger.clone()));
        let compression = match options.compression {
            Compression::Zstd => Some(foxglove::McapCompression::Zstd),
            Compression::None => None,
        };
        let write_options = McapWriteOptions::new().compression(compression);
        let mcap = McapWriter::with_options(write_options)
            .context(logger.context())
            .create(BufWriter::with_capacity(1 << 20, file))?;
        let mut r = Recorder {
            path,
            logger,
            mcap: Some(mcap),
            capture: None,
            live: None,
            live_options: options.live.clone(),
            offset_written: false,
        };
        r.write_offset()?;
        Ok(r)
    }

    /// Writes the wall-clock metadata record once the offset is known.
    fn write_offset(&mut self) -> Result<(), RecordError> {
        if self.offset_written {
            return Ok(());
        }
        let (Some(mcap), Some((offset, given))) = (&self.mcap, self.logger.wall_clock_offset_ns()) else {
            return Ok(());
        };
        let mut m = std::collections::BTreeMap::new();
        m.insert(OFFSET_KEY.to_owned(), offset.to_string());
        m.insert(
            "wall_clock_source".to_owned(),
            if given { "run" } else { "first_entry" }.to_owned(),
        );
        mcap.write_metadata(METADATA_NAME, m)?;
        self.offset_written = true;
        Ok(())
    }

    /// Creates `path` and captures `topics` from their Multi-Buffers until [`Recorder::finish`].
    pub fn record_topics(
        path: impl AsRef<Path>,
        topics: &[String],
        options: &CaptureOptions,
    ) -> Result<Recorder, RecordError> {
        let mut r = Recorder::create(path)?;
        r.capture(topics, options)?;
        Ok(r)
    }

    /// Starts capturing `topics` (see [`Capture::start`]). Call once.
    pub fn capture(&mut self, topics: &[String], options: &CaptureOptions) -> Result<(), RecordError> {
        let c = Capture::start(self.logger.clone(), topics, options)?;
        if let Some(old) = self.capture.replace(c) {
            old.stop();
        }
        Ok(())
    }

    /// Also serves the recorded channels over the Foxglove WebSocket protocol on `addr`
    /// (`host:port`; port 0 picks a free one). Returns the bound port.
    pub fn serve_live(&mut self, addr: &str) -> Result<u16, RecordError> {
        let handle = start_server(&self.logger, addr, &self.live_options)?;
        let port = handle.port();
        self.live = Some(handle);
        Ok(port)
    }

    /// The logger (its Foxglove context has the MCAP sink).
    pub fn logger(&self) -> &Arc<Logger> {
        &self.logger
    }

    /// Logs one wire entry of `topic`, which arrived at `log_time_ns` (Unix epoch nanoseconds;
    /// see [`crate::unix_nanos_now`]).
    pub fn log(&self, topic: &str, bytes: &[u8], log_time_ns: u64) -> Result<(), RecordError> {
        self.logger.log(topic, bytes, log_time_ns)
    }

    /// Ends the current chunk and writes it to the file, so that a crash after this loses none
    /// of the entries logged so far ([`crate::split::recover`] keeps them). A long-running
    /// recorder calls it a few times a second (`syncscan record`: every 250 ms).
    pub fn flush(&self) -> Result<(), RecordError> {
        if let Some(m) = &self.mcap {
            m.flush()?;
        }
        Ok(())
    }

    /// The MCAP file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Stops the capture (draining what the readers hold), closes the file and the live view.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        let captured = self.capture.take().map(Capture::stop).unwrap_or_default();
        if let Some(live) = self.live.take() {
            live.stop();
        }
        self.write_offset()?;
        if let Some(mcap) = self.mcap.take() {
            mcap.close()?;
        }
        let file_bytes = std::fs::metadata(&self.path)
            .map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?
            .len();
        Ok(RecordSummary {
            topics: self
                .logger
                .topic_names()
                .into_iter()
                .map(|topic| TopicSummary {
                    stats: self.logger.stats(&topic).unwrap_or_default(),
                    dropped: captured
                        .iter()
                        .find(|c| c.topic == topic)
                        .map_or(0, |c: &CaptureStats| c.dropped),
                    topic,
                })
                .collect(),
            path: self.path.clone(),
            file_bytes,
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Some(c) = self.capture.take() {
            c.stop();
        }
    }
}
