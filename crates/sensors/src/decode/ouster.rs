//! Ouster OS lidar packets: the legacy and the RNG19 single/dual-return and RNG15 low-data
//! profiles, batched into scans, with ray tables from the beam intrinsics.
//!
//! # Layout
//! A lidar packet holds `columns_per_packet` columns of `pixels_per_column` pixels. Legacy
//! packets are a bare sequence of columns (16-byte column header: timestamp u64, measurement id
//! u16, frame id u16, encoder count u32; 12-byte pixels; a u32 status after the pixels, all ones
//! when the column is valid). The other profiles open with a 32-byte packet header (packet
//! type u16, frame id u16, ...), use a 12-byte column header (timestamp u64, measurement id u16,
//! status u16, bit 0 = valid) and end with a 32-byte footer. Field positions per profile follow
//! the sensor's firmware user manual (and ouster-sdk's field tables).
//!
//! # Scans
//! [`ScanBatcher`] collects columns by measurement id until the frame id changes, like
//! ouster-sdk's batcher: invalid columns and columns with an out-of-range measurement id are
//! dropped (and counted), so the fields of a scan are byte-for-byte the arrays ouster-sdk
//! digests. Fields are kept *staggered* (row = beam, column = measurement id); the ray table from
//! [`OusterMeta::ray_table`] describes the staggered cells directly (it is ouster-sdk's XYZ
//! look-up table), so range images need no destaggering for 3D. [`OusterMeta::destagger`]
//! is there for display.

use serde::Serialize;
use serde_json::Value;
use syncscan_core::{RangeImage, RangeModel, RayTable};
use thiserror::Error;

use super::bytes::{le_u16, le_u32, le_u64};

/// The lidar UDP profile of the packets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[non_exhaustive]
pub enum Profile {
    /// `LEGACY`: 12-byte pixels, per-column frame id and encoder count.
    Legacy,
    /// `RNG19_RFL8_SIG16_NIR16_DUAL`: two returns per pixel, 16-byte pixels.
    Dual,
    /// `RNG19_RFL8_SIG16_NIR16`: one return, 12-byte pixels.
    Single,
    /// `RNG15_RFL8_NIR8`: low data rate, 4-byte pixels, range in units of 8 mm.
    LowData,
}

impl Profile {
    /// Parses the metadata's `udp_profile_lidar` string.
    pub fn from_name(name: &str) -> Option<Profile> {
        match name {
            "LEGACY" => Some(Profile::Legacy),
            "RNG19_RFL8_SIG16_NIR16_DUAL" => Some(Profile::Dual),
            "RNG19_RFL8_SIG16_NIR16" => Some(Profile::Single),
            "RNG15_RFL8_NIR8" => Some(Profile::LowData),
            _ => None,
        }
    }

    fn pixel_size(self) -> usize {
        match self {
            Profile::Legacy | Profile::Single => 12,
            Profile::Dual => 16,
            Profile::LowData => 4,
        }
    }

    fn packet_header(self) -> usize {
        if self == Profile::Legacy {
            0
        } else {
            32
        }
    }

    fn column_header(self) -> usize {
        if self == Profile::Legacy {
            16
        } else {
            12
        }
    }

    fn column_footer(self) -> usize {
        if self == Profile::Legacy {
            4
        } else {
            0
        }
    }

    fn packet_footer(self) -> usize {
        self.packet_header()
    }
}

/// The sensor metadata could not be used.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum MetaError {
    /// The file is not JSON.
    #[error("metadata is not JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A required key is missing or has the wrong type.
    #[error("metadata key `{0}` is missing or malformed")]
    Missing(&'static str),
    /// A value is out of range (zero columns, angle lists of the wrong length, ...).
    #[error("metadata value `{key}` is invalid: {why}")]
    Invalid {
        /// The key.
        key: &'static str,
        /// What is wrong.
        why: String,
    },
    /// The lidar profile is not one this decoder knows.
    #[error("unsupported udp_profile_lidar `{0}`")]
    UnsupportedProfile(String),
}

