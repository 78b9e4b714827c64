//! The wire format: the only definition of how syncscan messages look in a Multi-Buffer slot,
//! a recording or a network packet.
//!
//! # Layout
//! Every message is little-endian and 8-byte aligned: a fixed 48-byte [`Header`], then a typed
//! header, then the arrays. The total length is padded to a multiple of 8.
//!
//! ```text
//! offset size  field
//!  0     4     magic "SSCN"
//!  4     2     version (1)
//!  6     2     message type (MsgType)
//!  8     4     sensor id
//! 12     1     sync kind (1 h-synced, 2 s-synced, 3 unsynced)
//! 13     1     flags (0)
//! 14     2     reserved (0)
//! 16     8     sequence
//! 24     8     stamp: acquisition instant, i64 ns of the global clock
//! 32     8     payload length in bytes (typed header + arrays, without trailing padding)
//! 40     4     reserved (0)
//! 44     4     CRC-32 (IEEE) of bytes 0..44
//! 48     ...   payload
//! ```
//!
//! Payloads (offsets relative to the payload start, which is 8-aligned):
//! - `RangeImage`: `nu: u32, nv: u32`, then `nu * nv` f32 distances, row-major.
//! - `Pose`: `quality: f32, reserved: u32`, then `world_T_local` as 16 f64, row-major 4x4.
//! - `Image`: `width, height, stride, format: u32`, then `stride * height` bytes.
//! - `PointBatch`: `count: u32, flags: u32, origin: [f64; 3]`, then `count` `[f32; 3]`, then
//!   with flag bit 0 ([`POINT_BATCH_INTENSITY`]) `count` f32 intensities (the sensor's
//!   units, as the source gives them).
//! - `SyncPulse`: `index: u64, global_time: i64`.
//! - `Bytes`: opaque bytes.
//! - `MeshChunk`: `key: [i32; 3], flags, vertex count V, triangle count T: u32`, then V u64
//!   weld keys, V `[f32; 3]` positions, T `[u32; 3]` triangles, V `[u8; 3]` colours (see
//!   [`mesh_chunk`]); V = T = 0 removes the chunk.
//! - `Imu`: 37 f64: orientation `[x, y, z, w]`, its 3 x 3 covariance (row-major), angular
//!   velocity (rad/s), its covariance, linear acceleration (m/s^2), its covariance: ROS
//!   `sensor_msgs/Imu`'s fields in its order (covariance element 0 = -1: not estimated).
//! - `GnssFix`: `status: i8, covariance_type: u8, service: u16, reserved: u32`, then latitude,
//!   longitude (degrees), altitude (m above the WGS 84 ellipsoid) and the 3 x 3 position
//!   covariance (east-north-up, m^2) as f64: ROS `sensor_msgs/NavSatFix`'s fields.
//! - `SensorInfo`: a 224-byte fixed part (see [`sensor_info`]), the name padded to 8, and for
//!   ray-table models the origins and then the directions, each padded to 8.
//!
//! # Encoding and decoding
//! [`encode`] writes a [`Message`] into a caller-provided `&mut [u8]` (a Multi-Buffer slot);
//! [`encode_range_image_with`] and [`encode_image_with`] let a driver fill the arrays in place.
//! [`decode`] validates the header, every length and every offset, and returns a [`Message`]
//! whose arrays borrow from the input (bytemuck casts; the input must be aligned for them, as
//! slots and [`AlignedBuf`] are). Malformed input gives a [`DecodeError`] saying what is wrong;
//! decoding never panics.

mod cursor;
pub mod mesh_chunk;
pub mod sensor_info;

use std::borrow::Cow;

use crate::geometry::{Pose, PoseError, PoseSample};
use crate::image::{image_bytes, ImageError, ImageView, PixelFormat};
use crate::points::PointBatchView;
use crate::range::{MappingError, RangeImageView, MAX_CELLS};
use crate::sensor::SensorInfo;
use crate::time::{Stamp, SyncKind};
use cursor::{pad8, Reader, Writer};
pub use mesh_chunk::MeshChunkView;

