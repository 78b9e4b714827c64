//! SICK CoLa-A (ASCII) and CoLa-B (binary) telegrams of today's SICK laser scanners (LMS1xx,
//! LMS5xx, TiM, LMS4000, MRS): framing in a TCP byte stream and `LMDscandata` scans.
//!
//! # Framing
//! - **CoLa-B**: `02 02 02 02`, the payload length (u32, big-endian), the payload, one checksum
//!   byte: the XOR of every payload byte.
//! - **CoLa-A**: `STX (0x02)`, printable ASCII, `ETX (0x03)`.
//!
//! Either way the payload is a command: a three-letter type (`sRN` read, `sRA` its answer,
//! `sWN`/`sWA` write, `sMN`/`sAN` method, `sEN`/`sEA` event subscription, `sSN` an event,
//! `sFA` an error), a space, the command name (`LMDscandata`), and when there are arguments a
//! space and the arguments: binary in CoLa-B, space-separated tokens in CoLa-A (numbers in
//! hexadecimal, or decimal with a `+`/`-` sign; reals as the hexadecimal bits of an IEEE 754
//! float).
//!
//! [`Framer`] finds both framings in one byte stream and resynchronises after garbage: bytes
//! outside a telegram are skipped (counted in [`Framer::skipped`]); a CoLa-B frame with an
//! impossible length, a payload that is not a command or a wrong checksum is an error and the
//! search goes on one byte later, so the next good telegram is found. A CoLa-A candidate is
//! accepted only when its payload starts like a command (`s` and two letters), so the bytes of
//! a damaged binary telegram are not mistaken for text.
//!
//! # Scans
//! [`ScanData::decode`] reads an `sSN LMDscandata` (or `sRA LMDscandata`) telegram with every
//! field of SICK's telegram listing: version, device number, serial number, device status,
//! telegram and scan counters, time since start-up and time of transmission (µs), input and
//! output status, the reserved word (the layer angle on multi-layer scanners), scan frequency
//! (1/100 Hz) and measurement frequency (100 Hz), the encoders, every 16-bit channel (`DIST1`
//! .. `DIST5`, `RSSI1` .. `RSSI5`, `ANGL1`, `REFL1`: name, scale factor, scale offset, start
//! angle and angular step in 1/10000 degree, the values) and every 8-bit channel, then the
//! optional position, device name, comment, time (date and time) and event blocks.
//!
//! Decoding reuses the [`ScanData`] it writes into, so a stream of scans of the same shape
//! allocates nothing per telegram.

use std::fmt;

use serde::Serialize;
use thiserror::Error;

/// Start of text: every CoLa-A telegram starts with one, every CoLa-B telegram with four.
pub const STX: u8 = 0x02;
/// End of text: every CoLa-A telegram ends with it.
pub const ETX: u8 = 0x03;
/// The start of a CoLa-B telegram.
pub const COLA_B_START: [u8; 4] = [STX; 4];
/// The largest payload accepted in either framing, bytes. The largest scans (five distance
/// and five RSSI channels of 1141 values, in ASCII) stay well below it; a larger length field
/// is damage, and waiting for that many bytes would stall a live stream.
pub const MAX_PAYLOAD: usize = 256 * 1024;
/// The most values one channel can hold (the count is a u16).
pub const MAX_CHANNEL_VALUES: usize = u16::MAX as usize;

/// Which framing a telegram came in.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// CoLa-A: ASCII between STX and ETX.
    ColaA,
    /// CoLa-B: binary with a length and a checksum.
    ColaB,
}

impl fmt::Display for Encoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Encoding::ColaA => "CoLa-A",
            Encoding::ColaB => "CoLa-B",
        })
    }
}

/// The XOR checksum of a CoLa-B payload.
pub fn checksum(payload: &[u8]) -> u8 {
    payload.iter().fold(0, |a, &b| a ^ b)
}

/// Frames `payload` (a command: type, space, name, arguments) in `encoding`.
pub fn frame(encoding: Encoding, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 9);
    frame_into(encoding, payload, &mut out);
    out
}

/// Appends `payload` framed in `encoding` to `out`.
pub fn frame_into(encoding: Encoding, payload: &[u8], out: &mut Vec<u8>) {
    match encoding {
        Encoding::ColaB => {
            out.extend_from_slice(&COLA_B_START);
            out.extend_from_slice(&(payload.len() as u32).to_be_bytes());
            out.extend_from_slice(payload);
            out.push(checksum(payload));
        }
        Encoding::ColaA => {
            out.push(STX);
            out.extend_from_slice(payload);
            out.push(ETX);
        }
    }
}

/// A framing error: the bytes at `offset` (of the whole stream) looked like a telegram but
/// are not one. The framer went on one byte later.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum FrameError {
    /// A CoLa-B length field of zero or above [`MAX_PAYLOAD`].
    #[error("CoLa-B telegram at stream byte {offset}: length field {length} is not 1..={max}", max = MAX_PAYLOAD)]
    BadLength {
        /// Stream offset of the telegram's first byte.
        offset: u64,
        /// The length field.
        length: u32,
    },
    /// A CoLa-B payload that does not start with a command type (`s`).
    #[error("CoLa-B telegram at stream byte {offset}: payload starts with {first:#04x}, not a command ('s')")]
    NotCommand {
        /// Stream offset of the telegram's first byte.
        offset: u64,
        /// The payload's first byte.
        first: u8,
    },
    /// A CoLa-B checksum that does not match the payload.
    #[error(
        "CoLa-B telegram {command:?} at stream byte {offset}: checksum {found:#04x}, payload XOR is {computed:#04x}"
    )]
    Checksum {
        /// Stream offset of the telegram's first byte.
        offset: u64,
        /// The start of the payload (the command), for the log.
        command: String,
        /// The checksum byte of the telegram.
        found: u8,
        /// The XOR of the payload.
        computed: u8,
    },
    /// A CoLa-B frame whose checksum matches but whose payload holds the start of another
    /// CoLa-B telegram: a damaged length field running over the next telegram.
    #[error("CoLa-B telegram at stream byte {offset}: its length runs over the telegram at stream byte {inner}")]
    Overlap {
        /// Stream offset of the damaged telegram.
        offset: u64,
        /// Stream offset of the telegram inside it.
        inner: u64,
    },
    /// A CoLa-A telegram longer than [`MAX_PAYLOAD`] without its ETX.
    #[error("CoLa-A telegram at stream byte {offset}: no ETX within {max} bytes", max = MAX_PAYLOAD)]
    AsciiTooLong {
        /// Stream offset of the STX.
        offset: u64,
    },
    /// The stream ended inside a telegram.
    #[error("stream ends inside a telegram: {pending} bytes from stream byte {offset} are incomplete")]
    Incomplete {
        /// Stream offset of the incomplete telegram.
        offset: u64,
        /// Bytes held.
        pending: usize,
    },
}

