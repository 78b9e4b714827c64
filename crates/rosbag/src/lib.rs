//! ROS bags as message sources: ROS 1 bags (v2.0, `none` / `bz2` / `lz4` chunks), ROS 2 bags
//! (a directory with `metadata.yaml` and sqlite3 `.db3` or `.mcap` files, zstd file or message
//! compression) and bare ROS 2 `.mcap` files, read into [`RawMessage`]s in record-time order and
//! decoded by `syncscan-rosmsg` into typed messages.
//!
//! [`Bag::open`] tells the format from the path (a directory, the ROS 1 magic, the MCAP magic,
//! the SQLite magic); [`Bag::connections`] are the topics with type, encoding, definition and
//! count; [`Bag::messages`] iterates. Every error is a [`BagError`] naming the file and the
//! record offset (ROS 1) or message (ROS 2); messages before a bad record are still returned,
//! and nothing panics on a malformed file.
//!
//! [`export`] writes the other way: a syncscan MCAP recording as a rosbag2 directory.
#![warn(missing_docs)]

pub mod export;
pub mod ros1;
pub mod ros2;

use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use syncscan_rosmsg as msg;
use syncscan_rosmsg::{AnyMessage, DecodeError, Encoding};

/// Why a bag could not be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// The file could not be opened or read.
    #[error("{path}: {detail}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        detail: String,
    },
    /// Not a bag of a known format.
    #[error("{path}: not a ROS bag: {detail}")]
    NotABag {
        /// The path.
        path: PathBuf,
        /// Why.
        detail: String,
    },
    /// The file ends inside a record.
    #[error("{path}: truncated at byte {offset}: {what} cut off")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Offset of the record that is cut.
        offset: u64,
        /// What is missing.
        what: &'static str,
    },
    /// A record is malformed (bad length, missing field, bad content).
    #[error("{path}: bad record at byte {offset}: {detail}")]
    BadRecord {
        /// The file.
        path: PathBuf,
        /// Offset of the record.
        offset: u64,
        /// What is wrong.
        detail: String,
    },
    /// A chunk uses a compression this reader does not know.
    #[error("{path}: chunk at byte {offset}: unknown compression {compression:?} (none, bz2, lz4 are read)")]
    UnknownCompression {
        /// The file.
        path: PathBuf,
        /// Offset of the chunk.
        offset: u64,
        /// The compression named.
        compression: String,
    },
    /// Compressed data is corrupt.
    #[error("{path}: at byte {offset}: decompression failed: {detail}")]
    Decompress {
        /// The file.
        path: PathBuf,
        /// Offset of the chunk (0 for whole-file compression).
        offset: u64,
        /// What failed.
        detail: String,
    },
    /// `metadata.yaml` is malformed.
    #[error("{path}: {detail}")]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// `metadata.yaml` names a storage file that does not exist.
    #[error("{metadata}: names {file}, which does not exist")]
    MissingFile {
        /// The metadata file.
        metadata: PathBuf,
        /// The missing file.
        file: PathBuf,
    },
    /// The sqlite3 storage failed.
    #[error("{path}: sqlite3: {detail}")]
    Sqlite {
        /// The `.db3` file.
        path: PathBuf,
        /// What failed.
        detail: String,
    },
    /// The MCAP storage failed.
    #[error("{path}: MCAP: {detail}")]
    Mcap {
        /// The `.mcap` file.
        path: PathBuf,
        /// What failed (the MCAP reader's message).
        detail: String,
    },
    /// One message's data is bad (a zstd-compressed message that does not decompress).
    #[error("{path}: message {index} on {topic}: {detail}")]
    Message {
        /// The storage file.
        path: PathBuf,
        /// Index of the message in the bag's order.
        index: u64,
        /// Its topic.
        topic: String,
        /// What is wrong.
        detail: String,
    },
}

impl BagError {
    pub(crate) fn io(path: &Path, e: std::io::Error) -> BagError {
        BagError::Io {
            path: path.to_path_buf(),
            detail: e.to_string(),
        }
    }
}

/// The bag formats.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// A ROS 1 `.bag` (v2.0).
    Ros1,
    /// A ROS 2 bag directory with sqlite3 storage.
    Ros2Sqlite,
    /// A ROS 2 bag directory with MCAP storage.
    Ros2Mcap,
    /// A bare `.mcap` file.
    Mcap,
    /// A bare `.db3` file (a ROS 2 sqlite3 storage file without its metadata).
    Sqlite,
}