/// The magic number, the bytes `SSCN`.
pub const MAGIC: u32 = u32::from_le_bytes(*b"SSCN");
/// The wire format version this build reads and writes.
pub const VERSION: u16 = 1;
/// Length of the fixed header.
pub const HEADER_LEN: usize = 48;
/// Alignment of messages, payloads and arrays.
pub const ALIGN: usize = 8;

/// The type of a message.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
#[repr(u16)]
#[non_exhaustive]
pub enum MsgType {
    /// [`SensorInfo`] of a stream.
    SensorInfo = 1,
    /// A range image.
    RangeImage = 2,
    /// A pose sample.
    Pose = 3,
    /// A camera image.
    Image = 4,
    /// World points with the sensor origin.
    PointBatch = 5,
    /// A sync bridge pulse (index and global time).
    SyncPulse = 6,
    /// Opaque bytes.
    Bytes = 7,
    /// One chunk of an incremental surface mesh (or its removal).
    MeshChunk = 8,
    /// An inertial measurement.
    Imu = 9,
    /// A satellite navigation fix.
    GnssFix = 10,
}

impl MsgType {
    /// The type of a wire code.
    pub const fn from_code(code: u16) -> Option<MsgType> {
        Some(match code {
            1 => MsgType::SensorInfo,
            2 => MsgType::RangeImage,
            3 => MsgType::Pose,
            4 => MsgType::Image,
            5 => MsgType::PointBatch,
            6 => MsgType::SyncPulse,
            7 => MsgType::Bytes,
            8 => MsgType::MeshChunk,
            9 => MsgType::Imu,
            10 => MsgType::GnssFix,
            _ => return None,
        })
    }

    /// A short lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            MsgType::SensorInfo => "sensor_info",
            MsgType::RangeImage => "range_image",
            MsgType::Pose => "pose",
            MsgType::Image => "image",
            MsgType::PointBatch => "point_batch",
            MsgType::SyncPulse => "sync_pulse",
            MsgType::Bytes => "bytes",
            MsgType::MeshChunk => "mesh_chunk",
            MsgType::Imu => "imu",
            MsgType::GnssFix => "gnss_fix",
        }
    }
}

/// The per-message fields of the header that the sender chooses.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Meta {
    /// The sensor that produced the message.
    pub sensor_id: u32,
    /// The sender's sequence number (consecutive per stream).
    pub sequence: u64,
    /// Acquisition instant on the global clock.
    pub stamp: Stamp,
    /// How the stamp was obtained.
    pub sync: SyncKind,
}

/// A decoded fixed header.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// The message type.
    pub msg_type: MsgType,
    /// Sender-chosen fields.
    pub meta: Meta,
    /// Length of the payload in bytes.
    pub payload_len: usize,
}

impl Header {
    /// Length of the whole message including trailing padding.
    pub fn message_len(&self) -> usize {
        pad8(HEADER_LEN + self.payload_len)
    }
}

/// The pose payload: quality and `world_T_local` (sensor id and stamp are in the header).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct PoseMsg {
    /// Quality in `[0, 1]`; 0 = not valid.
    pub quality: f32,
    /// The measured transform.
    pub world_t_local: Pose,
}

/// A sync bridge pulse: the pulse index and its instant on the global clock.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct SyncPulse {
    /// Index of the pulse since the bridge started.
    pub index: u64,
    /// The pulse's instant on the global clock.
    pub global_time: Stamp,
}

/// An inertial measurement (the fields of ROS `sensor_msgs/Imu` without its header).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct ImuMsg {
    /// Orientation quaternion `[x, y, z, w]` (all 0 when the sensor gives none).
    pub orientation_xyzw: [f64; 4],
    /// Row-major 3 x 3 orientation covariance (element 0 = -1: no orientation estimate).
    pub orientation_covariance: [f64; 9],
    /// Angular velocity, rad/s.
    pub angular_velocity: [f64; 3],
    /// Row-major 3 x 3 angular velocity covariance.
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration, m/s^2.
    pub linear_acceleration: [f64; 3],
    /// Row-major 3 x 3 linear acceleration covariance.
    pub linear_acceleration_covariance: [f64; 9],
}

