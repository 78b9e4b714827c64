//! ROS messages to syncscan's unified data: the conversions `rosbag play` (and a live ROS 2
//! input) apply, pure functions of decoded `syncscan-rosmsg` messages.
//!
//! - `sensor_msgs/LaserScan`: a `1 x N` range image with `RangeModel::Polar` (`angle_min`,
//!   `angle_increment`); ranges outside `[range_min, range_max]` or not finite are NaN.
//! - `sensor_msgs/PointCloud2`: the finite `x`, `y`, `z` (float32 or float64, either byte order)
//!   of every point, in the cloud's frame, with its `intensity` field (any numeric datatype,
//!   as f32 in the source's units) when the cloud has one.
//! - depth `sensor_msgs/Image` (`16UC1` millimetres, `32FC1` metres; 0 and NaN are no return)
//!   with its `CameraInfo`: a pinhole z-depth range image (`K` gives fx, fy, cx, cy).
//! - colour / grey `sensor_msgs/Image` (`rgb8`, `bgr8`, `mono8`, `mono16`): an image.
//! - `velodyne_msgs/VelodyneScan`: its packets through the Velodyne decoder, binned into a
//!   `16 x columns` image as the `vlp16` driver does ([`velodyne_cells`]).
//! - `geometry_msgs/PoseStamped`, `nav_msgs/Odometry`: the pose; `tf2_msgs/TFMessage`: a
//!   [`TfTree`] composing the chain from a parent frame to a child frame.
//! - `sensor_msgs/Imu`, `sensor_msgs/NavSatFix`: the wire format's typed `Imu` and `GnssFix`
//!   entries, every field as is ([`imu`], [`gnss_fix`]).

use std::collections::HashMap;

use syncscan_core::wire::{GnssFixMsg, ImuMsg};
use syncscan_core::{PixelFormat, Pose, RangeModel};
use syncscan_rosbag::msg::{
    CameraInfo, Image, Imu, LaserScan, NavSatFix, PointCloud2, PointField, TfMessage, Transform, VelodyneScan,
};

// The Velodyne decoder behind VelodyneScan packets: one line to swap for another decoder with
// the same `Packet` API.
use crate::decode::velodyne;

/// The `1 x N` polar model of a scan: `(nu, nv, model)`.
pub fn laser_scan_model(s: &LaserScan<'_>) -> (u32, u32, RangeModel) {
    (
        1,
        s.ranges.len() as u32,
        RangeModel::Polar {
            angle0: f64::from(s.angle_min),
            step: f64::from(s.angle_increment),
        },
    )
}

/// Writes a scan's ranges (metres; NaN outside the valid limits) into `out`; returns the valid
/// cells.
pub fn laser_scan_cells(s: &LaserScan<'_>, out: &mut [f32]) -> u64 {
    let mut valid = 0;
    for (o, &r) in out.iter_mut().zip(&s.ranges) {
        *o = if r.is_finite() && r >= s.range_min && r <= s.range_max {
            valid += 1;
            r
        } else {
            f32::NAN
        };
    }
    valid
}

fn field_reader(c: &PointCloud2<'_>, name: &str) -> Result<(usize, u8), String> {
    let f: &PointField<'_> = c
        .fields
        .iter()
        .find(|f| f.name == name)
        .ok_or_else(|| format!("the cloud has no {name:?} field"))?;
    if f.datatype != PointField::FLOAT32 && f.datatype != PointField::FLOAT64 {
        return Err(format!(
            "field {name:?} has datatype {} (float32 or float64 expected)",
            f.datatype
        ));
    }
    let size = PointField::datatype_size(f.datatype).unwrap_or(4);
    if f.offset as usize + size > c.point_step as usize {
        return Err(format!(
            "field {name:?} at offset {} runs past the point step {}",
            f.offset, c.point_step
        ));
    }
    Ok((f.offset as usize, f.datatype))
}

/// The `intensity` field of a cloud, if it has one: its offset and datatype (any numeric one).
fn intensity_reader(c: &PointCloud2<'_>) -> Result<Option<(usize, u8)>, String> {
    let Some(f) = c.fields.iter().find(|f| f.name == "intensity") else {
        return Ok(None);
    };
    let size = PointField::datatype_size(f.datatype)
        .ok_or_else(|| format!("field \"intensity\" has the unknown datatype {}", f.datatype))?;
    if f.offset as usize + size > c.point_step as usize {
        return Err(format!(
            "field \"intensity\" at offset {} runs past the point step {}",
            f.offset, c.point_step
        ));
    }
    Ok(Some((f.offset as usize, f.datatype)))
}

