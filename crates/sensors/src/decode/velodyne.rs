//! The Velodyne family: VLP-16 (Puck), Puck LITE, Puck Hi-Res, VLP-32C and HDL-32E data packets,
//! and the 512-byte position packets (GPS time, PPS status, NMEA).
//!
//! # Data packets (UDP port 2368, 1206 bytes)
//! 12 blocks of 100 bytes, then a `u32` timestamp (microseconds past the hour of the first
//! firing), the return-mode byte (`0x37` strongest, `0x38` last, `0x39` dual) and the product-id
//! byte (`0x21` HDL-32E, `0x22` VLP-16 / Puck LITE, `0x24` Puck Hi-Res, `0x28` VLP-32C). Each block
//! is the flag `0xFFEE`, an azimuth in hundredths of a degree (36000 is read as 0) and 32 returns
//! of `u16 distance, u8 reflectivity`. 16-laser models put two firings of the 16 lasers in a
//! block; 32-laser models one firing of all 32. The distance unit is 2 mm (4 mm on the VLP-32C).
//! In dual-return mode the blocks come in pairs (last, strongest) with the same azimuth; a last
//! and a strongest return that are equal are one point. Longer datagrams decode as a data packet
//! with the extra bytes ignored (some recorders append a few bytes).
//!
//! # Geometry
//! The model comes from each packet's product byte unless overridden ([`DecoderConfig::model`]:
//! early VLP-16 firmware sends the HDL-32E code `0x21`). Each return's azimuth is interpolated
//! from its firing time (the per-model firing timing tables of the user manuals) at the packet's
//! rotation rate (its last block's azimuth minus its first, over the time between them), rounded
//! to a hundredth of a degree, plus the laser's azimuth offset (VLP-32C). Points follow the
//! manual's formula without the vertical offset, in ROS axes (x forward, y left, z up):
//! `x = R cos(w) cos(a)`, `y = -R cos(w) sin(a)`, `z = R sin(w)`, computed in `f32` exactly as
//! `velodyne-decoder` 3.1.0 does, so sums agree to the rounding of the last bit. Returns are
//! kept with a range in `[0.1, 200]` m. Rings number the lasers by elevation, 0 the lowest.
//!
//! # Scans
//! By default a scan ends at the packet whose last block azimuth has covered 360 degrees since
//! the azimuth the scan started from (the previous scan's last packet; the first packet for the
//! first scan), the rule of `velodyne-decoder`'s `ScanBatcher`. With a cut angle, a scan ends
//! when the azimuth crosses that angle. A scan also ends when its packets span more than 0.3 s
//! of capture time (a gap in the stream); the packet after the gap starts the next scan.
//!
//! # Position packets (UDP port 8308, 512 bytes)
//! Microseconds past the hour at offset 198 (`u32`), the PPS status at 202 (0 absent, 1
//! synchronizing, 2 locked, 3 error) and the NMEA sentence (NUL-terminated, up to 128 bytes) at
//! 206. The sentence must be printable ASCII with a correct `*HH` checksum; `$GPRMC` / `$GNRMC`
//! and `$GPGGA` / `$GNGGA` are parsed into a [`NmeaFix`]. Anything else that does not check out
//! is an error, and the decoder's state is untouched.

use std::sync::OnceLock;

use serde::Serialize;
use thiserror::Error;

use super::bytes::{le_u16, le_u32};

/// Bytes of a data packet.
pub const PACKET_SIZE: usize = 1206;
/// Bytes of a position packet.
pub const POSITION_PACKET_SIZE: usize = 512;
/// Blocks per data packet.
pub const BLOCKS: usize = 12;
/// Returns per block.
pub const CHANNELS: usize = 32;
/// The default UDP port of data packets.
pub const DATA_PORT: u16 = 2368;
/// The default UDP port of position packets.
pub const POSITION_PORT: u16 = 8308;
/// Returns kept: at least this far, metres.
pub const MIN_RANGE_M: f32 = 0.1;
/// Returns kept: at most this far, metres.
pub const MAX_RANGE_M: f32 = 200.0;
/// A scan ends when its packets span more than this much capture time, ns.
pub const MAX_SCAN_SPAN_NS: i64 = 300_000_000;

const HOUR_US: u32 = 3_600_000_000;

/// A sensor model of the family.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum Model {
    /// VLP-16 (Puck), 16 lasers at -15..15 degrees.
    #[serde(rename = "VLP16")]
    Vlp16,
    /// Puck LITE: the VLP-16's layout and angles (it sends the VLP-16 product code).
    #[serde(rename = "PuckLITE")]
    PuckLite,
    /// Puck Hi-Res (VLP-16 Hi-Res), 16 lasers at -10..10 degrees.
    #[serde(rename = "PuckHiRes")]
    PuckHiRes,
    /// VLP-32C (Ultra Puck), 32 lasers at -25..15 degrees, 4 mm distance unit.
    #[serde(rename = "VLP32C")]
    Vlp32c,
    /// HDL-32E, 32 lasers at -30.67..10.67 degrees.
    #[serde(rename = "HDL32E")]
    Hdl32e,
}

const VLP16_ELEV: [f32; 16] = [
    -15.0, 1.0, -13.0, 3.0, -11.0, 5.0, -9.0, 7.0, -7.0, 9.0, -5.0, 11.0, -3.0, 13.0, -1.0, 15.0,
];
const HIRES_ELEV: [f32; 16] = [
    -10.0, 0.667, -8.667, 2.0, -7.333, 3.333, -6.0, 4.667, -4.667, 6.0, -3.333, 7.333, -2.0, 8.667, -0.667, 10.0,
];
const HDL32_ELEV: [f32; 32] = [
    -30.67, -9.33, -29.33, -8.0, -28.0, -6.67, -26.67, -5.33, -25.33, -4.0, -24.0, -2.67, -22.67, -1.33, -21.33, 0.0,
    -20.0, 1.33, -18.67, 2.67, -17.33, 4.0, -16.0, 5.33, -14.67, 6.67, -13.33, 8.0, -12.0, 9.33, -10.67, 10.67,
];
const VLP32C_ELEV: [f32; 32] = [
    -25.0, -1.0, -1.667, -15.639, -11.31, 0.0, -0.667, -8.843, -7.254, 0.333, -0.333, -6.148, -5.333, 1.333, 0.667,
    -4.0, -4.667, 1.667, 1.0, -3.667, -3.333, 3.333, 2.333, -2.667, -3.0, 7.0, 4.667, -2.333, -2.0, 15.0, 10.333,
    -1.333,
];
const VLP32C_AZ_OFFSET: [f32; 32] = [
    -1.4, 4.2, -1.4, 1.4, -1.4, 1.4, -4.2, 1.4, -1.4, 4.2, -1.4, 1.4, -4.2, 1.4, -4.2, 1.4, -1.4, 4.2, -1.4, 4.2, -4.2,
    1.4, -1.4, 1.4, -1.4, 1.4, -1.4, 4.2, -4.2, 1.4, -1.4, 1.4,
];
const ZERO_32: [f32; 32] = [0.0; 32];

