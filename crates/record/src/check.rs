//! A check of an MCAP file's chunk headers before the `mcap` crate reads it.
//!
//! The crate allocates a chunk's `uncompressed_size` (a field read from the file) before it
//! decompresses: a corrupt size aborts the process on a failed allocation, which no
//! `catch_unwind` catches. [`check_chunk_sizes`] walks the top-level records (no decompression,
//! no allocation) and refuses a chunk whose stated size no real compressor reaches.
//! [`check_chunk_sizes_in`] does the same on a file, one chunk at a time.

use std::io::{Read, Seek, SeekFrom};

/// Opcode of a Chunk record.
const OP_CHUNK: u8 = 0x06;
/// A chunk may always claim this much, whatever its compressed size.
const ALWAYS_PLAUSIBLE: u64 = 256 << 20;
/// Largest believable compression ratio (zstd's best on runs of zeros is about 32,000 in theory;
/// the recorder's data reaches 5 to 20).
const MAX_RATIO: u64 = 1024;

/// Where and why a chunk header is implausible.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImplausibleChunk {
    /// Byte offset of the chunk record.
    pub offset: usize,
    /// What the header claims.
    pub detail: String,
}

/// Checks every top-level chunk header of `data` (an MCAP file): an uncompressed size above
/// `max(256 MiB, 1024 x the chunk's records)` is an error naming the record's offset. A record
/// that runs past the end stops the walk (the reader reports truncation itself).
pub fn check_chunk_sizes(data: &[u8]) -> Result<(), ImplausibleChunk> {
    let mut cursor = std::io::Cursor::new(data);
    check_chunk_sizes_in(&mut cursor, data.len() as u64).map_err(|e| match e {
        CheckError::Implausible(bad) => bad,
        // A cursor over a slice cannot fail to read within its length.
        CheckError::Io(e) => ImplausibleChunk {
            offset: 0,
            detail: format!("reading the file: {e}"),
        },
    })
}

/// Why [`check_chunk_sizes_in`] stopped.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// A chunk header is implausible.
    #[error("{}", .0.detail)]
    Implausible(ImplausibleChunk),
    /// The file could not be read.
    #[error("reading the file: {0}")]
    Io(#[from] std::io::Error),
}

/// [`check_chunk_sizes`] on a file of `len` bytes read through `r`, streaming: only one
/// chunk record (and its decompressed content) is held at a time, never the whole file. The
/// position of `r` is left anywhere.
pub fn check_chunk_sizes_in<R: Read + Seek>(r: &mut R, len: u64) -> Result<(), CheckError> {
    let mut at: u64 = 8; // the magic
    let mut head = [0u8; 9];
    let mut body = Vec::new();
    loop {
        if at.checked_add(9).is_none_or(|e| e > len) {
            return Ok(());
        }
        r.seek(SeekFrom::Start(at))?;
        r.read_exact(&mut head)?;
        let op = head[0];
        let rec_len = u64::from_le_bytes([head[1], head[2], head[3], head[4], head[5], head[6], head[7], head[8]]);
        let body_at = at + 9;
        let Some(end) = body_at.checked_add(rec_len).filter(|&e| e <= len) else {
            return Ok(());
        };
        if op == OP_CHUNK {
            let (Ok(n), Ok(offset)) = (usize::try_from(rec_len), usize::try_from(at)) else {
                return Ok(());
            };
            body.clear();
            body.resize(n, 0);
            r.read_exact(&mut body)?;
            check_chunk(&body, offset).map_err(CheckError::Implausible)?;
        }
        at = end;
    }
}

