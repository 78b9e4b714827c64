//! ROS 2 bags: a directory with `metadata.yaml` naming sqlite3 (`.db3`) or MCAP storage files,
//! and bare `.mcap` / `.db3` files.
//!
//! - `metadata.yaml` (`rosbag2_bagfile_information`): storage, files, topics with type,
//!   serialization format, type hash and count, start and duration, and compression: `file`
//!   mode (each storage file is one zstd frame, `x.db3.zstd`) or `message` mode (each message's
//!   data is a zstd frame).
//! - sqlite3: tables `topics(id, name, type, serialization_format, ...)` and
//!   `messages(id, topic_id, timestamp, data)`; newer versions add `message_definitions`. The
//!   messages are read by one statement ordered by `(timestamp, id)`, on a reader thread that
//!   hands rows over in batches.
//! - MCAP (through the `mcap` crate): channels with `ros2msg` schemas (the definition) and `cdr`
//!   messages (also `ros1` messages), in log-time order. A file with a summary and chunk indexes
//!   (what rosbag2, `rosbags` and the `mcap` writers leave) is streamed chunk by chunk through
//!   the crate's indexed reader, its topics and counts taken from the summary's statistics;
//!   any other file (no summary, cut, whole-file zstd) is read into memory, its messages
//!   borrowed from it (uncompressed chunks) and sorted by log time.
//!
//! Files are opened one after another during iteration, so a missing or corrupt file is an
//! error after the messages of the files before it.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use syncscan_rosmsg::Encoding;

use crate::{BagError, Connection, Format, Payload, RawMessage};

/// Storage plugins.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Storage {
    /// sqlite3 `.db3`.
    Sqlite,
    /// `.mcap`.
    Mcap,
}