/// What the decoder needs from the sensor's metadata JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OusterMeta {
    /// Product line, e.g. `OS-1-32-G`.
    pub prod_line: String,
    /// Lidar UDP profile.
    pub profile: Profile,
    /// Columns per full scan (512, 1024, 2048).
    pub columns_per_frame: usize,
    /// Columns per packet (16 for these firmwares).
    pub columns_per_packet: usize,
    /// Beams (pixels per column).
    pub pixels_per_column: usize,
    /// Per beam, the column shift that destaggers it.
    pub pixel_shift_by_row: Vec<i32>,
    /// Per beam, elevation in degrees.
    pub beam_altitude_angles: Vec<f64>,
    /// Per beam, azimuth offset in degrees.
    pub beam_azimuth_angles: Vec<f64>,
    /// Distance from the lidar origin to the beam origins, mm.
    pub lidar_origin_to_beam_origin_mm: f64,
    /// Row-major 4x4 lidar-to-sensor transform (translation in mm).
    pub lidar_to_sensor_transform: [f64; 16],
    /// Destination UDP port of lidar packets (7502 unless the metadata says otherwise).
    pub udp_port_lidar: u16,
}

fn get<'a>(v: &'a Value, paths: &[&[&str]]) -> Option<&'a Value> {
    paths.iter().find_map(|p| p.iter().try_fold(v, |v, k| v.get(k)))
}

fn f64_list(v: &Value, key: &'static str, paths: &[&[&str]]) -> Result<Vec<f64>, MetaError> {
    get(v, paths)
        .and_then(Value::as_array)
        .ok_or(MetaError::Missing(key))?
        .iter()
        .map(|x| x.as_f64().ok_or(MetaError::Missing(key)))
        .collect()
}