impl Format {
    /// `ros1`, `ros2-sqlite3`, `ros2-mcap`, `mcap` or `sqlite3`: the `format` of `rosbag info`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Ros1 => "ros1",
            Format::Ros2Sqlite => "ros2-sqlite3",
            Format::Ros2Mcap => "ros2-mcap",
            Format::Mcap => "mcap",
            Format::Sqlite => "sqlite3",
        }
    }
}

/// One connection (ROS 1) or topic / channel (ROS 2) of a bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Connection {
    /// The bag's own id of it (ROS 1 `conn`, sqlite topic id, MCAP channel id).
    pub id: u32,
    /// The topic.
    pub topic: String,
    /// The message type as the bag spells it (`sensor_msgs/LaserScan`, `sensor_msgs/msg/...`).
    pub msgtype: String,
    /// The serialization, `None` for one this crate does not decode (then its messages are
    /// still returned raw).
    pub encoding: Option<Encoding>,
    /// ROS 1 md5sum of the definition (empty in ROS 2).
    pub md5sum: String,
    /// RIHS01 hash when the bag gives one (ROS 2 metadata / MCAP), else empty.
    pub type_hash: String,
    /// The message definition the bag carries (empty when it has none).
    pub definition: String,
    /// Messages on it.
    pub count: u64,
}

/// A message's bytes: a range of a shared buffer (a decompressed chunk, an MCAP file, one
/// sqlite row), so handing messages out copies nothing.
#[derive(Clone, Debug)]
pub struct Payload {
    buf: Arc<Vec<u8>>,
    start: usize,
    end: usize,
}

impl Payload {
    /// `buf[start..end]` (clamped to the buffer).
    pub fn new(buf: Arc<Vec<u8>>, start: usize, end: usize) -> Payload {
        let end = end.min(buf.len());
        let start = start.min(end);
        Payload { buf, start, end }
    }

    /// A payload owning `v`.
    pub fn owned(v: Vec<u8>) -> Payload {
        let end = v.len();
        Payload {
            buf: Arc::new(v),
            start: 0,
            end,
        }
    }

    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.buf[self.start..self.end]
    }
}

/// One message of a bag.
#[derive(Clone, Debug)]
pub struct RawMessage {
    /// Index into [`Bag::connections`].
    pub conn: usize,
    /// Record time (ROS 1) / receive timestamp (ROS 2), ns since the epoch.
    pub log_time: i64,
    /// Position in the bag's message order (0-based).
    pub index: u64,
    /// The serialized message.
    pub data: Payload,
}

/// Why a message could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("message {index} on {topic} ({msgtype}): {source}")]
pub struct MessageError {
    /// Index of the message in the bag.
    pub index: u64,
    /// Its topic.
    pub topic: String,
    /// Its type.
    pub msgtype: String,
    /// What was wrong.
    #[source]
    pub source: DecodeError,
}

/// An open bag of any format.
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    format: Format,
    inner: Inner,
}

#[derive(Debug)]
enum Inner {
    Ros1(ros1::Ros1Bag),
    Ros2(ros2::Ros2Bag),
}

/// Summary of a bag (`rosbag info`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BagInfo {
    /// [`Format::name`].
    pub format: &'static str,
    /// From the first to the last message, seconds.
    pub duration_s: f64,
    /// First message time, ns (0 without messages).
    pub start_ns: i64,
    /// Last message time, ns.
    pub end_ns: i64,
    /// Messages in all.
    pub messages: u64,
    /// Per topic and type.
    pub topics: Vec<TopicInfo>,
}

/// One topic of a [`BagInfo`].
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct TopicInfo {
    /// The topic.
    pub topic: String,
    /// The type as the bag spells it.
    #[serde(rename = "type")]
    pub msgtype: String,
    /// Messages.
    pub messages: u64,
}