#[derive(Debug, serde::Deserialize)]
struct MetaFile {
    rosbag2_bagfile_information: Meta,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct Meta {
    storage_identifier: String,
    relative_file_paths: Vec<String>,
    duration: Nanos,
    starting_time: SinceEpoch,
    topics_with_message_count: Vec<TopicCount>,
    compression_format: String,
    compression_mode: String,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct Nanos {
    nanoseconds: i64,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct SinceEpoch {
    nanoseconds_since_epoch: i64,
}

#[derive(Debug, serde::Deserialize)]
struct TopicCount {
    topic_metadata: TopicMeta,
    #[serde(default)]
    message_count: u64,
}

#[derive(Debug, serde::Deserialize)]
struct TopicMeta {
    name: String,
    #[serde(rename = "type")]
    msgtype: String,
    #[serde(default)]
    serialization_format: String,
    #[serde(default)]
    type_description_hash: String,
}

/// An open ROS 2 bag (or bare storage file).
#[derive(Debug)]
pub struct Ros2Bag {
    format: Format,
    metadata: Option<PathBuf>,
    storage: Storage,
    files: Vec<PathBuf>,
    file_zstd: bool,
    message_zstd: bool,
    pub(crate) connections: Vec<Connection>,
    range: Option<(i64, i64)>,
}

fn encoding_of(s: &str) -> Option<Encoding> {
    match s {
        "cdr" | "" => Some(Encoding::Cdr),
        "ros1" => Some(Encoding::Ros1),
        _ => None,
    }
}

fn sqlite_err(path: &Path, e: rusqlite::Error) -> BagError {
    BagError::Sqlite {
        path: path.to_path_buf(),
        detail: e.to_string(),
    }
}

fn mcap_err(path: &Path, e: mcap::McapError) -> BagError {
    BagError::Mcap {
        path: path.to_path_buf(),
        detail: e.to_string(),
    }
}

/// The largest decompressed size accepted for one zstd-compressed file or message.
const MAX_DECOMPRESSED: u64 = 16 << 30;

fn unzstd(data: &[u8], limit: u64) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let dec = zstd::stream::read::Decoder::new(data).map_err(|e| e.to_string())?;
    dec.take(limit + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("zstd: {e}"))?;
    if out.len() as u64 > limit {
        return Err(format!("zstd: more than {limit} bytes"));
    }
    Ok(out)
}

/// A temporary copy of a decompressed sqlite3 file, removed when dropped.
struct TempFile(PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

impl Ros2Bag {
    /// Opens a bag directory through its `metadata.yaml`.
    pub fn open_dir(dir: &Path) -> Result<Ros2Bag, BagError> {
        let mpath = dir.join("metadata.yaml");
        let text = std::fs::read_to_string(&mpath).map_err(|e| BagError::io(&mpath, e))?;
        let meta: MetaFile = serde_yaml_ng::from_str(&text).map_err(|e| BagError::Metadata {
            path: mpath.clone(),
            detail: e.to_string(),
        })?;
        let m = meta.rosbag2_bagfile_information;
        let storage = match m.storage_identifier.as_str() {
            "sqlite3" => Storage::Sqlite,
            "mcap" => Storage::Mcap,
            other => {
                return Err(BagError::Metadata {
                    path: mpath,
                    detail: format!("storage_identifier {other:?} (sqlite3 or mcap are read)"),
                })
            }
        };
        let mode = m.compression_mode.to_ascii_lowercase();
        let (file_zstd, message_zstd) = match (mode.as_str(), m.compression_format.as_str()) {
            ("" | "none", _) => (false, false),
            ("file", "zstd") => (true, false),
            ("message", "zstd") => (false, true),
            (mode, fmt) => {
                return Err(BagError::Metadata {
                    path: mpath,
                    detail: format!("compression {fmt:?} in mode {mode:?} (zstd file or message compression is read)"),
                })
            }
        };
        let connections = m
            .topics_with_message_count
            .iter()
            .enumerate()
            .map(|(i, t)| Connection {
                id: i as u32,
                topic: t.topic_metadata.name.clone(),
                msgtype: t.topic_metadata.msgtype.clone(),
                encoding: encoding_of(&t.topic_metadata.serialization_format),
                md5sum: String::new(),
                type_hash: t.topic_metadata.type_description_hash.clone(),
                definition: syncscan_rosmsg::defs::full_definition(&t.topic_metadata.msgtype).unwrap_or_default(),
                count: t.message_count,
            })
            .collect();
        let start = m.starting_time.nanoseconds_since_epoch;
        let has_msgs = m.topics_with_message_count.iter().any(|t| t.message_count > 0);
        Ok(Ros2Bag {
            format: match storage {
                Storage::Sqlite => Format::Ros2Sqlite,
                Storage::Mcap => Format::Ros2Mcap,
            },
            metadata: Some(mpath),
            storage,
            files: m.relative_file_paths.iter().map(|f| dir.join(f)).collect(),
            file_zstd,
            message_zstd,
            connections,
            range: has_msgs.then_some((start, start + m.duration.nanoseconds)),
        })
    }

    /// Opens one bare storage file; its topics, counts and time range are read from it.
    pub fn open_file(path: &Path, storage: Storage) -> Result<Ros2Bag, BagError> {
        let mut bag = Ros2Bag {
            format: match storage {
                Storage::Sqlite => Format::Sqlite,
                Storage::Mcap => Format::Mcap,
            },
            metadata: None,
            storage,
            files: vec![path.to_path_buf()],
            file_zstd: false,
            message_zstd: false,
            connections: Vec::new(),
            range: None,
        };
        match storage {
            Storage::Sqlite => {
                let db = rusqlite::Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
                    .map_err(|e| sqlite_err(path, e))?;
                for t in sqlite_topics(&db, path)? {
                    bag.connections.push(t);
                }
                let mut counts = db
                    .prepare(
                        "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id",
                    )
                    .map_err(|e| sqlite_err(path, e))?;
                let rows = counts
                    .query_map([], |r| {
                        Ok((
                            r.get::<_, i64>(0)?,
                            r.get::<_, i64>(1)?,
                            r.get::<_, i64>(2)?,
                            r.get::<_, i64>(3)?,
                        ))
                    })
                    .map_err(|e| sqlite_err(path, e))?;
                for row in rows {
                    let (id, n, lo, hi) = row.map_err(|e| sqlite_err(path, e))?;
                    if let Some(c) = bag.connections.iter_mut().find(|c| c.id as i64 == id) {
                        c.count = n as u64;
                    }
                    bag.range = Some(bag.range.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
                }
            }
            Storage::Mcap => {
                // The summary's statistics give the topics, counts and time range without
                // reading a message; a file without them (or with inconsistent ones) is read.
                if let Some((conns, range)) = mcap_file_summary(path)?.1.as_ref().and_then(mcap_summary) {
                    bag.connections = conns;
                    bag.range = range;
                } else {
                    let buf = std::fs::read(path).map_err(|e| BagError::io(path, e))?;
                    let mut index = HashMap::new();
                    let list = mcap_messages(&buf, path, &mut bag.connections, &mut index, true)?;
                    bag.range = list.iter().map(|m| m.0).min().zip(list.iter().map(|m| m.0).max());
                }
            }
        }
        Ok(bag)
    }

    /// `Ros2Sqlite`, `Ros2Mcap`, `Mcap` or `Sqlite`.
    pub fn format(&self) -> Format {
        self.format
    }

    /// Start and end, ns.
    pub fn time_range(&self) -> Option<(i64, i64)> {
        self.range
    }

    /// The messages of every file, in order.
    pub(crate) fn messages(&self) -> Ros2Messages<'_> {
        Ros2Messages {
            bag: self,
            next_file: 0,
            current: None,
            path: PathBuf::new(),
            index: 0,
            done: false,
        }
    }

    /// Ok when `path` exists, else the error naming the metadata file that lists it.
    fn check_file(&self, path: &Path) -> Result<(), BagError> {
        if path.exists() {
            return Ok(());
        }
        Err(match &self.metadata {
            Some(m) => BagError::MissingFile {
                metadata: m.clone(),
                file: path.to_path_buf(),
            },
            None => BagError::io(path, std::io::Error::from(std::io::ErrorKind::NotFound)),
        })
    }

    fn open_storage(&self, path: &Path, file_no: usize) -> Result<FileIter, BagError> {
        self.check_file(path)?;
        let by_name: HashMap<(String, String), usize> = self
            .connections
            .iter()
            .enumerate()
            .map(|(i, c)| ((c.topic.clone(), syncscan_rosmsg::normalize_type(&c.msgtype)), i))
            .collect();
        let lookup = |topic: &str, ty: &str| {
            by_name
                .get(&(topic.to_string(), syncscan_rosmsg::normalize_type(ty)))
                .copied()
        };
        match self.storage {
            Storage::Mcap if !self.file_zstd => {
                if let Some(stream) = McapStream::open(path, |topic, ty, id| {
                    if self.metadata.is_some() {
                        lookup(topic, ty)
                    } else {
                        self.connections.iter().position(|b| b.id == u32::from(id))
                    }
                })? {
                    return Ok(FileIter::McapStream(Box::new(stream)));
                }
                self.read_mcap(path, lookup)
            }
            Storage::Mcap => self.read_mcap(path, lookup),
            Storage::Sqlite => {
                let (db_path, tmp) = if self.file_zstd {
                    let raw = std::fs::read(path).map_err(|e| BagError::io(path, e))?;
                    let db = unzstd(&raw, MAX_DECOMPRESSED).map_err(|detail| BagError::Decompress {
                        path: path.to_path_buf(),
                        offset: 0,
                        detail,
                    })?;
                    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
                    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let tmp =
                        std::env::temp_dir().join(format!("syncscan-rosbag-{}-{n}-{file_no}.db3", std::process::id()));
                    std::fs::write(&tmp, db).map_err(|e| BagError::io(&tmp, e))?;
                    (tmp.clone(), Some(TempFile(tmp)))
                } else {
                    (path.to_path_buf(), None)
                };
                let db = rusqlite::Connection::open_with_flags(&db_path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
                    .map_err(|e| sqlite_err(path, e))?;
                let topics = sqlite_topics(&db, path)?;
                let mut map = HashMap::new();
                for t in &topics {
                    let target = if self.metadata.is_some() {
                        lookup(&t.topic, &t.msgtype)
                    } else {
                        self.connections.iter().position(|c| c.id == t.id)
                    };
                    if let Some(ci) = target {
                        map.insert(t.id as i64, ci);
                    }
                }
                // Blobs span overflow pages: read through a memory map, not one pread() per
                // page (half the time of a lidar bag). SQLite falls back to reads where it
                // cannot map; like any mapped file, truncating it while it is read is not
                // survived, which a bag being played does not see.
                db.pragma_update(None, "mmap_size", SQLITE_MMAP)
                    .map_err(|e| sqlite_err(path, e))?;
                // The statement is prepared here so a malformed table fails before the first
                // message; the rows are then read by one thread, in timestamp order.
                db.prepare(SQLITE_MESSAGES).map_err(|e| sqlite_err(path, e))?;
                let (tx, rx) = std::sync::mpsc::sync_channel(SQLITE_BATCHES);
                let thread_path = path.to_path_buf();
                std::thread::Builder::new()
                    .name("rosbag sqlite3".into())
                    .spawn(move || {
                        // The decompressed copy lives as long as the reader needs it.
                        let _tmp = tmp;
                        sqlite_rows(&db, &thread_path, &map, &tx);
                    })
                    .map_err(|e| BagError::io(path, e))?;
                Ok(FileIter::Sqlite {
                    rows: rx,
                    batch: Vec::new().into_iter(),
                })
            }
        }
    }

    /// Reads a whole MCAP file (a zstd-compressed one, one without a summary or chunk indexes)
    /// into memory and lists its messages in log-time order.
    fn read_mcap(&self, path: &Path, lookup: impl Fn(&str, &str) -> Option<usize>) -> Result<FileIter, BagError> {
        let buf = std::fs::read(path).map_err(|e| BagError::io(path, e))?;
        let buf = if self.file_zstd {
            unzstd(&buf, MAX_DECOMPRESSED).map_err(|detail| BagError::Decompress {
                path: path.to_path_buf(),
                offset: 0,
                detail,
            })?
        } else {
            buf
        };
        let buf = Arc::new(buf);
        // Channels are listed afresh and matched to the bag's connections: by topic and
        // type for a bag directory, by channel id for a bare file (whose connections were
        // listed from this file at open).
        let mut conns = Vec::new();
        let mut index = HashMap::new();
        let mut list = mcap_messages(&buf, path, &mut conns, &mut index, self.metadata.is_none())?;
        // Channel ids of this file to the bag's connections.
        let mut map = HashMap::new();
        for (chan, ci) in &index {
            let c = &conns[*ci];
            let target = if self.metadata.is_some() {
                lookup(&c.topic, &c.msgtype)
            } else {
                self.connections.iter().position(|b| b.id == u32::from(*chan))
            };
            if let Some(t) = target {
                map.insert(*chan, t);
            }
        }
        let mut out = Vec::with_capacity(list.len());
        for (t, chan, data) in list.drain(..) {
            let Some(&conn) = map.get(&chan) else {
                return Err(BagError::Mcap {
                    path: path.to_path_buf(),
                    detail: format!("channel {chan} is on a topic metadata.yaml does not list"),
                });
            };
            let payload = match data {
                McapData::Range(s, e) => Payload::new(buf.clone(), s, e),
                McapData::Owned(v) => Payload::owned(v),
            };
            out.push((t, conn, payload));
        }
        Ok(FileIter::Mcap { list: out.into_iter() })
    }
}

/// Every message of a sqlite3 storage file in the bag's order, read by one statement.
const SQLITE_MESSAGES: &str = "SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id";

/// The most of a sqlite3 file SQLite maps into memory for reading (`PRAGMA mmap_size`).
const SQLITE_MMAP: i64 = 1 << 40;

/// Batches of rows a sqlite3 reader thread may have ready ahead of the player.
const SQLITE_BATCHES: usize = 4;

/// Payload bytes (or [`SQLITE_BATCH_ROWS`] rows) per batch a sqlite3 reader thread hands over.
const SQLITE_BATCH_BYTES: usize = 4 << 20;

/// Rows per batch at most.
const SQLITE_BATCH_ROWS: usize = 256;

/// One message row: `(connection index, timestamp, data)`.
type SqliteRow = (usize, i64, Vec<u8>);

/// The reader thread of a sqlite3 storage file: runs [`SQLITE_MESSAGES`] once and sends its
/// rows in batches until they end, an error (sent as the last item) or the receiver is gone.
/// `map`: topic id to connection index; a row with any other topic id is an error.
fn sqlite_rows(
    db: &rusqlite::Connection,
    path: &Path,
    map: &HashMap<i64, usize>,
    tx: &std::sync::mpsc::SyncSender<Result<Vec<SqliteRow>, BagError>>,
) {
    let run = || -> Result<(), BagError> {
        let mut st = db.prepare(SQLITE_MESSAGES).map_err(|e| sqlite_err(path, e))?;
        let mut rows = st.query([]).map_err(|e| sqlite_err(path, e))?;
        let mut batch = Vec::new();
        let mut bytes = 0usize;
        while let Some(r) = rows.next().map_err(|e| sqlite_err(path, e))? {
            let id: i64 = r.get(0).map_err(|e| sqlite_err(path, e))?;
            let topic_id: i64 = r.get(1).map_err(|e| sqlite_err(path, e))?;
            let t: i64 = r.get(2).map_err(|e| sqlite_err(path, e))?;
            let Some(&conn) = map.get(&topic_id) else {
                return Err(BagError::Sqlite {
                    path: path.to_path_buf(),
                    detail: format!("message {id} has topic_id {topic_id}, which no listed topic has"),
                });
            };
            let data = match r.get_ref(3).map_err(|e| sqlite_err(path, e))? {
                rusqlite::types::ValueRef::Blob(b) => b.to_vec(),
                rusqlite::types::ValueRef::Null => Vec::new(),
                other => {
                    return Err(BagError::Sqlite {
                        path: path.to_path_buf(),
                        detail: format!("message {id}: data is {:?}, not a blob", other.data_type()),
                    })
                }
            };
            bytes += data.len();
            batch.push((conn, t, data));
            if bytes >= SQLITE_BATCH_BYTES || batch.len() >= SQLITE_BATCH_ROWS {
                bytes = 0;
                if tx.send(Ok(std::mem::take(&mut batch))).is_err() {
                    return Ok(());
                }
            }
        }
        if !batch.is_empty() {
            let _ = tx.send(Ok(batch));
        }
        Ok(())
    };
    if let Err(e) = run() {
        let _ = tx.send(Err(e));
    }
}

fn sqlite_topics(db: &rusqlite::Connection, path: &Path) -> Result<Vec<Connection>, BagError> {
    let has_hash = db.prepare("SELECT type_description_hash FROM topics LIMIT 0").is_ok();
    let sql = if has_hash {
        "SELECT id, name, type, serialization_format, type_description_hash FROM topics ORDER BY id"
    } else {
        "SELECT id, name, type, serialization_format, '' FROM topics ORDER BY id"
    };
    let mut defs: HashMap<String, String> = HashMap::new();
    if let Ok(mut st) = db.prepare("SELECT topic_type, encoded_message_definition FROM message_definitions") {
        if let Ok(rows) = st.query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?))) {
            for (t, d) in rows.flatten() {
                defs.insert(t, d);
            }
        }
    }
    let mut st = db.prepare(sql).map_err(|e| sqlite_err(path, e))?;
    let rows = st
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
                r.get::<_, String>(4).unwrap_or_default(),
            ))
        })
        .map_err(|e| sqlite_err(path, e))?;
    let mut out = Vec::new();
    for r in rows {
        let (id, name, ty, fmt, hash) = r.map_err(|e| sqlite_err(path, e))?;
        let definition = defs
            .get(&ty)
            .filter(|d| !d.is_empty())
            .cloned()
            .unwrap_or_else(|| syncscan_rosmsg::defs::full_definition(&ty).unwrap_or_default());
        out.push(Connection {
            id: id as u32,
            topic: name,
            msgtype: ty,
            encoding: encoding_of(&fmt),
            md5sum: String::new(),
            type_hash: hash,
            definition,
            count: 0,
        });
    }
    Ok(out)
}