impl Model {
    /// Every model.
    pub const ALL: [Model; 5] = [
        Model::Vlp16,
        Model::PuckLite,
        Model::PuckHiRes,
        Model::Vlp32c,
        Model::Hdl32e,
    ];

    /// The model a product-id byte names (`0x22` is read as the VLP-16, whose layout the Puck
    /// LITE shares).
    pub fn from_product_id(id: u8) -> Option<Model> {
        match id {
            0x21 => Some(Model::Hdl32e),
            0x22 => Some(Model::Vlp16),
            0x24 => Some(Model::PuckHiRes),
            0x28 => Some(Model::Vlp32c),
            _ => None,
        }
    }

    /// The product-id byte the model sends.
    pub fn product_id(self) -> u8 {
        match self {
            Model::Hdl32e => 0x21,
            Model::Vlp16 | Model::PuckLite => 0x22,
            Model::PuckHiRes => 0x24,
            Model::Vlp32c => 0x28,
        }
    }

    /// The name used in JSON and on the command line (`VLP16`, `PuckLITE`, `PuckHiRes`,
    /// `VLP32C`, `HDL32E`).
    pub fn name(self) -> &'static str {
        match self {
            Model::Vlp16 => "VLP16",
            Model::PuckLite => "PuckLITE",
            Model::PuckHiRes => "PuckHiRes",
            Model::Vlp32c => "VLP32C",
            Model::Hdl32e => "HDL32E",
        }
    }

    /// Parses a model name, ignoring case, `-` and `_` (`vlp16`, `VLP-16`, `puck-hi-res`,
    /// `hdl32e`, `vlp-32c`, `puck-lite`).
    pub fn parse(s: &str) -> Option<Model> {
        let k: String = s
            .chars()
            .filter(|c| !matches!(c, '-' | '_' | ' '))
            .map(|c| c.to_ascii_lowercase())
            .collect();
        match k.as_str() {
            "vlp16" | "puck" => Some(Model::Vlp16),
            "pucklite" | "vlp16lite" => Some(Model::PuckLite),
            "puckhires" | "vlp16hires" | "hires" => Some(Model::PuckHiRes),
            "vlp32c" | "ultrapuck" => Some(Model::Vlp32c),
            "hdl32e" | "hdl32" => Some(Model::Hdl32e),
            _ => None,
        }
    }

    /// Lasers (16 or 32).
    pub fn lasers(self) -> usize {
        match self {
            Model::Vlp16 | Model::PuckLite | Model::PuckHiRes => 16,
            Model::Vlp32c | Model::Hdl32e => 32,
        }
    }

    /// Firings per block: 2 for the 16-laser models, 1 for the 32-laser ones.
    pub fn firings_per_block(self) -> usize {
        CHANNELS / self.lasers()
    }

    /// The distance unit, millimetres (2, or 4 on the VLP-32C).
    pub fn distance_unit_mm(self) -> u64 {
        match self {
            Model::Vlp32c => 4,
            _ => 2,
        }
    }

    fn distance_unit_m(self) -> f32 {
        match self {
            Model::Vlp32c => 0.004,
            _ => 0.002,
        }
    }

    /// The elevation of each laser id, degrees.
    pub fn elevations_deg(self) -> &'static [f32] {
        match self {
            Model::Vlp16 | Model::PuckLite => &VLP16_ELEV,
            Model::PuckHiRes => &HIRES_ELEV,
            Model::Hdl32e => &HDL32_ELEV,
            Model::Vlp32c => &VLP32C_ELEV,
        }
    }

    /// The azimuth offset of each laser id, degrees (non-zero on the VLP-32C only).
    pub fn azimuth_offsets_deg(self) -> &'static [f32] {
        match self {
            Model::Vlp32c => &VLP32C_AZ_OFFSET,
            _ => &ZERO_32[..self.lasers()],
        }
    }

    /// The ring (rank by elevation, 0 the lowest) of each laser id.
    pub fn rings(self) -> Vec<u8> {
        let e = self.elevations_deg();
        let mut order: Vec<usize> = (0..e.len()).collect();
        order.sort_by(|&a, &b| e[a].total_cmp(&e[b]));
        let mut ring = vec![0u8; e.len()];
        for (r, &l) in order.iter().enumerate() {
            ring[l] = r as u8;
        }
        ring
    }

    /// Firing time of return `channel` of block `block` after the packet's timestamp, seconds
    /// (the user manuals' timing tables; `f32` as `velodyne-decoder` keeps them).
    pub fn firing_offset_s(self, block: usize, channel: usize) -> f32 {
        let (i, j) = (block as f64, channel);
        let t = match self {
            Model::Vlp16 | Model::PuckLite | Model::PuckHiRes => {
                // 16 firings of 2.304 us + 18.43 us recharge = 55.296 us per sequence.
                55.296e-6 * (2.0 * i + (j / 16) as f64) + 2.304e-6 * (j % 16) as f64
            }
            // Lasers fire in pairs.
            Model::Vlp32c => 55.296e-6 * i + 2.304e-6 * (j / 2) as f64,
            // 32 firings of 1.152 us + 9.216 us recharge = 46.08 us per sequence.
            Model::Hdl32e => 46.080e-6 * i + 1.152e-6 * j as f64,
        };
        t as f32
    }
}

impl std::fmt::Display for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The return mode of a data packet.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReturnMode {
    /// One return per firing, the strongest (`0x37`; also any unset byte: HDL-32E firmware
    /// before 2.2.20 leaves it 0).
    Strongest,
    /// One return per firing, the last (`0x38`).
    Last,
    /// Both (`0x39`): blocks in (last, strongest) pairs.
    Dual,
}

impl ReturnMode {
    /// The mode of a return-mode byte.
    pub fn from_byte(b: u8) -> ReturnMode {
        match b {
            0x38 => ReturnMode::Last,
            0x39 => ReturnMode::Dual,
            _ => ReturnMode::Strongest,
        }
    }

