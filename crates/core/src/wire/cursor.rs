//! Bounds-checked little-endian cursors over byte buffers: the only place the wire module
//! touches raw offsets.

use super::{DecodeError, ALIGN};

/// Rounds `n` up to a multiple of 8.
pub(crate) const fn pad8(n: usize) -> usize {
    n.div_ceil(ALIGN) * ALIGN
}

/// Writes fields into a buffer that the caller sized for the whole message.
///
/// Callers compute the exact length first (`Message::payload_len`), so a write past the end is
/// a bug in this module, not bad input: slicing panics in that case rather than corrupting.
pub(crate) struct Writer<'o> {
    out: &'o mut [u8],
    pos: usize,
}

impl<'o> Writer<'o> {
    pub(crate) fn new(out: &'o mut [u8]) -> Self {
        Writer { out, pos: 0 }
    }

    pub(crate) fn bytes(&mut self, b: &[u8]) {
        self.out[self.pos..self.pos + b.len()].copy_from_slice(b);
        self.pos += b.len();
    }

    pub(crate) fn reserve(&mut self, n: usize) -> &mut [u8] {
        let start = self.pos;
        self.pos += n;
        &mut self.out[start..start + n]
    }

    pub(crate) fn pad8(&mut self) {
        let end = pad8(self.pos);
        self.out[self.pos..end].fill(0);
        self.pos = end;
    }

    pub(crate) fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    pub(crate) fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn i64(&mut self, v: i64) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn f64(&mut self, v: f64) {
        self.bytes(&v.to_le_bytes());
    }

    /// The first `n` bytes written so far.
    pub(crate) fn written(&self, n: usize) -> &[u8] {
        &self.out[..n]
    }

    /// Zero-fills the trailing padding and returns the message length.
    pub(crate) fn finish(self) -> usize {
        let end = self.out.len();
        self.out[self.pos..].fill(0);
        end
    }
}

/// Reads fields from untrusted bytes; every read is bounds-checked and fails with
/// [`DecodeError::Truncated`].
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Offset of `buf` within the message, for error messages only.
    base: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8], base: usize) -> Self {
        Reader { buf, pos: 0, base }
    }

    pub(crate) fn pos(&self) -> usize {
        self.pos
    }

    pub(crate) fn bytes(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], DecodeError> {
        let available = self.buf.len() - self.pos;
        if n > available {
            return Err(DecodeError::Truncated {
                what,
                needed: n,
                available,
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    pub(crate) fn skip_pad8(&mut self, what: &'static str) -> Result<(), DecodeError> {
        let end = pad8(self.base + self.pos) - self.base;
        let n = end - self.pos;
        self.bytes(n, what).map(|_| ())
    }

    pub(crate) fn cast_slice<T: bytemuck::Pod>(
        &mut self,
        count: usize,
        what: &'static str,
    ) -> Result<&'a [T], DecodeError> {
        let n = count
            .checked_mul(std::mem::size_of::<T>())
            .ok_or(DecodeError::Truncated {
                what,
                needed: usize::MAX,
                available: self.buf.len() - self.pos,
            })?;
        let b = self.bytes(n, what)?;
        bytemuck::try_cast_slice(b).map_err(|_| DecodeError::Misaligned { what })
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], DecodeError> {
        let b = self.bytes(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        Ok(a)
    }

    pub(crate) fn u8(&mut self, what: &'static str) -> Result<u8, DecodeError> {
        Ok(self.array::<1>(what)?[0])
    }
    pub(crate) fn u16(&mut self, what: &'static str) -> Result<u16, DecodeError> {
        self.array(what).map(u16::from_le_bytes)
    }
    pub(crate) fn u32(&mut self, what: &'static str) -> Result<u32, DecodeError> {
        self.array(what).map(u32::from_le_bytes)
    }
    pub(crate) fn u64(&mut self, what: &'static str) -> Result<u64, DecodeError> {
        self.array(what).map(u64::from_le_bytes)
    }
    pub(crate) fn i64(&mut self, what: &'static str) -> Result<i64, DecodeError> {
        self.array(what).map(i64::from_le_bytes)
    }
    pub(crate) fn f32(&mut self, what: &'static str) -> Result<f32, DecodeError> {
        self.array(what).map(f32::from_le_bytes)
    }
    pub(crate) fn f64(&mut self, what: &'static str) -> Result<f64, DecodeError> {
        self.array(what).map(f64::from_le_bytes)
    }
}
