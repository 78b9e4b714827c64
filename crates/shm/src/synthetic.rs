//! A synthetic, self-checking payload for tools and tests (`syncscan pub`/`echo`, the
//! multi-process tests, the benchmark): a sequence number, a checksum and filler bytes.
//!
//! ```text
//!  [0..8)   sequence number (u64 little-endian)
//!  [8..16)  checksum of the sequence number, the length and bytes [16..)
//!  [16..)   filler derived from the sequence number
//! ```
//! This is not the syncscan wire format (that lives in `syncscan-core`); the Multi-Buffer
//! treats every payload as opaque bytes.

/// Smallest synthetic payload.
pub const MIN_LEN: usize = 16;

/// Why a payload failed [`verify`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum VerifyError {
    /// Shorter than [`MIN_LEN`].
    #[error("payload of {0} B is shorter than {MIN_LEN} B")]
    TooShort(usize),
    /// The checksum does not match: a torn or corrupt entry.
    #[error("checksum mismatch in payload with sequence number {seq}")]
    Checksum {
        /// The sequence number the payload claims.
        seq: u64,
    },
}

const K: u64 = 0x9E37_79B9_7F4A_7C15;

fn mix(h: u64, w: u64) -> u64 {
    (h ^ w).wrapping_mul(K).rotate_left(29)
}

fn checksum(seq: u64, body: &[u8], total: usize) -> u64 {
    let mut h = mix(mix(0x5EED, seq), total as u64);
    let mut chunks = body.chunks_exact(8);
    for c in &mut chunks {
        h = mix(h, u64::from_le_bytes(c.try_into().expect("8 bytes")));
    }
    for &b in chunks.remainder() {
        h = mix(h, u64::from(b));
    }
    h
}

/// Fills `buf` (at least [`MIN_LEN`] bytes) as payload number `seq`.
pub fn fill(buf: &mut [u8], seq: u64) {
    assert!(buf.len() >= MIN_LEN, "synthetic payloads are at least {MIN_LEN} B");
    let total = buf.len();
    let (head, body) = buf.split_at_mut(MIN_LEN);
    let mut x = seq.wrapping_mul(K) | 1;
    let mut chunks = body.chunks_exact_mut(8);
    for c in &mut chunks {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        c.copy_from_slice(&x.to_le_bytes());
    }
    for b in chunks.into_remainder() {
        *b = x as u8;
    }
    head[..8].copy_from_slice(&seq.to_le_bytes());
    let sum = checksum(seq, body, total);
    head[8..16].copy_from_slice(&sum.to_le_bytes());
}

/// Checks a payload and returns its sequence number.
pub fn verify(buf: &[u8]) -> Result<u64, VerifyError> {
    if buf.len() < MIN_LEN {
        return Err(VerifyError::TooShort(buf.len()));
    }
    let seq = u64::from_le_bytes(buf[..8].try_into().expect("8 bytes"));
    let sum = u64::from_le_bytes(buf[8..16].try_into().expect("8 bytes"));
    if checksum(seq, &buf[MIN_LEN..], buf.len()) != sum {
        return Err(VerifyError::Checksum { seq });
    }
    Ok(seq)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_torn_detection() {
        for len in [16, 17, 24, 100, 4099] {
            let mut b = vec![0u8; len];
            fill(&mut b, 7);
            assert_eq!(verify(&b), Ok(7));
            let mut torn = b.clone();
            let mut other = vec![0u8; len];
            fill(&mut other, 8);
            torn[len / 2..].copy_from_slice(&other[len / 2..]);
            assert!(verify(&torn).is_err(), "len {len}");
        }
        assert_eq!(verify(&[0; 3]), Err(VerifyError::TooShort(3)));
    }
}
