//! [`Recorder`]: an MCAP file sink on a [`Logger`], fed in-process or by a [`Capture`].

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::{McapWriteOptions, McapWriter, McapWriterHandle, WebSocketServer};

use crate::capture::{Capture, CaptureOptions, CaptureStats};
use crate::convert::{Logger, TopicStats};
use crate::live::parse_addr;
use crate::RecordError;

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
    live: Option<foxglove::WebSocketServerHandle>,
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
        let path = path.as_ref().to_owned();
        let io = |source| RecordError::Io {
            path: path.clone(),
            source,
        };
        let file = File::create(&path).map_err(io)?;
        let logger = Arc::new(Logger::new());
        let options = McapWriteOptions::new().compression(Some(foxglove::McapCompression::Zstd));
        let mcap = McapWriter::with_options(options)
            .context(logger.context())
            .create(BufWriter::with_capacity(1 << 20, file))?;
        Ok(Recorder {
            path,
            logger,
            mcap: Some(mcap),
            capture: None,
            live: None,
        })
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
        let (host, port) = parse_addr(addr)?;
        let handle = WebSocketServer::new()
            .name("syncscan")
            .bind(host, port)
            .context(self.logger.context())
            .start_blocking()?;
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
            live.stop().wait_blocking();
        }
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
