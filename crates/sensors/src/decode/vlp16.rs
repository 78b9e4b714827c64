//! Velodyne VLP-16 data packets into range images.
//!
//! A data packet (UDP payload, port 2368) is 12 blocks of 100 bytes, then a u32 timestamp
//! (microseconds past the hour) and two factory bytes (return mode, product id): 1206 bytes.
//! Each block is the flag `0xFFEE`, an azimuth in hundredths of a degree, and 32 channel
//! returns of `u16 distance (2 mm units), u8 reflectivity`: two firings of the 16 lasers. The
//! second firing's azimuth is interpolated halfway to the next block's (VLP-16 user manual,
//! "Precision Azimuth Calculation"; the last block uses the previous block's step).
//!
//! A scan is a `16 x N` range image with one column per firing, rows ordered by laser id
//! (elevation `-15, 1, -13, 3, ... , 15` degrees), and a `RayTable` from the laser elevations and
//! the firing azimuths (Velodyne frame: `x = cos(w) sin(a)`, `y = cos(w) cos(a)`, `z = sin(w)`).
//! Packets longer than 1206 bytes decode with the extra bytes reported in
//! [`Packet::trailer_len`] (the shared sample capture has 6 such bytes).

use serde::Serialize;
use syncscan_core::{RangeImage, RangeModel, RayTable};
use thiserror::Error;

use super::bytes::{le_u16, le_u32};

/// Bytes of a standard data packet.
pub const PACKET_SIZE: usize = 1206;
/// Blocks per packet.
pub const BLOCKS: usize = 12;
/// Lasers.
pub const LASERS: usize = 16;
/// Firings (columns) per packet.
pub const FIRINGS_PER_PACKET: usize = 2 * BLOCKS;
/// Elevation of each laser id, degrees.
pub const LASER_ELEVATION_DEG: [f64; LASERS] = [
    -15.0, 1.0, -13.0, 3.0, -11.0, 5.0, -9.0, 7.0, -7.0, 9.0, -5.0, 11.0, -3.0, 13.0, -1.0, 15.0,
];
/// Distance unit, metres.
pub const DISTANCE_UNIT_M: f64 = 0.002;

/// A VLP-16 packet could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum Vlp16Error {
    /// Shorter than a data packet.
    #[error("packet of {got} bytes is shorter than a {PACKET_SIZE}-byte VLP-16 data packet")]
    TooShort {
        /// Bytes received.
        got: usize,
    },
    /// A block does not start with the `0xFFEE` flag.
    #[error("block {block} starts with {flag:#06x}, not the 0xffee flag")]
    BadBlockFlag {
        /// Block index.
        block: usize,
        /// The flag read.
        flag: u16,
    },
    /// An azimuth is 360 degrees or more.
    #[error("block {block}: azimuth {azimuth} is not below 36000 (hundredths of a degree)")]
    BadAzimuth {
        /// Block index.
        block: usize,
        /// The azimuth read.
        azimuth: u16,
    },
}

/// A checked data packet.
#[derive(Debug, Clone, Copy)]
pub struct Packet<'a> {
    bytes: &'a [u8],
}

