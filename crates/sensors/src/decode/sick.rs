//! SICK LMS2xx (LMS200/211/221/291) binary telegrams: framing, the CRC of the SICK telegram
//! listing, and measured-value replies into ranges.
//!
//! A telegram is `STX (0x02), ADR, LEN (u16 LE), CMD, DATA..., [STATUS], CRC (u16 LE)`. `LEN`
//! counts the bytes from `CMD` up to and including the status byte. `ADR` is the device address
//! (`0x80` added on replies from the scanner). The CRC covers every byte from `STX` to the last
//! byte before it, with the generator `0x8005` in SICK's bytewise formulation ([`crc16`]).
//!
//! [`Framer`] finds telegrams in a serial byte stream: on a bad length or CRC it drops one byte
//! and searches for the next `STX`, so one corrupted telegram never hides the ones after it.
//! The measured-values reply (`CMD 0xB0`) decodes into [`Scan`]: a count word whose bits 14-15
//! give the unit (00 cm, 01 mm), then `count` values whose low 13 bits are the distance.

use serde::Serialize;
use thiserror::Error;

/// Start of a telegram.
pub const STX: u8 = 0x02;
/// Largest telegram (`LEN` + 6) the LMS2xx sends: a 721-value reply plus framing.
pub const MAX_TELEGRAM: usize = 1024;
/// Command byte of the measured-values reply.
pub const CMD_MEASURED_VALUES: u8 = 0xB0;

/// The CRC of the SICK LMS2xx telegram listing over `data`.
pub fn crc16(data: &[u8]) -> u16 {
    let mut crc: u16 = 0;
    let mut prev: u8 = 0;
    for &b in data {
        if crc & 0x8000 != 0 {
            crc = ((crc & 0x7fff) << 1) ^ 0x8005;
        } else {
            crc <<= 1;
        }
        crc ^= u16::from(b) | (u16::from(prev) << 8);
        prev = b;
    }
    crc
}

/// Builds a telegram around `cmd` and `data` (data includes any status byte).
pub fn encode(adr: u8, cmd: u8, data: &[u8]) -> Vec<u8> {
    let len = (1 + data.len()) as u16;
    let mut t = vec![STX, adr];
    t.extend_from_slice(&len.to_le_bytes());
    t.push(cmd);
    t.extend_from_slice(data);
    let crc = crc16(&t);
    t.extend_from_slice(&crc.to_le_bytes());
    t
}

/// A telegram could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum SickError {
    /// The first byte is not STX.
    #[error("telegram starts with {0:#04x}, not STX")]
    NoStx(u8),
    /// Fewer bytes than the header or the length field promise.
    #[error("telegram truncated: needs {needed} bytes, has {got}")]
    Truncated {
        /// Bytes needed.
        needed: usize,
        /// Bytes present.
        got: usize,
    },
    /// The length field is zero or larger than any LMS2xx telegram.
    #[error("implausible telegram length {0}")]
    BadLength(usize),
    /// The CRC does not match.
    #[error("CRC mismatch: telegram says {found:#06x}, computed {computed:#06x}")]
    Crc {
        /// CRC in the telegram.
        found: u16,
        /// CRC computed over the telegram.
        computed: u16,
    },
    /// A measured-values reply whose value count does not fit its length.
    #[error("measured values: {count} values need {needed} data bytes, telegram has {got}")]
    BadValueCount {
        /// Values announced.
        count: usize,
        /// Data bytes needed.
        needed: usize,
        /// Data bytes present.
        got: usize,
    },
    /// A measured-values reply with a unit code this decoder does not know.
    #[error("measured values: unknown unit code {0}")]
    BadUnit(u8),
    /// The telegram is not a measured-values reply.
    #[error("command {0:#04x} is not a measured-values reply (0xb0)")]
    NotMeasuredValues(u8),
}

/// A telegram with a valid frame and CRC.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Telegram {
    /// Address byte.
    pub address: u8,
    /// Command byte.
    pub command: u8,
    /// Bytes after the command, up to and including the status byte.
    pub data: Vec<u8>,
}

impl Telegram {
    /// Parses exactly one telegram occupying all of `bytes`.
    pub fn parse(bytes: &[u8]) -> Result<Telegram, SickError> {
        let n = frame_len(bytes)?;
        if n != bytes.len() {
            return Err(SickError::BadLength(bytes.len().saturating_sub(6)));
        }
        Telegram::check(bytes)
    }

