//! The hardware sync bridge's message format, and receivers for it.
//!
//! A hardware bridge sends one fixed 32-byte frame per pulse, at the pulse, over UDP (one frame
//! per datagram) or a serial line (frames back to back; the receiver resynchronizes on the magic
//! number). All fields are little-endian:
//!
//! | offset | size | field | meaning |
//! | --- | --- | --- | --- |
//! | 0 | 4 | magic | `0x4E59_5353` (`"SSYN"` as bytes) |
//! | 4 | 1 | version | `1` |
//! | 5 | 1 | flags | reserved, `0` |
//! | 6 | 2 | reserved | `0` |
//! | 8 | 8 | pulse index | `u64`, pulses since the bridge started |
//! | 16 | 8 | global time | `i64` nanoseconds of the global clock at the pulse edge |
//! | 24 | 4 | divider mask | `u32`, bit `k` set when divided output `k` fired at this pulse |
//! | 28 | 4 | crc | CRC-32 (IEEE, as zlib's `crc32`) of bytes 0..28 |
//!
//! A microcontroller building one needs a 64-bit pulse counter, the global time of each edge
//! (its own clock *is* the global clock) and the divider counters; the frame is sent when the
//! edge is emitted. A receiver never trusts a frame whose magic, version or CRC is wrong.

use crate::bridge::{SyncBridge, SyncMessage};
use crate::error::BridgeError;
use std::collections::VecDeque;
use syncscan_core::Stamp;

/// Size of one frame in bytes.
pub const FRAME_LEN: usize = 32;
/// The magic number at offset 0 (`b"SSYN"` read as a little-endian `u32`).
pub const MAGIC: u32 = u32::from_le_bytes(*b"SSYN");
/// The format version this build writes and reads.
pub const VERSION: u8 = 1;

/// Encodes `msg` into one frame.
pub fn encode(msg: &SyncMessage) -> [u8; FRAME_LEN] {
    let mut f = [0u8; FRAME_LEN];
    f[0..4].copy_from_slice(&MAGIC.to_le_bytes());
    f[4] = VERSION;
    f[8..16].copy_from_slice(&msg.pulse_index.to_le_bytes());
    f[16..24].copy_from_slice(&msg.global.0.to_le_bytes());
    f[24..28].copy_from_slice(&msg.divider_mask.to_le_bytes());
    let crc = crc32fast::hash(&f[0..28]);
    f[28..32].copy_from_slice(&crc.to_le_bytes());
    f
}

/// Decodes one frame, checking size, magic, version and CRC.
pub fn decode(frame: &[u8]) -> Result<SyncMessage, BridgeError> {
    if frame.len() != FRAME_LEN {
        return Err(BridgeError::Length {
            len: frame.len(),
            expected: FRAME_LEN,
        });
    }
    let u32_at = |o: usize| u32::from_le_bytes(frame[o..o + 4].try_into().expect("4 bytes"));
    let u64_at = |o: usize| u64::from_le_bytes(frame[o..o + 8].try_into().expect("8 bytes"));
    let magic = u32_at(0);
    if magic != MAGIC {
        return Err(BridgeError::Magic {
            found: magic,
            expected: MAGIC,
        });
    }
    if frame[4] != VERSION {
        return Err(BridgeError::Version {
            found: frame[4],
            supported: VERSION,
        });
    }
    let found = u32_at(28);
    let computed = crc32fast::hash(&frame[0..28]);
    if found != computed {
        return Err(BridgeError::Crc { found, computed });
    }
    Ok(SyncMessage {
        pulse_index: u64_at(8),
        global: Stamp(u64_at(16) as i64),
        divider_mask: u32_at(24),
    })
}

/// Reassembles frames from a byte stream (a serial line), resynchronizing on the magic number
/// after garbage or a corrupted frame.
///
/// Feed bytes with [`FrameDecoder::push`], take messages with [`FrameDecoder::next_message`].
/// Bytes that cannot start a valid frame are skipped and counted in
/// [`FrameDecoder::skipped_bytes`]; nothing is lost silently.
#[derive(Debug, Default)]
pub struct FrameDecoder {
    buf: VecDeque<u8>,
    skipped: u64,
}

impl FrameDecoder {
    /// An empty decoder.
    pub fn new() -> FrameDecoder {
        FrameDecoder::default()
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend(bytes);
    }

    /// Bytes discarded so far while looking for valid frames.
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped
    }

    /// The next valid frame in the buffered bytes, if a complete one is there.
    pub fn next_message(&mut self) -> Option<SyncMessage> {
        let magic = MAGIC.to_le_bytes();
        loop {
            // Drop bytes until the buffer starts with the magic number (or could, when short).
            while !self.buf.is_empty() {
                let n = self.buf.len().min(4);
                if self.buf.iter().take(n).eq(magic[..n].iter()) {
                    break;
                }
                self.buf.pop_front();
                self.skipped += 1;
            }
            if self.buf.len() < FRAME_LEN {
                return None;
            }
            let frame: Vec<u8> = self.buf.iter().take(FRAME_LEN).copied().collect();
            match decode(&frame) {
                Ok(m) => {
                    self.buf.drain(..FRAME_LEN);
                    return Some(m);
                }
                Err(_) => {
                    // A false magic or a corrupted frame: skip one byte and search again.
                    self.buf.pop_front();
                    self.skipped += 1;
                }
            }
        }
    }
}