impl<'a> Packet<'a> {
    /// Checks the length, block flags and azimuths.
    pub fn parse(bytes: &'a [u8]) -> Result<Packet<'a>, Vlp16Error> {
        if bytes.len() < PACKET_SIZE {
            return Err(Vlp16Error::TooShort { got: bytes.len() });
        }
        for block in 0..BLOCKS {
            let flag = le_u16(bytes, block * 100);
            if flag != 0xeeff {
                return Err(Vlp16Error::BadBlockFlag {
                    block,
                    flag: flag.swap_bytes(),
                });
            }
            let azimuth = le_u16(bytes, block * 100 + 2);
            if azimuth >= 36000 {
                return Err(Vlp16Error::BadAzimuth { block, azimuth });
            }
        }
        Ok(Packet { bytes })
    }

    /// Microseconds past the hour of the first firing (sensor clock).
    pub fn timestamp_us(&self) -> u32 {
        le_u32(self.bytes, 1200)
    }

    /// The return-mode factory byte (0x37 strongest, 0x38 last, 0x39 dual).
    pub fn return_mode(&self) -> u8 {
        self.bytes[1204]
    }

    /// The product-id factory byte (0x22 for a VLP-16).
    pub fn product_id(&self) -> u8 {
        self.bytes[1205]
    }

    /// Bytes after the standard 1206.
    pub fn trailer_len(&self) -> usize {
        self.bytes.len() - PACKET_SIZE
    }

    /// Azimuth of block `b`, hundredths of a degree.
    pub fn azimuth(&self, b: usize) -> u16 {
        le_u16(self.bytes, b * 100 + 2)
    }

    /// Distance (2 mm units) and reflectivity of channel `ch` (0..32) of block `b`.
    pub fn channel(&self, b: usize, ch: usize) -> (u16, u8) {
        let o = b * 100 + 4 + ch * 3;
        (le_u16(self.bytes, o), self.bytes[o + 2])
    }

    /// The azimuth of both firings of every block, degrees.
    pub fn firing_azimuths_deg(&self) -> [f64; FIRINGS_PER_PACKET] {
        let az: Vec<f64> = (0..BLOCKS).map(|b| f64::from(self.azimuth(b)) / 100.0).collect();
        let mut out = [0.0; FIRINGS_PER_PACKET];
        for b in 0..BLOCKS {
            let step = if b + 1 < BLOCKS {
                az[b + 1] - az[b]
            } else {
                az[b] - az[b - 1]
            };
            let step = step.rem_euclid(360.0);
            out[2 * b] = az[b];
            out[2 * b + 1] = (az[b] + step / 2.0).rem_euclid(360.0);
        }
        out
    }
}

/// Firings accumulated from packets: a range image with per-column azimuths.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Scan {
    /// Packets decoded.
    pub packets: usize,
    /// Per firing, the azimuth in degrees.
    pub azimuths_deg: Vec<f64>,
    /// Distances, metres, firing-major (`firing * 16 + laser id`, the packet order, so that
    /// appending a packet is a copy); NaN = no return. [`Scan::range_image`] transposes.
    pub distances_m: Vec<f32>,
    /// Reflectivity, same layout.
    pub reflectivity: Vec<u8>,
    /// Sensor timestamp (µs past the hour) of each packet.
    pub timestamps_us: Vec<u32>,
    /// Capture time of the first packet (pcap clock, ns), when known.
    pub capture_time_ns: Option<i64>,
    /// Packets that carried bytes beyond the standard 1206.
    pub packets_with_trailer: usize,
}

impl Scan {
    /// An empty scan.
    pub fn new() -> Scan {
        Scan::default()
    }

    /// Appends the 24 firings of a packet.
    pub fn push(&mut self, bytes: &[u8], capture_time_ns: Option<i64>) -> Result<(), Vlp16Error> {
        let p = Packet::parse(bytes)?;
        self.distances_m.reserve(FIRINGS_PER_PACKET * LASERS);
        for b in 0..BLOCKS {
            for ch in 0..2 * LASERS {
                let (dist, refl) = p.channel(b, ch);
                let d = if dist == 0 {
                    f32::NAN
                } else {
                    (f64::from(dist) * DISTANCE_UNIT_M) as f32
                };
                // Channels 0..16 are the block's first firing, 16..32 its second, so the
                // firing-major layout is the packet's own order.
                self.distances_m.push(d);
                self.reflectivity.push(refl);
            }
        }
        self.azimuths_deg.extend(p.firing_azimuths_deg());
        self.timestamps_us.push(p.timestamp_us());
        self.packets += 1;
        if p.trailer_len() > 0 {
            self.packets_with_trailer += 1;
        }
        if self.capture_time_ns.is_none() {
            self.capture_time_ns = capture_time_ns;
        }
        Ok(())
    }

    /// Columns (firings).
    pub fn firings(&self) -> usize {
        self.azimuths_deg.len()
    }

    /// Cells (`16 x firings`).
    pub fn points(&self) -> usize {
        self.distances_m.len()
    }

    /// Cells with a return.
    pub fn valid(&self) -> usize {
        self.distances_m.iter().filter(|d| !d.is_nan()).count()
    }

    /// The range image (`16 x firings`, row = laser id, column = firing).
    pub fn range_image(&self) -> RangeImage {
        let n = self.firings();
        let mut d = vec![f32::NAN; LASERS * n];
        for (f, firing) in self.distances_m.chunks_exact(LASERS).enumerate() {
            for (laser, &x) in firing.iter().enumerate() {
                d[laser * n + f] = x;
            }
        }
        RangeImage::from_vec(LASERS as u32, n as u32, d).expect("16 x firings cells")
    }

    /// The rays of every cell: a `RayTable` from the laser elevations and firing azimuths.
    pub fn range_model(&self) -> RangeModel {
        let n = self.firings();
        let mut dirs = Vec::with_capacity(LASERS * n);
        for elev in LASER_ELEVATION_DEG {
            let (sw, cw) = elev.to_radians().sin_cos();
            for az in &self.azimuths_deg {
                let (sa, ca) = az.to_radians().sin_cos();
                dirs.push([(cw * sa) as f32, (cw * ca) as f32, sw as f32]);
            }
        }
        RangeModel::RayTable(RayTable {
            origins: vec![[0.0; 3]; LASERS * n],
            dirs,
            z_depth: false,
        })
    }
}