/// One framed telegram's payload, borrowed from the framer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// The framing.
    pub encoding: Encoding,
    /// Stream offset of the telegram's first byte.
    pub offset: u64,
    /// Bytes of the telegram including its framing.
    pub framed_len: usize,
    /// The payload (without framing and checksum).
    pub payload: &'a [u8],
}

/// Where a frame is in the framer's buffer.
#[derive(Debug, Clone)]
struct Span {
    encoding: Encoding,
    offset: u64,
    framed_len: usize,
    payload: std::ops::Range<usize>,
}

/// Finds CoLa-A and CoLa-B telegrams in a byte stream. See the module docs.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    start: usize,
    base: u64,
    skipped: u64,
    /// Buffer index of the last frame returned.
    last: Option<usize>,
    /// The stream has ended: an incomplete candidate is an error, not a wait.
    ended: bool,
}

/// Whether `p` starts like a command type: `s`, two ASCII letters, then a space or the end.
fn looks_like_command(p: &[u8]) -> bool {
    p.len() >= 3
        && p[0] == b's'
        && p[1].is_ascii_alphabetic()
        && p[2].is_ascii_alphabetic()
        && p.get(3).is_none_or(|&b| b == b' ')
}

impl Framer {
    /// An empty framer.
    pub fn new() -> Framer {
        Framer::default()
    }

    /// Bytes skipped so far because they were outside any telegram (damaged telegrams count
    /// one byte each: the framer resumes its search one byte later).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Bytes held that do not make a complete telegram yet.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Stream offset of the first byte not yet framed or skipped.
    pub fn position(&self) -> u64 {
        self.base + self.start as u64
    }

    /// Stream offset of the next byte [`Framer::push`] appends.
    pub fn stream_len(&self) -> u64 {
        self.base + self.buf.len() as u64
    }

    /// Drops every held byte (after a reconnection: a new stream starts).
    pub fn reset(&mut self) {
        self.base += self.buf.len() as u64;
        self.buf.clear();
        self.start = 0;
        self.last = None;
        self.ended = false;
    }

    /// Declares the last frame returned (since the last [`Framer::push`]) a false one: a
    /// CoLa-B checksum matches damaged bytes once in 256 times, so a telegram that frames but
    /// does not decode may be bytes of others. The search resumes one byte after its start,
    /// so the telegrams it swallowed are still found.
    pub fn reject_last(&mut self) {
        if let Some(i) = self.last.take() {
            self.skipped += 1;
            self.start = i + 1;
        }
    }

    /// Declares the end of the stream: from now on a telegram that cannot complete is an
    /// [`FrameError::Incomplete`] error and the search goes on one byte later (so a damaged
    /// length field at the end of a capture hides nothing after it).
    pub fn end_of_stream(&mut self) {
        self.ended = true;
    }

    /// Appends stream bytes; then call [`Framer::next_frame`] until it returns `None`.
    pub fn push(&mut self, bytes: &[u8]) {
        self.last = None;
        if self.start > 0 {
            self.base += self.start as u64;
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// The next complete telegram, a framing error (after which the search goes on), or `None`
    /// when the held bytes end before a telegram is complete.
    pub fn next_frame(&mut self) -> Option<Result<Frame<'_>, FrameError>> {
        let span = self.next_span()?;
        Some(span.map(|s| self.frame(&s)))
    }

    fn frame(&self, s: &Span) -> Frame<'_> {
        Frame {
            encoding: s.encoding,
            offset: s.offset,
            framed_len: s.framed_len,
            payload: &self.buf[s.payload.clone()],
        }
    }

    fn next_span(&mut self) -> Option<Result<Span, FrameError>> {
        loop {
            let rest = &self.buf[self.start..];
            let Some(pos) = rest.iter().position(|&b| b == STX) else {
                self.skipped += rest.len() as u64;
                self.start = self.buf.len();
                return None;
            };
            self.skipped += pos as u64;
            self.start += pos;
            let rest = &self.buf[self.start..];
            let offset = self.base + self.start as u64;
            let stx = rest.iter().take(4).take_while(|&&b| b == STX).count();
            if stx == 4 {
                if rest.len() < 8 {
                    return self.incomplete();
                }
                let length = u32::from_be_bytes([rest[4], rest[5], rest[6], rest[7]]);
                let len = length as usize;
                if len == 0 || len > MAX_PAYLOAD {
                    self.skip_one();
                    return Some(Err(FrameError::BadLength { offset, length }));
                }
                if let Some(&first) = rest.get(8) {
                    if first != b's' {
                        self.skip_one();
                        return Some(Err(FrameError::NotCommand { offset, first }));
                    }
                }
                if rest.len() < 9 + len {
                    return self.incomplete();
                }
                let payload_range = self.start + 8..self.start + 8 + len;
                let found = rest[8 + len];
                let computed = checksum(&rest[8..8 + len]);
                if found != computed {
                    let command = command_prefix(&rest[8..8 + len]);
                    self.skip_one();
                    return Some(Err(FrameError::Checksum {
                        offset,
                        command,
                        found,
                        computed,
                    }));
                }
                if let Some(at) = cola_b_header_in(&rest[8..8 + len]) {
                    // The length runs over the next telegram, whose bytes XOR to little (a
                    // checksum and the zero bytes of a length): a damaged length, not a
                    // telegram.
                    self.skip_one();
                    return Some(Err(FrameError::Overlap {
                        offset,
                        inner: offset + 8 + at as u64,
                    }));
                }
                if !looks_like_command(&rest[8..8 + len.min(4)]) {
                    let first = rest[8];
                    self.skip_one();
                    return Some(Err(FrameError::NotCommand { offset, first }));
                }
                self.last = Some(self.start);
                self.start += 9 + len;
                return Some(Ok(Span {
                    encoding: Encoding::ColaB,
                    offset,
                    framed_len: 9 + len,
                    payload: payload_range,
                }));
            }
            if stx == rest.len() {
                // Only STX bytes so far: the start of a CoLa-B telegram, or not; wait.
                return self.incomplete();
            }
            if stx > 1 {
                // `02 02 x`: only the last STX can start a CoLa-A telegram.
                self.skipped += (stx - 1) as u64;
                self.start += stx - 1;
                continue;
            }
            // One STX then a byte that is not STX: a CoLa-A candidate, accepted only if its
            // text starts like a command.
            let body = &rest[1..];
            let limit = body.len().min(MAX_PAYLOAD + 1);
            match body[..limit].iter().position(|&b| !(0x20..=0x7e).contains(&b)) {
                Some(n) if body[n] == ETX && looks_like_command(&body[..n]) => {
                    let range = self.start + 1..self.start + 1 + n;
                    self.last = Some(self.start);
                    self.start += n + 2;
                    return Some(Ok(Span {
                        encoding: Encoding::ColaA,
                        offset,
                        framed_len: n + 2,
                        payload: range,
                    }));
                }
                // Not text up to an ETX, or not a command: not a CoLa-A telegram.
                Some(_) => self.skip_one(),
                None if !looks_like_command_prefix(&body[..body.len().min(4)]) => self.skip_one(),
                None if body.len() > MAX_PAYLOAD => {
                    self.skip_one();
                    return Some(Err(FrameError::AsciiTooLong { offset }));
                }
                None => return self.incomplete(),
            }
        }
    }