/// A connection for an MCAP channel (count 0).
fn mcap_connection(ch: &mcap::Channel<'_>) -> Connection {
    let (msgtype, definition) = match &ch.schema {
        Some(s) => (s.name.clone(), String::from_utf8_lossy(&s.data).into_owned()),
        None => (String::new(), String::new()),
    };
    Connection {
        id: u32::from(ch.id),
        topic: ch.topic.clone(),
        msgtype,
        encoding: encoding_of(&ch.message_encoding).filter(|_| !ch.message_encoding.is_empty()),
        md5sum: ch.metadata.get("md5sum").cloned().unwrap_or_default(),
        type_hash: String::new(),
        definition,
        count: 0,
    }
}

/// First and last message time, ns (`None` without messages).
type TimeRange = Option<(i64, i64)>;

/// The connections (ordered by channel id, with their message counts) and time range of an
/// MCAP file from its summary section, when it has statistics whose per-channel counts add up
/// to its message count and name only listed channels; `None` otherwise.
fn mcap_summary(summary: &mcap::Summary) -> Option<(Vec<Connection>, TimeRange)> {
    let stats = summary.stats.as_ref()?;
    let counted: u64 = stats.channel_message_counts.values().sum();
    if counted != stats.message_count
        || stats
            .channel_message_counts
            .keys()
            .any(|id| !summary.channels.contains_key(id))
    {
        return None;
    }
    let mut ids: Vec<u16> = summary.channels.keys().copied().collect();
    ids.sort_unstable();
    let conns = ids
        .iter()
        .map(|id| {
            let mut c = mcap_connection(&summary.channels[id]);
            c.count = stats.channel_message_counts.get(id).copied().unwrap_or(0);
            c
        })
        .collect();
    let range = (stats.message_count > 0).then(|| {
        (
            i64::try_from(stats.message_start_time).unwrap_or(i64::MAX),
            i64::try_from(stats.message_end_time).unwrap_or(i64::MAX),
        )
    });
    Some((conns, range))
}

