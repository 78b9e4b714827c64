//! ROS 1 bag format 2.0.
//!
//! The file is `#ROSBAG V2.0\n` and then records: `u32` header length, header fields (each a
//! `u32` length and `name=value`, `op` naming the record kind), `u32` data length, data. The bag
//! header record (`op` 3) gives the position of the index: the connection records (7) and one
//! chunk info record (6) per chunk (its position, time range and per-connection counts). Chunks
//! (5) hold connection and message data records (2), compressed with `none`, `bz2` or `lz4`
//! (roslz4: the LZ4 frame format); each is followed by index data records (4).
//!
//! With a valid index, [`Ros1Bag`] reads the connections and chunk infos from it and merges
//! chunks by time, so messages come in record-time order even when chunks overlap. Without one
//! (an unindexed or torn bag) it walks the records from the start, keeping every complete chunk,
//! and reports the first bad record, by offset, after the messages before it.

use std::collections::{BinaryHeap, HashMap};
use std::fs::File;
use std::io::Read;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::{BagError, Connection, Payload, RawMessage};
use syncscan_rosmsg::Encoding;

/// The magic line at the start of every ROS 1 bag v2.0.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

const OP_MSG_DATA: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;

/// Record headers larger than this are refused (real ones are well below 1 MiB; connection
/// records carry the message definition).
const MAX_HEADER: usize = 16 << 20;

/// The header fields of one record.
#[derive(Debug, Default)]
pub struct Fields<'a> {
    items: Vec<(&'a [u8], &'a [u8])>,
}

impl<'a> Fields<'a> {
    /// Parses `name=value` fields; `None` when a field length runs past the end or a field has
    /// no `=`.
    pub fn parse(mut b: &'a [u8]) -> Option<Fields<'a>> {
        let mut items = Vec::new();
        while !b.is_empty() {
            if b.len() < 4 {
                return None;
            }
            let n = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize;
            let f = b.get(4..4usize.checked_add(n)?)?;
            let eq = f.iter().position(|&c| c == b'=')?;
            items.push((&f[..eq], &f[eq + 1..]));
            b = &b[4 + n..];
        }
        Some(Fields { items })
    }

    /// The value of field `name`.
    pub fn get(&self, name: &str) -> Option<&'a [u8]> {
        self.items.iter().find(|(k, _)| *k == name.as_bytes()).map(|(_, v)| *v)
    }

    /// Field `name` as a little-endian `u32`.
    pub fn u32(&self, name: &str) -> Option<u32> {
        let v = self.get(name)?;
        Some(u32::from_le_bytes(v.try_into().ok()?))
    }

    /// Field `name` as a little-endian `u64`.
    pub fn u64(&self, name: &str) -> Option<u64> {
        let v = self.get(name)?;
        Some(u64::from_le_bytes(v.try_into().ok()?))
    }

    /// Field `name` as a ROS time (`u32` seconds, `u32` nanoseconds) in nanoseconds.
    pub fn time(&self, name: &str) -> Option<i64> {
        let v = self.get(name)?;
        if v.len() != 8 {
            return None;
        }
        let s = u32::from_le_bytes([v[0], v[1], v[2], v[3]]) as i64;
        let ns = u32::from_le_bytes([v[4], v[5], v[6], v[7]]) as i64;
        Some(s * 1_000_000_000 + ns)
    }

    /// Field `name` as UTF-8 text (lossy).
    pub fn string(&self, name: &str) -> Option<String> {
        self.get(name).map(|v| String::from_utf8_lossy(v).into_owned())
    }

    /// The `op` field.
    pub fn op(&self) -> Option<u8> {
        match self.get("op")? {
            [op] => Some(*op),
            _ => None,
        }
    }
}

