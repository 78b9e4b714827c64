//! [`Recorder`]: an MCAP file sink on a [`Logger`], fed in-process or by a [`Capture`].

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::{McapWriteOptions, McapWriter, McapWriterHandle};

use crate::capture::{Capture, CaptureOptions, CaptureStats, CommitPoints};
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
    mcap: Option<McapWriterHandle<HoldWriter>>,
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
        let mut logger_options = options.logger.clone();
        // A live view serving the raw channels sends whole entries on them (the same channels
        // feed both sinks).
        logger_options.whole_raw |= options.live.raw;
        let logger = Arc::new(Logger::with_options(foxglove::Context::new(), logger_options));
        let compression = match options.compression {
            Compression::Zstd => Some(foxglove::McapCompression::Zstd),
            Compression::None => None,
        };
        // No seeking: each chunk is compressed in memory and written whole, and the file receives
        // data only at [`Recorder::flush`] (see [`HoldWriter`]).
        // Chunks of up to 4 MiB (the SDK's default is 1 MiB): zstd finds more to share in a
        // larger chunk (5% smaller demo recordings); a flush still ends the chunk.
        let write_options = McapWriteOptions::new()
            .compression(compression)
            .chunk_size(Some(CHUNK_SIZE))
            .disable_seeking(true);
        let mcap = McapWriter::with_options(write_options)
            .context(logger.context())
            .create(HoldWriter::new(file))?;
        // The magic and header reach the file at once: a recorder killed before its first
        // flush leaves a file that starts as an MCAP.
        mcap.flush()?;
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
        // The first line of the commit log: the part as it starts (what a successor cuts a
        // part back to if this recorder dies before its first flush).
        self.flush()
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
    ///
    /// Named fifo readers of the capture (under `syncscan run`) record their position only
    /// here: the positions reached before the write are committed after it, so a recorder
    /// killed before a write leaves those entries to its successor, which receives them again
    /// (those still in the ring; the others it counts as lost), instead of losing them silently.
    pub fn flush(&self) -> Result<(), RecordError> {
        self.flush_uncommitted()?.commit()
    }

    /// The first half of [`Recorder::flush`]: writes the chunk to the file and returns the
    /// readers' positions that it made durable, for [`PendingCommit::commit`]. A recorder killed
    /// between the two leaves its successor the same state as dropping the [`PendingCommit`]
    /// and [`Recorder::abandon`]ing the recorder (what the crash tests do).
    pub fn flush_uncommitted(&self) -> Result<PendingCommit, RecordError> {
        let Some(m) = &self.mcap else {
            return Ok(PendingCommit::default());
        };
        // Between entries: an entry stored once has both of its messages in the file, or
        // neither (see `LoggerOptions::whole_raw`).
        let Some(c) = &self.capture else {
            self.logger.between_entries(|| m.flush())?;
            return Ok(PendingCommit::default());
        };
        let (len, points) = c.flush_with(|| -> Result<u64, RecordError> {
            self.logger.between_entries(|| m.flush())?;
            self.file_len()
        });
        Ok(PendingCommit {
            log: Some((self.path.clone(), len?)),
            points: Some(points),
            logged: false,
        })
    }

    fn file_len(&self) -> Result<u64, RecordError> {
        Ok(std::fs::metadata(&self.path)
            .map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?
            .len())
    }

    /// What `kill -9` leaves, for tests of the recovery: stops the capture without committing
    /// the readers' positions, and leaves the file as the last flush wrote it (torn: no summary;
    /// what was held in memory since is lost).
    pub fn abandon(mut self) {
        drop(self.capture.take().map(|c| c.stop_uncommitted()));
        if let Some(live) = self.live.take() {
            live.stop();
        }
        // The writer would complete the file on drop: a crash does not.
        std::mem::forget(self.mcap.take());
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
            live.stop();
        }
        self.write_offset()?;
        if let Some(mcap) = self.mcap.take() {
            let mut file = mcap.close()?;
            file.flush().map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        let file_bytes = self.file_len()?;
        if let Some(points) = points {
            PendingCommit {
                log: Some((self.path.clone(), file_bytes)),
                points: Some(points),
                logged: false,
            }
            .commit()?;
        }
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
        if let Some(points) = points {
            let log = self.file_len().ok().map(|len| (self.path.clone(), len));
            let _ = PendingCommit {
                log,
                points: Some(points),
                logged: false,
            }
            .commit();
        }
    }
}

/// A flush's write done, its commit not yet ([`Recorder::flush_uncommitted`]).
#[derive(Debug, Default)]
#[must_use = "the positions are committed by `commit`"]
pub struct PendingCommit {
    /// The part and its length after the write.
    log: Option<(PathBuf, u64)>,
    points: Option<CommitPoints>,
    logged: bool,
}

impl PendingCommit {
    /// Appends the line of the part's commit log ([`crate::split::CommitRecord`]): from here
    /// the entries up to the positions are committed, whatever happens to the process.
    pub fn log(&mut self) -> Result<(), RecordError> {
        if self.logged {
            return Ok(());
        }
        if let (Some((path, len)), Some(points)) = (&self.log, &self.points) {
            let record = crate::split::CommitRecord {
                len: *len,
                topics: points.topics(),
            };
            crate::split::append_commit(path, &record).map_err(|source| RecordError::Io {
                path: crate::split::commit_log_path(path),
                source,
            })?;
        }
        self.logged = true;
        Ok(())
    }

    /// [`PendingCommit::log`], then records the positions in the Multi-Buffers' reader tables
    /// (where a restarted named reader resumes, and what `syncscan topics` shows).
    pub fn commit(mut self) -> Result<(), RecordError> {
        self.log()?;
        if let Some(points) = self.points.take() {
            points.commit();
        }
        Ok(())
    }
}

/// Bytes held in memory before a [`HoldWriter`] writes through without waiting for a flush (a
/// recorder fed in-process that never flushes keeps its memory bounded; its readers are not
/// named, so what reaches the file when does not matter to them).
const HOLD_LIMIT: usize = 32 << 20;

/// The uncompressed size at which the MCAP writer ends a chunk.
const CHUNK_SIZE: u64 = 4 << 20;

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