enum McapData {
    Range(usize, usize),
    Owned(Vec<u8>),
}

/// Reads every message of an MCAP buffer, ordered by log time (stable): `(log_time, channel id,
/// data)`. Channels not yet in `conns` are added (`index`: channel id to connection), counting
/// messages when `count` is set.
fn mcap_messages(
    buf: &[u8],
    path: &Path,
    conns: &mut Vec<Connection>,
    index: &mut HashMap<u16, usize>,
    count: bool,
) -> Result<Vec<(i64, u16, McapData)>, BagError> {
    let base = buf.as_ptr() as usize;
    let mut out = Vec::new();
    // A corrupt chunk size would abort the process in the `mcap` crate's allocation.
    if let Err(bad) = syncscan_record::check::check_chunk_sizes(buf) {
        return Err(BagError::BadRecord {
            path: path.to_owned(),
            offset: bad.offset as u64,
            detail: bad.detail,
        });
    }
    for m in mcap::MessageStream::new(buf).map_err(|e| mcap_err(path, e))? {
        let m = m.map_err(|e| mcap_err(path, e))?;
        let ch = &m.channel;
        let ci = *index.entry(ch.id).or_insert_with(|| {
            conns.push(mcap_connection(ch));
            conns.len() - 1
        });
        if count {
            conns[ci].count += 1;
        }
        let data = match m.data {
            std::borrow::Cow::Borrowed(d) => {
                let s = d.as_ptr() as usize - base;
                McapData::Range(s, s + d.len())
            }
            std::borrow::Cow::Owned(v) => McapData::Owned(v),
        };
        out.push((m.log_time as i64, ch.id, data));
    }
    out.sort_by_key(|m| m.0);
    Ok(out)
}