impl OusterMeta {
    /// Parses the metadata JSON written by the sensor (`/api/v1/sensor/metadata`) or by
    /// ouster-sdk, in the flat (firmware 2.x) or the nested (`lidar_data_format`,
    /// `beam_intrinsics`) layout.
    pub fn from_json(text: &str) -> Result<OusterMeta, MetaError> {
        let v: Value = serde_json::from_str(text)?;
        let fmt = get(&v, &[&["data_format"], &["lidar_data_format"]]).ok_or(MetaError::Missing("data_format"))?;
        let usize_of = |key: &'static str| -> Result<usize, MetaError> {
            let n = fmt.get(key).and_then(Value::as_u64).ok_or(MetaError::Missing(key))?;
            usize::try_from(n).map_err(|_| MetaError::Invalid {
                key,
                why: format!("{n}"),
            })
        };
        let columns_per_frame = usize_of("columns_per_frame")?;
        let columns_per_packet = usize_of("columns_per_packet")?;
        let pixels_per_column = usize_of("pixels_per_column")?;
        for (key, n, max) in [
            ("columns_per_frame", columns_per_frame, 4096),
            ("columns_per_packet", columns_per_packet, 1 << 10),
            ("pixels_per_column", pixels_per_column, 256),
        ] {
            if n == 0 || n > max {
                return Err(MetaError::Invalid {
                    key,
                    why: format!("{n} is not in 1..={max}"),
                });
            }
        }
        let profile_name = get(
            &v,
            &[
                &["data_format", "udp_profile_lidar"],
                &["config_params", "udp_profile_lidar"],
            ],
        )
        .and_then(Value::as_str)
        .unwrap_or("LEGACY");
        let profile =
            Profile::from_name(profile_name).ok_or_else(|| MetaError::UnsupportedProfile(profile_name.to_string()))?;
        let pixel_shift_by_row = fmt
            .get("pixel_shift_by_row")
            .and_then(Value::as_array)
            .ok_or(MetaError::Missing("pixel_shift_by_row"))?
            .iter()
            .map(|x| {
                x.as_i64()
                    .map(|s| s as i32)
                    .ok_or(MetaError::Missing("pixel_shift_by_row"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let beam_altitude_angles = f64_list(
            &v,
            "beam_altitude_angles",
            &[&["beam_altitude_angles"], &["beam_intrinsics", "beam_altitude_angles"]],
        )?;
        let beam_azimuth_angles = f64_list(
            &v,
            "beam_azimuth_angles",
            &[&["beam_azimuth_angles"], &["beam_intrinsics", "beam_azimuth_angles"]],
        )?;
        for (key, n) in [
            ("pixel_shift_by_row", pixel_shift_by_row.len()),
            ("beam_altitude_angles", beam_altitude_angles.len()),
            ("beam_azimuth_angles", beam_azimuth_angles.len()),
        ] {
            if n != pixels_per_column {
                return Err(MetaError::Invalid {
                    key,
                    why: format!("{n} entries for {pixels_per_column} beams"),
                });
            }
        }
        let lidar_origin_to_beam_origin_mm = get(
            &v,
            &[
                &["lidar_origin_to_beam_origin_mm"],
                &["beam_intrinsics", "lidar_origin_to_beam_origin_mm"],
            ],
        )
        .and_then(Value::as_f64)
        .ok_or(MetaError::Missing("lidar_origin_to_beam_origin_mm"))?;
        let t = f64_list(
            &v,
            "lidar_to_sensor_transform",
            &[
                &["lidar_to_sensor_transform"],
                &["lidar_intrinsics", "lidar_to_sensor_transform"],
            ],
        )
        .unwrap_or_else(|_| {
            vec![
                -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 36.18, 0.0, 0.0, 0.0, 1.0,
            ]
        });
        let lidar_to_sensor_transform: [f64; 16] = t.try_into().map_err(|t: Vec<f64>| MetaError::Invalid {
            key: "lidar_to_sensor_transform",
            why: format!("{} values", t.len()),
        })?;
        let udp_port_lidar = get(&v, &[&["udp_port_lidar"], &["config_params", "udp_port_lidar"]])
            .and_then(Value::as_u64)
            .and_then(|p| u16::try_from(p).ok())
            .unwrap_or(7502);
        let prod_line = get(&v, &[&["prod_line"], &["sensor_info", "prod_line"]])
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string();
        Ok(OusterMeta {
            prod_line,
            profile,
            columns_per_frame,
            columns_per_packet,
            pixels_per_column,
            pixel_shift_by_row,
            beam_altitude_angles,
            beam_azimuth_angles,
            lidar_origin_to_beam_origin_mm,
            lidar_to_sensor_transform,
            udp_port_lidar,
        })
    }

    fn column_size(&self) -> usize {
        let p = self.profile;
        p.column_header() + self.pixels_per_column * p.pixel_size() + p.column_footer()
    }

    /// The size of one lidar packet in bytes.
    pub fn packet_size(&self) -> usize {
        let p = self.profile;
        p.packet_header() + self.columns_per_packet * self.column_size() + p.packet_footer()
    }

    /// The ray of every staggered cell (row = beam, column = measurement id) in the sensor
    /// frame, in metres: ouster-sdk's XYZ look-up table. The origins carry the offset from the
    /// lidar origin to the beam origin and the lidar-to-sensor transform.
    pub fn ray_table(&self) -> RayTable {
        let (w, h) = (self.columns_per_frame, self.pixels_per_column);
        let m = &self.lidar_to_sensor_transform;
        let rot = |v: [f64; 3]| {
            [
                m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
                m[4] * v[0] + m[5] * v[1] + m[6] * v[2],
                m[8] * v[0] + m[9] * v[1] + m[10] * v[2],
            ]
        };
        let n = self.lidar_origin_to_beam_origin_mm;
        let mut origins = Vec::with_capacity(w * h);
        let mut dirs = Vec::with_capacity(w * h);
        for u in 0..h {
            let azimuth = -self.beam_azimuth_angles[u].to_radians();
            let altitude = self.beam_altitude_angles[u].to_radians();
            for v in 0..w {
                let encoder = 2.0 * std::f64::consts::PI * (1.0 - v as f64 / w as f64);
                let d = [
                    (encoder + azimuth).cos() * altitude.cos(),
                    (encoder + azimuth).sin() * altitude.cos(),
                    altitude.sin(),
                ];
                let o = [(encoder.cos() - d[0]) * n, (encoder.sin() - d[1]) * n, -d[2] * n];
                let (d, o) = (rot(d), rot(o));
                dirs.push([d[0] as f32, d[1] as f32, d[2] as f32]);
                origins.push([
                    ((o[0] + m[3]) * 1e-3) as f32,
                    ((o[1] + m[7]) * 1e-3) as f32,
                    ((o[2] + m[11]) * 1e-3) as f32,
                ]);
            }
        }
        RayTable {
            origins,
            dirs,
            z_depth: false,
        }
    }

    /// Destaggers a staggered `h x w` field: row `u` is shifted right by
    /// `pixel_shift_by_row[u]` columns (with wrap-around), so that columns line up in azimuth.
    pub fn destagger<T: Copy>(&self, staggered: &[T]) -> Vec<T> {
        let w = self.columns_per_frame;
        let mut out = staggered.to_vec();
        for (u, shift) in self.pixel_shift_by_row.iter().enumerate() {
            let Some(row) = staggered.get(u * w..(u + 1) * w) else {
                break;
            };
            let s = shift.rem_euclid(w as i32) as usize;
            for (v, &x) in row.iter().enumerate() {
                out[u * w + (v + s) % w] = x;
            }
        }
        out
    }
}

/// An Ouster lidar packet could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum OusterError {
    /// The packet length does not match the metadata's profile and sizes.
    #[error("lidar packet of {got} bytes, the {profile:?} profile with this metadata needs {expected}")]
    WrongSize {
        /// Bytes expected.
        expected: usize,
        /// Bytes received.
        got: usize,
        /// The profile.
        profile: Profile,
    },
    /// The packet type of a non-legacy packet is not 1 (lidar data).
    #[error("packet type {0} is not a lidar data packet")]
    PacketType(u16),
}

/// One return of one pixel, raw units (range in mm).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Pixel {
    /// First-return range, mm (0 = no return).
    pub range: u32,
    /// Second-return range, mm (dual profile; 0 otherwise).
    pub range2: u32,
    /// Signal photons, first return.
    pub signal: u16,
    /// Signal photons, second return.
    pub signal2: u16,
    /// Calibrated reflectivity, first return.
    pub reflectivity: u8,
    /// Calibrated reflectivity, second return.
    pub reflectivity2: u8,
    /// Near-infrared ambient photons.
    pub near_ir: u16,
    /// Flags, first return.
    pub flags: u8,
    /// Flags, second return.
    pub flags2: u8,
}

/// A lidar packet whose size was checked: an index over its bytes.
#[derive(Debug, Clone, Copy)]
pub struct Packet<'a> {
    bytes: &'a [u8],
    meta: &'a OusterMeta,
}