/// One record inside a byte buffer (a decompressed chunk, or a fuzzer's input).
#[derive(Debug)]
pub struct Record<'a> {
    /// Offset of the record in the buffer.
    pub offset: usize,
    /// Its header fields.
    pub fields: Fields<'a>,
    /// Offset of its data in the buffer.
    pub data_offset: usize,
    /// Its data.
    pub data: &'a [u8],
}

/// Why a record in a buffer could not be parsed: the offset and what was wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordError {
    /// Offset of the bad record.
    pub offset: usize,
    /// What is wrong.
    pub detail: String,
}

/// Parses the records of `buf` one after another (the content of a chunk); stops at the first
/// bad one with its offset. Never panics.
pub fn parse_records(buf: &[u8]) -> impl Iterator<Item = Result<Record<'_>, RecordError>> + '_ {
    let mut pos = 0usize;
    let mut failed = false;
    std::iter::from_fn(move || {
        if failed || pos >= buf.len() {
            return None;
        }
        let at = pos;
        let r = (|| {
            let rd =
                |p: usize| -> Option<u32> { Some(u32::from_le_bytes(buf.get(p..p.checked_add(4)?)?.try_into().ok()?)) };
            let hlen = rd(at).ok_or("record header length cut off")? as usize;
            let hstart = at + 4;
            let hend = hstart
                .checked_add(hlen)
                .filter(|&e| e <= buf.len())
                .ok_or("record header runs past the end")?;
            let fields = Fields::parse(&buf[hstart..hend]).ok_or("malformed header fields")?;
            let dlen = rd(hend).ok_or("record data length cut off")? as usize;
            let dstart = hend + 4;
            let dend = dstart
                .checked_add(dlen)
                .filter(|&e| e <= buf.len())
                .ok_or("record data runs past the end")?;
            Ok::<_, &str>((
                Record {
                    offset: at,
                    fields,
                    data_offset: dstart,
                    data: &buf[dstart..dend],
                },
                dend,
            ))
        })();
        match r {
            Ok((rec, next)) => {
                pos = next;
                Some(Ok(rec))
            }
            Err(detail) => {
                failed = true;
                Some(Err(RecordError {
                    offset: at,
                    detail: detail.to_string(),
                }))
            }
        }
    })
}

/// A chunk of the bag: where it is and what the index says about it.
#[derive(Clone, Debug)]
struct ChunkRef {
    /// Offset of the chunk record in the file.
    pos: u64,
    /// Earliest message time, ns (from the chunk info; 0 when unindexed).
    start: i64,
    /// Messages per connection id (from the chunk info; empty when unindexed).
    counts: Vec<(u32, u32)>,
    /// Latest message time, ns.
    end: i64,
}

/// An open ROS 1 bag.
#[derive(Debug)]
pub struct Ros1Bag {
    path: PathBuf,
    file: Arc<File>,
    len: u64,
    /// Connections, in the order found; `conn_index` maps the bag's ids to them.
    pub(crate) connections: Vec<Connection>,
    conn_index: HashMap<u32, usize>,
    chunks: Vec<ChunkRef>,
    /// Whether the index was read (otherwise the chunks come from a scan).
    indexed: bool,
    /// The first bad record of a scan, returned after the messages.
    scan_error: Option<BagError>,
}

fn read_at(file: &File, path: &Path, pos: u64, n: usize, what: &'static str, len: u64) -> Result<Vec<u8>, BagError> {
    if pos.checked_add(n as u64).is_none_or(|e| e > len) {
        return Err(BagError::Truncated {
            path: path.to_path_buf(),
            offset: pos,
            what,
        });
    }
    let mut buf = Vec::new();
    read_at_into(file, path, pos, n, what, len, &mut buf)?;
    Ok(buf)
}