/// The summary section of an MCAP file (`None`: it has none, or it does not read) and the open
/// file; only the footer and the summary are read.
fn mcap_file_summary(path: &Path) -> Result<(std::fs::File, Option<mcap::Summary>), BagError> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::Seek;
    let mut file = std::fs::File::open(path).map_err(|e| BagError::io(path, e))?;
    let len = file.metadata().map_err(|e| BagError::io(path, e))?.len();
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(MCAP_RECORD_LIMIT),
    );
    while let Some(event) = reader.next_event() {
        // A file without a readable summary (cut, corrupt) is read whole, which names what is
        // wrong with it.
        let Ok(event) = event else {
            return Ok((file, None));
        };
        match event {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file.read(reader.insert(n)).map_err(|e| BagError::io(path, e))?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = file.seek(to).map_err(|e| BagError::io(path, e))?;
                reader.notify_seeked(at);
            }
        }
    }
    Ok((file, reader.finish()))
}

/// The largest MCAP record (a chunk's compressed or decompressed content included) the
/// streaming reader accepts: a corrupt length is an error, never an allocation of it.
const MCAP_RECORD_LIMIT: usize = 1 << 31;

/// An indexed MCAP file (a summary with chunk indexes) read in log-time order one chunk at a
/// time through the `mcap` crate's [`IndexedReader`](mcap::sans_io::IndexedReader): only the
/// chunks that overlap in time are held, never the whole file.
struct McapStream {
    path: PathBuf,
    file: std::fs::File,
    reader: mcap::sans_io::IndexedReader,
    /// Channel id to connection index (channels of no listed topic: none).
    map: HashMap<u16, usize>,
    buf: Vec<u8>,
    /// The summary's message count, checked at the end (messages outside chunks are not
    /// indexed).
    expected: u64,
    yielded: u64,
}