/// One column header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColumnHeader {
    /// Timestamp, ns (sensor clock).
    pub timestamp: u64,
    /// Measurement id: the column index in the scan.
    pub measurement_id: u16,
    /// Frame id (per column in legacy packets, from the packet header otherwise).
    pub frame_id: u16,
    /// Encoder count (legacy only, 0 otherwise).
    pub encoder_count: u32,
    /// Column status (legacy: the u32 footer; other profiles: the u16 status).
    pub status: u32,
}

impl ColumnHeader {
    /// Whether the sensor marked the column valid.
    pub fn valid(&self) -> bool {
        self.status & 1 != 0
    }
}

impl<'a> Packet<'a> {
    /// Checks the size (and, for non-legacy profiles, the packet type) of a lidar packet.
    pub fn parse(bytes: &'a [u8], meta: &'a OusterMeta) -> Result<Packet<'a>, OusterError> {
        let expected = meta.packet_size();
        if bytes.len() != expected {
            return Err(OusterError::WrongSize {
                expected,
                got: bytes.len(),
                profile: meta.profile,
            });
        }
        if meta.profile != Profile::Legacy {
            let ty = le_u16(bytes, 0);
            if ty != 1 {
                return Err(OusterError::PacketType(ty));
            }
        }
        Ok(Packet { bytes, meta })
    }

    /// The packet's frame id (of its first column for legacy packets).
    pub fn frame_id(&self) -> u16 {
        match self.meta.profile {
            Profile::Legacy => le_u16(self.bytes, 10),
            _ => le_u16(self.bytes, 2),
        }
    }

    /// Number of columns.
    pub fn columns(&self) -> usize {
        self.meta.columns_per_packet
    }

    fn column_offset(&self, c: usize) -> usize {
        self.meta.profile.packet_header() + c * self.meta.column_size()
    }

    /// The header of column `c` (`c < columns()`).
    pub fn column(&self, c: usize) -> ColumnHeader {
        let o = self.column_offset(c);
        let b = self.bytes;
        match self.meta.profile {
            Profile::Legacy => ColumnHeader {
                timestamp: le_u64(b, o),
                measurement_id: le_u16(b, o + 8),
                frame_id: le_u16(b, o + 10),
                encoder_count: le_u32(b, o + 12),
                status: le_u32(b, o + self.meta.column_size() - 4),
            },
            _ => ColumnHeader {
                timestamp: le_u64(b, o),
                measurement_id: le_u16(b, o + 8),
                frame_id: le_u16(b, 2),
                encoder_count: 0,
                status: u32::from(le_u16(b, o + 10)),
            },
        }
    }

    /// The raw bytes of pixel `u` of column `c`.
    pub fn pixel_bytes(&self, c: usize, u: usize) -> &'a [u8] {
        let p = self.meta.profile;
        let o = self.column_offset(c) + p.column_header() + u * p.pixel_size();
        &self.bytes[o..o + p.pixel_size()]
    }

    /// Pixel `u` of column `c`, decoded.
    #[inline]
    pub fn pixel(&self, c: usize, u: usize) -> Pixel {
        let b = self.pixel_bytes(c, u);
        match self.meta.profile {
            Profile::Legacy => Pixel {
                range: le_u32(b, 0) & 0x000f_ffff,
                flags: b[3] >> 4,
                reflectivity: b[4],
                signal: le_u16(b, 6),
                near_ir: le_u16(b, 8),
                ..Pixel::default()
            },
            Profile::Dual => Pixel {
                range: le_u32(b, 0) & 0x0007_ffff,
                flags: b[2] >> 3,
                reflectivity: b[3],
                range2: le_u32(b, 4) & 0x0007_ffff,
                flags2: b[6] >> 3,
                reflectivity2: b[7],
                signal: le_u16(b, 8),
                signal2: le_u16(b, 10),
                near_ir: le_u16(b, 12),
            },
            Profile::Single => Pixel {
                range: le_u32(b, 0) & 0x0007_ffff,
                flags: b[2] >> 3,
                reflectivity: b[4],
                signal: le_u16(b, 6),
                near_ir: le_u16(b, 8),
                ..Pixel::default()
            },
            Profile::LowData => Pixel {
                range: u32::from(le_u16(b, 0) & 0x7fff) * 8,
                flags: b[1] >> 7,
                reflectivity: b[2],
                near_ir: u16::from(b[3]) << 4,
                ..Pixel::default()
            },
        }
    }
}