    /// The held bytes end inside a candidate: wait for more, or after the end of the stream
    /// report it and search on one byte later.
    fn incomplete(&mut self) -> Option<Result<Span, FrameError>> {
        if !self.ended {
            return None;
        }
        let offset = self.base + self.start as u64;
        let pending = self.pending();
        if self.buf[self.start..].iter().all(|&b| b == STX) {
            self.skipped += pending as u64;
            self.start = self.buf.len();
        } else {
            self.skip_one();
        }
        Some(Err(FrameError::Incomplete { offset, pending }))
    }

    fn skip_one(&mut self) {
        self.skipped += 1;
        self.start += 1;
    }
}

/// Where `p` holds the start of a CoLa-B telegram (`02 02 02 02`, a length, `s`).
fn cola_b_header_in(p: &[u8]) -> Option<usize> {
    let mut from = 0;
    while let Some(i) = p[from..].windows(4).position(|w| w == COLA_B_START) {
        let at = from + i;
        if p.get(at + 8) == Some(&b's') {
            return Some(at);
        }
        from = at + 1;
    }
    None
}

/// Whether a short prefix (fewer than 4 bytes) could still become a command type.
fn looks_like_command_prefix(p: &[u8]) -> bool {
    p.iter().enumerate().all(|(i, &b)| match i {
        0 => b == b's',
        1 | 2 => b.is_ascii_alphabetic(),
        _ => b == b' ',
    })
}

/// The command at the start of a payload (type and name), lossy, for messages.
fn command_prefix(payload: &[u8]) -> String {
    let end = payload
        .iter()
        .enumerate()
        .filter(|&(_, &b)| b == b' ')
        .nth(1)
        .map_or(payload.len(), |(i, _)| i)
        .min(48);
    String::from_utf8_lossy(&payload[..end]).into_owned()
}

/// A framed telegram split into its command type, name and arguments.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Telegram<'a> {
    /// The framing.
    pub encoding: Encoding,
    /// Stream offset of the telegram.
    pub offset: u64,
    /// The command type: `sSN`, `sRA`, `sAN`, `sFA`, ...
    pub kind: &'a str,
    /// The command name (`LMDscandata`; empty for an `sFA` error code without a name).
    pub name: &'a str,
    /// The arguments (binary in CoLa-B, tokens in CoLa-A).
    pub args: &'a [u8],
}

impl<'a> Telegram<'a> {
    /// Splits a frame's payload. A payload too short for a command type gives `kind` and
    /// `name` empty and everything in `args`.
    pub fn split(frame: &Frame<'a>) -> Telegram<'a> {
        let p = frame.payload;
        let mut t = Telegram {
            encoding: frame.encoding,
            offset: frame.offset,
            kind: "",
            name: "",
            args: p,
        };
        if p.len() < 3 || !p[..3].iter().all(u8::is_ascii_alphabetic) {
            return t;
        }
        // The three bytes are ASCII letters.
        t.kind = std::str::from_utf8(&p[..3]).unwrap_or("");
        let rest = match p.get(3) {
            None => {
                t.args = &[];
                return t;
            }
            Some(b' ') => &p[4..],
            Some(_) => {
                t.args = &p[3..];
                return t;
            }
        };
        let n = rest.iter().position(|&b| b == b' ').unwrap_or(rest.len());
        if n > 0 && rest[..n].iter().all(u8::is_ascii_graphic) {
            t.name = std::str::from_utf8(&rest[..n]).unwrap_or("");
            t.args = rest.get(n + 1..).unwrap_or(&[]);
        } else {
            t.args = rest;
        }
        t
    }

    /// `kind name`, e.g. `sSN LMDscandata`.
    pub fn command(&self) -> String {
        format!("{} {}", self.kind, self.name)
    }

    /// Whether this is a scan: `sSN LMDscandata` (streamed) or `sRA LMDscandata` (polled).
    pub fn is_scan(&self) -> bool {
        self.name == "LMDscandata" && (self.kind == "sSN" || self.kind == "sRA")
    }
}

/// Why an `LMDscandata` telegram could not be decoded. Offsets are bytes into the telegram's
/// arguments (after `sSN LMDscandata `).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum ScanError {
    /// The telegram is not an `LMDscandata` scan.
    #[error("{command:?} is not an LMDscandata scan (sSN or sRA)")]
    NotScan {
        /// The telegram's command.
        command: String,
    },
    /// The telegram ends inside a field.
    #[error("`{field}` is past the end: needs {needed} more {unit} at offset {offset} of {len}")]
    Truncated {
        /// The field.
        field: &'static str,
        /// Offset of the field.
        offset: usize,
        /// Bytes (CoLa-B) or tokens (CoLa-A) the field needs.
        needed: usize,
        /// `bytes` or `tokens`.
        unit: &'static str,
        /// Length of the arguments, bytes.
        len: usize,
    },
    /// A CoLa-A token that is not a number of the field's type.
    #[error("`{field}` at offset {offset}: {token:?} is not {expected}")]
    BadToken {
        /// The field.
        field: &'static str,
        /// Offset of the token.
        offset: usize,
        /// The token (its first 24 characters).
        token: String,
        /// What the field holds.
        expected: &'static str,
    },
    /// More channels announced than the telegram holds.
    #[error("{bits}-bit channel count {declared} is beyond the telegram: channel {index} at offset {offset} {why}")]
    ChannelCount {
        /// 16 or 8.
        bits: u8,
        /// The announced count.
        declared: u16,
        /// The first channel that is not there (0-based).
        index: u16,
        /// Where it should start.
        offset: usize,
        /// What is there instead.
        why: &'static str,
    },
    /// A channel whose values run past the end of the telegram.
    #[error(
        "channel {name} ({bits}-bit) announces {n} values at offset {offset}: {needed} {unit} needed, {available} left"
    )]
    ChannelValues {
        /// The channel's name.
        name: String,
        /// 16 or 8.
        bits: u8,
        /// The announced count.
        n: u16,
        /// Offset of the first value.
        offset: usize,
        /// Bytes or tokens the values need.
        needed: usize,
        /// Bytes or tokens left.
        available: usize,
        /// `bytes` or `tokens`.
        unit: &'static str,
    },
    /// An on/off word of an optional block that is neither 0 nor 1.
    #[error("`{field}` at offset {offset} must be 0 or 1, is {value}")]
    BadFlag {
        /// The block's flag.
        field: &'static str,
        /// Its offset.
        offset: usize,
        /// Its value.
        value: u32,
    },
    /// Bytes left after the last block (the event info).
    #[error("{count} {unit} after the event info at offset {offset}")]
    Trailing {
        /// Where they start.
        offset: usize,
        /// How many.
        count: usize,
        /// `bytes` or `tokens`.
        unit: &'static str,
    },
}