/// A numeric field of any datatype as f32 (the caller checked `off + size <= b.len()`).
fn read_num(b: &[u8], off: usize, dt: u8, big: bool) -> f32 {
    macro_rules! num {
        ($t:ty) => {{
            const N: usize = std::mem::size_of::<$t>();
            let mut a = [0u8; N];
            a.copy_from_slice(&b[off..off + N]);
            (if big {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }) as f32
        }};
    }
    match dt {
        PointField::INT8 => b[off] as i8 as f32,
        PointField::UINT8 => b[off] as f32,
        PointField::INT16 => num!(i16),
        PointField::UINT16 => num!(u16),
        PointField::INT32 => num!(i32),
        PointField::UINT32 => num!(u32),
        PointField::FLOAT64 => num!(f64),
        _ => num!(f32),
    }
}

fn read_f(b: &[u8], off: usize, dt: u8, big: bool) -> f32 {
    if dt == PointField::FLOAT64 {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[off..off + 8]);
        (if big {
            f64::from_be_bytes(a)
        } else {
            f64::from_le_bytes(a)
        }) as f32
    } else {
        let a = [b[off], b[off + 1], b[off + 2], b[off + 3]];
        if big {
            f32::from_be_bytes(a)
        } else {
            f32::from_le_bytes(a)
        }
    }
}

/// A `PointCloud2`'s point layout, checked against its data: where x, y, z (and an intensity)
/// are, so that its points can be written anywhere ([`CloudLayout::write`]), a Multi-Buffer
/// slot included.
#[derive(Clone, Copy, Debug)]
pub struct CloudLayout {
    x: (usize, u8),
    y: (usize, u8),
    z: (usize, u8),
    intensity: Option<(usize, u8)>,
    step: usize,
    width: usize,
    height: usize,
    row_step: usize,
    row_bytes: usize,
    big: bool,
}

impl CloudLayout {
    /// The layout of `c`, or what is wrong with it (a missing field, a field beyond the point
    /// step, data shorter than its rows).
    pub fn new(c: &PointCloud2<'_>) -> Result<CloudLayout, String> {
        let (x, y, z) = (field_reader(c, "x")?, field_reader(c, "y")?, field_reader(c, "z")?);
        let intensity = intensity_reader(c)?;
        let step = c.point_step as usize;
        let width = c.width as usize;
        if step == 0 {
            return Err("point_step is 0".into());
        }
        let row_bytes = width.checked_mul(step).ok_or("width x point_step overflows")?;
        if (c.row_step as usize) < row_bytes {
            return Err(format!(
                "row_step {} is less than width x point_step {row_bytes}",
                c.row_step
            ));
        }
        let need = (c.row_step as usize)
            .checked_mul(c.height as usize)
            .ok_or("row_step x height overflows")?;
        if c.data.len() < need {
            return Err(format!("data has {} bytes, row_step x height is {need}", c.data.len()));
        }
        width.checked_mul(c.height as usize).ok_or("width x height overflows")?;
        Ok(CloudLayout {
            x,
            y,
            z,
            intensity,
            step,
            width,
            height: c.height as usize,
            row_step: c.row_step as usize,
            row_bytes,
            big: c.is_bigendian,
        })
    }

    /// Points in the cloud (finite or not): the room [`CloudLayout::write`] may fill.
    pub fn points(&self) -> usize {
        self.width * self.height
    }

    /// Whether the cloud has an `intensity` field.
    pub fn has_intensity(&self) -> bool {
        self.intensity.is_some()
    }