/// One full (or partial) scan, fields staggered, `pixels_per_column x columns_per_frame`
/// row-major (row = beam, column = measurement id). Columns never received are zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Frame id.
    pub frame_id: u16,
    /// Beams (rows).
    pub beams: usize,
    /// Columns.
    pub columns: usize,
    /// First-return range, mm.
    pub range: Vec<u32>,
    /// Second-return range, mm (dual profile only).
    pub range2: Option<Vec<u32>>,
    /// Signal, first return.
    pub signal: Vec<u16>,
    /// Signal, second return (dual profile only).
    pub signal2: Option<Vec<u16>>,
    /// Reflectivity, first return.
    pub reflectivity: Vec<u8>,
    /// Reflectivity, second return (dual profile only).
    pub reflectivity2: Option<Vec<u8>>,
    /// Near-infrared.
    pub near_ir: Vec<u16>,
    /// Flags, first return.
    pub flags: Vec<u8>,
    /// Flags, second return (dual profile only).
    pub flags2: Option<Vec<u8>>,
    /// Per column: timestamp, ns (sensor clock).
    pub timestamp: Vec<u64>,
    /// Per column: measurement id.
    pub measurement_id: Vec<u16>,
    /// Per column: status.
    pub status: Vec<u32>,
    /// Per column: encoder count (legacy only).
    pub encoder_count: Vec<u32>,
    /// Columns received (valid and in range).
    pub columns_received: usize,
    /// Columns dropped because the sensor marked them invalid.
    pub invalid_columns: usize,
    /// Columns dropped because their measurement id is outside the scan.
    pub out_of_range_columns: usize,
    /// Packets that contributed.
    pub packets: usize,
    /// Capture time of the first packet of the scan (pcap clock, ns), when known.
    pub capture_time_ns: Option<i64>,
}

impl Scan {
    fn new(meta: &OusterMeta, frame_id: u16) -> Scan {
        let (h, w) = (meta.pixels_per_column, meta.columns_per_frame);
        let dual = meta.profile == Profile::Dual;
        Scan {
            frame_id,
            beams: h,
            columns: w,
            range: vec![0; h * w],
            range2: dual.then(|| vec![0; h * w]),
            signal: vec![0; h * w],
            signal2: dual.then(|| vec![0; h * w]),
            reflectivity: vec![0; h * w],
            reflectivity2: dual.then(|| vec![0; h * w]),
            near_ir: vec![0; h * w],
            flags: vec![0; h * w],
            flags2: dual.then(|| vec![0; h * w]),
            timestamp: vec![0; w],
            measurement_id: vec![0; w],
            status: vec![0; w],
            encoder_count: vec![0; w],
            columns_received: 0,
            invalid_columns: 0,
            out_of_range_columns: 0,
            packets: 0,
            capture_time_ns: None,
        }
    }