/// [`read_at`] into `buf` (replacing its content; its allocation is reused).
fn read_at_into(
    file: &File,
    path: &Path,
    pos: u64,
    n: usize,
    what: &'static str,
    len: u64,
    buf: &mut Vec<u8>,
) -> Result<(), BagError> {
    if pos.checked_add(n as u64).is_none_or(|e| e > len) {
        return Err(BagError::Truncated {
            path: path.to_path_buf(),
            offset: pos,
            what,
        });
    }
    buf.clear();
    buf.resize(n, 0);
    file.read_exact_at(buf, pos).map_err(|e| BagError::io(path, e))
}

/// A top-level record of the file: header fields (owned bytes) and where its data is.
struct FileRecord {
    header: Vec<u8>,
    data_pos: u64,
    data_len: u32,
    /// Offset of the next record.
    next: u64,
}

impl Ros1Bag {
    fn record_at(&self, pos: u64) -> Result<FileRecord, BagError> {
        let bad = |detail: String| BagError::BadRecord {
            path: self.path.clone(),
            offset: pos,
            detail,
        };
        // Errors name the record's offset, not the field's.
        let at = |e: BagError| match e {
            BagError::Truncated { path, what, .. } => BagError::Truncated {
                path,
                offset: pos,
                what,
            },
            e => e,
        };
        let hl = read_at(&self.file, &self.path, pos, 4, "record header length", self.len).map_err(at)?;
        let hlen = u32::from_le_bytes([hl[0], hl[1], hl[2], hl[3]]) as usize;
        if hlen > MAX_HEADER {
            return Err(bad(format!("record header of {hlen} bytes")));
        }
        let header = read_at(&self.file, &self.path, pos + 4, hlen, "record header", self.len).map_err(at)?;
        let dpos = pos + 4 + hlen as u64;
        let dl = read_at(&self.file, &self.path, dpos, 4, "record data length", self.len).map_err(at)?;
        let data_len = u32::from_le_bytes([dl[0], dl[1], dl[2], dl[3]]);
        let next = dpos + 4 + data_len as u64;
        if next > self.len {
            return Err(BagError::Truncated {
                path: self.path.clone(),
                offset: pos,
                what: "record data",
            });
        }
        Ok(FileRecord {
            header,
            data_pos: dpos + 4,
            data_len,
            next,
        })
    }

