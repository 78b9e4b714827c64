//! A bounds-checked little/big-endian reader over a byte slice, shared by the binary decoders.
//!
//! Every read either returns a value or a [`Truncated`] error naming the field that did not fit,
//! so a decoder can never index past the end of a packet.

use thiserror::Error;

/// A field did not fit in the bytes that were left.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("truncated at `{field}`: needs {needed} bytes at offset {offset}, packet has {len}")]
pub struct Truncated {
    /// The field being read.
    pub field: &'static str,
    /// Offset of the field in the packet.
    pub offset: usize,
    /// Bytes the field needs.
    pub needed: usize,
    /// Total length of the packet.
    pub len: usize,
}

/// A cursor over a byte slice.
#[derive(Debug, Clone)]
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

macro_rules! le {
    ($name:ident, $t:ty) => {
        pub(crate) fn $name(&mut self, field: &'static str) -> Result<$t, Truncated> {
            let b = self.take(std::mem::size_of::<$t>(), field)?;
            Ok(<$t>::from_le_bytes(
                b.try_into().expect("take returned the requested length"),
            ))
        }
    };
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Reader { buf, pos: 0 }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub(crate) fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], Truncated> {
        if self.remaining() < n {
            return Err(Truncated {
                field,
                offset: self.pos,
                needed: n,
                len: self.buf.len(),
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// Reads a NUL-terminated string (the NUL is consumed, not returned).
    pub(crate) fn cstr(&mut self, field: &'static str) -> Result<String, Truncated> {
        let rest = &self.buf[self.pos..];
        match rest.iter().position(|&b| b == 0) {
            Some(n) => {
                let s = String::from_utf8_lossy(&rest[..n]).into_owned();
                self.pos += n + 1;
                Ok(s)
            }
            None => Err(Truncated {
                field,
                offset: self.pos,
                needed: rest.len() + 1,
                len: self.buf.len(),
            }),
        }
    }

    /// Reads a fixed-size field holding a NUL-padded string.
    pub(crate) fn fixed_str(&mut self, n: usize, field: &'static str) -> Result<String, Truncated> {
        let b = self.take(n, field)?;
        let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
        Ok(String::from_utf8_lossy(&b[..end]).into_owned())
    }

    le!(u8, u8);
    le!(u16, u16);
    le!(i16, i16);
    le!(u32, u32);
    le!(i32, i32);
    le!(u64, u64);
    le!(f32, f32);
    le!(f64, f64);

    pub(crate) fn vec3(&mut self, field: &'static str) -> Result<[f32; 3], Truncated> {
        Ok([self.f32(field)?, self.f32(field)?, self.f32(field)?])
    }
}

/// Reads a little-endian u16 at `off` of a slice known to be long enough.
#[inline]
pub(crate) fn le_u16(b: &[u8], off: usize) -> u16 {
    u16::from_le_bytes([b[off], b[off + 1]])
}

/// Reads a little-endian u32 at `off` of a slice known to be long enough.
#[inline]
pub(crate) fn le_u32(b: &[u8], off: usize) -> u32 {
    u32::from_le_bytes([b[off], b[off + 1], b[off + 2], b[off + 3]])
}

/// Reads a little-endian u64 at `off` of a slice known to be long enough.
#[inline]
pub(crate) fn le_u64(b: &[u8], off: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[off..off + 8]);
    u64::from_le_bytes(a)
}