    /// Whether every column of the scan arrived.
    pub fn complete(&self) -> bool {
        self.columns_received == self.columns
    }

    /// Cells with a non-zero first-return range.
    pub fn valid(&self) -> usize {
        self.range.iter().filter(|&&r| r != 0).count()
    }

    /// Sum of the raw first-return range field, mm.
    pub fn range_sum_mm(&self) -> u64 {
        self.range.iter().map(|&r| u64::from(r)).sum()
    }

    /// The first return as a range image in metres (staggered, NaN where there is no return);
    /// pair it with [`OusterMeta::range_model`].
    pub fn range_image(&self) -> RangeImage {
        image_of(&self.range, self.beams, self.columns)
    }

    /// The second return as a range image (dual profile only).
    pub fn range_image_second(&self) -> Option<RangeImage> {
        self.range2.as_ref().map(|r| image_of(r, self.beams, self.columns))
    }

    fn add(&mut self, p: &Packet<'_>, capture_time_ns: Option<i64>) {
        self.packets += 1;
        if self.capture_time_ns.is_none() {
            self.capture_time_ns = capture_time_ns;
        }
        let w = self.columns;
        for c in 0..p.columns() {
            let col = p.column(c);
            if !col.valid() {
                self.invalid_columns += 1;
                continue;
            }
            let m = usize::from(col.measurement_id);
            if m >= w {
                self.out_of_range_columns += 1;
                continue;
            }
            self.timestamp[m] = col.timestamp;
            self.measurement_id[m] = col.measurement_id;
            self.status[m] = col.status;
            self.encoder_count[m] = col.encoder_count;
            self.columns_received += 1;
            for u in 0..self.beams {
                let px = p.pixel(c, u);
                let i = u * w + m;
                self.range[i] = px.range;
                self.signal[i] = px.signal;
                self.reflectivity[i] = px.reflectivity;
                self.near_ir[i] = px.near_ir;
                self.flags[i] = px.flags;
                if let Some(r) = self.range2.as_mut() {
                    r[i] = px.range2;
                }
                if let Some(r) = self.signal2.as_mut() {
                    r[i] = px.signal2;
                }
                if let Some(r) = self.reflectivity2.as_mut() {
                    r[i] = px.reflectivity2;
                }
                if let Some(r) = self.flags2.as_mut() {
                    r[i] = px.flags2;
                }
            }
        }
    }
}

fn image_of(range_mm: &[u32], h: usize, w: usize) -> RangeImage {
    let d = range_mm
        .iter()
        .map(|&r| if r == 0 { f32::NAN } else { r as f32 * 1e-3 })
        .collect();
    RangeImage::from_vec(h as u32, w as u32, d).expect("scan dimensions come from validated metadata")
}

impl OusterMeta {
    /// The range model of this sensor's scans: a [`RayTable`] (see [`OusterMeta::ray_table`]).
    pub fn range_model(&self) -> RangeModel {
        RangeModel::RayTable(self.ray_table())
    }
}

/// Batches lidar packets into scans; a scan is emitted when the frame id changes.
#[derive(Debug)]
pub struct ScanBatcher {
    meta: OusterMeta,
    current: Option<Scan>,
}

impl ScanBatcher {
    /// A batcher for the sensor described by `meta`.
    pub fn new(meta: OusterMeta) -> Self {
        ScanBatcher { meta, current: None }
    }

    /// The metadata in use.
    pub fn meta(&self) -> &OusterMeta {
        &self.meta
    }

    /// Adds one lidar packet. Returns the previous scan when this packet starts a new frame.
    /// A malformed packet is rejected with an error and changes nothing.
    pub fn push(&mut self, packet: &[u8], capture_time_ns: Option<i64>) -> Result<Option<Scan>, OusterError> {
        let p = Packet::parse(packet, &self.meta)?;
        let fid = p.frame_id();
        let done = match &self.current {
            Some(s) if s.frame_id != fid => self.current.take(),
            _ => None,
        };
        let meta = &self.meta;
        let scan = self.current.get_or_insert_with(|| Scan::new(meta, fid));
        scan.add(&p, capture_time_ns);
        Ok(done)
    }

    /// Returns the scan in progress, if any (call at the end of a capture).
    pub fn finish(&mut self) -> Option<Scan> {
        self.current.take()
    }
}