    /// `strongest`, `last` or `dual`.
    pub fn name(self) -> &'static str {
        match self {
            ReturnMode::Strongest => "strongest",
            ReturnMode::Last => "last",
            ReturnMode::Dual => "dual",
        }
    }
}

/// Which return of a firing a point is.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReturnKind {
    /// The strongest return.
    Strongest,
    /// The last return.
    Last,
    /// Both the strongest and the last (dual mode, equal distances).
    Both,
}

/// A datagram could not be decoded. The decoder's state is unchanged.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum VelodyneError {
    /// Neither a data packet (1206 bytes) nor a position packet (512 bytes).
    #[error("datagram of {got} bytes is shorter than a {PACKET_SIZE}-byte Velodyne data packet and is not a {POSITION_PACKET_SIZE}-byte position packet")]
    BadLength {
        /// Bytes received.
        got: usize,
    },
    /// A block does not start with the `0xFFEE` flag.
    #[error("block {block} starts with {flag:#06x}, not the 0xffee flag")]
    BadBlockFlag {
        /// Block index.
        block: usize,
        /// The flag read (as written in the manual, big-endian).
        flag: u16,
    },
    /// An azimuth is above 36000.
    #[error("block {block}: azimuth {azimuth} is above 36000 (hundredths of a degree)")]
    BadAzimuth {
        /// Block index.
        block: usize,
        /// The azimuth read.
        azimuth: u16,
    },
    /// The product byte names no model of the family, and no model was given.
    #[error("product id {product:#04x} is not a known Velodyne model (0x21 HDL-32E, 0x22 VLP-16, 0x24 Puck Hi-Res, 0x28 VLP-32C); give the model explicitly")]
    UnknownProduct {
        /// The product byte.
        product: u8,
    },
    /// A packet's product byte differs from the model of the stream.
    #[error(
        "product id {product:#04x} in a stream of {expected} packets (give the model explicitly to ignore the byte)"
    )]
    ModelMismatch {
        /// The stream's model.
        expected: Model,
        /// The packet's product byte.
        product: u8,
    },
    /// The PPS status byte of a position packet is not 0..=3.
    #[error("position packet: PPS status {value} is not 0..=3")]
    BadPps {
        /// The byte read.
        value: u8,
    },
    /// The timestamp of a position packet is an hour or more.
    #[error("position packet: {us} microseconds past the hour is an hour or more")]
    BadTime {
        /// The value read.
        us: u32,
    },
    /// The NMEA sentence of a position packet is malformed.
    #[error("position packet: NMEA sentence {sentence:?}: {reason}")]
    BadNmea {
        /// The sentence (lossy text).
        sentence: String,
        /// What is wrong.
        reason: String,
    },
}

/// A data packet whose length, block flags and azimuths were checked.
#[derive(Debug, Clone, Copy)]
pub struct DataPacket<'a> {
    bytes: &'a [u8],
}

impl<'a> DataPacket<'a> {
    /// Checks the length (at least 1206 bytes), the block flags and azimuths (at most 36000).
    pub fn parse(bytes: &'a [u8]) -> Result<DataPacket<'a>, VelodyneError> {
        if bytes.len() < PACKET_SIZE {
            return Err(VelodyneError::BadLength { got: bytes.len() });
        }
        for block in 0..BLOCKS {
            let flag = le_u16(bytes, block * 100);
            if flag != 0xeeff {
                return Err(VelodyneError::BadBlockFlag {
                    block,
                    flag: flag.swap_bytes(),
                });
            }
            let azimuth = le_u16(bytes, block * 100 + 2);
            if azimuth > 36000 {
                return Err(VelodyneError::BadAzimuth { block, azimuth });
            }
        }
        Ok(DataPacket { bytes })
    }

    /// Microseconds past the hour of the first firing (sensor clock).
    pub fn timestamp_us(&self) -> u32 {
        le_u32(self.bytes, 1200)
    }

    /// The return-mode byte.
    pub fn return_mode_byte(&self) -> u8 {
        self.bytes[1204]
    }

    /// The return mode.
    pub fn return_mode(&self) -> ReturnMode {
        ReturnMode::from_byte(self.return_mode_byte())
    }

    /// The product-id byte.
    pub fn product_id(&self) -> u8 {
        self.bytes[1205]
    }

    /// Bytes after the standard 1206.
    pub fn trailer_len(&self) -> usize {
        self.bytes.len() - PACKET_SIZE
    }

    /// Azimuth of block `b` in hundredths of a degree, 0..36000 (36000 read as 0).
    pub fn azimuth(&self, b: usize) -> u16 {
        le_u16(self.bytes, b * 100 + 2) % 36000
    }

    /// The raw azimuth field of block `b` (may be 36000).
    pub fn raw_azimuth(&self, b: usize) -> u16 {
        le_u16(self.bytes, b * 100 + 2)
    }

    /// Raw distance (model units) and reflectivity of return `ch` (0..32) of block `b`.
    pub fn channel(&self, b: usize, ch: usize) -> (u16, u8) {
        let o = b * 100 + 4 + ch * 3;
        (le_u16(self.bytes, o), self.bytes[o + 2])
    }

    /// Calls `f` with every return of the packet with a distance in range, for `geom`'s model:
    /// single mode, every non-zero return; dual mode, per block pair the last and the
    /// strongest return, once when they are equal.
    pub fn for_each_return(&self, geom: &Geometry, mut f: impl FnMut(Return)) {
        let model = geom.model;
        let dual = self.return_mode() == ReturnMode::Dual;
        let last_block = if dual { (BLOCKS - 1) / 2 } else { BLOCKS - 1 };
        let az_diff = (i32::from(self.raw_azimuth(BLOCKS - 1)) - i32::from(self.raw_azimuth(0)) + 36000) % 36000;
        let duration = model.firing_offset_s(last_block, 0) - model.firing_offset_s(0, 0);
        let rate = az_diff as f32 / duration;
        let lasers = model.lasers();
        let step = if dual { 2 } else { 1 };
        for i in (0..BLOCKS).step_by(step) {
            let tb = if dual { i / 2 } else { i };
            let block_az = self.raw_azimuth(i) as f32;
            let t0 = geom.timing[tb][0];
            for j in 0..CHANNELS {
                let (d0, r0) = self.channel(i, j);
                let (second, d1, r1) = if dual {
                    let (d1, r1) = self.channel(i + 1, j);
                    (true, d1, r1)
                } else {
                    (false, 0, 0)
                };
                if d0 == 0 && d1 == 0 {
                    continue;
                }
                let t = geom.timing[tb][j];
                let az = block_az + rate * (t - t0);
                // `lround(az + 36000) % 36000` as velodyne-decoder: the sum is at least 36000,
                // where adding 0.5 is exact in f32, so truncating it is rounding half away from
                // zero (without a libm call).
                let mut azimuth = ((az + 36000.0) + 0.5) as u32;
                while azimuth >= 36000 {
                    azimuth -= 36000;
                }
                let azimuth = azimuth as u16;
                let laser = (j % lasers) as u8;
                let firing = (i / step) * model.firings_per_block() + j / lasers;
                let mut emit = |distance: u16, intensity: u8, kind: ReturnKind| {
                    if geom.in_range(distance) {
                        f(Return {
                            laser,
                            ring: geom.ring[usize::from(laser)],
                            firing: firing as u16,
                            azimuth,
                            distance,
                            intensity,
                            kind,
                            time_offset_s: t,
                        });
                    }
                };
                if !second {
                    let kind = match self.return_mode() {
                        ReturnMode::Last => ReturnKind::Last,
                        _ => ReturnKind::Strongest,
                    };
                    emit(d0, r0, kind);
                } else if d0 == d1 {
                    emit(d1, r1, ReturnKind::Both);
                } else {
                    if d0 > 0 {
                        emit(d0, r0, ReturnKind::Last);
                    }
                    if d1 > 0 {
                        emit(d1, r1, ReturnKind::Strongest);
                    }
                }
            }
        }
    }
}

/// One return of a data packet, with its interpolated azimuth.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Return {
    /// Laser id (the channel's place in its firing).
    pub laser: u8,
    /// Rank of the laser by elevation, 0 the lowest.
    pub ring: u8,
    /// Firing within the packet (0..24 for 16 lasers, 0..12 for 32; dual: per block pair).
    pub firing: u16,
    /// Azimuth, hundredths of a degree (clockwise seen from above, 0 forward), before the
    /// laser's azimuth offset.
    pub azimuth: u16,
    /// Raw distance, model units.
    pub distance: u16,
    /// Reflectivity.
    pub intensity: u8,
    /// Which return it is.
    pub kind: ReturnKind,
    /// Firing time after the packet's timestamp, seconds.
    pub time_offset_s: f32,
}