/// A hardware sync bridge received over UDP: one frame per datagram, read without blocking.
///
/// Invalid datagrams are counted in [`UdpSyncBridge::rejected`] and skipped, so a stray packet on
/// the port cannot stop synchronization.
#[derive(Debug)]
pub struct UdpSyncBridge {
    socket: std::net::UdpSocket,
    rejected: u64,
}

impl UdpSyncBridge {
    /// Receives on `socket`, which is switched to non-blocking mode.
    pub fn new(socket: std::net::UdpSocket) -> Result<UdpSyncBridge, BridgeError> {
        socket.set_nonblocking(true)?;
        Ok(UdpSyncBridge { socket, rejected: 0 })
    }

    /// Datagrams rejected so far (wrong size, magic, version or CRC).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

impl SyncBridge for UdpSyncBridge {
    fn try_recv(&mut self) -> Result<Option<SyncMessage>, BridgeError> {
        let mut buf = [0u8; 512];
        loop {
            match self.socket.recv(&mut buf) {
                Ok(n) => match decode(&buf[..n]) {
                    Ok(m) => return Ok(Some(m)),
                    Err(_) => self.rejected += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) => return Err(e.into()),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn msg(i: u64) -> SyncMessage {
        SyncMessage {
            pulse_index: i,
            global: Stamp(i as i64 * 3_333_333 - 7),
            divider_mask: 0b101,
        }
    }

    #[test]
    fn layout_is_as_documented() {
        let f = encode(&msg(2));
        assert_eq!(&f[0..4], b"SSYN");
        assert_eq!(f[4], 1);
        assert_eq!(u64::from_le_bytes(f[8..16].try_into().unwrap()), 2);
        assert_eq!(i64::from_le_bytes(f[16..24].try_into().unwrap()), 6_666_659);
        assert_eq!(u32::from_le_bytes(f[24..28].try_into().unwrap()), 0b101);
        assert_eq!(
            u32::from_le_bytes(f[28..32].try_into().unwrap()),
            crc32fast::hash(&f[..28])
        );
    }

    #[test]
    fn bad_frames_are_rejected_with_reason() {
        let f = encode(&msg(1));
        assert!(matches!(decode(&f[..31]), Err(BridgeError::Length { len: 31, .. })));
        let mut g = f;
        g[0] = b'X';
        assert!(matches!(decode(&g), Err(BridgeError::Magic { .. })));
        let mut g = f;
        g[4] = 9;
        assert!(matches!(decode(&g), Err(BridgeError::Version { found: 9, .. })));
        let mut g = f;
        g[12] ^= 1;
        assert!(matches!(decode(&g), Err(BridgeError::Crc { .. })));
    }

    #[test]
    fn stream_decoder_resyncs_after_garbage_and_corruption() {
        let mut d = FrameDecoder::new();
        d.push(b"noiseSSY");
        d.push(&encode(&msg(1)));
        let mut bad = encode(&msg(2));
        bad[20] ^= 0xff;
        d.push(&bad);
        let f3 = encode(&msg(3));
        d.push(&f3[..10]);
        assert_eq!(d.next_message(), Some(msg(1)));
        assert_eq!(d.next_message(), None);
        d.push(&f3[10..]);
        assert_eq!(d.next_message(), Some(msg(3)));
        assert_eq!(d.next_message(), None);
        assert_eq!(d.skipped_bytes(), 8 + 32);
    }

    #[test]
    fn udp_bridge_receives_frames_on_loopback() {
        let rx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = rx.local_addr().unwrap();
        let mut bridge = UdpSyncBridge::new(rx).unwrap();
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(b"junk", addr).unwrap();
        for i in 0..3 {
            tx.send_to(&encode(&msg(i)), addr).unwrap();
        }
        let mut got = Vec::new();
        // Loopback delivery is quick but not instantaneous: poll a bounded number of times.
        for _ in 0..2_000 {
            got.extend(bridge.drain().unwrap());
            if got.len() == 3 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(got, vec![msg(0), msg(1), msg(2)]);
        assert_eq!(bridge.rejected(), 1);
    }

    proptest! {
        #[test]
        fn round_trip(i in any::<u64>(), t in any::<i64>(), m in any::<u32>()) {
            let m = SyncMessage { pulse_index: i, global: Stamp(t), divider_mask: m };
            prop_assert_eq!(decode(&encode(&m)).unwrap(), m);
        }
    }
}