/// A satellite navigation fix (the fields of ROS `sensor_msgs/NavSatFix` without its header).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct GnssFixMsg {
    /// -1 no fix, 0 fix, 1 SBAS-augmented, 2 GBAS-augmented.
    pub status: i8,
    /// Bit mask of the services used (1 GPS, 2 GLONASS, 4 COMPASS, 8 GALILEO).
    pub service: u16,
    /// Degrees north.
    pub latitude_deg: f64,
    /// Degrees east.
    pub longitude_deg: f64,
    /// Metres above the WGS 84 ellipsoid.
    pub altitude_m: f64,
    /// Row-major 3 x 3 position covariance in east-north-up, m^2.
    pub position_covariance: [f64; 9],
    /// 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    pub covariance_type: u8,
}

const IMU_PAYLOAD: usize = 37 * 8;
const GNSS_FIX_PAYLOAD: usize = 8 + 12 * 8;

/// Flag bit of a point batch: per-point intensities follow the points.
pub const POINT_BATCH_INTENSITY: u32 = 1;

/// One message, borrowing its arrays (from the encoder's caller or from the decoded buffer).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Message<'a> {
    /// A stream's sensor description.
    SensorInfo(Cow<'a, SensorInfo>),
    /// A range image.
    RangeImage(RangeImageView<'a>),
    /// A pose sample.
    Pose(PoseMsg),
    /// A camera image.
    Image(ImageView<'a>),
    /// World points with the sensor origin.
    PointBatch(PointBatchView<'a>),
    /// A sync bridge pulse.
    SyncPulse(SyncPulse),
    /// Opaque bytes.
    Bytes(&'a [u8]),
    /// One chunk of an incremental surface mesh (or its removal).
    MeshChunk(MeshChunkView<'a>),
    /// An inertial measurement.
    Imu(ImuMsg),
    /// A satellite navigation fix.
    GnssFix(GnssFixMsg),
}

impl Message<'_> {
    /// The message type.
    pub fn msg_type(&self) -> MsgType {
        match self {
            Message::SensorInfo(_) => MsgType::SensorInfo,
            Message::RangeImage(_) => MsgType::RangeImage,
            Message::Pose(_) => MsgType::Pose,
            Message::Image(_) => MsgType::Image,
            Message::PointBatch(_) => MsgType::PointBatch,
            Message::SyncPulse(_) => MsgType::SyncPulse,
            Message::Bytes(_) => MsgType::Bytes,
            Message::MeshChunk(_) => MsgType::MeshChunk,
            Message::Imu(_) => MsgType::Imu,
            Message::GnssFix(_) => MsgType::GnssFix,
        }
    }

    /// The payload length this message encodes to.
    pub fn payload_len(&self) -> usize {
        match self {
            Message::SensorInfo(info) => sensor_info::payload_len(info),
            Message::RangeImage(r) => 8 + 4 * r.data().len(),
            Message::Pose(_) => POSE_PAYLOAD,
            Message::Image(img) => 16 + img.data.len(),
            Message::PointBatch(p) => 32 + 12 * p.points.len() + 4 * p.intensity.len(),
            Message::SyncPulse(_) => 16,
            Message::Bytes(b) => b.len(),
            Message::MeshChunk(c) => c.payload_len(),
            Message::Imu(_) => IMU_PAYLOAD,
            Message::GnssFix(_) => GNSS_FIX_PAYLOAD,
        }
    }

    /// The total encoded length, including the header and trailing padding.
    pub fn encoded_len(&self) -> usize {
        pad8(HEADER_LEN + self.payload_len())
    }
}

impl PoseSample {
    /// The message and header fields of this sample.
    pub fn to_message(&self, sequence: u64, sync: SyncKind) -> (Meta, Message<'static>) {
        let meta = Meta {
            sensor_id: self.sensor_id,
            sequence,
            stamp: self.stamp,
            sync,
        };
        (
            meta,
            Message::Pose(PoseMsg {
                quality: self.quality,
                world_t_local: self.world_t_local,
            }),
        )
    }

    /// The sample carried by a decoded pose message.
    pub fn from_message(header: &Header, msg: &PoseMsg) -> PoseSample {
        PoseSample {
            sensor_id: header.meta.sensor_id,
            stamp: header.meta.stamp,
            quality: msg.quality,
            world_t_local: msg.world_t_local,
        }
    }
}

const POSE_PAYLOAD: usize = 8 + 16 * 8;

/// Why a message cannot be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The output buffer is too small.
    #[error("message needs {needed} bytes, the buffer has {capacity}")]
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes available.
        capacity: usize,
    },
    /// The output buffer is not 8-byte aligned.
    #[error("output buffer is not {ALIGN}-byte aligned")]
    Misaligned,
    /// A field does not fit its wire representation.
    #[error("{what} cannot be encoded: {detail}")]
    Unrepresentable {
        /// Which field.
        what: &'static str,
        /// Why.
        detail: String,
    },
}

/// Why bytes are not a valid message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The input ends before a field.
    #[error("truncated: {what} needs {needed} bytes, {available} available")]
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Bytes it needs (from its start).
        needed: usize,
        /// Bytes left.
        available: usize,
    },
    /// The first four bytes are not `SSCN`.
    #[error("bad magic 0x{found:08x} (expected \"SSCN\")")]
    BadMagic {
        /// The value found.
        found: u32,
    },
    /// A version this build does not read.
    #[error("wire version {found} is not supported (this build reads {VERSION})")]
    UnsupportedVersion {
        /// The version found.
        found: u16,
    },
    /// The header checksum does not match.
    #[error("header checksum mismatch: stored 0x{stored:08x}, computed 0x{computed:08x}")]
    HeaderChecksum {
        /// Stored CRC.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// An unknown message type.
    #[error("unknown message type {code}")]
    UnknownType {
        /// The code found.
        code: u16,
    },
    /// A field holds a value outside its range.
    #[error("invalid {what}: {value}")]
    BadField {
        /// Which field.
        what: &'static str,
        /// The value found.
        value: u64,
    },
    /// The payload length disagrees with its content.
    #[error("payload length {declared} does not match the {msg} content of {expected} bytes")]
    PayloadLength {
        /// The message type.
        msg: &'static str,
        /// Length in the header.
        declared: usize,
        /// Length the typed header implies.
        expected: usize,
    },
    /// An array is not aligned for a zero-copy view.
    #[error("{what} is not aligned for a zero-copy view (decode from an 8-byte aligned buffer)")]
    Misaligned {
        /// Which array.
        what: &'static str,
    },
    /// The pose matrix is not a rigid transform.
    #[error("pose: {0}")]
    BadPose(#[from] PoseError),
    /// The range grid or model is invalid.
    #[error("range data: {0}")]
    BadRange(#[from] MappingError),
    /// The image dimensions do not fit.
    #[error("image: {0}")]
    BadImage(#[from] ImageError),
    /// A name is not UTF-8.
    #[error("sensor name is not UTF-8")]
    BadName,
}

/// Encodes `msg` with `meta` into `out` (which must be 8-byte aligned, as slots are) and returns
/// the number of bytes written (a multiple of 8).
pub fn encode(msg: &Message<'_>, meta: &Meta, out: &mut [u8]) -> Result<usize, EncodeError> {
    let payload_len = msg.payload_len();
    let mut w = begin(msg.msg_type(), meta, payload_len, out)?;
    match msg {
        Message::SensorInfo(info) => sensor_info::write(info, &mut w)?,
        Message::RangeImage(r) => {
            w.u32(r.nu());
            w.u32(r.nv());
            w.bytes(bytemuck::cast_slice(r.data()));
        }
        Message::Pose(p) => {
            w.f32(p.quality);
            w.u32(0);
            for v in p.world_t_local.to_row_major() {
                w.f64(v);
            }
        }
        Message::Image(img) => {
            w.u32(img.width);
            w.u32(img.height);
            w.u32(img.stride);
            w.u32(img.format.code());
            w.bytes(img.data);
        }
        Message::PointBatch(p) => {
            let count = u32::try_from(p.points.len()).map_err(|_| EncodeError::Unrepresentable {
                what: "point count",
                detail: p.points.len().to_string(),
            })?;
            let with_intensity = !p.intensity.is_empty();
            if with_intensity && p.intensity.len() != p.points.len() {
                return Err(EncodeError::Unrepresentable {
                    what: "point intensities",
                    detail: format!("{} intensities for {} points", p.intensity.len(), p.points.len()),
                });
            }
            w.u32(count);
            w.u32(if with_intensity { POINT_BATCH_INTENSITY } else { 0 });
            for v in p.origin {
                w.f64(v);
            }
            w.bytes(bytemuck::cast_slice(p.points));
            if with_intensity {
                w.bytes(bytemuck::cast_slice(p.intensity));
            }
        }
        Message::SyncPulse(s) => {
            w.u64(s.index);
            w.i64(s.global_time.nanos());
        }
        Message::Bytes(b) => w.bytes(b),
        Message::MeshChunk(c) => mesh_chunk::write(c, &mut w)?,
        Message::Imu(m) => {
            for v in m.orientation_xyzw.iter().chain(&m.orientation_covariance) {
                w.f64(*v);
            }
            for v in m.angular_velocity.iter().chain(&m.angular_velocity_covariance) {
                w.f64(*v);
            }
            for v in m.linear_acceleration.iter().chain(&m.linear_acceleration_covariance) {
                w.f64(*v);
            }
        }
        Message::GnssFix(g) => {
            w.u8(g.status as u8);
            w.u8(g.covariance_type);
            w.u16(g.service);
            w.u32(0);
            for v in [g.latitude_deg, g.longitude_deg, g.altitude_m] {
                w.f64(v);
            }
            for v in g.position_covariance {
                w.f64(v);
            }
        }
    }
    Ok(w.finish())
}

/// Encodes a range image whose distances the caller writes in place: `fill` gets the
/// `nu * nv` cells (initialised to NaN) inside `out`. Returns the bytes written.
pub fn encode_range_image_with(
    meta: &Meta,
    nu: u32,
    nv: u32,
    out: &mut [u8],
    fill: impl FnOnce(&mut [f32]),
) -> Result<usize, EncodeError> {
    let cells = (nu as usize)
        .checked_mul(nv as usize)
        .filter(|&c| c <= MAX_CELLS)
        .ok_or_else(|| EncodeError::Unrepresentable {
            what: "range image",
            detail: format!("{nu} x {nv} cells"),
        })?;
    let mut w = begin(MsgType::RangeImage, meta, 8 + 4 * cells, out)?;
    w.u32(nu);
    w.u32(nv);
    let cells_bytes = w.reserve(4 * cells);
    let cells_f32: &mut [f32] = bytemuck::try_cast_slice_mut(cells_bytes).map_err(|_| EncodeError::Misaligned)?;
    cells_f32.fill(f32::NAN);
    fill(cells_f32);
    Ok(w.finish())
}

/// Encodes a point batch whose points the caller writes in place (a converter writing straight
/// into a Multi-Buffer slot, without building the batch first): `fill` gets room for `max`
/// points and, with `intensity`, `max` intensities inside `out`, writes the first `k` of each
/// and returns `k`. The entry is the batch of those `k` (the bytes [`encode`] gives for it: no
/// intensity flag when `k` is 0). `k` above `max` is an error. Returns the bytes written.
pub fn encode_point_batch_with(
    meta: &Meta,
    origin: [f64; 3],
    max: usize,
    intensity: bool,
    out: &mut [u8],
    fill: impl FnOnce(&mut [[f32; 3]], &mut [f32]) -> usize,
) -> Result<usize, EncodeError> {
    let per = if intensity { 16 } else { 12 };
    let payload = |n: usize| {
        n.checked_mul(per)
            .and_then(|b| b.checked_add(32))
            .filter(|_| u32::try_from(n).is_ok())
            .ok_or_else(|| EncodeError::Unrepresentable {
                what: "point count",
                detail: n.to_string(),
            })
    };
    // Checks the room and the alignment (the header is written again below).
    begin(MsgType::PointBatch, meta, payload(max)?, out)?;
    let at = HEADER_LEN + 32;
    let k = {
        let (pts, ints) = out[at..at + per * max].split_at_mut(12 * max);
        let pts: &mut [[f32; 3]] = bytemuck::try_cast_slice_mut(pts).map_err(|_| EncodeError::Misaligned)?;
        let ints: &mut [f32] = bytemuck::try_cast_slice_mut(ints).map_err(|_| EncodeError::Misaligned)?;
        fill(pts, ints)
    };
    if k > max {
        return Err(EncodeError::Unrepresentable {
            what: "point batch",
            detail: format!("{k} points written into room for {max}"),
        });
    }
    let with_intensity = intensity && k > 0;
    if with_intensity && k < max {
        // The intensities follow the points that were written.
        let from = at + 12 * max;
        out.copy_within(from..from + 4 * k, at + 12 * k);
    }
    let mut w = begin(MsgType::PointBatch, meta, payload(k)?, out)?;
    w.u32(k as u32);
    w.u32(if with_intensity { POINT_BATCH_INTENSITY } else { 0 });
    for v in origin {
        w.f64(v);
    }
    w.reserve(if with_intensity { 16 * k } else { 12 * k });
    Ok(w.finish())
}

/// Encodes an image whose pixels the caller writes in place: `fill` gets the
/// `stride * height` bytes (zeroed) inside `out`. Returns the bytes written.
pub fn encode_image_with(
    meta: &Meta,
    width: u32,
    height: u32,
    stride: u32,
    format: PixelFormat,
    out: &mut [u8],
    fill: impl FnOnce(&mut [u8]),
) -> Result<usize, EncodeError> {
    let n = image_bytes(width, height, stride, format).map_err(|e| EncodeError::Unrepresentable {
        what: "image",
        detail: e.to_string(),
    })?;
    let mut w = begin(MsgType::Image, meta, 16 + n, out)?;
    w.u32(width);
    w.u32(height);
    w.u32(stride);
    w.u32(format.code());
    let px = w.reserve(n);
    px.fill(0);
    fill(px);
    Ok(w.finish())
}

fn begin<'o>(ty: MsgType, meta: &Meta, payload_len: usize, out: &'o mut [u8]) -> Result<Writer<'o>, EncodeError> {
    let total = pad8(HEADER_LEN + payload_len);
    if out.len() < total {
        return Err(EncodeError::BufferTooSmall {
            needed: total,
            capacity: out.len(),
        });
    }
    if out.as_ptr() as usize % ALIGN != 0 {
        return Err(EncodeError::Misaligned);
    }
    let out = &mut out[..total];
    let mut w = Writer::new(out);
    w.u32(MAGIC);
    w.u16(VERSION);
    w.u16(ty as u16);
    w.u32(meta.sensor_id);
    w.u8(meta.sync.code());
    w.u8(0);
    w.u16(0);
    w.u64(meta.sequence);
    w.i64(meta.stamp.nanos());
    w.u64(payload_len as u64);
    w.u32(0);
    let crc = crc32fast::hash(w.written(44));
    w.u32(crc);
    Ok(w)
}

/// Decodes and validates the fixed header at the start of `buf`; checks that the whole
/// payload is present.
pub fn decode_header(buf: &[u8]) -> Result<Header, DecodeError> {
    let mut r = Reader::new(buf, 0);
    let fixed = r.bytes(HEADER_LEN, "header")?;
    let mut h = Reader::new(fixed, 0);
    let magic = h.u32("magic")?;
    if magic != MAGIC {
        return Err(DecodeError::BadMagic { found: magic });
    }
    let version = h.u16("version")?;
    if version != VERSION {
        return Err(DecodeError::UnsupportedVersion { found: version });
    }
    let stored = u32::from_le_bytes([fixed[44], fixed[45], fixed[46], fixed[47]]);
    let computed = crc32fast::hash(&fixed[..44]);
    if stored != computed {
        return Err(DecodeError::HeaderChecksum { stored, computed });
    }
    let code = h.u16("type")?;
    let msg_type = MsgType::from_code(code).ok_or(DecodeError::UnknownType { code })?;
    let sensor_id = h.u32("sensor id")?;
    let sync_code = h.u8("sync kind")?;
    let sync = SyncKind::from_code(sync_code).ok_or(DecodeError::BadField {
        what: "sync kind",
        value: sync_code as u64,
    })?;
    let flags = h.u8("flags")?;
    if flags != 0 {
        return Err(DecodeError::BadField {
            what: "flags",
            value: flags as u64,
        });
    }
    let reserved = h.u16("reserved")?;
    if reserved != 0 {
        return Err(DecodeError::BadField {
            what: "reserved header field",
            value: reserved as u64,
        });
    }
    let sequence = h.u64("sequence")?;
    let stamp = Stamp(h.i64("stamp")?);
    let payload_len = h.u64("payload length")?;
    let available = buf.len() - HEADER_LEN;
    if payload_len > available as u64 {
        return Err(DecodeError::Truncated {
            what: "payload",
            needed: usize::try_from(payload_len).unwrap_or(usize::MAX),
            available,
        });
    }
    Ok(Header {
        msg_type,
        meta: Meta {
            sensor_id,
            sequence,
            stamp,
            sync,
        },
        payload_len: payload_len as usize,
    })
}

/// Decodes one message from the start of `buf`, validating every length and offset. Arrays in
/// the result borrow from `buf`, which must be 8-byte aligned for them.
pub fn decode(buf: &[u8]) -> Result<(Header, Message<'_>), DecodeError> {
    let header = decode_header(buf)?;
    let payload = &buf[HEADER_LEN..HEADER_LEN + header.payload_len];
    let mut r = Reader::new(payload, HEADER_LEN);
    let expect = |expected: usize| {
        if expected != header.payload_len {
            Err(DecodeError::PayloadLength {
                msg: header.msg_type.name(),
                declared: header.payload_len,
                expected,
            })
        } else {
            Ok(())
        }
    };
    let msg = match header.msg_type {
        MsgType::SensorInfo => {
            let info = sensor_info::read(&mut r, header.meta.sensor_id, header.meta.sync)?;
            expect(r.pos())?;
            Message::SensorInfo(Cow::Owned(info))
        }
        MsgType::RangeImage => {
            let nu = r.u32("range image nu")?;
            let nv = r.u32("range image nv")?;
            let cells = (nu as usize)
                .checked_mul(nv as usize)
                .filter(|&c| c <= MAX_CELLS)
                .ok_or(DecodeError::BadRange(MappingError::TooLarge { nu, nv }))?;
            expect(8 + 4 * cells)?;
            let data: &[f32] = r.cast_slice(cells, "range image cells")?;
            Message::RangeImage(RangeImageView::new(nu, nv, data)?)
        }
        MsgType::Pose => {
            expect(POSE_PAYLOAD)?;
            let quality = r.f32("pose quality")?;
            let _reserved = r.u32("pose reserved")?;
            let mut m = [0.0; 16];
            for v in &mut m {
                *v = r.f64("pose matrix")?;
            }
            Message::Pose(PoseMsg {
                quality,
                world_t_local: Pose::from_row_major(&m)?,
            })
        }
        MsgType::Image => {
            let width = r.u32("image width")?;
            let height = r.u32("image height")?;
            let stride = r.u32("image stride")?;
            let code = r.u32("pixel format")?;
            let format = PixelFormat::from_code(code).ok_or(DecodeError::BadField {
                what: "pixel format",
                value: code as u64,
            })?;
            let n = image_bytes(width, height, stride, format)?;
            expect(16usize.saturating_add(n))?;
            let data = r.bytes(n, "image pixels")?;
            Message::Image(ImageView::new(width, height, stride, format, data)?)
        }
        MsgType::PointBatch => {
            let count = r.u32("point count")? as usize;
            let flags = r.u32("point batch flags")?;
            if flags & !POINT_BATCH_INTENSITY != 0 {
                return Err(DecodeError::BadField {
                    what: "point batch flags",
                    value: flags as u64,
                });
            }
            let with_intensity = flags & POINT_BATCH_INTENSITY != 0;
            let origin = [r.f64("origin")?, r.f64("origin")?, r.f64("origin")?];
            let extra = if with_intensity { 4 * count } else { 0 };
            expect(32 + 12 * count + extra)?;
            let flat: &[f32] = r.cast_slice(3 * count, "points")?;
            let points: &[[f32; 3]] =
                bytemuck::try_cast_slice(flat).map_err(|_| DecodeError::Misaligned { what: "points" })?;
            let intensity: &[f32] = if with_intensity {
                r.cast_slice(count, "point intensities")?
            } else {
                &[]
            };
            Message::PointBatch(PointBatchView {
                origin,
                points,
                intensity,
            })
        }
        MsgType::SyncPulse => {
            expect(16)?;
            Message::SyncPulse(SyncPulse {
                index: r.u64("pulse index")?,
                global_time: Stamp(r.i64("pulse time")?),
            })
        }
        MsgType::Bytes => Message::Bytes(payload),
        MsgType::MeshChunk => Message::MeshChunk(mesh_chunk::read(&mut r, header.payload_len)?),
        MsgType::Imu => {
            expect(IMU_PAYLOAD)?;
            Message::Imu(ImuMsg {
                orientation_xyzw: f64s(&mut r, "imu orientation")?,
                orientation_covariance: f64s(&mut r, "imu orientation covariance")?,
                angular_velocity: f64s(&mut r, "imu angular velocity")?,
                angular_velocity_covariance: f64s(&mut r, "imu angular velocity covariance")?,
                linear_acceleration: f64s(&mut r, "imu linear acceleration")?,
                linear_acceleration_covariance: f64s(&mut r, "imu linear acceleration covariance")?,
            })
        }
        MsgType::GnssFix => {
            expect(GNSS_FIX_PAYLOAD)?;
            let status = r.u8("gnss status")? as i8;
            let covariance_type = r.u8("gnss covariance type")?;
            let service = r.u16("gnss service")?;
            let _reserved = r.u32("gnss reserved")?;
            let latitude_deg = r.f64("gnss latitude")?;
            let longitude_deg = r.f64("gnss longitude")?;
            let altitude_m = r.f64("gnss altitude")?;
            let position_covariance = f64s(&mut r, "gnss covariance")?;
            Message::GnssFix(GnssFixMsg {
                status,
                service,
                latitude_deg,
                longitude_deg,
                altitude_m,
                position_covariance,
                covariance_type,
            })
        }
    };
    Ok((header, msg))
}

fn f64s<const N: usize>(r: &mut Reader<'_>, what: &'static str) -> Result<[f64; N], DecodeError> {
    let mut v = [0.0; N];
    for x in &mut v {
        *x = r.f64(what)?;
    }
    Ok(v)
}

/// A heap buffer aligned to 8 bytes, for encoding or decoding outside a Multi-Buffer slot.
#[derive(Clone, Debug, Default)]
pub struct AlignedBuf {
    words: Vec<u64>,
    len: usize,
}

impl AlignedBuf {
    /// A zeroed buffer of `len` bytes.
    pub fn zeroed(len: usize) -> Self {
        AlignedBuf {
            words: vec![0; len.div_ceil(8)],
            len,
        }
    }

    /// A buffer holding a copy of `bytes`.
    pub fn from_bytes(bytes: &[u8]) -> Self {
        let mut b = AlignedBuf::zeroed(bytes.len());
        b.as_mut_slice().copy_from_slice(bytes);
        b
    }

    /// The bytes.
    pub fn as_slice(&self) -> &[u8] {
        &bytemuck::cast_slice(&self.words)[..self.len]
    }

    /// The bytes, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [u8] {
        &mut bytemuck::cast_slice_mut(&mut self.words)[..self.len]
    }

    /// Shortens the buffer to `len` bytes (no-op if longer).
    pub fn truncate(&mut self, len: usize) {
        self.len = self.len.min(len);
    }
}

/// Encodes `msg` into a new [`AlignedBuf`] of exactly its encoded length.
pub fn encode_to_buf(msg: &Message<'_>, meta: &Meta) -> Result<AlignedBuf, EncodeError> {
    let mut buf = AlignedBuf::zeroed(msg.encoded_len());
    let n = encode(msg, meta, buf.as_mut_slice())?;
    buf.truncate(n);
    Ok(buf)
}

#[cfg(test)]
mod tests;