    /// Writes the finite points of `c` (whose layout this is) to the start of `pts` (its frame,
    /// metres) and, when it has intensities, each one's intensity to the start of `ints`;
    /// returns how many. Stops when `pts` (or `ints`, with intensities) is full.
    pub fn write(&self, c: &PointCloud2<'_>, pts: &mut [[f32; 3]], ints: &mut [f32]) -> usize {
        let (x, y, z) = (self.x, self.y, self.z);
        let inten = self.intensity;
        let room = if inten.is_some() {
            pts.len().min(ints.len())
        } else {
            pts.len()
        };
        let mut k = 0;
        let rows = (0..self.height).map(|row| &c.data[row * self.row_step..][..self.row_bytes]);
        let f32_xyz = !self.big && [x.1, y.1, z.1].iter().all(|&d| d == PointField::FLOAT32);
        if f32_xyz && inten.is_none_or(|(_, dt)| dt == PointField::FLOAT32) {
            // The common layout (little-endian float32 x, y, z, a float32 intensity or none),
            // without per-field dispatch; x y z next to each other read as one [f32; 3].
            let packed = (x.0 + 4, x.0 + 8) == (y.0, z.0);
            // Offsets were checked against the point step, and every `p` is one step long.
            let at = |p: &[u8], o: usize| {
                p.get(o..o + 4)
                    .map_or(f32::NAN, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            };
            for r in rows {
                for p in r.chunks_exact(self.step) {
                    if k == room {
                        return k;
                    }
                    let v: [f32; 3] = match p.get(x.0..x.0 + 12) {
                        Some(&[a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3]) if packed => [
                            f32::from_le_bytes([a0, a1, a2, a3]),
                            f32::from_le_bytes([b0, b1, b2, b3]),
                            f32::from_le_bytes([c0, c1, c2, c3]),
                        ],
                        _ => [at(p, x.0), at(p, y.0), at(p, z.0)],
                    };
                    if v[0].is_finite() & v[1].is_finite() & v[2].is_finite() {
                        pts[k] = v;
                        if let Some((oi, _)) = inten {
                            ints[k] = at(p, oi);
                        }
                        k += 1;
                    }
                }
            }
            return k;
        }
        let big = self.big;
        for r in rows {
            for p in r.chunks_exact(self.step) {
                if k == room {
                    return k;
                }
                let v = [
                    read_f(p, x.0, x.1, big),
                    read_f(p, y.0, y.1, big),
                    read_f(p, z.0, z.1, big),
                ];
                if v.iter().all(|c| c.is_finite()) {
                    pts[k] = v;
                    if let Some((o, dt)) = inten {
                        ints[k] = read_num(p, o, dt, big);
                    }
                    k += 1;
                }
            }
        }
        k
    }
}

/// Appends the finite points of a cloud to `out` (its frame, metres) and, when the cloud has an
/// `intensity` field, each one's intensity to `intensity` (else `intensity` is left as is).
/// Returns whether the cloud has intensities.
pub fn cloud_points(c: &PointCloud2<'_>, out: &mut Vec<[f32; 3]>, intensity: &mut Vec<f32>) -> Result<bool, String> {
    let layout = CloudLayout::new(c)?;
    let n = layout.points();
    let with = layout.has_intensity();
    let (base, ibase) = (out.len(), intensity.len());
    out.resize(base + n, [0.0; 3]);
    if with {
        intensity.resize(ibase + n, 0.0);
    }
    let k = layout.write(c, &mut out[base..], &mut intensity[ibase..]);
    out.truncate(base + k);
    if with {
        intensity.truncate(ibase + k);
    }
    Ok(with)
}

/// The typed entry of an `Imu` message (every field as is).
pub fn imu(m: &Imu<'_>) -> ImuMsg {
    let q = &m.orientation;
    let v = |v: &syncscan_rosbag::msg::Vector3| [v.x, v.y, v.z];
    ImuMsg {
        orientation_xyzw: [q.x, q.y, q.z, q.w],
        orientation_covariance: m.orientation_covariance,
        angular_velocity: v(&m.angular_velocity),
        angular_velocity_covariance: m.angular_velocity_covariance,
        linear_acceleration: v(&m.linear_acceleration),
        linear_acceleration_covariance: m.linear_acceleration_covariance,
    }
}

/// The typed entry of a `NavSatFix` message (every field as is).
pub fn gnss_fix(m: &NavSatFix<'_>) -> GnssFixMsg {
    GnssFixMsg {
        status: m.status.status,
        service: m.status.service,
        latitude_deg: m.latitude,
        longitude_deg: m.longitude,
        altitude_m: m.altitude,
        position_covariance: m.position_covariance,
        covariance_type: m.position_covariance_type,
    }
}

/// Whether an image encoding is a depth encoding this module maps.
pub fn is_depth(encoding: &str) -> bool {
    matches!(encoding, "16UC1" | "32FC1")
}

/// The pinhole z-depth model of a camera: `(nu = rows, nv = columns, model)`.
pub fn depth_model(info: &CameraInfo<'_>) -> Result<(u32, u32, RangeModel), String> {
    let (fx, fy, cx, cy) = (info.k[0], info.k[4], info.k[2], info.k[5]);
    if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0 && cx.is_finite() && cy.is_finite()) {
        return Err(format!("CameraInfo K has no valid intrinsics: {:?}", info.k));
    }
    Ok((
        info.height,
        info.width,
        RangeModel::Pinhole {
            fx,
            fy,
            cx,
            cy,
            z_depth: true,
        },
    ))
}

