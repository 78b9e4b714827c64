//! The two serializations of ROS messages behind one reader and one writer.
//!
//! - **CDR** (ROS 2, XCDR1 as rmw and rosbag2 write it): a 4-byte encapsulation header
//!   (`00 00` big-endian or `00 01` little-endian, then two option bytes), then the fields in
//!   order; every primitive is aligned to its size (at most 8) relative to the first byte after
//!   the header; strings are a `u32` length that counts a trailing NUL, the bytes and the NUL;
//!   sequences are a `u32` count and the elements; fixed arrays are the elements only.
//! - **ROS 1**: little-endian, no alignment, strings are a `u32` length and the bytes (no NUL),
//!   `time` / `duration` are two 32-bit words, `std_msgs/Header` starts with a `u32 seq`.
//!
//! [`MsgReader`] validates every length against the bytes left before reading, so a payload
//! shorter than its lengths say is a [`DecodeError`] naming the byte offset, never a panic or
//! a large allocation.

use crate::DecodeError;

/// Which serialization a payload uses.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// ROS 2 CDR (XCDR1, plain CDR encapsulation, either byte order).
    Cdr,
    /// ROS 1 serialization.
    Ros1,
}

/// The CDR encapsulation kinds this crate reads: plain CDR big- and little-endian.
pub const CDR_BE: [u8; 4] = [0, 0, 0, 0];
/// Little-endian plain CDR, what every ROS 2 middleware writes on little-endian hosts.
pub const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// A cursor over one serialized message.
#[derive(Clone, Debug)]
pub struct MsgReader<'a> {
    /// The bytes after the encapsulation header (CDR) or the whole payload (ROS 1).
    buf: &'a [u8],
    pos: usize,
    /// Bytes before `buf` in the caller's payload (4 for CDR), for error offsets.
    base: usize,
    little: bool,
    encoding: Encoding,
}

impl<'a> MsgReader<'a> {
    /// A reader of a CDR payload: checks the 4-byte encapsulation header and positions after it.
    pub fn cdr(payload: &'a [u8]) -> Result<MsgReader<'a>, DecodeError> {
        if payload.len() < 4 {
            return Err(DecodeError::Short {
                offset: 0,
                needed: 4,
                available: payload.len(),
                what: "CDR encapsulation header",
            });
        }
        let little = match (payload[0], payload[1]) {
            (0, 0) => false,
            (0, 1) => true,
            (a, b) => return Err(DecodeError::Encapsulation([a, b])),
        };
        Ok(MsgReader {
            buf: &payload[4..],
            pos: 0,
            base: 4,
            little,
            encoding: Encoding::Cdr,
        })
    }

    /// A reader of a ROS 1 payload.
    pub fn ros1(payload: &'a [u8]) -> MsgReader<'a> {
        MsgReader {
            buf: payload,
            pos: 0,
            base: 0,
            little: true,
            encoding: Encoding::Ros1,
        }
    }

    /// A reader of `payload` in `encoding`.
    pub fn new(payload: &'a [u8], encoding: Encoding) -> Result<MsgReader<'a>, DecodeError> {
        match encoding {
            Encoding::Cdr => MsgReader::cdr(payload),
            Encoding::Ros1 => Ok(MsgReader::ros1(payload)),
        }
    }

    /// The serialization.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// The offset of the next byte in the caller's payload.
    pub fn offset(&self) -> usize {
        self.base + self.pos
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn align(&mut self, n: usize) -> Result<(), DecodeError> {
        if self.encoding == Encoding::Cdr {
            let pad = (n - self.pos % n) % n;
            if pad > 0 {
                // Trailing padding may be cut at the very end of a payload; it is checked when
                // the next value is read.
                self.pos = (self.pos + pad).min(self.buf.len());
            }
        }
        Ok(())
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], DecodeError> {
        if self.remaining() < n {
            return Err(DecodeError::Short {
                offset: self.offset(),
                needed: n,
                available: self.remaining(),
                what,
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn fixed<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], DecodeError> {
        self.align(N)?;
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    /// A `uint8` / `byte` / `char`.
    pub fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1, "uint8")?[0])
    }

    /// An `int8`.
    pub fn i8(&mut self) -> Result<i8, DecodeError> {
        Ok(self.u8()? as i8)
    }

    /// A `bool` (any non-zero byte is true).
    pub fn bool(&mut self) -> Result<bool, DecodeError> {
        Ok(self.u8()? != 0)
    }

    /// A `uint16`.
    pub fn u16(&mut self) -> Result<u16, DecodeError> {
        let b = self.fixed::<2>("uint16")?;
        Ok(if self.little {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        })
    }

    /// An `int16`.
    pub fn i16(&mut self) -> Result<i16, DecodeError> {
        Ok(self.u16()? as i16)
    }

    /// A `uint32`.
    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        let b = self.fixed::<4>("uint32")?;
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// An `int32`.
    pub fn i32(&mut self) -> Result<i32, DecodeError> {
        Ok(self.u32()? as i32)
    }

    /// A `uint64`.
    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        let b = self.fixed::<8>("uint64")?;
        Ok(if self.little {
            u64::from_le_bytes(b)
        } else {
            u64::from_be_bytes(b)
        })
    }

    /// An `int64`.
    pub fn i64(&mut self) -> Result<i64, DecodeError> {
        Ok(self.u64()? as i64)
    }

    /// A `float32`.
    pub fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_bits(self.u32()?))
    }

    /// A `float64`.
    pub fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_bits(self.u64()?))
    }