    /// Opens `path`: checks the magic and the bag header, then reads the index (or scans).
    pub fn open(path: &Path) -> Result<Ros1Bag, BagError> {
        let file = File::open(path).map_err(|e| BagError::io(path, e))?;
        let len = file.metadata().map_err(|e| BagError::io(path, e))?.len();
        let mut bag = Ros1Bag {
            path: path.to_path_buf(),
            file: Arc::new(file),
            len,
            connections: Vec::new(),
            conn_index: HashMap::new(),
            chunks: Vec::new(),
            indexed: false,
            scan_error: None,
        };
        let magic = read_at(&bag.file, path, 0, MAGIC.len(), "magic", len)?;
        if magic != MAGIC {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
                detail: "no `#ROSBAG V2.0` line".into(),
            });
        }
        let hpos = MAGIC.len() as u64;
        let rec = bag.record_at(hpos)?;
        let f = Fields::parse(&rec.header).ok_or_else(|| bag.bad(hpos, "malformed bag header fields"))?;
        if f.op() != Some(OP_BAG_HEADER) {
            return Err(bag.bad(hpos, "the first record is not the bag header"));
        }
        let index_pos = f
            .u64("index_pos")
            .ok_or_else(|| bag.bad(hpos, "bag header without index_pos"))?;
        let chunk_count = f.u32("chunk_count").unwrap_or(0);
        if index_pos > 0 && index_pos < len && bag.read_index(index_pos, chunk_count).is_ok() {
            bag.indexed = true;
        } else {
            bag.connections.clear();
            bag.conn_index.clear();
            bag.chunks.clear();
            bag.scan(rec.next);
        }
        Ok(bag)
    }

    fn bad(&self, offset: u64, detail: &str) -> BagError {
        BagError::BadRecord {
            path: self.path.clone(),
            offset,
            detail: detail.to_string(),
        }
    }

    fn add_connection(
        &mut self,
        id: u32,
        topic_field: Option<String>,
        data: &[u8],
        offset: u64,
    ) -> Result<(), BagError> {
        if self.conn_index.contains_key(&id) {
            return Ok(());
        }
        let c = Fields::parse(data).ok_or_else(|| self.bad(offset, "malformed connection header"))?;
        let topic = c
            .string("topic")
            .or(topic_field)
            .ok_or_else(|| self.bad(offset, "connection without topic"))?;
        let msgtype = c
            .string("type")
            .ok_or_else(|| self.bad(offset, "connection without type"))?;
        self.conn_index.insert(id, self.connections.len());
        self.connections.push(Connection {
            id,
            topic,
            msgtype,
            encoding: Some(Encoding::Ros1),
            md5sum: c.string("md5sum").unwrap_or_default(),
            type_hash: String::new(),
            definition: c.string("message_definition").unwrap_or_default(),
            count: 0,
        });
        Ok(())
    }

    fn read_index(&mut self, index_pos: u64, chunk_count: u32) -> Result<(), BagError> {
        let mut pos = index_pos;
        while pos < self.len {
            let rec = self.record_at(pos)?;
            let f = Fields::parse(&rec.header).ok_or_else(|| self.bad(pos, "malformed header fields"))?;
            match f.op() {
                Some(OP_CONNECTION) => {
                    let id = f.u32("conn").ok_or_else(|| self.bad(pos, "connection without conn"))?;
                    let data = read_at(
                        &self.file,
                        &self.path,
                        rec.data_pos,
                        rec.data_len as usize,
                        "connection",
                        self.len,
                    )?;
                    self.add_connection(id, f.string("topic"), &data, pos)?;
                }
                Some(OP_CHUNK_INFO) => {
                    let chunk_pos = f
                        .u64("chunk_pos")
                        .ok_or_else(|| self.bad(pos, "chunk info without chunk_pos"))?;
                    let start = f
                        .time("start_time")
                        .ok_or_else(|| self.bad(pos, "chunk info without start_time"))?;
                    let end = f
                        .time("end_time")
                        .ok_or_else(|| self.bad(pos, "chunk info without end_time"))?;
                    let n = f.u32("count").unwrap_or(0) as usize;
                    if n.saturating_mul(8) > rec.data_len as usize {
                        return Err(self.bad(pos, "chunk info count past its data"));
                    }
                    let data = read_at(&self.file, &self.path, rec.data_pos, n * 8, "chunk info", self.len)?;
                    let counts = data
                        .chunks_exact(8)
                        .map(|c| {
                            (
                                u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                                u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
                            )
                        })
                        .collect();
                    self.chunks.push(ChunkRef {
                        pos: chunk_pos,
                        start,
                        end,
                        counts,
                    });
                }
                _ => {}
            }
            pos = rec.next;
        }
        if self.chunks.len() != chunk_count as usize {
            return Err(self.bad(index_pos, "the index lists fewer chunks than the bag header"));
        }
        for ch in &self.chunks {
            for &(id, n) in &ch.counts {
                if let Some(&i) = self.conn_index.get(&id) {
                    self.connections[i].count += n as u64;
                }
            }
        }
        self.chunks.sort_by_key(|c| (c.start, c.pos));
        Ok(())
    }

    /// Walks the top-level records from `pos`: keeps every complete chunk, reads connection
    /// records (also those inside chunks) and counts messages; stops at the first bad record.
    fn scan(&mut self, mut pos: u64) {
        while pos < self.len {
            let rec = match self.record_at(pos) {
                Ok(r) => r,
                Err(e) => {
                    self.scan_error = Some(e);
                    return;
                }
            };
            let Some(f) = Fields::parse(&rec.header) else {
                self.scan_error = Some(self.bad(pos, "malformed header fields"));
                return;
            };
            match f.op() {
                Some(OP_CHUNK) => match self.load_chunk(pos) {
                    Ok((start, end, counts)) => self.chunks.push(ChunkRef {
                        pos,
                        start,
                        end,
                        counts,
                    }),
                    Err(e) => {
                        self.scan_error = Some(e);
                        return;
                    }
                },
                Some(OP_CONNECTION) => {
                    let r = (|| {
                        let id = f.u32("conn").ok_or_else(|| self.bad(pos, "connection without conn"))?;
                        let data = read_at(
                            &self.file,
                            &self.path,
                            rec.data_pos,
                            rec.data_len as usize,
                            "connection",
                            self.len,
                        )?;
                        self.add_connection(id, f.string("topic"), &data, pos)
                    })();
                    if let Err(e) = r {
                        self.scan_error = Some(e);
                        return;
                    }
                }
                _ => {}
            }
            pos = rec.next;
        }
    }

    /// Loads the chunk at `pos` during a scan: registers its connections and returns its time
    /// range and counts.
    #[allow(clippy::type_complexity)]
    fn load_chunk(&mut self, pos: u64) -> Result<(i64, i64, Vec<(u32, u32)>), BagError> {
        let (buf, _) = self.chunk_bytes(pos)?;
        let mut start = i64::MAX;
        let mut end = i64::MIN;
        let mut counts: HashMap<u32, u32> = HashMap::new();
        for r in parse_records(&buf) {
            let r = r.map_err(|e| self.in_chunk(pos, e))?;
            match r.fields.op() {
                Some(OP_CONNECTION) => {
                    let id = r
                        .fields
                        .u32("conn")
                        .ok_or_else(|| self.bad(pos, "connection without conn in chunk"))?;
                    let topic = r.fields.string("topic");
                    let data = r.data.to_vec();
                    self.add_connection(id, topic, &data, pos)?;
                }
                Some(OP_MSG_DATA) => {
                    let id = r
                        .fields
                        .u32("conn")
                        .ok_or_else(|| self.bad(pos, "message without conn"))?;
                    let t = r
                        .fields
                        .time("time")
                        .ok_or_else(|| self.bad(pos, "message without time"))?;
                    start = start.min(t);
                    end = end.max(t);
                    *counts.entry(id).or_default() += 1;
                    if let Some(&i) = self.conn_index.get(&id) {
                        self.connections[i].count += 1;
                    }
                }
                _ => {}
            }
        }
        Ok((start, end, counts.into_iter().collect()))
    }

    fn in_chunk(&self, chunk_pos: u64, e: RecordError) -> BagError {
        BagError::BadRecord {
            path: self.path.clone(),
            offset: chunk_pos,
            detail: format!("chunk content at byte {}: {}", e.offset, e.detail),
        }
    }

    /// Reads and decompresses the chunk record at `pos`.
    fn chunk_bytes(&self, pos: u64) -> Result<(Arc<Vec<u8>>, u64), BagError> {
        let mut out = Vec::new();
        let next = self.chunk_bytes_into(pos, &mut out, &mut Vec::new())?;
        Ok((Arc::new(out), next))
    }

    /// The decompressed content of the chunk at `pos` into `out` (`scratch` holds the compressed
    /// bytes; both allocations are reused); returns the offset of the next record.
    fn chunk_bytes_into(&self, pos: u64, out: &mut Vec<u8>, scratch: &mut Vec<u8>) -> Result<u64, BagError> {
        let rec = self.record_at(pos)?;
        let f = Fields::parse(&rec.header).ok_or_else(|| self.bad(pos, "malformed chunk header"))?;
        if f.op() != Some(OP_CHUNK) {
            return Err(self.bad(pos, "the index points at a record that is not a chunk"));
        }
        let compression = f
            .string("compression")
            .ok_or_else(|| self.bad(pos, "chunk without compression"))?;
        let size = f.u32("size").ok_or_else(|| self.bad(pos, "chunk without size"))? as usize;
        // An uncompressed chunk is read straight into `out`.
        let raw = if compression == "none" {
            &mut *out
        } else {
            &mut *scratch
        };
        read_at_into(
            &self.file,
            &self.path,
            rec.data_pos,
            rec.data_len as usize,
            "chunk data",
            self.len,
            raw,
        )?;
        let r = if compression == "none" {
            if out.len() == size {
                Ok(())
            } else {
                Err(ChunkError::Bad(format!(
                    "none: {} bytes stored, the chunk header says {size}",
                    out.len()
                )))
            }
        } else {
            decompress_chunk_into(&compression, scratch, size, out)
        };
        r.map_err(|e| match e {
            ChunkError::Unknown => BagError::UnknownCompression {
                path: self.path.clone(),
                offset: pos,
                compression: compression.clone(),
            },
            ChunkError::Bad(detail) => BagError::Decompress {
                path: self.path.clone(),
                offset: pos,
                detail,
            },
        })?;
        Ok(rec.next)
    }

    /// The bag's time range from the index (or the scan), ns; `None` without messages.
    pub fn time_range(&self) -> Option<(i64, i64)> {
        let s = self.chunks.iter().filter(|c| c.start <= c.end).map(|c| c.start).min()?;
        let e = self.chunks.iter().filter(|c| c.start <= c.end).map(|c| c.end).max()?;
        Some((s, e))
    }

    /// Whether the bag's index was used (false: the records were scanned).
    pub fn indexed(&self) -> bool {
        self.indexed
    }

    /// The messages in record-time order.
    pub(crate) fn messages(&self) -> Ros1Messages<'_> {
        Ros1Messages {
            bag: self,
            next_chunk: 0,
            heap: BinaryHeap::new(),
            error: None,
            done: false,
            conn_index: self.conn_index.clone(),
            index: 0,
            pool: Vec::new(),
            scratch: Vec::new(),
        }
    }
}