/// Writes a depth image (metres; NaN for no return) into `out` (`height x width`); returns the
/// valid cells.
pub fn depth_cells(img: &Image<'_>, out: &mut [f32]) -> Result<u64, String> {
    let (w, h) = (img.width as usize, img.height as usize);
    let bpp = match img.encoding.as_ref() {
        "16UC1" => 2,
        "32FC1" => 4,
        e => return Err(format!("encoding {e:?} is not a depth encoding (16UC1, 32FC1)")),
    };
    if out.len() != w * h {
        return Err(format!("image is {w} x {h}, the stream is {} cells", out.len()));
    }
    let step = img.step as usize;
    if step < w * bpp || img.data.len() < step * h {
        return Err(format!(
            "step {step} / data {} too small for {w} x {h} x {bpp}",
            img.data.len()
        ));
    }
    let big = img.is_bigendian != 0;
    let mut valid = 0;
    for i in 0..h {
        let row = &img.data[i * step..][..w * bpp];
        for (j, px) in row.chunks_exact(bpp).enumerate() {
            let d = if bpp == 2 {
                let v = if big {
                    u16::from_be_bytes([px[0], px[1]])
                } else {
                    u16::from_le_bytes([px[0], px[1]])
                };
                if v == 0 {
                    f32::NAN
                } else {
                    f32::from(v) / 1000.0
                }
            } else {
                let a = [px[0], px[1], px[2], px[3]];
                let v = if big {
                    f32::from_be_bytes(a)
                } else {
                    f32::from_le_bytes(a)
                };
                if v.is_finite() && v > 0.0 {
                    v
                } else {
                    f32::NAN
                }
            };
            if !d.is_nan() {
                valid += 1;
            }
            out[i * w + j] = d;
        }
    }
    Ok(valid)
}

/// The wire pixel format of a colour / grey image encoding.
pub fn pixel_format(encoding: &str) -> Option<PixelFormat> {
    match encoding {
        "rgb8" => Some(PixelFormat::Rgb8),
        "bgr8" => Some(PixelFormat::Bgr8),
        "mono8" | "8UC1" => Some(PixelFormat::Mono8),
        "mono16" => Some(PixelFormat::Mono16),
        _ => None,
    }
}

/// Copies an image's rows into a tight `width * bpp` stride buffer `out` (`mono16` big-endian
/// swapped to little-endian).
pub fn image_pixels(img: &Image<'_>, format: PixelFormat, out: &mut [u8]) -> Result<(), String> {
    let bpp = format.bytes_per_pixel();
    let (w, h) = (img.width as usize, img.height as usize);
    let row = w * bpp;
    let step = img.step as usize;
    if step < row || img.data.len() < step * h || out.len() < row * h {
        return Err(format!(
            "image {w} x {h} {}: step {step} / data {} too small",
            img.encoding,
            img.data.len()
        ));
    }
    for i in 0..h {
        let dst = &mut out[i * row..][..row];
        dst.copy_from_slice(&img.data[i * step..][..row]);
        if format == PixelFormat::Mono16 && img.is_bigendian != 0 {
            for px in dst.chunks_exact_mut(2) {
                px.swap(0, 1);
            }
        }
    }
    Ok(())
}

/// A ROS pose as a syncscan [`Pose`] (the quaternion normalized; a zero quaternion is an error).
pub fn pose(p: &syncscan_rosbag::msg::Pose) -> Result<Pose, String> {
    let o = p.orientation;
    Pose::from_translation_quaternion([p.position.x, p.position.y, p.position.z], [o.x, o.y, o.z, o.w])
        .map_err(|e| e.to_string())
}

/// A ROS transform as a syncscan [`Pose`] (`parent_T_child`).
pub fn transform(t: &Transform) -> Result<Pose, String> {
    let (p, q) = (t.translation, t.rotation);
    Pose::from_translation_quaternion([p.x, p.y, p.z], [q.x, q.y, q.z, q.w]).map_err(|e| e.to_string())
}

fn frame(s: &str) -> &str {
    s.trim_start_matches('/')
}

/// The latest transform of every frame to its parent (`/tf` and `/tf_static`), and the
/// composed chain from one frame to another.
#[derive(Debug, Default, Clone)]
pub struct TfTree {
    /// child -> (parent, parent_T_child).
    edges: HashMap<String, (String, Pose)>,
}

impl TfTree {
    /// An empty tree.
    pub fn new() -> TfTree {
        TfTree::default()
    }