impl Bag {
    /// Opens a bag: a ROS 2 bag directory (or its `metadata.yaml`), a ROS 1 `.bag`, a bare
    /// `.mcap` or a bare `.db3`.
    pub fn open(path: impl AsRef<Path>) -> Result<Bag, BagError> {
        let path = path.as_ref();
        let dir = if path.is_dir() {
            Some(path.to_path_buf())
        } else if path.file_name().is_some_and(|n| n == "metadata.yaml") {
            path.parent().map(Path::to_path_buf)
        } else {
            None
        };
        if let Some(dir) = dir {
            let b = ros2::Ros2Bag::open_dir(&dir)?;
            return Ok(Bag {
                path: dir,
                format: b.format(),
                inner: Inner::Ros2(b),
            });
        }
        let mut magic = [0u8; 16];
        let n = {
            use std::io::Read;
            let mut f = std::fs::File::open(path).map_err(|e| BagError::io(path, e))?;
            let mut n = 0;
            while n < magic.len() {
                match f.read(&mut magic[n..]) {
                    Ok(0) => break,
                    Ok(k) => n += k,
                    Err(e) => return Err(BagError::io(path, e)),
                }
            }
            n
        };
        let magic = &magic[..n];
        let (format, inner) = if magic.starts_with(b"#ROSBAG") {
            (Format::Ros1, Inner::Ros1(ros1::Ros1Bag::open(path)?))
        } else if magic.starts_with(b"\x89MCAP") {
            (
                Format::Mcap,
                Inner::Ros2(ros2::Ros2Bag::open_file(path, ros2::Storage::Mcap)?),
            )
        } else if magic.starts_with(b"SQLite format 3\0") {
            (
                Format::Sqlite,
                Inner::Ros2(ros2::Ros2Bag::open_file(path, ros2::Storage::Sqlite)?),
            )
        } else {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
                detail: "neither a ROS 1 bag, an MCAP file, a sqlite3 file nor a ROS 2 bag directory".into(),
            });
        };
        Ok(Bag {
            path: path.to_path_buf(),
            format,
            inner,
        })
    }

    /// The path opened.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The format.
    pub fn format(&self) -> Format {
        self.format
    }

    /// The connections (ROS 1) / topics (ROS 2).
    pub fn connections(&self) -> &[Connection] {
        match &self.inner {
            Inner::Ros1(b) => &b.connections,
            Inner::Ros2(b) => &b.connections,
        }
    }

    /// The time range of the messages, ns, from the index or metadata.
    pub fn time_range(&self) -> Option<(i64, i64)> {
        match &self.inner {
            Inner::Ros1(b) => b.time_range(),
            Inner::Ros2(b) => b.time_range(),
        }
    }

    /// The summary: format, duration, per-topic counts (topics sorted by name, connections of
    /// one topic and type merged).
    pub fn info(&self) -> BagInfo {
        let mut topics: Vec<TopicInfo> = Vec::new();
        for c in self.connections() {
            match topics.iter_mut().find(|t| t.topic == c.topic && t.msgtype == c.msgtype) {
                Some(t) => t.messages += c.count,
                None => topics.push(TopicInfo {
                    topic: c.topic.clone(),
                    msgtype: c.msgtype.clone(),
                    messages: c.count,
                }),
            }
        }
        topics.sort_by(|a, b| (&a.topic, &a.msgtype).cmp(&(&b.topic, &b.msgtype)));
        let (start_ns, end_ns) = self.time_range().unwrap_or((0, 0));
        BagInfo {
            format: self.format.name(),
            duration_s: (end_ns - start_ns) as f64 * 1e-9,
            start_ns,
            end_ns,
            messages: topics.iter().map(|t| t.messages).sum(),
            topics,
        }
    }

    /// The messages in record-time order. After an error the iterator ends.
    pub fn messages(&self) -> Box<dyn Iterator<Item = Result<RawMessage, BagError>> + '_> {
        match &self.inner {
            Inner::Ros1(b) => Box::new(b.messages()),
            Inner::Ros2(b) => Box::new(b.messages()),
        }
    }

    /// Decodes `m` into a typed message; `Ok(None)` for a type or encoding not supported.
    pub fn decode<'m>(&self, m: &'m RawMessage) -> Result<Option<AnyMessage<'m>>, MessageError> {
        let Some(c) = self.connections().get(m.conn) else {
            return Ok(None);
        };
        let Some(enc) = c.encoding else {
            return Ok(None);
        };
        AnyMessage::decode(&c.msgtype, m.data.bytes(), enc).map_err(|source| MessageError {
            index: m.index,
            topic: c.topic.clone(),
            msgtype: c.msgtype.clone(),
            source,
        })
    }
}