/// A model's ray geometry: per-laser sines and cosines and the shared azimuth tables.
#[derive(Debug, Clone)]
pub struct Geometry {
    model: Model,
    ring: Vec<u8>,
    cos_vert: Vec<f32>,
    sin_vert: Vec<f32>,
    cos_rot: Vec<f32>,
    sin_rot: Vec<f32>,
    timing: [[f32; CHANNELS]; BLOCKS],
    unit: f32,
    tables: &'static AzimuthTables,
}

/// `cos` and `sin` of every azimuth in hundredths of a degree.
#[derive(Debug)]
struct AzimuthTables {
    cos: Vec<f32>,
    sin: Vec<f32>,
}

fn azimuth_tables() -> &'static AzimuthTables {
    static T: OnceLock<AzimuthTables> = OnceLock::new();
    T.get_or_init(|| {
        let deg2rad = (std::f64::consts::PI / 180.0) as f32;
        let (mut cos, mut sin) = (Vec::with_capacity(36000), Vec::with_capacity(36000));
        for i in 0..36000u16 {
            let r = 0.01f32 * f32::from(i) * deg2rad;
            cos.push(r.cos());
            sin.push(r.sin());
        }
        AzimuthTables { cos, sin }
    })
}

impl Geometry {
    /// The geometry of `model`.
    pub fn new(model: Model) -> Geometry {
        let rad = |deg: f32| (f64::from(deg) * std::f64::consts::PI / 180.0) as f32;
        let vert: Vec<f32> = model.elevations_deg().iter().map(|&d| rad(d)).collect();
        let rot: Vec<f32> = model.azimuth_offsets_deg().iter().map(|&d| rad(d)).collect();
        let mut timing = [[0f32; CHANNELS]; BLOCKS];
        for (b, row) in timing.iter_mut().enumerate() {
            for (c, t) in row.iter_mut().enumerate() {
                *t = model.firing_offset_s(b, c);
            }
        }
        Geometry {
            model,
            ring: model.rings(),
            cos_vert: vert.iter().map(|v| v.cos()).collect(),
            sin_vert: vert.iter().map(|v| v.sin()).collect(),
            cos_rot: rot.iter().map(|v| v.cos()).collect(),
            sin_rot: rot.iter().map(|v| v.sin()).collect(),
            timing,
            unit: model.distance_unit_m(),
            tables: azimuth_tables(),
        }
    }

    /// The model.
    pub fn model(&self) -> Model {
        self.model
    }

    /// Whether a raw distance is in `[0.1, 200]` m.
    pub fn in_range(&self, raw: u16) -> bool {
        let m = f32::from(raw) * self.unit;
        (MIN_RANGE_M..=MAX_RANGE_M).contains(&m)
    }

    /// The range of a raw distance, metres.
    pub fn range_m(&self, raw: u16) -> f32 {
        f32::from(raw) * self.unit
    }

    /// The point of a return, metres, ROS axes (x forward, y left, z up), without the vertical
    /// offset.
    pub fn xyz(&self, r: &Return) -> [f32; 3] {
        let l = usize::from(r.laser);
        let a = usize::from(r.azimuth);
        let (ct, st) = (self.tables.cos[a], self.tables.sin[a]);
        let cos_a = ct * self.cos_rot[l] + st * self.sin_rot[l];
        let sin_a = st * self.cos_rot[l] - ct * self.sin_rot[l];
        let d = f32::from(r.distance) * self.unit;
        let xy = d * self.cos_vert[l];
        [xy * cos_a, -xy * sin_a, d * self.sin_vert[l]]
    }

    /// The unit direction of laser `laser` at azimuth `azimuth_deg` (before the laser's offset),
    /// ROS axes.
    pub fn direction(&self, laser: usize, azimuth_deg: f64) -> [f32; 3] {
        let a = (azimuth_deg - f64::from(self.model.azimuth_offsets_deg()[laser])).to_radians();
        let w = f64::from(self.model.elevations_deg()[laser]).to_radians();
        [(w.cos() * a.cos()) as f32, (-w.cos() * a.sin()) as f32, w.sin() as f32]
    }

