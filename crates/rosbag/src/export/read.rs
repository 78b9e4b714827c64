//! Reading a recording for [`export`](super::export): its records in file order, every chunk
//! decompressed once, on a reader thread that runs ahead of the converter.
//!
//! The file is streamed through the `mcap` crate's sans-io
//! [`LinearReader`](mcap::sans_io::LinearReader) (top-level structure, magic, record lengths
//! against [`RECORD_LIMIT`]), which hands over whole chunk records; this module decompresses each
//! chunk into one buffer (a size no real compressor reaches is refused before anything is
//! allocated, as `syncscan_record::check` does), checks its CRC and sends it on. Buffers come back
//! to the reader for the next chunks, so steady state allocates nothing.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, SyncSender};

use mcap::records::{op, Record};

use super::ExportError;

/// The largest record accepted: a top-level record (a chunk with its compressed content) or a
/// record inside a chunk. A syncscan entry is one Multi-Buffer slot, far below it.
pub(super) const RECORD_LIMIT: usize = 256 << 20;
/// A chunk may always claim this many uncompressed bytes ...
const ALWAYS_PLAUSIBLE: u64 = 256 << 20;
/// ... and beyond that at most this many times its compressed size (the recorder's data reaches
/// 5 to 20).
const MAX_RATIO: u64 = 1024;
/// Most bytes asked of the file per read (a request for more is served in several reads, so a
/// corrupt length never allocates more than the file holds).
const READ_SIZE: usize = 4 << 20;
/// Blocks decompressed ahead of the converter.
const AHEAD: usize = 3;

/// A run of records in chunk layout (opcode u8, length u64 LE, body), in file order: a
/// decompressed chunk's content, or one top-level record.
pub(super) struct Block {
    pub(super) records: Vec<u8>,
    /// Which top-level record it is (1-based), for errors.
    pub(super) index: u64,
}

/// A record in a [`Block`] that export reads.
pub(super) enum Item<'a> {
    /// A channel.
    Channel(mcap::records::Channel),
    /// A message: channel id, log time, payload.
    Message {
        channel: u16,
        log_time: u64,
        data: &'a [u8],
    },
    /// A metadata record.
    Metadata(mcap::records::Metadata),
}

/// The records of a block export reads (others are skipped), or what is wrong with one.
pub(super) fn items<'a>(path: &'a Path, block: &'a Block) -> impl Iterator<Item = Result<Item<'a>, ExportError>> + 'a {
    let buf = block.records.as_slice();
    let mut at = 0usize;
    let mut failed = false;
    std::iter::from_fn(move || loop {
        if failed || at >= buf.len() {
            return None;
        }
        let bad = |detail: String| {
            Some(Err(ExportError::Mcap {
                path: path.to_path_buf(),
                detail: format!("record {}: {detail}", block.index),
            }))
        };
        let Some(head) = buf.get(at..at + 9) else {
            failed = true;
            return bad(format!(
                "{} bytes left at the end of the chunk, less than a record header",
                buf.len() - at
            ));
        };
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
        let body_at = at + 9;
        let Some(body) = usize::try_from(len)
            .ok()
            .and_then(|l| body_at.checked_add(l))
            .and_then(|end| buf.get(body_at..end))
        else {
            failed = true;
            return bad(format!(
                "a record (opcode {opcode:#04x}) of {len} bytes runs past the end of its chunk ({} bytes left)",
                buf.len() - body_at
            ));
        };
        at = body_at + body.len();
        let parsed = match opcode {
            op::MESSAGE => {
                // channel id u16, sequence u32, log time u64, publish time u64, data.
                if body.len() < 22 {
                    failed = true;
                    return bad(format!(
                        "a message record of {} bytes, shorter than its 22-byte header",
                        body.len()
                    ));
                }
                let channel = u16::from_le_bytes([body[0], body[1]]);
                let log_time = u64::from_le_bytes(body[6..14].try_into().unwrap_or_default());
                return Some(Ok(Item::Message {
                    channel,
                    log_time,
                    data: &body[22..],
                }));
            }
            op::CHANNEL | op::METADATA => mcap::parse_record(opcode, body),
            _ => continue,
        };
        return match parsed {
            Ok(Record::Channel(c)) => Some(Ok(Item::Channel(c))),
            Ok(Record::Metadata(m)) => Some(Ok(Item::Metadata(m))),
            Ok(_) => continue,
            Err(e) => {
                failed = true;
                bad(e.to_string())
            }
        };
    })
}

/// The blocks of one file, read and decompressed on a thread; buffers given back through
/// [`Blocks::recycle`] are reused.
pub(super) struct Blocks {
    rx: Option<Receiver<Result<Block, ExportError>>>,
    back: SyncSender<Vec<u8>>,
    thread: Option<std::thread::JoinHandle<()>>,
    path: PathBuf,
}

impl Blocks {
    /// Starts reading `path`.
    pub(super) fn open(path: &Path) -> Result<Blocks, ExportError> {
        let file = std::fs::File::open(path).map_err(|e| super::io_err(path, e))?;
        let (tx, rx) = mpsc::sync_channel(AHEAD);
        let (back, spare) = mpsc::sync_channel(AHEAD + 2);
        let p = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("export read".into())
            .spawn(move || read_blocks(&p, file, &tx, &spare))
            .map_err(|e| super::io_err(path, e))?;
        Ok(Blocks {
            rx: Some(rx),
            back,
            thread: Some(thread),
            path: path.to_path_buf(),
        })
    }