/// Why a chunk could not be decompressed.
#[derive(Debug)]
pub enum ChunkError {
    /// Not `none`, `bz2` or `lz4`.
    Unknown,
    /// The compressed data is bad or its size is not the announced one.
    Bad(String),
}

/// Decompresses chunk data compressed with `compression` to its announced `size`.
pub fn decompress_chunk(compression: &str, raw: &[u8], size: usize) -> Result<Vec<u8>, ChunkError> {
    let mut out = Vec::new();
    decompress_chunk_into(compression, raw, size, &mut out)?;
    Ok(out)
}

/// [`decompress_chunk`] into `out` (replacing its content; its allocation is reused).
pub fn decompress_chunk_into(compression: &str, raw: &[u8], size: usize, out: &mut Vec<u8>) -> Result<(), ChunkError> {
    let limit = size as u64 + 1;
    out.clear();
    // Capacity is bounded so a lying size cannot allocate much up front.
    out.reserve(size.min(raw.len().saturating_mul(8)).min(256 << 20));
    let r = match compression {
        "none" => {
            out.extend_from_slice(raw);
            Ok(raw.len())
        }
        "bz2" => bzip2::read::BzDecoder::new(raw).take(limit).read_to_end(out),
        "lz4" => lz4_flex::frame::FrameDecoder::new(raw).take(limit).read_to_end(out),
        _ => return Err(ChunkError::Unknown),
    };
    r.map_err(|e| ChunkError::Bad(format!("{compression}: {e}")))?;
    if out.len() != size {
        return Err(ChunkError::Bad(format!(
            "{compression}: {} bytes decompressed, the chunk header says {size}",
            out.len()
        )));
    }
    Ok(())
}