    /// The ring of each laser id.
    pub fn rings(&self) -> &[u8] {
        &self.ring
    }
}

/// The PPS status of a position packet.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PpsStatus {
    /// No PPS detected.
    Absent,
    /// Synchronizing to the PPS.
    Synchronizing,
    /// Locked: the device clock is UTC.
    Locked,
    /// Error.
    Error,
}

/// A fix parsed from the NMEA sentence.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NmeaFix {
    /// The sentence type (`GPRMC`, `GNGGA`, ...).
    pub sentence: String,
    /// UTC time of day, seconds.
    pub utc_time_of_day_s: f64,
    /// UTC date `[year, month, day]` (RMC only).
    pub date: Option<[u16; 3]>,
    /// Whether the fix is valid (RMC status `A`, GGA quality > 0).
    pub valid: bool,
    /// Latitude, degrees north (`None` when the field is empty).
    pub latitude_deg: Option<f64>,
    /// Longitude, degrees east.
    pub longitude_deg: Option<f64>,
    /// Altitude above mean sea level, metres (GGA only).
    pub altitude_m: Option<f64>,
}

/// A decoded position packet.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PositionPacket {
    /// Microseconds past the hour (device clock; UTC while the PPS is locked).
    pub usec_toh: u32,
    /// PPS status.
    pub pps: PpsStatus,
    /// The NMEA sentence without its line ending (`None` when the packet carries none).
    pub nmea: Option<String>,
    /// Its fix, for RMC and GGA sentences.
    pub fix: Option<NmeaFix>,
    /// Capture time, ns, when known.
    pub capture_time_ns: Option<i64>,
}

impl PositionPacket {
    /// Decodes a 512-byte position packet.
    pub fn parse(bytes: &[u8], capture_time_ns: Option<i64>) -> Result<PositionPacket, VelodyneError> {
        if bytes.len() != POSITION_PACKET_SIZE {
            return Err(VelodyneError::BadLength { got: bytes.len() });
        }
        let usec_toh = le_u32(bytes, 0xC6);
        if usec_toh >= HOUR_US {
            return Err(VelodyneError::BadTime { us: usec_toh });
        }
        let pps = match bytes[0xCA] {
            0 => PpsStatus::Absent,
            1 => PpsStatus::Synchronizing,
            2 => PpsStatus::Locked,
            3 => PpsStatus::Error,
            value => return Err(VelodyneError::BadPps { value }),
        };
        let field = &bytes[0xCE..0xCE + 128];
        let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
        let raw = &field[..end];
        let (nmea, fix) = if raw.is_empty() {
            (None, None)
        } else {
            let (s, fix) = parse_nmea(raw)?;
            (Some(s), fix)
        };
        Ok(PositionPacket {
            usec_toh,
            pps,
            nmea,
            fix,
            capture_time_ns,
        })
    }
}

/// Checks an NMEA sentence (printable ASCII, `$`, `*HH` checksum) and parses RMC / GGA fixes.
pub fn parse_nmea(raw: &[u8]) -> Result<(String, Option<NmeaFix>), VelodyneError> {
    let lossy = String::from_utf8_lossy(raw).into_owned();
    let bad = |reason: &str| VelodyneError::BadNmea {
        sentence: lossy.clone(),
        reason: reason.to_string(),
    };
    let trimmed = {
        let mut t = raw;
        while let [rest @ .., b'\r' | b'\n'] = t {
            t = rest;
        }
        t
    };
    if trimmed.iter().any(|&b| !(0x20..0x7f).contains(&b)) {
        return Err(bad("not printable ASCII"));
    }
    let s = std::str::from_utf8(trimmed).map_err(|_| bad("not ASCII"))?;
    let body = s.strip_prefix('$').ok_or_else(|| bad("does not start with '$'"))?;
    let (body, sum) = body.rsplit_once('*').ok_or_else(|| bad("no '*' checksum"))?;
    let want = u8::from_str_radix(sum, 16)
        .ok()
        .filter(|_| sum.len() == 2)
        .ok_or_else(|| bad("the checksum is not two hex digits"))?;
    let got = body.bytes().fold(0u8, |a, b| a ^ b);
    if got != want {
        return Err(bad(&format!("checksum {got:02X} computed, {want:02X} written")));
    }
    let f: Vec<&str> = body.split(',').collect();
    let kind = f[0];
    let num = |i: usize, what: &str| -> Result<Option<f64>, VelodyneError> {
        match f.get(i).copied().unwrap_or("") {
            "" => Ok(None),
            v => v
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .map(Some)
                .ok_or_else(|| bad(&format!("{what} {v:?} is not a number"))),
        }
    };
    let time = |i: usize| -> Result<f64, VelodyneError> {
        let v = f.get(i).copied().unwrap_or("");
        let ok = v.len() >= 6 && v.as_bytes()[..6].iter().all(u8::is_ascii_digit);
        if !ok {
            return Err(bad(&format!("UTC time {v:?} is not hhmmss[.ss]")));
        }
        let (h, m): (f64, f64) = (v[0..2].parse().unwrap_or(99.0), v[2..4].parse().unwrap_or(99.0));
        let sec: f64 = v[4..]
            .parse()
            .map_err(|_| bad(&format!("UTC time {v:?} is not hhmmss[.ss]")))?;
        if h >= 24.0 || m >= 60.0 || !(0.0..61.0).contains(&sec) {
            return Err(bad(&format!("UTC time {v:?} is out of range")));
        }
        Ok(h * 3600.0 + m * 60.0 + sec)
    };
    let coord = |i: usize, deg_digits: usize, what: &str| -> Result<Option<f64>, VelodyneError> {
        let v = f.get(i).copied().unwrap_or("");
        let hemi = f.get(i + 1).copied().unwrap_or("");
        if v.is_empty() {
            return Ok(None);
        }
        let bad_coord = || {
            bad(&format!(
                "{what} {v:?} {hemi:?} is not d{}mm.mmmm N/S/E/W",
                "d".repeat(deg_digits - 1)
            ))
        };
        if v.len() < deg_digits + 2 || !v.is_char_boundary(deg_digits) {
            return Err(bad_coord());
        }
        let deg: f64 = v[..deg_digits].parse().map_err(|_| bad_coord())?;
        let min: f64 = v[deg_digits..].parse().map_err(|_| bad_coord())?;
        if !(0.0..60.0).contains(&min) {
            return Err(bad_coord());
        }
        let sign = match (what, hemi) {
            ("latitude", "N") | ("longitude", "E") => 1.0,
            ("latitude", "S") | ("longitude", "W") => -1.0,
            _ => return Err(bad_coord()),
        };
        Ok(Some(sign * (deg + min / 60.0)))
    };
    let tail = kind.get(2..).unwrap_or("");
    let fix = match tail {
        "RMC" => {
            let valid = match f.get(2).copied() {
                Some("A") => true,
                Some("V") => false,
                other => return Err(bad(&format!("RMC status {other:?} is neither A nor V"))),
            };
            let date = match f.get(9).copied().unwrap_or("") {
                "" => None,
                d if d.len() == 6 && d.bytes().all(|b| b.is_ascii_digit()) => {
                    let n = |a: usize| d[a..a + 2].parse::<u16>().unwrap_or(0);
                    Some([2000 + n(4), n(2), n(0)])
                }
                d => return Err(bad(&format!("RMC date {d:?} is not ddmmyy"))),
            };
            Some(NmeaFix {
                sentence: kind.to_string(),
                utc_time_of_day_s: time(1)?,
                date,
                valid,
                latitude_deg: coord(3, 2, "latitude")?,
                longitude_deg: coord(5, 3, "longitude")?,
                altitude_m: None,
            })
        }
        "GGA" => {
            let quality = num(6, "GGA quality")?;
            Some(NmeaFix {
                sentence: kind.to_string(),
                utc_time_of_day_s: time(1)?,
                date: None,
                valid: quality.is_some_and(|q| q > 0.0),
                latitude_deg: coord(2, 2, "latitude")?,
                longitude_deg: coord(4, 3, "longitude")?,
                altitude_m: num(9, "GGA altitude")?,
            })
        }
        _ => None,
    };
    Ok((s.to_string(), fix))
}