    fn check(bytes: &[u8]) -> Result<Telegram, SickError> {
        let n = bytes.len();
        let found = u16::from_le_bytes([bytes[n - 2], bytes[n - 1]]);
        let computed = crc16(&bytes[..n - 2]);
        if found != computed {
            return Err(SickError::Crc { found, computed });
        }
        Ok(Telegram {
            address: bytes[1],
            command: bytes[4],
            data: bytes[5..n - 2].to_vec(),
        })
    }

    /// Decodes a measured-values reply. The byte after the values is the status byte.
    pub fn measured_values(&self) -> Result<Scan, SickError> {
        if self.command != CMD_MEASURED_VALUES {
            return Err(SickError::NotMeasuredValues(self.command));
        }
        if self.data.len() < 2 {
            return Err(SickError::Truncated {
                needed: 7 + 2,
                got: 7 + self.data.len(),
            });
        }
        let word = u16::from_le_bytes([self.data[0], self.data[1]]);
        let count = usize::from(word & 0x03ff);
        let unit_mm = match word >> 14 {
            0 => 10,
            1 => 1,
            u => return Err(SickError::BadUnit(u as u8)),
        };
        let needed = 2 + 2 * count;
        if self.data.len() < needed {
            return Err(SickError::BadValueCount {
                count,
                needed,
                got: self.data.len(),
            });
        }
        let raw: Vec<u16> = self.data[2..needed]
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        let ranges_mm = raw.iter().map(|v| u32::from(v & 0x1fff) * unit_mm).collect();
        Ok(Scan {
            unit_mm,
            ranges_mm,
            raw,
            status: self.data.get(needed).copied(),
        })
    }
}

/// Length of the telegram at the start of `bytes`, from its header.
fn frame_len(bytes: &[u8]) -> Result<usize, SickError> {
    if bytes.len() < 4 {
        return Err(SickError::Truncated {
            needed: 4,
            got: bytes.len(),
        });
    }
    if bytes[0] != STX {
        return Err(SickError::NoStx(bytes[0]));
    }
    let len = usize::from(u16::from_le_bytes([bytes[2], bytes[3]]));
    if len == 0 || len + 6 > MAX_TELEGRAM {
        return Err(SickError::BadLength(len));
    }
    if bytes.len() < len + 6 {
        return Err(SickError::Truncated {
            needed: len + 6,
            got: bytes.len(),
        });
    }
    Ok(len + 6)
}

/// A measured-values reply.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Scan {
    /// Unit of the values, mm (10 for cm mode, 1 for mm mode).
    pub unit_mm: u32,
    /// Distances, mm (low 13 bits times the unit).
    pub ranges_mm: Vec<u32>,
    /// The raw 16-bit values (the high bits carry flags in some modes).
    pub raw: Vec<u16>,
    /// The status byte, when present.
    pub status: Option<u8>,
}

/// Finds telegrams in a byte stream.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    skipped: usize,
}

impl Framer {
    /// An empty framer.
    pub fn new() -> Self {
        Framer::default()
    }

    /// Bytes dropped while searching for a valid telegram.
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// Appends bytes; returns every complete telegram (or the error that made the framer
    /// drop a candidate and resynchronize).
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Result<Telegram, SickError>> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut start = 0;
        loop {
            let Some(off) = self.buf[start..].iter().position(|&b| b == STX) else {
                self.skipped += self.buf.len() - start;
                start = self.buf.len();
                break;
            };
            self.skipped += off;
            start += off;
            match frame_len(&self.buf[start..]) {
                Ok(n) => match Telegram::check(&self.buf[start..start + n]) {
                    Ok(t) => {
                        out.push(Ok(t));
                        start += n;
                    }
                    Err(e) => {
                        out.push(Err(e));
                        self.skipped += 1;
                        start += 1;
                    }
                },
                Err(SickError::Truncated { .. }) => break,
                Err(e) => {
                    out.push(Err(e));
                    self.skipped += 1;
                    start += 1;
                }
            }
        }
        self.buf.drain(..start);
        out
    }

    /// Bytes held waiting for the rest of a telegram.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }
}