    /// Adds the transforms of a message; returns the frames (children) it updated. Transforms
    /// with a bad quaternion are skipped.
    pub fn update(&mut self, m: &TfMessage<'_>) -> Vec<String> {
        let mut out = Vec::new();
        for t in &m.transforms {
            if let Ok(p) = transform(&t.transform) {
                let child = frame(&t.child_frame_id).to_string();
                self.edges
                    .insert(child.clone(), (frame(&t.header.frame_id).to_string(), p));
                out.push(child);
            }
        }
        out
    }

    /// The top of `frame`'s chain: its first ancestor that has no parent itself; `None` when
    /// `frame` has no parent (or its chain loops).
    pub fn root(&self, frame: &str) -> Option<String> {
        let mut cur = self.edges.get(self::frame(frame))?.0.as_str();
        for _ in 0..256 {
            match self.edges.get(cur) {
                Some((p, _)) => cur = p,
                None => return Some(cur.to_string()),
            }
        }
        None
    }

    /// `parent_T_child` composed along the chain from `child` up to `parent`, and the frames of
    /// the chain (child first); `None` while a link is missing.
    pub fn lookup(&self, parent: &str, child: &str) -> Option<(Pose, Vec<String>)> {
        let (parent, mut cur) = (frame(parent), frame(child).to_string());
        let mut acc = Pose::identity();
        let mut chain = vec![cur.clone()];
        while cur != parent {
            let (p, t) = self.edges.get(&cur)?;
            acc = Pose(t.0 * acc.0);
            cur = p.clone();
            chain.push(cur.clone());
            if chain.len() > 256 {
                return None;
            }
        }
        Some((acc, chain))
    }
}

/// Lasers of the models `VelodyneScan` play bins (VLP-16, Puck LITE, Puck Hi-Res).
const VELODYNE_LASERS: usize = 16;

/// Bins the packets of a `VelodyneScan` into a `16 x columns` image (row = laser id, column =
/// azimuth bin `[j, j + 1) * 360 / columns` degrees; the last firing of a bin wins; in dual
/// mode the strongest return), decoded by [`velodyne::VelodyneDecoder`]'s packet reader with the
/// model of each packet's product byte (VLP-16 when the byte names none); returns the valid
/// cells. A bad packet, or one of a 32-laser model, is an error naming it.
pub fn velodyne_cells(scan: &VelodyneScan<'_>, columns: u32, out: &mut [f32]) -> Result<u64, String> {
    let n = columns as usize;
    if out.len() != VELODYNE_LASERS * n {
        return Err(format!("stream is {} cells, 16 x {n} expected", out.len()));
    }
    out.fill(f32::NAN);
    let mut geom: Option<velodyne::Geometry> = None;
    for (k, pkt) in scan.packets.iter().enumerate() {
        let p = velodyne::DataPacket::parse(&pkt.data).map_err(|e| format!("packet {k}: {e}"))?;
        let model = velodyne::Model::from_product_id(p.product_id()).unwrap_or(velodyne::Model::Vlp16);
        if model.lasers() != VELODYNE_LASERS {
            return Err(format!(
                "packet {k}: a {model} has {} lasers; VelodyneScan play bins 16-laser models",
                model.lasers()
            ));
        }
        if geom.as_ref().map(velodyne::Geometry::model) != Some(model) {
            geom = Some(velodyne::Geometry::new(model));
        }
        let Some(g) = geom.as_ref() else { continue };
        p.for_each_return(g, |r| {
            if r.kind == velodyne::ReturnKind::Last {
                return;
            }
            let az = f64::from(r.azimuth) / 100.0;
            let j = ((az / 360.0 * n as f64) as usize).min(n - 1);
            out[usize::from(r.laser) * n + j] = g.range_m(r.distance);
        });
    }
    Ok(out.iter().filter(|d| !d.is_nan()).count() as u64)
}

/// The `16 x columns` ray table of [`velodyne_cells`] (bin centres, VLP-16 geometry, ROS axes:
/// x forward, y left, z up).
pub fn velodyne_model(columns: u32) -> RangeModel {
    let n = columns as usize;
    let geom = velodyne::Geometry::new(velodyne::Model::Vlp16);
    let mut dirs = Vec::with_capacity(VELODYNE_LASERS * n);
    for laser in 0..VELODYNE_LASERS {
        for j in 0..n {
            dirs.push(geom.direction(laser, (j as f64 + 0.5) * 360.0 / n as f64));
        }
    }
    RangeModel::RayTable(syncscan_core::RayTable {
        origins: vec![[0.0; 3]; VELODYNE_LASERS * n],
        dirs,
        z_depth: false,
    })
}