    /// The next block (`None` at the end of the file).
    pub(super) fn next_block(&mut self) -> Option<Result<Block, ExportError>> {
        match self.rx.as_ref()?.recv() {
            Ok(b) => Some(b),
            Err(_) => {
                // The reader ended without an error: at the end of the file, or it panicked.
                self.rx = None;
                let panicked = self.thread.take().is_some_and(|t| t.join().is_err());
                panicked.then(|| {
                    Err(ExportError::Mcap {
                        path: self.path.clone(),
                        detail: "the MCAP reader failed on a malformed file".into(),
                    })
                })
            }
        }
    }

    /// Gives a block's buffer back for a later chunk.
    pub(super) fn recycle(&self, block: Block) {
        let _ = self.back.try_send(block.records);
    }
}

impl Drop for Blocks {
    fn drop(&mut self) {
        // Closing the channel stops the reader at its next send.
        self.rx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The reader thread: every top-level record of `file` in order; chunks decompressed.
fn read_blocks(
    path: &Path,
    mut file: std::fs::File,
    tx: &SyncSender<Result<Block, ExportError>>,
    spare: &Receiver<Vec<u8>>,
) {
    let mcap_err = |index: u64, detail: String| ExportError::Mcap {
        path: path.to_path_buf(),
        detail: if index == 0 {
            detail
        } else {
            format!("record {index}: {detail}")
        },
    };
    let options = mcap::sans_io::LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_record_length_limit(RECORD_LIMIT);
    let mut reader = mcap::sans_io::LinearReader::new_with_options(options);
    let mut zstd = None;
    let mut index = 0u64;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(e) => {
                let _ = tx.send(Err(mcap_err(index + 1, e.to_string())));
                return;
            }
        };
        let (opcode, data) = match event {
            mcap::sans_io::LinearReadEvent::ReadRequest(n) => {
                let n = n.min(READ_SIZE);
                match file.read(reader.insert(n)) {
                    Ok(got) => reader.notify_read(got),
                    Err(e) => {
                        let _ = tx.send(Err(super::io_err(path, e)));
                        return;
                    }
                }
                continue;
            }
            mcap::sans_io::LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        index += 1;
        if !matches!(opcode, op::CHUNK | op::CHANNEL | op::MESSAGE | op::METADATA) {
            continue;
        }
        let mut buf = spare.try_recv().unwrap_or_default();
        buf.clear();
        let block = match opcode {
            op::CHUNK => match decompress(opcode, data, &mut buf, &mut zstd) {
                Ok(()) => Ok(Block { records: buf, index }),
                Err(detail) => Err(mcap_err(index, detail)),
            },
            _ => {
                buf.push(opcode);
                buf.extend_from_slice(&(data.len() as u64).to_le_bytes());
                buf.extend_from_slice(data);
                Ok(Block { records: buf, index })
            }
        };
        let stop = block.is_err();
        if tx.send(block).is_err() || stop {
            return;
        }
    }
}

/// Decompresses the chunk record `data` into `out` (cleared): its size checked for
/// plausibility before allocating, its CRC checked when it has one.
pub(super) fn decompress(
    opcode: u8,
    data: &[u8],
    out: &mut Vec<u8>,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> Result<(), String> {
    let Record::Chunk {
        header,
        data: compressed,
    } = mcap::parse_record(opcode, data).map_err(|e| e.to_string())?
    else {
        return Err("not a chunk".into());
    };
    let size = header.uncompressed_size;
    let limit = ALWAYS_PLAUSIBLE.max(MAX_RATIO.saturating_mul(compressed.len() as u64));
    if size > limit {
        return Err(format!(
            "the chunk claims {size} uncompressed bytes from {} compressed ones (more than any compressor gives)",
            compressed.len()
        ));
    }
    let size = usize::try_from(size).map_err(|_| format!("the chunk claims {size} uncompressed bytes"))?;
    match header.compression.as_str() {
        "" => out.extend_from_slice(&compressed),
        "zstd" => {
            if zstd.is_none() {
                *zstd = Some(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?);
            }
            let z = zstd.as_mut().ok_or("zstd: no decompressor")?;
            out.reserve(size);
            z.decompress_to_buffer(&compressed, out)
                .map_err(|e| format!("zstd chunk: {e}"))?;
        }
        "lz4" => {
            out.reserve(size);
            let mut r = lz4_flex::frame::FrameDecoder::new(&compressed[..]).take(size as u64 + 1);
            r.read_to_end(out).map_err(|e| format!("lz4 chunk: {e}"))?;
        }
        other => return Err(format!("unknown chunk compression {other:?} (zstd, lz4 or none)")),
    }
    if out.len() != size {
        return Err(format!(
            "the chunk decompresses to {} bytes, its header says {size}",
            out.len()
        ));
    }
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(out);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "bad chunk CRC (header {:#010x}, content {crc:#010x})",
                header.uncompressed_crc
            ));
        }
    }
    Ok(())
}