/// One chunk record's body (`body`, the record at byte `at` of the file): its stated size is
/// plausible, and every record of its (decompressed) content ends within the content.
fn check_chunk(body: &[u8], at: usize) -> Result<(), ImplausibleChunk> {
    let bad = |detail: String| ImplausibleChunk { offset: at, detail };
    let u64_at = |o: usize| -> Option<u64> {
        let b = body.get(o..o.checked_add(8)?)?;
        Some(u64::from_le_bytes(b.try_into().ok()?))
    };
    // message_start_time, message_end_time, uncompressed_size, uncompressed_crc,
    // compression (u32 length + bytes), records (u64 length + bytes).
    let (Some(size), Some(name_len)) = (u64_at(16), body.get(28..32)) else {
        return Err(bad(format!("chunk at byte {at}: header cut off")));
    };
    let limit = ALWAYS_PLAUSIBLE.max((body.len() as u64).saturating_mul(MAX_RATIO));
    if size > limit {
        return Err(bad(format!(
            "chunk at byte {at} claims {size} uncompressed bytes from {} stored",
            body.len()
        )));
    }
    let name_len = u32::from_le_bytes([name_len[0], name_len[1], name_len[2], name_len[3]]) as usize;
    let name_end = 32usize.saturating_add(name_len);
    let (Some(name), Some(records_len)) = (body.get(32..name_end), u64_at(name_end)) else {
        return Err(bad(format!("chunk at byte {at}: compression name cut off")));
    };
    let records_start = name_end + 8;
    let Some(records) = usize::try_from(records_len)
        .ok()
        .and_then(|l| body.get(records_start..records_start.checked_add(l)?))
    else {
        return Err(bad(format!("chunk at byte {at}: records run past the chunk")));
    };
    let content = match name {
        b"" => std::borrow::Cow::Borrowed(records),
        b"zstd" => std::borrow::Cow::Owned(
            zstd::bulk::decompress(records, size as usize)
                .map_err(|e| bad(format!("chunk at byte {at}: zstd: {e}")))?,
        ),
        // Left to the reader, which names an unsupported compression itself.
        _ => return Ok(()),
    };
    let mut o = 0usize;
    while o < content.len() {
        let end = content
            .get(o + 1..o + 9)
            .map(|b| u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .and_then(|l| usize::try_from(l).ok())
            .and_then(|l| (o + 9).checked_add(l))
            .filter(|&e| e <= content.len());
        let Some(end) = end else {
            return Err(bad(format!(
                "chunk at byte {at}: the record at byte {o} of its content runs past its {} bytes",
                content.len()
            )));
        };
        o = end;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file of one uncompressed chunk holding `content` (its stated size `uncompressed`).
    fn chunk_of(uncompressed: u64, content: &[u8]) -> Vec<u8> {
        let mut body = vec![0u8; 16];
        body.extend_from_slice(&uncompressed.to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes()); // crc
        body.extend_from_slice(&0u32.to_le_bytes()); // compression ""
        body.extend_from_slice(&(content.len() as u64).to_le_bytes());
        body.extend_from_slice(content);
        let mut v = b"\x89MCAP0\r\n".to_vec();
        v.push(OP_CHUNK);
        v.extend_from_slice(&(body.len() as u64).to_le_bytes());
        v.extend_from_slice(&body);
        v
    }

    fn record(op: u8, len: u64, body: &[u8]) -> Vec<u8> {
        let mut v = vec![op];
        v.extend_from_slice(&len.to_le_bytes());
        v.extend_from_slice(body);
        v
    }

    fn chunk(uncompressed: u64, body_len: usize) -> Vec<u8> {
        chunk_of(uncompressed, &vec![0u8; body_len])
    }

    #[test]
    fn plausible_sizes_pass_and_absurd_ones_name_the_offset() {
        let fine = record(0x05, 3, b"abc");
        assert_eq!(check_chunk_sizes(&chunk_of(1 << 20, &fine)), Ok(()));
        let two = [fine.clone(), fine].concat();
        assert_eq!(check_chunk_sizes(&chunk_of(1 << 27, &two)), Ok(()));
        let e = check_chunk_sizes(&chunk(8_314_610_804_955_545_609, 100)).unwrap_err();
        assert_eq!(e.offset, 8);
        assert!(e.detail.contains("8314610804955545609"), "{}", e.detail);
        // A record inside the chunk that claims more than the chunk holds.
        let e = check_chunk_sizes(&chunk_of(100, &record(0x05, 42_354_287_413_559_305, b"abc"))).unwrap_err();
        assert!(e.detail.contains("runs past"), "{}", e.detail);
        // Truncated or short input ends the walk quietly.
        let c = chunk(u64::MAX, 100);
        assert_eq!(check_chunk_sizes(&c[..50]), Ok(()));
        assert_eq!(check_chunk_sizes(b"\x89MCAP0\r\n"), Ok(()));
        assert_eq!(check_chunk_sizes(b""), Ok(()));
    }
}