/// What the decoder completed.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// A scan (one revolution, or up to the cut angle).
    Scan(Scan),
    /// A position packet.
    Position(PositionPacket),
}

/// One scan's summary: counts and sums over its points.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scan {
    /// The model its packets were decoded with.
    pub model: Model,
    /// The return mode of its first packet.
    pub return_mode: ReturnMode,
    /// Data packets.
    pub packets: usize,
    /// Points: returns with a range in `[0.1, 200]` m (dual: equal last and strongest once).
    pub points: usize,
    /// Sum of the points' ranges, mm (exact: raw distance times the unit).
    pub range_sum_mm: u64,
    /// Sum of the points' x, y, z, metres (ROS axes, no vertical offset).
    pub sum_xyz_m: [f64; 3],
    /// Points per ring (by elevation, lowest first).
    pub count_per_ring: Vec<usize>,
    /// Timestamp of the first packet, µs past the hour.
    pub first_device_time_us: u32,
    /// Timestamp of the last packet, µs past the hour.
    pub last_device_time_us: u32,
    /// Capture time of the first packet, ns, when known.
    pub first_capture_time_ns: Option<i64>,
    /// Capture time of the last packet, ns, when known.
    pub last_capture_time_ns: Option<i64>,
}

impl Scan {
    fn new(model: Model, mode: ReturnMode, us: u32, t: Option<i64>) -> Scan {
        Scan {
            model,
            return_mode: mode,
            packets: 0,
            points: 0,
            range_sum_mm: 0,
            sum_xyz_m: [0.0; 3],
            count_per_ring: vec![0; model.lasers()],
            first_device_time_us: us,
            last_device_time_us: us,
            first_capture_time_ns: t,
            last_capture_time_ns: t,
        }
    }

    /// `sum_xyz_m` in millimetres, rounded.
    pub fn sum_xyz_mm(&self) -> [i64; 3] {
        self.sum_xyz_m.map(|v| (v * 1000.0).round() as i64)
    }
}

/// How the decoder reads a stream.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DecoderConfig {
    /// The model, overriding every packet's product byte.
    pub model: Option<Model>,
    /// Split scans at this azimuth, degrees, instead of after every 360 degrees covered.
    pub cut_angle_deg: Option<f64>,
}

/// Decodes a stream of Velodyne datagrams (data and position packets) into [`Event`]s.
#[derive(Debug)]
pub struct VelodyneDecoder {
    config: DecoderConfig,
    cut: Option<i32>,
    geom: Option<Geometry>,
    initial_az: Option<i32>,
    coverage: i32,
    current: Option<Scan>,
    last_az: Option<i32>,
    data_packets: u64,
    position_packets: u64,
}

impl VelodyneDecoder {
    /// A decoder. A negative or non-finite cut angle is no cut angle.
    pub fn new(config: DecoderConfig) -> VelodyneDecoder {
        let cut = config
            .cut_angle_deg
            .filter(|a| a.is_finite() && *a >= 0.0)
            .map(|a| ((a * 100.0).round() as i64).rem_euclid(36000) as i32);
        let geom = config.model.map(Geometry::new);
        VelodyneDecoder {
            config,
            cut,
            geom,
            initial_az: cut,
            coverage: 0,
            current: None,
            last_az: None,
            data_packets: 0,
            position_packets: 0,
        }
    }

    /// The stream's model: the configured one, else that of the first data packet.
    pub fn model(&self) -> Option<Model> {
        self.geom.as_ref().map(|g| g.model)
    }

    /// The geometry in use, once the model is known.
    pub fn geometry(&self) -> Option<&Geometry> {
        self.geom.as_ref()
    }

