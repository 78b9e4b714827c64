//! [`Recorder`]: an MCAP file sink on a [`Logger`], fed in-process or by a [`Capture`].

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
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
    mcap: Option<McapWriterHandle<HoldWriter>>,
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
        // No seeking: each chunk is compressed in memory and written whole, and the file receives
        // data only at [`Recorder::flush`] (see [`HoldWriter`]).
        let options = McapWriteOptions::new()
            .compression(Some(foxglove::McapCompression::Zstd))
            .disable_seeking(true);
        let mcap = McapWriter::with_options(options)
            .context(logger.context())
            .create(HoldWriter::new(file))?;
        // The magic and header reach the file at once: a recorder killed before its first
        // flush leaves a file that starts as an MCAP.
        mcap.flush()?;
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
    /// Named readers commit their position at [`Recorder::flush`] only (see there).
    pub fn capture(&mut self, topics: &[String], options: &CaptureOptions) -> Result<(), RecordError> {
        let options = CaptureOptions {
            commit_on_flush: true,
            ..options.clone()
        };
        let c = Capture::start(self.logger.clone(), topics, &options)?;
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
    ///
    /// Named fifo readers of the capture (under `syncscan run`) record their position only
    /// here: the positions reached before the write are committed after it, so a recorder
    /// killed before a write leaves those entries to its successor, which receives them again
    /// (those still in the ring; the others it counts as lost), instead of losing them silently.
    pub fn flush(&self) -> Result<(), RecordError> {
        let Some(m) = &self.mcap else {
            return Ok(());
        };
        match &self.capture {
            Some(c) => {
                let (written, points) = c.flush_with(|| m.flush());
                written?;
                points.commit();
            }
            None => m.flush()?,
        }
        Ok(())
    }

    /// The MCAP file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Stops the capture (draining what the readers hold), closes the file and the live view.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        let (captured, points) = match self.capture.take() {
            Some(c) => {
                let (stats, points) = c.stop_uncommitted();
                (stats, Some(points))
            }
            None => (Vec::new(), None),
        };
        if let Some(live) = self.live.take() {
            live.stop().wait_blocking();
        }
        if let Some(mcap) = self.mcap.take() {
            let mut file = mcap.close()?;
            file.flush().map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        if let Some(p) = points {
            p.commit();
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
        // Not finished: the file is completed all the same, and what it holds committed.
        let points = self.capture.take().map(|c| c.stop_uncommitted().1);
        if let Some(mcap) = self.mcap.take() {
            let written = mcap.close().map(|mut f| f.flush());
            if !matches!(written, Ok(Ok(()))) {
                return;
            }
        }
        if let Some(p) = points {
            p.commit();
        }
    }
}

/// Bytes held in memory before a [`HoldWriter`] writes through without waiting for a flush (a
/// recorder fed in-process that never flushes keeps its memory bounded; its readers are not
/// named, so what reaches the file when does not matter to them).
const HOLD_LIMIT: usize = 32 << 20;

/// The recording's file writer: holds everything the MCAP writer writes (whole chunks, with
/// seeking disabled) until the MCAP writer flushes, then writes it at once. The file thus holds
/// what was logged up to the last [`Recorder::flush`] and nothing after it, which is what the
/// commit of the named readers' positions after a flush relies on.
struct HoldWriter {
    file: File,
    /// Bytes written to the file.
    written: u64,
    held: Vec<u8>,
}

impl HoldWriter {
    fn new(file: File) -> HoldWriter {
        HoldWriter {
            file,
            written: 0,
            held: Vec::new(),
        }
    }

    fn write_held(&mut self) -> std::io::Result<()> {
        self.file.write_all(&self.held)?;
        self.written += self.held.len() as u64;
        self.held.clear();
        // A burst (a large chunk) does not keep its memory.
        if self.held.capacity() > 4 << 20 {
            self.held.shrink_to(1 << 20);
        }
        Ok(())
    }
}

impl Write for HoldWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.held.extend_from_slice(buf);
        if self.held.len() > HOLD_LIMIT {
            self.write_held()?;
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.write_held()?;
        self.file.flush()
    }
}

impl Drop for HoldWriter {
    fn drop(&mut self) {
        // Best effort (an error has no one to go to): the MCAP writer's own drop path.
        let _ = self.write_held();
    }
}

impl Seek for HoldWriter {
    /// Only the position can be asked (`SeekFrom::Current(0)`): the MCAP writer does not seek
    /// with seeking disabled.
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        match pos {
            SeekFrom::Current(0) => Ok(self.written + self.held.len() as u64),
            _ => Err(std::io::Error::new(
                std::io::ErrorKind::Unsupported,
                "the recording's writer does not seek",
            )),
        }
    }
}