impl McapStream {
    /// Opens `path` for streaming when it has a summary with statistics and chunk indexes
    /// (`Ok(None)`: it has not, read it whole). `conn(topic, schema name, channel id)` maps a
    /// channel to its connection.
    fn open(path: &Path, conn: impl Fn(&str, &str, u16) -> Option<usize>) -> Result<Option<McapStream>, BagError> {
        let (file, summary) = match mcap_file_summary(path)? {
            (f, Some(s)) => (f, s),
            (_, None) => return Ok(None),
        };
        let Some(stats) = summary.stats.as_ref() else {
            return Ok(None);
        };
        if summary.chunk_indexes.is_empty() && stats.message_count > 0 {
            return Ok(None);
        }
        let mut map = HashMap::new();
        for (id, ch) in &summary.channels {
            let ty = ch.schema.as_ref().map_or("", |s| s.name.as_str());
            if let Some(c) = conn(&ch.topic, ty, *id) {
                map.insert(*id, c);
            }
        }
        let options = mcap::sans_io::IndexedReaderOptions::new().with_record_length_limit(MCAP_RECORD_LIMIT);
        let reader =
            mcap::sans_io::IndexedReader::new_with_options(&summary, options).map_err(|e| mcap_err(path, e))?;
        Ok(Some(McapStream {
            path: path.to_path_buf(),
            file,
            reader,
            map,
            buf: Vec::new(),
            expected: stats.message_count,
            yielded: 0,
        }))
    }