/// A message waiting in the merge: ordered by time, then by chunk, then by position.
#[derive(Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Pending {
    key: std::cmp::Reverse<(i64, usize, usize)>,
    conn: usize,
    start: usize,
    end: usize,
    chunk: ArcBytes,
}

#[derive(Debug)]
struct ArcBytes(Arc<Vec<u8>>);

impl PartialEq for ArcBytes {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}
impl Eq for ArcBytes {}
impl PartialOrd for ArcBytes {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for ArcBytes {
    fn cmp(&self, _: &Self) -> std::cmp::Ordering {
        std::cmp::Ordering::Equal
    }
}

/// The message iterator of a [`Ros1Bag`].
pub(crate) struct Ros1Messages<'b> {
    bag: &'b Ros1Bag,
    next_chunk: usize,
    heap: BinaryHeap<Pending>,
    error: Option<BagError>,
    done: bool,
    conn_index: HashMap<u32, usize>,
    index: u64,
    /// Chunk buffers handed out before: one no message refers to any more is reused (a fresh
    /// buffer per chunk costs its page faults again).
    pool: Vec<Arc<Vec<u8>>>,
    /// The compressed bytes of the chunk being loaded.
    scratch: Vec<u8>,
}

/// Chunk buffers a [`Ros1Messages`] keeps for reuse.
const CHUNK_POOL: usize = 4;