    /// A `string`, borrowed (UTF-8 checked).
    pub fn string(&mut self) -> Result<&'a str, DecodeError> {
        let at = self.offset();
        let n = self.u32()? as usize;
        let bytes = self.take(n, "string bytes")?;
        let bytes = match self.encoding {
            Encoding::Cdr => match bytes.split_last() {
                Some((0, s)) => s,
                // Some writers omit the NUL of an empty string (length 0).
                None => bytes,
                Some(_) => return Err(DecodeError::StringNotTerminated { offset: at }),
            },
            Encoding::Ros1 => bytes,
        };
        std::str::from_utf8(bytes).map_err(|_| DecodeError::Utf8 { offset: at })
    }

    /// A sequence length, checked against the bytes left (each element takes at least
    /// `min_elem` bytes), so a corrupt count cannot make the caller allocate much.
    pub fn seq_len(&mut self, min_elem: usize) -> Result<usize, DecodeError> {
        let at = self.offset();
        let n = self.u32()? as usize;
        if n.saturating_mul(min_elem.max(1)) > self.remaining() {
            return Err(DecodeError::Short {
                offset: at,
                needed: n.saturating_mul(min_elem.max(1)),
                available: self.remaining(),
                what: "sequence elements",
            });
        }
        Ok(n)
    }

    /// `n` raw bytes (a `uint8[]` / `uint8[N]` body), borrowed.
    pub fn bytes(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        self.take(n, "byte array")
    }

    /// A `uint8[]` sequence, borrowed.
    pub fn byte_seq(&mut self) -> Result<&'a [u8], DecodeError> {
        let n = self.seq_len(1)?;
        self.bytes(n)
    }

    /// `n` `float32` values.
    pub fn f32_array(&mut self, n: usize) -> Result<Vec<f32>, DecodeError> {
        if n == 0 {
            return Ok(Vec::new());
        }
        self.align(4)?;
        let s = self.take(n.saturating_mul(4), "float32 array")?;
        let little = self.little;
        Ok(s.chunks_exact(4)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3]];
                f32::from_bits(if little {
                    u32::from_le_bytes(b)
                } else {
                    u32::from_be_bytes(b)
                })
            })
            .collect())
    }

    /// A `float32[]` sequence.
    pub fn f32_seq(&mut self) -> Result<Vec<f32>, DecodeError> {
        let n = self.seq_len(4)?;
        self.f32_array(n)
    }

    /// `N` `float64` values.
    pub fn f64_fixed<const N: usize>(&mut self) -> Result<[f64; N], DecodeError> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = self.f64()?;
        }
        Ok(a)
    }

    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self) -> Result<Vec<f64>, DecodeError> {
        let n = self.seq_len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
}

/// A writer of one serialized message (the inverse of [`MsgReader`]); CDR output is
/// little-endian with the `00 01 00 00` header.
#[derive(Clone, Debug)]
pub struct MsgWriter {
    buf: Vec<u8>,
    base: usize,
    encoding: Encoding,
}

impl MsgWriter {
    /// A writer in `encoding` (CDR starts with the little-endian encapsulation header).
    pub fn new(encoding: Encoding) -> MsgWriter {
        MsgWriter::with_capacity(encoding, 256)
    }