    fn next(&mut self) -> Option<Result<(usize, i64, Payload), BagError>> {
        use mcap::sans_io::IndexedReadEvent;
        use std::io::{Seek, SeekFrom};
        loop {
            let event = match self.reader.next_event() {
                Some(Ok(e)) => e,
                Some(Err(e)) => return Some(Err(mcap_err(&self.path, e))),
                None if self.yielded != self.expected => {
                    let (yielded, expected) = (self.yielded, self.expected);
                    self.expected = yielded;
                    return Some(Err(BagError::Mcap {
                        path: self.path.clone(),
                        detail: format!("the chunk indexes hold {yielded} messages, the summary counts {expected}"),
                    }));
                }
                None => return None,
            };
            match event {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    self.buf.clear();
                    let read = self
                        .file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| (&self.file).take(length as u64).read_to_end(&mut self.buf));
                    match read {
                        Ok(n) if n == length => {}
                        Ok(_) => {
                            return Some(Err(BagError::Truncated {
                                path: self.path.clone(),
                                offset,
                                what: "an MCAP chunk",
                            }))
                        }
                        Err(e) => return Some(Err(BagError::io(&self.path, e))),
                    }
                    if let Err(e) = self.reader.insert_chunk_record_data(offset, &self.buf) {
                        return Some(Err(BagError::BadRecord {
                            path: self.path.clone(),
                            offset,
                            detail: format!("MCAP chunk: {e}"),
                        }));
                    }
                }
                IndexedReadEvent::Message { header, data } => {
                    self.yielded += 1;
                    let Some(&conn) = self.map.get(&header.channel_id) else {
                        return Some(Err(BagError::Mcap {
                            path: self.path.clone(),
                            detail: format!("channel {} is on a topic the bag does not list", header.channel_id),
                        }));
                    };
                    let t = i64::try_from(header.log_time).unwrap_or(i64::MAX);
                    return Some(Ok((conn, t, Payload::owned(data.to_vec()))));
                }
            }
        }
    }
}