/// Any error of [`ColaDecoder`]: a framing error, or a scan telegram that did not decode.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum ColaError {
    /// Damaged framing.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A well-framed scan telegram with a bad field.
    #[error("{encoding} telegram {command:?} at stream byte {offset}: {source}")]
    Scan {
        /// The framing.
        encoding: Encoding,
        /// The telegram's command (`sSN LMDscandata`).
        command: String,
        /// Stream offset of the telegram.
        offset: u64,
        /// What was wrong.
        #[source]
        source: ScanError,
    },
}

/// One encoder of a scan.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Encoder {
    /// Position, ticks.
    pub position: u32,
    /// Speed, ticks/mm.
    pub speed: u16,
}

/// One measurement channel of a scan.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Channel {
    /// `DIST1` .. `DIST5`, `RSSI1` .. `RSSI5`, `ANGL1`, `REFL1`, ...
    pub name: String,
    /// 16 or 8.
    pub bits: u8,
    /// The scale factor's IEEE 754 bits (as sent).
    pub scale_bits: u32,
    /// The scale offset's IEEE 754 bits (as sent).
    pub offset_bits: u32,
    /// Angle of the first value, 1/10000 degree.
    pub start_angle: i32,
    /// Angle between values, 1/10000 degree.
    pub step: u16,
    /// The raw values (8-bit channels widened).
    pub values: Vec<u16>,
}

impl Channel {
    /// The scale factor (value × scale + offset is the measurement: mm for `DIST`).
    pub fn scale(&self) -> f32 {
        f32::from_bits(self.scale_bits)
    }

    /// The scale offset.
    pub fn offset(&self) -> f32 {
        f32::from_bits(self.offset_bits)
    }

    /// Angle of the first value, degrees.
    pub fn start_angle_deg(&self) -> f64 {
        f64::from(self.start_angle) / 10_000.0
    }

    /// Angle between values, degrees.
    pub fn step_deg(&self) -> f64 {
        f64::from(self.step) / 10_000.0
    }

    /// The exact sum of the raw values.
    pub fn sum(&self) -> u64 {
        self.values.iter().map(|&v| u64::from(v)).sum()
    }

    /// Whether this is a distance channel (`DIST*`).
    pub fn is_distance(&self) -> bool {
        self.name.starts_with("DIST")
    }

    /// Whether this is a received-signal-strength channel (`RSSI*`).
    pub fn is_rssi(&self) -> bool {
        self.name.starts_with("RSSI")
    }
}

/// The position block: where the scanner is, in a coordinate system set in SOPAS.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Position {
    /// X, Y, Z position.
    pub xyz: [f32; 3],
    /// X, Y, Z rotation.
    pub rotation: [f32; 3],
    /// 0 none, 1 pitch, 2 roll, 3 free.
    pub rotation_type: u8,
    /// Whether the device name is transmitted (as the listing has it).
    pub transmits_name: u8,
}

/// The time block: the scanner's real-time clock when the scan was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct DateTime {
    /// Year (1970 ..).
    pub year: u16,
    /// Month 1 .. 12.
    pub month: u8,
    /// Day 1 .. 31.
    pub day: u8,
    /// Hour 0 .. 23.
    pub hour: u8,
    /// Minute 0 .. 59.
    pub minute: u8,
    /// Second 0 .. 59.
    pub second: u8,
    /// Microsecond 0 .. 999999.
    pub microsecond: u32,
}

/// The event block (a fast digital input edge).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct EventInfo {
    /// The event type (`FDIN`).
    pub kind: String,
    /// Encoder position at the event, ticks.
    pub encoder_position: u32,
    /// Time of the event, µs (scanner clock).
    pub time_us: u32,
    /// Angle of the event, 1/10000 degree.
    pub angle: i32,
}

/// One decoded `LMDscandata` scan. See the module docs for the fields.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ScanData {
    /// The framing it came in.
    pub encoding: Option<Encoding>,
    /// Whether it was a polled answer (`sRA`) rather than a streamed event (`sSN`).
    pub polled: bool,
    /// Telegram format version (1).
    pub version: u16,
    /// Device number (set in SOPAS).
    pub device_number: u16,
    /// Serial number.
    pub serial_number: u32,
    /// Device status bytes (`0 0` ok).
    pub device_status: [u8; 2],
    /// Telegrams the scanner finished.
    pub telegram_counter: u16,
    /// Scans the scanner made.
    pub scan_counter: u16,
    /// Scanner clock at the start of the scan, µs since power-up (wraps at 2^32).
    pub time_since_startup_us: u32,
    /// Scanner clock when the scan was handed to the output, µs.
    pub time_of_transmission_us: u32,
    /// Digital input status bytes.
    pub input_status: [u8; 2],
    /// Digital output status bytes.
    pub output_status: [u8; 2],
    /// The reserved word (the layer angle of a multi-layer scanner).
    pub reserved: u16,
    /// Scan frequency, 1/100 Hz.
    pub scan_frequency: u32,
    /// Measurement frequency, 100 Hz.
    pub measurement_frequency: u32,
    /// Encoders.
    pub encoders: Vec<Encoder>,
    /// The 16-bit channels, then the 8-bit channels.
    pub channels: Vec<Channel>,
    /// The position block.
    pub position: Option<Position>,
    /// The device name block.
    pub name: Option<String>,
    /// The comment block.
    pub comment: Option<String>,
    /// The time block.
    pub time: Option<DateTime>,
    /// The event block.
    pub event: Option<EventInfo>,
}