impl Ros1Messages<'_> {
    fn load(&mut self, ci: usize) -> Result<(), BagError> {
        let bag = self.bag;
        let pos = bag.chunks[ci].pos;
        let mut out = match self.pool.iter().position(|b| Arc::strong_count(b) == 1) {
            Some(i) => Arc::try_unwrap(self.pool.swap_remove(i)).unwrap_or_default(),
            None => Vec::new(),
        };
        bag.chunk_bytes_into(pos, &mut out, &mut self.scratch)?;
        let buf = Arc::new(out);
        if self.pool.len() >= CHUNK_POOL {
            self.pool.remove(0);
        }
        self.pool.push(buf.clone());
        for r in parse_records(&buf) {
            let r = r.map_err(|e| bag.in_chunk(pos, e))?;
            if r.fields.op() != Some(OP_MSG_DATA) {
                continue;
            }
            let id = r
                .fields
                .u32("conn")
                .ok_or_else(|| bag.bad(pos, "message without conn"))?;
            let t = r
                .fields
                .time("time")
                .ok_or_else(|| bag.bad(pos, "message without time"))?;
            let Some(&conn) = self.conn_index.get(&id) else {
                return Err(bag.bad(
                    pos,
                    &format!("message of connection {id}, which no connection record defines"),
                ));
            };
            self.heap.push(Pending {
                key: std::cmp::Reverse((t, ci, r.offset)),
                conn,
                start: r.data_offset,
                end: r.data_offset + r.data.len(),
                chunk: ArcBytes(buf.clone()),
            });
        }
        Ok(())
    }
}

impl Iterator for Ros1Messages<'_> {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            let chunks = &self.bag.chunks;
            let need_load = self.error.is_none()
                && self.next_chunk < chunks.len()
                && match self.heap.peek() {
                    None => true,
                    // Indexed: load every chunk that may hold an earlier message. Scanned: chunk
                    // ranges are known too (computed by the scan).
                    Some(p) => chunks[self.next_chunk].start <= p.key.0 .0,
                };
            if need_load {
                let ci = self.next_chunk;
                self.next_chunk += 1;
                if let Err(e) = self.load(ci) {
                    self.error = Some(e);
                }
                continue;
            }
            if let Some(p) = self.heap.pop() {
                let i = self.index;
                self.index += 1;
                return Some(Ok(RawMessage {
                    conn: p.conn,
                    log_time: p.key.0 .0,
                    index: i,
                    data: Payload::new(p.chunk.0, p.start, p.end),
                }));
            }
            self.done = true;
            if let Some(e) = self.error.take() {
                return Some(Err(e));
            }
            if let Some(e) = &self.bag.scan_error {
                return Some(Err(e.clone()));
            }
            return None;
        }
    }
}