enum FileIter {
    /// Batches from a [`sqlite_rows`] thread; it stops when this is dropped.
    Sqlite {
        rows: std::sync::mpsc::Receiver<Result<Vec<SqliteRow>, BagError>>,
        batch: std::vec::IntoIter<SqliteRow>,
    },
    Mcap {
        list: std::vec::IntoIter<(i64, usize, Payload)>,
    },
    /// An indexed MCAP file read chunk by chunk.
    McapStream(Box<McapStream>),
}

/// The message iterator of a [`Ros2Bag`].
pub(crate) struct Ros2Messages<'b> {
    bag: &'b Ros2Bag,
    next_file: usize,
    current: Option<FileIter>,
    /// The file being read.
    path: PathBuf,
    index: u64,
    done: bool,
}

impl Ros2Messages<'_> {
    fn next_in_file(&mut self) -> Option<Result<(usize, i64, Payload), BagError>> {
        match self.current.as_mut()? {
            FileIter::Mcap { list } => list.next().map(|(t, c, p)| Ok((c, t, p))),
            FileIter::McapStream(m) => m.next(),
            FileIter::Sqlite { rows, batch } => loop {
                if let Some((conn, t, data)) = batch.next() {
                    return Some(Ok((conn, t, Payload::owned(data))));
                }
                // The reader ends its batches with an error, or by dropping its sender.
                match rows.recv().ok()? {
                    Ok(b) => *batch = b.into_iter(),
                    Err(e) => return Some(Err(e)),
                }
            },
        }
    }
}

impl Iterator for Ros2Messages<'_> {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            match self.next_in_file() {
                Some(Ok((conn, t, data))) => {
                    let index = self.index;
                    self.index += 1;
                    let data = if self.bag.message_zstd {
                        match unzstd(data.bytes(), MAX_DECOMPRESSED) {
                            Ok(v) => Payload::owned(v),
                            Err(detail) => {
                                self.done = true;
                                return Some(Err(BagError::Message {
                                    path: self.path.clone(),
                                    index,
                                    topic: self.bag.connections[conn].topic.clone(),
                                    detail,
                                }));
                            }
                        }
                    } else {
                        data
                    };
                    return Some(Ok(RawMessage {
                        conn,
                        log_time: t,
                        index,
                        data,
                    }));
                }
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(e));
                }
                None => {
                    self.current = None;
                    let Some(path) = self.bag.files.get(self.next_file).cloned() else {
                        self.done = true;
                        return None;
                    };
                    let n = self.next_file;
                    self.next_file += 1;
                    match self.bag.open_storage(&path, n) {
                        Ok(f) => {
                            self.current = Some(f);
                            self.path = path;
                        }
                        Err(e) => {
                            self.done = true;
                            return Some(Err(e));
                        }
                    }
                }
            }
        }
    }
}