/// The optional blocks after the channels, read before they are stored.
#[derive(Default)]
struct Trailer {
    position: Option<Position>,
    name: Option<String>,
    comment: Option<String>,
    time: Option<DateTime>,
    event: Option<EventInfo>,
}

impl ScanData {
    /// Scan frequency, Hz.
    pub fn scan_frequency_hz(&self) -> f64 {
        f64::from(self.scan_frequency) / 100.0
    }

    /// The first channel called `name`.
    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.name == name)
    }

    /// The 16-bit channels.
    pub fn channels16(&self) -> impl Iterator<Item = &Channel> {
        self.channels.iter().filter(|c| c.bits == 16)
    }

    /// Decodes a scan telegram into `self`, reusing its allocations. On error `self` holds a
    /// partly decoded scan and must not be used.
    pub fn decode(&mut self, t: &Telegram<'_>) -> Result<(), ScanError> {
        if !t.is_scan() {
            return Err(ScanError::NotScan { command: t.command() });
        }
        self.encoding = Some(t.encoding);
        self.polled = t.kind == "sRA";
        match t.encoding {
            Encoding::ColaB => self.decode_fields(&mut Bin { b: t.args, pos: 0 }),
            Encoding::ColaA => self.decode_fields(&mut Ascii { b: t.args, pos: 0 }),
        }
    }

    fn decode_fields<F: Fields>(&mut self, f: &mut F) -> Result<(), ScanError> {
        self.version = f.u16("version")?;
        self.device_number = f.u16("device number")?;
        self.serial_number = f.u32("serial number")?;
        self.device_status = [f.u8("device status")?, f.u8("device status")?];
        self.telegram_counter = f.u16("telegram counter")?;
        self.scan_counter = f.u16("scan counter")?;
        self.time_since_startup_us = f.u32("time since startup")?;
        self.time_of_transmission_us = f.u32("time of transmission")?;
        self.input_status = [f.u8("input status")?, f.u8("input status")?];
        self.output_status = [f.u8("output status")?, f.u8("output status")?];
        self.reserved = f.u16("reserved (layer angle)")?;
        self.scan_frequency = f.u32("scan frequency")?;
        self.measurement_frequency = f.u32("measurement frequency")?;
        let encoders = f.u16("encoder count")?;
        self.encoders.clear();
        for _ in 0..encoders {
            let position = f.u32("encoder position")?;
            let speed = f.u16("encoder speed")?;
            self.encoders.push(Encoder { position, speed });
        }
        let mut used = 0;
        for bits in [16u8, 8] {
            let field = if bits == 16 {
                "16-bit channel count"
            } else {
                "8-bit channel count"
            };
            let declared = f.u16(field)?;
            for index in 0..declared {
                if used == self.channels.len() {
                    self.channels.push(Channel::default());
                }
                let c = &mut self.channels[used];
                used += 1;
                read_channel(f, c, bits, declared, index)?;
            }
        }
        self.channels.truncate(used);
        let t = read_trailer(f)?;
        if !f.at_end() {
            return Err(f.trailing());
        }
        self.position = t.position;
        self.name = t.name;
        self.comment = t.comment;
        self.time = t.time;
        self.event = t.event;
        Ok(())
    }
}

fn read_channel<F: Fields>(f: &mut F, c: &mut Channel, bits: u8, declared: u16, index: u16) -> Result<(), ScanError> {
    let offset = f.offset();
    let missing = |why| ScanError::ChannelCount {
        bits,
        declared,
        index,
        offset,
        why,
    };
    if f.at_end() {
        return Err(missing("is past the end"));
    }
    match f.name(&mut c.name) {
        Ok(()) => {}
        Err(ScanError::Truncated { .. }) => return Err(missing("is past the end")),
        Err(e) => return Err(e),
    }
    if c.name.len() != 5 || !c.name.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Err(missing("does not start with a channel name"));
    }
    c.bits = bits;
    c.scale_bits = f.real("scale factor")?;
    c.offset_bits = f.real("scale offset")?;
    c.start_angle = f.i32("start angle")?;
    c.step = f.u16("angular step")?;
    let n = f.u16("value count")?;
    let offset = f.offset();
    let (needed, available) = f.room(usize::from(n), usize::from(bits / 8));
    if needed > available {
        return Err(ScanError::ChannelValues {
            name: c.name.clone(),
            bits,
            n,
            offset,
            needed,
            available,
            unit: F::UNIT,
        });
    }
    c.values.clear();
    c.values.reserve(usize::from(n));
    match f.values(bits, usize::from(n), &mut c.values) {
        Err(ScanError::Truncated { .. }) => Err(ScanError::ChannelValues {
            name: c.name.clone(),
            bits,
            n,
            offset,
            needed: usize::from(n),
            available: c.values.len(),
            unit: F::UNIT,
        }),
        r => r,
    }
}

fn flag<F: Fields>(f: &mut F, field: &'static str) -> Result<bool, ScanError> {
    let offset = f.offset();
    match f.u16(field)? {
        0 => Ok(false),
        1 => Ok(true),
        v => Err(ScanError::BadFlag {
            field,
            offset,
            value: u32::from(v),
        }),
    }
}