    /// Data packets and position packets decoded so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.data_packets, self.position_packets)
    }

    /// Checks a data packet and settles the model it is decoded with (without changing state).
    pub fn check<'a>(&self, bytes: &'a [u8]) -> Result<(DataPacket<'a>, Model), VelodyneError> {
        let p = DataPacket::parse(bytes)?;
        let product = p.product_id();
        let model = match (self.config.model, &self.geom) {
            (Some(m), _) => m,
            (None, Some(g)) => match Model::from_product_id(product) {
                Some(m) if m == g.model => m,
                _ => {
                    return Err(VelodyneError::ModelMismatch {
                        expected: g.model,
                        product,
                    })
                }
            },
            (None, None) => Model::from_product_id(product).ok_or(VelodyneError::UnknownProduct { product })?,
        };
        Ok((p, model))
    }

    /// Decodes one datagram (a data packet of at least 1206 bytes, or a 512-byte position
    /// packet), appending what it completed. On error nothing changed.
    pub fn push(
        &mut self,
        bytes: &[u8],
        capture_time_ns: Option<i64>,
        out: &mut Vec<Event>,
    ) -> Result<(), VelodyneError> {
        if bytes.len() == POSITION_PACKET_SIZE {
            let p = PositionPacket::parse(bytes, capture_time_ns)?;
            self.position_packets += 1;
            out.push(Event::Position(p));
            return Ok(());
        }
        let (p, model) = self.check(bytes)?;
        if self.geom.as_ref().map(|g| g.model) != Some(model) {
            self.geom = Some(Geometry::new(model));
        }
        self.data_packets += 1;
        let az = i32::from(p.raw_azimuth(BLOCKS - 1));
        // A gap in the stream ends the scan before this packet.
        if let (Some(scan), Some(t)) = (&self.current, capture_time_ns) {
            if scan.first_capture_time_ns.is_some_and(|t0| t - t0 > MAX_SCAN_SPAN_NS) {
                self.complete(out);
            }
        }
        let init = *self.initial_az.get_or_insert(az);
        self.accumulate(&p, model, capture_time_ns);
        let new_cov = (az - init + 36000) % 36000;
        let done = self.coverage > 18000 && self.coverage > new_cov;
        self.coverage = new_cov;
        self.last_az = Some(az);
        if done {
            self.complete(out);
        }
        Ok(())
    }

    fn complete(&mut self, out: &mut Vec<Event>) {
        if let Some(scan) = self.current.take() {
            out.push(Event::Scan(scan));
        }
        self.initial_az = if self.cut.is_some() { self.cut } else { self.last_az };
        self.coverage = 0;
    }

    fn accumulate(&mut self, p: &DataPacket<'_>, model: Model, t: Option<i64>) {
        let geom = self.geom.as_ref().expect("set before accumulating");
        let us = p.timestamp_us();
        let scan = self
            .current
            .get_or_insert_with(|| Scan::new(model, p.return_mode(), us, t));
        scan.packets += 1;
        scan.last_device_time_us = us;
        scan.last_capture_time_ns = t;
        let unit = model.distance_unit_mm();
        let (mut sx, mut sy, mut sz) = (0f64, 0f64, 0f64);
        p.for_each_return(geom, |r| {
            let [x, y, z] = geom.xyz(&r);
            sx += f64::from(x);
            sy += f64::from(y);
            sz += f64::from(z);
            scan.points += 1;
            scan.range_sum_mm += u64::from(r.distance) * unit;
            scan.count_per_ring[usize::from(r.ring)] += 1;
        });
        scan.sum_xyz_m[0] += sx;
        scan.sum_xyz_m[1] += sy;
        scan.sum_xyz_m[2] += sz;
    }

    /// Appends the scan in progress (at the end of a stream).
    pub fn finish(&mut self, out: &mut Vec<Event>) {
        if let Some(scan) = self.current.take() {
            out.push(Event::Scan(scan));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A data packet of `model` with every return at `raw` distance, block azimuths from `az0`
    /// in steps of `step`.
    pub(crate) fn packet(model: Model, mode: u8, az0: u16, step: u16, raw: u16, us: u32) -> Vec<u8> {
        let mut p = vec![0u8; PACKET_SIZE];
        for b in 0..BLOCKS {
            let o = b * 100;
            p[o..o + 2].copy_from_slice(&0xeeffu16.to_le_bytes());
            let k = if mode == 0x39 { b / 2 } else { b } as u32;
            let az = ((u32::from(az0) + k * u32::from(step)) % 36000) as u16;
            p[o + 2..o + 4].copy_from_slice(&az.to_le_bytes());
            for c in 0..CHANNELS {
                let q = o + 4 + 3 * c;
                p[q..q + 2].copy_from_slice(&raw.to_le_bytes());
                p[q + 2] = 7;
            }
        }
        p[1200..1204].copy_from_slice(&us.to_le_bytes());
        p[1204] = mode;
        p[1205] = model.product_id();
        p
    }

    fn position(pps: u8, us: u32, nmea: &[u8]) -> Vec<u8> {
        let mut p = vec![0u8; POSITION_PACKET_SIZE];
        p[0xC6..0xCA].copy_from_slice(&us.to_le_bytes());
        p[0xCA] = pps;
        p[0xCE..0xCE + nmea.len()].copy_from_slice(nmea);
        p
    }

    const RMC: &[u8] = b"$GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,0.0,E,A*2E\r\n";

    #[test]
    fn models_rings_and_names() {
        for m in Model::ALL {
            assert_eq!(Model::parse(m.name()), Some(m));
            let mut r = m.rings();
            assert_eq!(r.len(), m.lasers());
            r.sort_unstable();
            assert_eq!(r, (0..m.lasers() as u8).collect::<Vec<_>>());
        }
        assert_eq!(Model::rings(Model::Vlp16)[..3], [0, 8, 1]);
        assert_eq!(Model::parse("VLP-32C"), Some(Model::Vlp32c));
        assert_eq!(Model::from_product_id(0x21), Some(Model::Hdl32e));
        assert_eq!(Model::from_product_id(0x99), None);
    }

    #[test]
    fn azimuth_36000_is_zero_and_the_rest_interpolates() {
        let mut p = packet(Model::Vlp16, 0x37, 35_980, 20, 1000, 5);
        p[2..4].copy_from_slice(&36000u16.to_le_bytes());
        let pk = DataPacket::parse(&p).unwrap();
        assert_eq!(pk.azimuth(0), 0);
        let g = Geometry::new(Model::Vlp16);
        let mut az = Vec::new();
        pk.for_each_return(&g, |r| az.push(r.azimuth));
        assert_eq!(az.len(), 384);
        // The second firing of block 0 is about half a block step (10) further.
        assert!((i32::from(az[16]) - 10).abs() <= 1, "{}", az[16]);
        p[2..4].copy_from_slice(&36001u16.to_le_bytes());
        assert_eq!(
            DataPacket::parse(&p).unwrap_err(),
            VelodyneError::BadAzimuth {
                block: 0,
                azimuth: 36001
            }
        );
    }

    #[test]
    fn dual_returns_that_are_equal_count_once() {
        let mut p = packet(Model::Vlp16, 0x39, 0, 40, 1000, 5);
        // Pair 0: last differs from strongest on channel 0; channel 1 has no strongest.
        p[4..6].copy_from_slice(&900u16.to_le_bytes());
        p[100 + 4 + 3..100 + 4 + 5].copy_from_slice(&0u16.to_le_bytes());
        let mut d = VelodyneDecoder::new(DecoderConfig::default());
        let mut out = Vec::new();
        d.push(&p, None, &mut out).unwrap();
        d.finish(&mut out);
        let Event::Scan(s) = &out[0] else { panic!() };
        // 6 pairs x 32 channels, plus one extra for the differing channel.
        assert_eq!(s.points, 6 * 32 + 1);
        assert_eq!(s.return_mode, ReturnMode::Dual);
        assert_eq!(s.range_sum_mm, (6 * 32 - 1) * 2000 + 900 * 2 + 1000 * 2);
    }

    #[test]
    fn scans_end_after_a_full_turn_or_at_the_cut_angle() {
        // 10 packets per turn of 36 degrees each (block step 300).
        let turn: Vec<Vec<u8>> = (0..25)
            .map(|k| {
                packet(
                    Model::Hdl32e,
                    0x37,
                    ((k * 3600 + 1000) % 36000) as u16,
                    300,
                    500,
                    k * 1000,
                )
            })
            .collect();
        let run = |cfg: DecoderConfig| {
            let mut d = VelodyneDecoder::new(cfg);
            let mut out = Vec::new();
            for p in &turn {
                d.push(p, None, &mut out).unwrap();
            }
            d.finish(&mut out);
            out.into_iter()
                .map(|e| match e {
                    Event::Scan(s) => s.packets,
                    Event::Position(_) => 0,
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(DecoderConfig::default()), vec![11, 10, 4]);
        let cut = run(DecoderConfig {
            cut_angle_deg: Some(0.0),
            ..Default::default()
        });
        assert_eq!(cut.iter().sum::<usize>(), 25);
        assert_eq!(cut[1], 10);
    }

    #[test]
    fn position_packets_and_their_nmea() {
        let p = PositionPacket::parse(&position(2, 1_082_342_001, RMC), Some(1)).unwrap();
        assert_eq!(p.pps, PpsStatus::Locked);
        assert_eq!(p.usec_toh, 1_082_342_001);
        let f = p.fix.unwrap();
        assert!(f.valid);
        assert!((f.latitude_deg.unwrap() - 36.82913093).abs() < 1e-8);
        assert!((f.longitude_deg.unwrap() + 2.4075715466666665).abs() < 1e-8);
        assert_eq!(f.date, Some([2016, 1, 21]));
        assert!((f.utc_time_of_day_s - (8.0 * 3600.0 + 18.0 * 60.0 + 2.0)).abs() < 1e-9);
        let none = PositionPacket::parse(&position(0, 5, b""), None).unwrap();
        assert_eq!((none.nmea, none.fix), (None, None));
        for bad in [
            &b"$GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,0.0,E,A*2F"[..],
            b"GPRMC,1*00",
            b"$GPRMC,08x802.00,A,,,,,,,,*00",
            b"\xff\xfe garbage",
            b"$GPRMC,081802.00,A,3649.7478558,Q,00224.4542928,W,0.034,212.5,210116,0.0,E,A",
        ] {
            let e = PositionPacket::parse(&position(2, 5, bad), None).unwrap_err();
            assert!(matches!(e, VelodyneError::BadNmea { .. }), "{e}");
        }
        assert_eq!(
            PositionPacket::parse(&position(9, 5, b""), None).unwrap_err(),
            VelodyneError::BadPps { value: 9 }
        );
    }

    #[test]
    fn model_override_and_mismatch() {
        let hdl = packet(Model::Hdl32e, 0x37, 0, 20, 500, 0);
        let vlp = packet(Model::Vlp16, 0x37, 240, 20, 500, 1000);
        let mut d = VelodyneDecoder::new(DecoderConfig::default());
        let mut out = Vec::new();
        d.push(&hdl, None, &mut out).unwrap();
        assert_eq!(d.model(), Some(Model::Hdl32e));
        assert!(matches!(
            d.push(&vlp, None, &mut out),
            Err(VelodyneError::ModelMismatch { .. })
        ));
        let mut d = VelodyneDecoder::new(DecoderConfig {
            model: Some(Model::Vlp16),
            ..Default::default()
        });
        d.push(&hdl, None, &mut out).unwrap();
        d.push(&vlp, None, &mut out).unwrap();
        d.finish(&mut out);
        let Some(Event::Scan(s)) = out.last() else { panic!() };
        assert_eq!((s.model, s.packets, s.count_per_ring.len()), (Model::Vlp16, 2, 16));
    }

    mod prop {
        use super::*;
        use proptest::prelude::*;

        fn state(d: &VelodyneDecoder) -> String {
            format!(
                "{:?} {:?} {} {:?} {:?} {:?}",
                d.model(),
                d.initial_az,
                d.coverage,
                d.current,
                d.last_az,
                d.counts()
            )
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(300))]
            #[test]
            fn never_panics_and_a_bad_packet_changes_nothing(
                kind in 0u8..6,
                at in 0usize..1206,
                val in any::<u8>(),
                cut in 0usize..1206,
                garbage in proptest::collection::vec(any::<u8>(), 0..128),
            ) {
                let good = packet(Model::Vlp16, 0x37, 100, 20, 1234, 10);
                let mut d = VelodyneDecoder::new(DecoderConfig::default());
                let mut out = Vec::new();
                d.push(&good, Some(0), &mut out).unwrap();
                let before = state(&d);
                let bad: Vec<u8> = match kind {
                    // Truncated.
                    0 => good[..cut].to_vec(),
                    // A corrupted byte (may still be a good packet).
                    1 => { let mut p = good.clone(); p[at] = val; p }
                    // A bad flag.
                    2 => { let mut p = good.clone(); p[(at % 12) * 100] = 0; p }
                    // A position packet with garbage NMEA.
                    3 => { let mut p = position(2, 5, b""); p[0xCE] = b'$'; p[0xCF..0xCF + garbage.len()].copy_from_slice(&garbage); p }
                    // A foreign product byte.
                    4 => { let mut p = good.clone(); p[1205] = 0x28; p }
                    // Random bytes of a data packet's length.
                    _ => { let mut p = garbage.repeat(1206 / garbage.len().max(1) + 1); p.resize(1206, val); p }
                };
                let mut o = Vec::new();
                if d.push(&bad, Some(1), &mut o).is_err() {
                    prop_assert_eq!(state(&d), before);
                    prop_assert!(o.is_empty());
                }
                d.push(&good, Some(2), &mut o).unwrap();
            }
        }
    }
}