    /// A writer with room for `cap` bytes.
    pub fn with_capacity(encoding: Encoding, cap: usize) -> MsgWriter {
        let mut buf = Vec::with_capacity(cap + 4);
        let base = match encoding {
            Encoding::Cdr => {
                buf.extend_from_slice(&CDR_LE);
                4
            }
            Encoding::Ros1 => 0,
        };
        MsgWriter { buf, base, encoding }
    }

    /// The serialization.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// The serialized bytes (with the encapsulation header for CDR).
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        if self.encoding == Encoding::Cdr {
            let pos = self.buf.len() - self.base;
            let pad = (n - pos % n) % n;
            self.buf.extend(std::iter::repeat_n(0u8, pad));
        }
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// An `int8`.
    pub fn i8(&mut self, v: i8) {
        self.buf.push(v as u8);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }

    /// A `uint16`.
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.u32(v as u32);
    }

    /// A `uint64`.
    pub fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.u32(v.to_bits());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }

    /// `float64` values one after the other (the elements of a sequence of structs of
    /// `float64`s, such as `geometry_msgs/Point[]`): the same bytes as [`MsgWriter::f64`] for
    /// each, aligned once (after one aligned `float64`, the next is aligned).
    pub fn f64s(&mut self, values: impl IntoIterator<Item = f64>) {
        let mut values = values.into_iter();
        let Some(first) = values.next() else {
            return;
        };
        self.f64(first);
        self.buf.reserve(8 * values.size_hint().0);
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// `float32` values one after the other, aligned once (see [`MsgWriter::f64s`]).
    pub fn f32s(&mut self, values: impl IntoIterator<Item = f32>) {
        let mut values = values.into_iter();
        let Some(first) = values.next() else {
            return;
        };
        self.f32(first);
        self.buf.reserve(4 * values.size_hint().0);
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// A `string`.
    ///
    /// # Panics
    /// Never for strings below 4 GiB; longer ones are cut at `u32::MAX` bytes.
    pub fn string(&mut self, s: &str) {
        let b = &s.as_bytes()[..s.len().min(u32::MAX as usize - 1)];
        match self.encoding {
            Encoding::Cdr => {
                self.u32(b.len() as u32 + 1);
                self.buf.extend_from_slice(b);
                self.buf.push(0);
            }
            Encoding::Ros1 => {
                self.u32(b.len() as u32);
                self.buf.extend_from_slice(b);
            }
        }
    }

    /// A sequence length.
    pub fn seq_len(&mut self, n: usize) {
        self.u32(n.min(u32::MAX as usize) as u32);
    }

    /// Raw bytes (a fixed `uint8[N]` body).
    pub fn bytes(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }

    /// A `uint8[]` sequence.
    pub fn byte_seq(&mut self, b: &[u8]) {
        self.seq_len(b.len());
        self.bytes(b);
    }

    /// A `float32[]` sequence.
    pub fn f32_seq(&mut self, v: &[f32]) {
        self.seq_len(v.len());
        for &x in v {
            self.f32(x);
        }
    }

    /// A fixed `float64[N]` array.
    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }

    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.seq_len(v.len());
        self.f64_array(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `f64s` / `f32s` write what one `f64` / `f32` call per value writes, from any offset and
    /// for no values, in both encodings.
    #[test]
    fn bulk_floats_are_the_single_writes() {
        for encoding in [Encoding::Cdr, Encoding::Ros1] {
            for lead in 0..8usize {
                for n in [0usize, 1, 2, 7] {
                    let vals: Vec<f64> = (0..n).map(|i| i as f64 * 1.5 - 2.0).collect();
                    let (mut a, mut b) = (MsgWriter::new(encoding), MsgWriter::new(encoding));
                    for w in [&mut a, &mut b] {
                        for _ in 0..lead {
                            w.u8(7);
                        }
                    }
                    a.f64s(vals.iter().copied());
                    a.u8(1);
                    a.f32s(vals.iter().map(|&v| v as f32));
                    a.u32(9);
                    for &v in &vals {
                        b.f64(v);
                    }
                    b.u8(1);
                    for &v in &vals {
                        b.f32(v as f32);
                    }
                    b.u32(9);
                    assert_eq!(a.finish(), b.finish(), "{encoding:?} lead {lead} n {n}");
                }
            }
        }
    }
}