fn read_trailer<F: Fields>(f: &mut F) -> Result<Trailer, ScanError> {
    let mut t = Trailer::default();
    if flag(f, "position flag")? {
        t.position = Some(Position {
            xyz: [f.f32("x position")?, f.f32("y position")?, f.f32("z position")?],
            rotation: [f.f32("x rotation")?, f.f32("y rotation")?, f.f32("z rotation")?],
            rotation_type: f.u8("rotation type")?,
            transmits_name: f.u8("transmits name")?,
        });
    }
    if flag(f, "name flag")? {
        let n = f.u8("name length")?;
        t.name = Some(f.text(usize::from(n), "device name")?);
    }
    if flag(f, "comment flag")? {
        let n = f.u8("comment length")?;
        t.comment = Some(f.text(usize::from(n), "comment")?);
    }
    if flag(f, "time flag")? {
        t.time = Some(DateTime {
            year: f.u16("year")?,
            month: f.u8("month")?,
            day: f.u8("day")?,
            hour: f.u8("hour")?,
            minute: f.u8("minute")?,
            second: f.u8("second")?,
            microsecond: f.u32("microsecond")?,
        });
    }
    if flag(f, "event flag")? {
        t.event = Some(EventInfo {
            kind: f.text(4, "event type")?,
            encoder_position: f.u32("event encoder position")?,
            time_us: f.u32("event time")?,
            angle: f.i32("event angle")?,
        });
    }
    Ok(t)
}

/// The field reader of one encoding.
trait Fields {
    const UNIT: &'static str;
    fn offset(&self) -> usize;
    fn at_end(&self) -> bool;
    fn trailing(&self) -> ScanError;
    fn u8(&mut self, field: &'static str) -> Result<u8, ScanError>;
    fn u16(&mut self, field: &'static str) -> Result<u16, ScanError>;
    fn u32(&mut self, field: &'static str) -> Result<u32, ScanError>;
    fn i32(&mut self, field: &'static str) -> Result<i32, ScanError>;
    /// A real as its IEEE 754 bits.
    fn real(&mut self, field: &'static str) -> Result<u32, ScanError>;
    fn f32(&mut self, field: &'static str) -> Result<f32, ScanError> {
        self.real(field).map(f32::from_bits)
    }
    /// A channel name into `out`.
    fn name(&mut self, out: &mut String) -> Result<(), ScanError>;
    /// A string of `n` bytes.
    fn text(&mut self, n: usize, field: &'static str) -> Result<String, ScanError>;
    /// (needed, available) units for `n` values of `width` bytes.
    fn room(&self, n: usize, width: usize) -> (usize, usize);
    /// `n` values of `bits` bits (checked by `room` first).
    fn values(&mut self, bits: u8, n: usize, out: &mut Vec<u16>) -> Result<(), ScanError>;
}

/// CoLa-B arguments: big-endian binary.
struct Bin<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Bin<'a> {
    fn take<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], ScanError> {
        let s = self.bytes(N, field)?;
        let mut a = [0; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    fn bytes(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], ScanError> {
        if self.b.len() - self.pos < n {
            return Err(ScanError::Truncated {
                field,
                offset: self.pos,
                needed: n,
                unit: "bytes",
                len: self.b.len(),
            });
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
}

impl Fields for Bin<'_> {
    const UNIT: &'static str = "bytes";

    fn offset(&self) -> usize {
        self.pos
    }
    fn at_end(&self) -> bool {
        self.pos == self.b.len()
    }
    fn trailing(&self) -> ScanError {
        ScanError::Trailing {
            offset: self.pos,
            count: self.b.len() - self.pos,
            unit: "bytes",
        }
    }
    fn u8(&mut self, field: &'static str) -> Result<u8, ScanError> {
        Ok(self.take::<1>(field)?[0])
    }
    fn u16(&mut self, field: &'static str) -> Result<u16, ScanError> {
        Ok(u16::from_be_bytes(self.take(field)?))
    }
    fn u32(&mut self, field: &'static str) -> Result<u32, ScanError> {
        Ok(u32::from_be_bytes(self.take(field)?))
    }
    fn i32(&mut self, field: &'static str) -> Result<i32, ScanError> {
        Ok(i32::from_be_bytes(self.take(field)?))
    }
    fn real(&mut self, field: &'static str) -> Result<u32, ScanError> {
        self.u32(field)
    }
    fn name(&mut self, out: &mut String) -> Result<(), ScanError> {
        let b = self.bytes(5, "channel name")?;
        out.clear();
        out.extend(b.iter().map(|&c| if c.is_ascii() { c as char } else { '?' }));
        Ok(())
    }
    fn text(&mut self, n: usize, field: &'static str) -> Result<String, ScanError> {
        Ok(String::from_utf8_lossy(self.bytes(n, field)?).into_owned())
    }
    fn room(&self, n: usize, width: usize) -> (usize, usize) {
        (n * width, self.b.len() - self.pos)
    }
    fn values(&mut self, bits: u8, n: usize, out: &mut Vec<u16>) -> Result<(), ScanError> {
        if bits == 16 {
            let b = self.bytes(2 * n, "channel values")?;
            out.extend(b.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])));
        } else {
            let b = self.bytes(n, "channel values")?;
            out.extend(b.iter().map(|&v| u16::from(v)));
        }
        Ok(())
    }
}

/// CoLa-A arguments: space-separated tokens.
struct Ascii<'a> {
    b: &'a [u8],
    pos: usize,
}

/// A CoLa-A number: hexadecimal, or decimal with a sign.
fn parse_number(tok: &[u8]) -> Option<i64> {
    let s = std::str::from_utf8(tok).ok()?;
    match tok.first()? {
        b'+' | b'-' => s.parse::<i64>().ok(),
        _ if tok.len() <= 16 => u64::from_str_radix(s, 16).ok().and_then(|v| i64::try_from(v).ok()),
        _ => None,
    }
}

impl<'a> Ascii<'a> {
    fn skip_spaces(&mut self) {
        while self.b.get(self.pos) == Some(&b' ') {
            self.pos += 1;
        }
    }

    fn token(&mut self, field: &'static str) -> Result<(&'a [u8], usize), ScanError> {
        self.skip_spaces();
        let start = self.pos;
        let n = self.b[start..]
            .iter()
            .position(|&c| c == b' ')
            .unwrap_or(self.b.len() - start);
        if n == 0 {
            return Err(ScanError::Truncated {
                field,
                offset: start,
                needed: 1,
                unit: "tokens",
                len: self.b.len(),
            });
        }
        self.pos += n;
        Ok((&self.b[start..start + n], start))
    }

    fn number(&mut self, field: &'static str, min: i64, max: i64, expected: &'static str) -> Result<i64, ScanError> {
        let (tok, offset) = self.token(field)?;
        match parse_number(tok) {
            Some(v) if (min..=max).contains(&v) => Ok(v),
            _ => Err(ScanError::BadToken {
                field,
                offset,
                token: String::from_utf8_lossy(&tok[..tok.len().min(24)]).into_owned(),
                expected,
            }),
        }
    }

    fn tokens_left(&self) -> usize {
        self.b[self.pos..]
            .split(|&c| c == b' ')
            .filter(|t| !t.is_empty())
            .count()
    }
}

impl Fields for Ascii<'_> {
    const UNIT: &'static str = "tokens";

    fn offset(&self) -> usize {
        self.pos
    }
    fn at_end(&self) -> bool {
        self.b[self.pos..].iter().all(|&c| c == b' ')
    }
    fn trailing(&self) -> ScanError {
        ScanError::Trailing {
            offset: self.pos,
            count: self.tokens_left(),
            unit: "tokens",
        }
    }
    fn u8(&mut self, field: &'static str) -> Result<u8, ScanError> {
        Ok(self.number(field, 0, 0xff, "an 8-bit unsigned number")? as u8)
    }
    fn u16(&mut self, field: &'static str) -> Result<u16, ScanError> {
        Ok(self.number(field, 0, 0xffff, "a 16-bit unsigned number")? as u16)
    }
    fn u32(&mut self, field: &'static str) -> Result<u32, ScanError> {
        Ok(self.number(field, 0, 0xffff_ffff, "a 32-bit unsigned number")? as u32)
    }
    fn i32(&mut self, field: &'static str) -> Result<i32, ScanError> {
        // Hexadecimal is the two's complement bits; a signed decimal is the value.
        let v = self.number(field, i64::from(i32::MIN), 0xffff_ffff, "a 32-bit number")?;
        Ok(if v > i64::from(i32::MAX) {
            v as u32 as i32
        } else {
            v as i32
        })
    }
    fn real(&mut self, field: &'static str) -> Result<u32, ScanError> {
        let (tok, offset) = self.token(field)?;
        let bad = || ScanError::BadToken {
            field,
            offset,
            token: String::from_utf8_lossy(&tok[..tok.len().min(24)]).into_owned(),
            expected: "a real (8 hex digits of its bits, or a signed decimal)",
        };
        match tok[0] {
            b'+' | b'-' => std::str::from_utf8(tok)
                .ok()
                .and_then(|s| s.parse::<f32>().ok())
                .map(f32::to_bits)
                .ok_or_else(bad),
            _ if tok.len() <= 8 => std::str::from_utf8(tok)
                .ok()
                .and_then(|s| u32::from_str_radix(s, 16).ok())
                .ok_or_else(bad),
            _ => Err(bad()),
        }
    }
    fn name(&mut self, out: &mut String) -> Result<(), ScanError> {
        let (tok, _) = self.token("channel name")?;
        out.clear();
        out.extend(tok.iter().map(|&c| c as char));
        Ok(())
    }
    fn text(&mut self, n: usize, field: &'static str) -> Result<String, ScanError> {
        // One separating space, then exactly `n` bytes (a name may hold spaces).
        if self.b.get(self.pos) == Some(&b' ') {
            self.pos += 1;
        }
        if self.b.len() - self.pos < n {
            return Err(ScanError::Truncated {
                field,
                offset: self.pos,
                needed: n - (self.b.len() - self.pos),
                unit: "bytes",
                len: self.b.len(),
            });
        }
        let s = String::from_utf8_lossy(&self.b[self.pos..self.pos + n]).into_owned();
        self.pos += n;
        Ok(s)
    }
    fn room(&self, n: usize, _width: usize) -> (usize, usize) {
        // Counting every token left would make a scan quadratic; a value takes at least two
        // bytes (a digit and a space, the last one only a digit).
        let left = self.b.len() - self.pos;
        if 2 * n <= left + 1 {
            (n, n)
        } else {
            (n, self.tokens_left())
        }
    }
    fn values(&mut self, bits: u8, n: usize, out: &mut Vec<u16>) -> Result<(), ScanError> {
        let max = if bits == 16 { 0xffff } else { 0xff };
        for _ in 0..n {
            let (tok, offset) = self.token("channel values")?;
            match parse_number(tok) {
                Some(v) if (0..=max).contains(&v) => out.push(v as u16),
                _ => {
                    return Err(ScanError::BadToken {
                        field: "channel values",
                        offset,
                        token: String::from_utf8_lossy(&tok[..tok.len().min(24)]).into_owned(),
                        expected: if bits == 16 { "a 16-bit value" } else { "an 8-bit value" },
                    })
                }
            }
        }
        Ok(())
    }
}

/// Encodes a scan as the arguments of an `LMDscandata` telegram in `encoding` (the inverse of
/// [`ScanData::decode`]). For tests, fake scanners and
/// benchmarks.
pub fn encode_scan_args(s: &ScanData, encoding: Encoding) -> Vec<u8> {
    let mut w = Writer {
        out: Vec::new(),
        ascii: encoding == Encoding::ColaA,
    };
    w.u16(s.version);
    w.u16(s.device_number);
    w.u32(s.serial_number);
    w.u8(s.device_status[0]);
    w.u8(s.device_status[1]);
    w.u16(s.telegram_counter);
    w.u16(s.scan_counter);
    w.u32(s.time_since_startup_us);
    w.u32(s.time_of_transmission_us);
    w.u8(s.input_status[0]);
    w.u8(s.input_status[1]);
    w.u8(s.output_status[0]);
    w.u8(s.output_status[1]);
    w.u16(s.reserved);
    w.u32(s.scan_frequency);
    w.u32(s.measurement_frequency);
    w.u16(s.encoders.len() as u16);
    for e in &s.encoders {
        w.u32(e.position);
        w.u16(e.speed);
    }
    for bits in [16u8, 8] {
        let chans: Vec<&Channel> = s.channels.iter().filter(|c| c.bits == bits).collect();
        w.u16(chans.len() as u16);
        for c in chans {
            w.raw_token(c.name.as_bytes());
            w.u32(c.scale_bits);
            w.u32(c.offset_bits);
            w.u32(c.start_angle as u32);
            w.u16(c.step);
            w.u16(c.values.len() as u16);
            for &v in &c.values {
                if bits == 16 {
                    w.u16(v);
                } else {
                    w.u8(v as u8);
                }
            }
        }
    }
    w.u16(u16::from(s.position.is_some()));
    if let Some(p) = &s.position {
        for v in p.xyz.iter().chain(&p.rotation) {
            w.u32(v.to_bits());
        }
        w.u8(p.rotation_type);
        w.u8(p.transmits_name);
    }
    w.u16(u16::from(s.name.is_some()));
    if let Some(n) = &s.name {
        w.u8(n.len() as u8);
        w.text(n.as_bytes());
    }
    w.u16(u16::from(s.comment.is_some()));
    if let Some(c) = &s.comment {
        w.u8(c.len() as u8);
        w.text(c.as_bytes());
    }
    w.u16(u16::from(s.time.is_some()));
    if let Some(t) = &s.time {
        w.u16(t.year);
        w.u8(t.month);
        w.u8(t.day);
        w.u8(t.hour);
        w.u8(t.minute);
        w.u8(t.second);
        w.u32(t.microsecond);
    }
    w.u16(u16::from(s.event.is_some()));
    if let Some(e) = &s.event {
        w.text(e.kind.as_bytes());
        w.u32(e.encoder_position);
        w.u32(e.time_us);
        w.u32(e.angle as u32);
    }
    w.out
}

/// Encodes a whole framed `kind LMDscandata` telegram (`kind`: `sSN` or `sRA`).
pub fn encode_scan(s: &ScanData, encoding: Encoding, kind: &str) -> Vec<u8> {
    let mut payload = format!("{kind} LMDscandata ").into_bytes();
    payload.extend_from_slice(&encode_scan_args(s, encoding));
    frame(encoding, &payload)
}

struct Writer {
    out: Vec<u8>,
    ascii: bool,
}

impl Writer {
    fn sep(&mut self) {
        if !self.out.is_empty() {
            self.out.push(b' ');
        }
    }
    fn hex(&mut self, v: u32) {
        self.sep();
        self.out.extend_from_slice(format!("{v:X}").as_bytes());
    }
    fn u8(&mut self, v: u8) {
        if self.ascii {
            self.hex(u32::from(v))
        } else {
            self.out.push(v)
        }
    }
    fn u16(&mut self, v: u16) {
        if self.ascii {
            self.hex(u32::from(v))
        } else {
            self.out.extend_from_slice(&v.to_be_bytes())
        }
    }
    fn u32(&mut self, v: u32) {
        if self.ascii {
            self.hex(v)
        } else {
            self.out.extend_from_slice(&v.to_be_bytes())
        }
    }
    fn raw_token(&mut self, b: &[u8]) {
        if self.ascii {
            self.sep();
        }
        self.out.extend_from_slice(b);
    }
    fn text(&mut self, b: &[u8]) {
        self.raw_token(b)
    }
}

/// What [`ColaDecoder::next_event`] found.
#[derive(Debug)]
pub enum Event<'a> {
    /// A scan telegram, decoded.
    Scan {
        /// The telegram (command and stream offset).
        telegram: Telegram<'a>,
        /// The scan (valid until the next call).
        scan: &'a ScanData,
    },
    /// Any other telegram (an answer, an error, another event), by name.
    Telegram(Telegram<'a>),
}

/// A CoLa byte stream in, telegrams and decoded scans out: a [`Framer`] and a reused
/// [`ScanData`].
#[derive(Debug, Default)]
pub struct ColaDecoder {
    framer: Framer,
    scan: ScanData,
}

impl ColaDecoder {
    /// A decoder at the start of a stream.
    pub fn new() -> ColaDecoder {
        ColaDecoder::default()
    }

    /// The framer (for its counters).
    pub fn framer(&self) -> &Framer {
        &self.framer
    }

    /// Appends stream bytes; then call [`ColaDecoder::next_event`] until it returns `None`.
    pub fn push(&mut self, bytes: &[u8]) {
        self.framer.push(bytes)
    }

    /// Drops held bytes: a new stream (connection) starts.
    pub fn reset(&mut self) {
        self.framer.reset()
    }

    /// Declares the end of the stream (see [`Framer::end_of_stream`]); then call
    /// [`ColaDecoder::next_event`] until it returns `None` for what the held bytes still hold.
    pub fn end_of_stream(&mut self) {
        self.framer.end_of_stream()
    }

    /// The next telegram or scan, an error (the stream goes on after it), or `None` when more
    /// bytes are needed.
    pub fn next_event(&mut self) -> Option<Result<Event<'_>, ColaError>> {
        let span = match self.framer.next_span()? {
            Ok(s) => s,
            Err(e) => return Some(Err(e.into())),
        };
        let decoded = {
            let telegram = Telegram::split(&self.framer.frame(&span));
            if !telegram.is_scan() {
                None
            } else {
                Some(self.scan.decode(&telegram).map_err(|source| ColaError::Scan {
                    encoding: telegram.encoding,
                    command: telegram.command(),
                    offset: telegram.offset,
                    source,
                }))
            }
        };
        match decoded {
            None => Some(Ok(Event::Telegram(Telegram::split(&self.framer.frame(&span))))),
            Some(Ok(())) => Some(Ok(Event::Scan {
                telegram: Telegram::split(&self.framer.frame(&span)),
                scan: &self.scan,
            })),
            Some(Err(e)) => {
                // A telegram that frames but does not decode may be a false frame over other
                // telegrams' bytes: search again from its second byte.
                self.framer.reject_last();
                Some(Err(e))
            }
        }
    }
}

/// Decodes a whole byte stream: every scan (cloned) and every error, in stream order, plus
/// the commands of the other telegrams.
pub fn decode_stream(bytes: &[u8]) -> StreamSummary {
    let mut d = ColaDecoder::new();
    d.push(bytes);
    let mut s = StreamSummary::default();
    for end in [false, true] {
        if end {
            d.end_of_stream();
        }
        while let Some(r) = d.next_event() {
            match r {
                Ok(Event::Scan { scan, .. }) => s.scans.push(scan.clone()),
                Ok(Event::Telegram(t)) => s.other.push(t.command()),
                Err(e) => s.errors.push(e),
            }
        }
    }
    s.skipped = d.framer().skipped();
    s
}

/// What [`decode_stream`] found.
#[derive(Debug, Default, Clone)]
pub struct StreamSummary {
    /// The scans.
    pub scans: Vec<ScanData>,
    /// The commands (`sAN SetAccessMode`) of the telegrams that were not scans.
    pub other: Vec<String>,
    /// Every error, in stream order.
    pub errors: Vec<ColaError>,
    /// Bytes outside any telegram.
    pub skipped: u64,
}
