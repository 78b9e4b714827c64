//! Calibrated range images and the unified mapping to 3D points.
//!
//! A [`RangeImage`] is `nu x nv` metric distances `d[i][j]` (f32 metres, row-major; NaN, ±inf
//! and `<= 0` are invalid). A [`RangeModel`] says what ray each cell measures along, so that for
//! every range sensor the point of cell `(i, j)` in the sensor frame is
//!
//! ```text
//! p_ij = o_ij + d_ij * r_ij            (distance along the unit ray r_ij)
//! p_ij = o_ij + d_ij / r_ij.z * r_ij   (z-depth models: d is the depth along the sensor's z)
//! ```
//!
//! The compact models ([`RangeModel::Pinhole`], [`RangeModel::Polar`],
//! [`RangeModel::LightPlane`]) each expand into an equal [`RayTable`] with
//! [`RangeModel::to_ray_table`]; the mapping functions never need to, they compute rays on the
//! fly (the pinhole fast path folds the pose's rotation into per-row and per-column terms).
//!
//! Index convention: `i` is the row (`0..nu`, the image's `y`), `j` the column (`0..nv`, the
//! image's `x`); a stripe profiler is `1 x N`, a touch probe `1 x 1`.

use crate::geometry::{Affine32, Pose};

/// A borrowed range image: `nu` rows of `nv` distances in metres, row-major.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct RangeImageView<'a> {
    nu: u32,
    nv: u32,
    data: &'a [f32],
}

impl<'a> RangeImageView<'a> {
    /// A view of `data` as `nu x nv` cells; `data.len()` must be exactly `nu * nv`.
    pub fn new(nu: u32, nv: u32, data: &'a [f32]) -> Result<Self, MappingError> {
        let cells = cell_count(nu, nv)?;
        if data.len() != cells {
            return Err(MappingError::SizeMismatch {
                what: "range image data",
                expected: cells,
                found: data.len(),
            });
        }
        Ok(RangeImageView { nu, nv, data })
    }

    /// Rows (`Nu`).
    pub fn nu(&self) -> u32 {
        self.nu
    }

    /// Columns (`Nv`).
    pub fn nv(&self) -> u32 {
        self.nv
    }

    /// The distances, row-major.
    pub fn data(&self) -> &'a [f32] {
        self.data
    }

    /// The distance at row `i`, column `j`, if inside the image.
    pub fn get(&self, i: u32, j: u32) -> Option<f32> {
        if i < self.nu && j < self.nv {
            self.data.get(i as usize * self.nv as usize + j as usize).copied()
        } else {
            None
        }
    }

    /// The number of valid cells (finite and `> 0`).
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|d| is_valid(**d)).count()
    }

    /// An owned copy.
    pub fn to_owned(&self) -> RangeImage {
        RangeImage {
            nu: self.nu,
            nv: self.nv,
            data: self.data.to_vec(),
        }
    }
}

/// An owned range image: `nu` rows of `nv` distances in metres, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct RangeImage {
    nu: u32,
    nv: u32,
    data: Vec<f32>,
}

impl RangeImage {
    /// An image of `nu x nv` cells, all invalid (NaN).
    pub fn new_invalid(nu: u32, nv: u32) -> Result<Self, MappingError> {
        let cells = cell_count(nu, nv)?;
        Ok(RangeImage {
            nu,
            nv,
            data: vec![f32::NAN; cells],
        })
    }

    /// An image from row-major data; `data.len()` must be `nu * nv`.
    pub fn from_vec(nu: u32, nv: u32, data: Vec<f32>) -> Result<Self, MappingError> {
        RangeImageView::new(nu, nv, &data)?;
        Ok(RangeImage { nu, nv, data })
    }

    /// The borrowed view.
    pub fn view(&self) -> RangeImageView<'_> {
        RangeImageView {
            nu: self.nu,
            nv: self.nv,
            data: &self.data,
        }
    }

    /// Rows (`Nu`).
    pub fn nu(&self) -> u32 {
        self.nu
    }

    /// Columns (`Nv`).
    pub fn nv(&self) -> u32 {
        self.nv
    }

    /// The distances, row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The distances, row-major, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }
}

/// Whether a distance is a valid measurement: finite and strictly positive.
#[inline(always)]
pub fn is_valid(d: f32) -> bool {
    d > 0.0 && d < f32::INFINITY
}

fn cell_count(nu: u32, nv: u32) -> Result<usize, MappingError> {
    (nu as usize)
        .checked_mul(nv as usize)
        .filter(|&n| n <= MAX_CELLS)
        .ok_or(MappingError::TooLarge { nu, nv })
}

/// The largest range image accepted (2^28 cells, 1 GiB of distances).
pub const MAX_CELLS: usize = 1 << 28;

/// Why a mapping or a model cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MappingError {
    /// An array does not have the length the grid requires.
    #[error("{what} has {found} elements, expected {expected}")]
    SizeMismatch {
        /// What was measured.
        what: &'static str,
        /// What the grid requires.
        expected: usize,
        /// What was found.
        found: usize,
    },
    /// The output buffer cannot hold every valid cell.
    #[error("output buffer holds {capacity} points, the image has up to {needed}")]
    OutputTooSmall {
        /// Cells in the image.
        needed: usize,
        /// Capacity of the buffer.
        capacity: usize,
    },
    /// The grid is larger than [`MAX_CELLS`].
    #[error("range image of {nu} x {nv} cells is too large")]
    TooLarge {
        /// Rows.
        nu: u32,
        /// Columns.
        nv: u32,
    },
    /// A model parameter is unusable (zero focal length, zero plane normal, non-finite value).
    #[error("invalid range model: {0}")]
    InvalidModel(&'static str),
}

/// A table of per-cell rays: the fully generic range model.
#[derive(Clone, Debug, PartialEq)]
pub struct RayTable {
    /// Ray origin of each cell in the sensor frame (metres), row-major.
    pub origins: Vec<[f32; 3]>,
    /// Unit ray direction of each cell in the sensor frame, row-major.
    pub dirs: Vec<[f32; 3]>,
    /// When set, distances are depths along the sensor's z axis (`p = o + d / r.z * r`).
    pub z_depth: bool,
}

/// How the cells of a range image map to rays in the sensor frame.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum RangeModel {
    /// A pinhole camera (ToF, stereo, structured light). Cell `(i, j)` looks along
    /// `((j - cx) / fx, (i - cy) / fy, 1)` from the optical centre.
    Pinhole {
        /// Focal length in pixels along x (columns).
        fx: f64,
        /// Focal length in pixels along y (rows).
        fy: f64,
        /// Principal point, column.
        cx: f64,
        /// Principal point, row.
        cy: f64,
        /// `true`: `d` is the z-depth; `false`: `d` is the distance along the ray.
        z_depth: bool,
    },
    /// A scanning line in the sensor's x-y plane: the `k`-th cell (row-major index
    /// `k = i * nv + j`) looks along `(cos a, sin a, 0)` with `a = angle0 + k * step` (radians).
    Polar {
        /// Angle of the first cell, radians from the x axis towards y.
        angle0: f64,
        /// Angle increment per cell, radians.
        step: f64,
    },
    /// A laser stripe profiler: a camera (the sensor frame, looking along z) sees a laser plane
    /// `n . p = c`. Image column `j` sees the plane along one line: the intersection of the
    /// column's plane of rays `x = ((j - cx) / fx) z` with the laser plane. That line is the
    /// cell's ray; its origin is the point of the line nearest to the camera centre, its
    /// direction points away from the camera (`r.z > 0`), and `d` is the distance along it.
    /// Rows (if `nu > 1`) repeat the same rays.
    LightPlane {
        /// Focal length of the camera along x (columns), pixels.
        fx: f64,
        /// Principal point column, pixels.
        cx: f64,
        /// Laser plane normal in the sensor frame (need not be unit).
        normal: [f64; 3],
        /// Laser plane offset: points `p` of the plane satisfy `normal . p = offset`.
        offset: f64,
    },
    /// Fully generic per-cell rays.
    RayTable(RayTable),
}

impl RangeModel {
    /// Checks the parameters and, for a [`RayTable`], that it has `nu * nv` cells.
    pub fn validate(&self, nu: u32, nv: u32) -> Result<(), MappingError> {
        let cells = cell_count(nu, nv)?;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            RangeModel::Pinhole { fx, fy, cx, cy, .. } => {
                if !finite(&[*fx, *fy, *cx, *cy]) || *fx == 0.0 || *fy == 0.0 {
                    return Err(MappingError::InvalidModel(
                        "pinhole needs finite, non-zero focal lengths",
                    ));
                }
            }
            RangeModel::Polar { angle0, step } => {
                if !finite(&[*angle0, *step]) {
                    return Err(MappingError::InvalidModel("polar angles must be finite"));
                }
            }
            RangeModel::LightPlane { fx, cx, normal, offset } => {
                if !finite(&[*fx, *cx, *offset]) || !finite(normal) || *fx == 0.0 {
                    return Err(MappingError::InvalidModel(
                        "light plane needs finite values and a non-zero fx",
                    ));
                }
                if normal.iter().map(|v| v * v).sum::<f64>() == 0.0 {
                    return Err(MappingError::InvalidModel("light plane normal is zero"));
                }
            }
            RangeModel::RayTable(t) => {
                if t.origins.len() != cells {
                    return Err(MappingError::SizeMismatch {
                        what: "ray table origins",
                        expected: cells,
                        found: t.origins.len(),
                    });
                }
                if t.dirs.len() != cells {
                    return Err(MappingError::SizeMismatch {
                        what: "ray table directions",
                        expected: cells,
                        found: t.dirs.len(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Whether distances are z-depths rather than distances along the ray.
    pub fn is_z_depth(&self) -> bool {
        match self {
            RangeModel::Pinhole { z_depth, .. } => *z_depth,
            RangeModel::RayTable(t) => t.z_depth,
            _ => false,
        }
    }

    /// The ray `(origin, unit direction)` of cell `(i, j)` in an `nu x nv` grid, in f64.
    ///
    /// `None` where the model has no ray for the cell (a light-plane column parallel to the
    /// laser plane, or a cell outside a ray table).
    pub fn ray(&self, i: u32, j: u32, nv: u32) -> Option<([f64; 3], [f64; 3])> {
        match self {
            RangeModel::Pinhole { fx, fy, cx, cy, .. } => {
                let x = (j as f64 - cx) / fx;
                let y = (i as f64 - cy) / fy;
                let n = (x * x + y * y + 1.0).sqrt();
                Some(([0.0; 3], [x / n, y / n, 1.0 / n]))
            }
            RangeModel::Polar { angle0, step } => {
                let k = i as f64 * nv as f64 + j as f64;
                let a = angle0 + k * step;
                Some(([0.0; 3], [a.cos(), a.sin(), 0.0]))
            }
            RangeModel::LightPlane { fx, cx, normal, offset } => light_plane_ray(*fx, *cx, *normal, *offset, j),
            RangeModel::RayTable(t) => {
                let k = i as usize * nv as usize + j as usize;
                let o = t.origins.get(k)?;
                let d = t.dirs.get(k)?;
                Some((o.map(f64::from), d.map(f64::from)))
            }
        }
    }

    /// Expands the model into an equal [`RayTable`] for an `nu x nv` grid (cells without a ray
    /// get NaN origins and directions, which map every distance to an invalid point).
    pub fn to_ray_table(&self, nu: u32, nv: u32) -> Result<RayTable, MappingError> {
        self.validate(nu, nv)?;
        if let RangeModel::RayTable(t) = self {
            return Ok(t.clone());
        }
        let cells = cell_count(nu, nv)?;
        let mut origins = Vec::with_capacity(cells);
        let mut dirs = Vec::with_capacity(cells);
        for i in 0..nu {
            for j in 0..nv {
                let (o, d) = self.ray(i, j, nv).unwrap_or(([f64::NAN; 3], [f64::NAN; 3]));
                origins.push(o.map(|v| v as f32));
                dirs.push(d.map(|v| v as f32));
            }
        }
        Ok(RayTable {
            origins,
            dirs,
            z_depth: self.is_z_depth(),
        })
    }
}

/// The ray of column `j` of a light-plane model; see [`RangeModel::LightPlane`].
fn light_plane_ray(fx: f64, cx: f64, n: [f64; 3], c: f64, j: u32) -> Option<([f64; 3], [f64; 3])> {
    let a = (j as f64 - cx) / fx;
    // Normal of the plane that holds every camera ray of column j: x - a z = 0.
    let m = [1.0, 0.0, -a];
    let cross = [
        m[1] * n[2] - m[2] * n[1],
        m[2] * n[0] - m[0] * n[2],
        m[0] * n[1] - m[1] * n[0],
    ];
    let len = (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
    if len < 1e-12 {
        return None;
    }
    let sign = if cross[2] < 0.0 || (cross[2] == 0.0 && cross[0] < 0.0) {
        -1.0
    } else {
        1.0
    };
    let dir = cross.map(|v| sign * v / len);
    // Nearest point to the origin on {m.p = 0, n.p = c}: p = alpha m + beta n.
    let mm = m[0] * m[0] + m[1] * m[1] + m[2] * m[2];
    let nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
    let mn = m[0] * n[0] + m[1] * n[1] + m[2] * n[2];
    let det = mm * nn - mn * mn;
    if det.abs() < 1e-18 {
        return None;
    }
    let alpha = -mn * c / det;
    let beta = mm * c / det;
    let origin = [
        alpha * m[0] + beta * n[0],
        alpha * m[1] + beta * n[1],
        alpha * m[2] + beta * n[2],
    ];
    Some((origin, dir))
}

/// Maps the valid cells of `image` to points in the sensor frame, in row-major order, into
/// `out`. Returns how many points were written. `out` must hold `nu * nv` points (every cell
/// could be valid).
pub fn map_to_sensor(
    model: &RangeModel,
    image: RangeImageView<'_>,
    out: &mut [[f32; 3]],
) -> Result<usize, MappingError> {
    map_with(model, image, &Affine32::identity(), out)
}

/// Maps the valid cells of `image` to world points, `p_w = world_T_sensor * p_s`, into `out`.
/// Returns how many points were written. `out` must hold `nu * nv` points.
pub fn map_to_world(
    model: &RangeModel,
    image: RangeImageView<'_>,
    world_t_sensor: &Pose,
    out: &mut [[f32; 3]],
) -> Result<usize, MappingError> {
    map_with(model, image, &Affine32::new(world_t_sensor), out)
}

/// Maps to world points given the pose sensor's `world_T_local` and the calibrated
/// `local_T_sensor`: `world_T_sensor = world_T_local * local_T_sensor`.
pub fn map_to_world_via(
    model: &RangeModel,
    image: RangeImageView<'_>,
    world_t_local: &Pose,
    local_t_sensor: &Pose,
    out: &mut [[f32; 3]],
) -> Result<usize, MappingError> {
    map_to_world(model, image, &world_t_local.compose(local_t_sensor), out)
}

fn map_with(
    model: &RangeModel,
    image: RangeImageView<'_>,
    tf: &Affine32,
    out: &mut [[f32; 3]],
) -> Result<usize, MappingError> {
    let (nu, nv) = (image.nu, image.nv);
    model.validate(nu, nv)?;
    let cells = image.data.len();
    if out.len() < cells {
        return Err(MappingError::OutputTooSmall {
            needed: cells,
            capacity: out.len(),
        });
    }
    Ok(match model {
        RangeModel::Pinhole {
            fx,
            fy,
            cx,
            cy,
            z_depth,
        } => map_pinhole(image, [*fx, *fy, *cx, *cy], *z_depth, tf, out),
        RangeModel::RayTable(t) => map_rays(image, tf, out, t.z_depth, |k| (t.origins[k], t.dirs[k])),
        _ => {
            // Polar and light-plane rays are cheap but not free (trigonometry, a plane cut):
            // compute the distinct rays once per call. A light plane's rows repeat its columns.
            let distinct = if matches!(model, RangeModel::LightPlane { .. }) {
                nv as usize
            } else {
                cells
            };
            let rays: Vec<([f32; 3], [f32; 3])> = (0..distinct)
                .map(|k| {
                    let (i, j) = if distinct == cells {
                        ((k / nv.max(1) as usize) as u32, (k % nv.max(1) as usize) as u32)
                    } else {
                        (0, k as u32)
                    };
                    let (o, d) = model.ray(i, j, nv).unwrap_or(([f64::NAN; 3], [f64::NAN; 3]));
                    (o.map(|v| v as f32), d.map(|v| v as f32))
                })
                .collect();
            map_rays(image, tf, out, false, |k| rays[k % distinct])
        }
    })
}

/// The pinhole fast path. With `R = [c0 c1 c2]`, the world point of cell `(i, j)` is
/// `t + s_ij * d * (x_j c0 + y_i c1 + c2)`, with `s_ij = 1` for z-depth and `1 / |(x, y, 1)|`
/// otherwise, so the rotation folds into one term per column (`x_j c0`) and one per row
/// (`y_i c1 + c2`): three multiply-adds per cell.
fn map_pinhole(image: RangeImageView<'_>, k: [f64; 4], z_depth: bool, tf: &Affine32, out: &mut [[f32; 3]]) -> usize {
    let (nu, nv) = (image.nu as usize, image.nv as usize);
    let [fx, fy, cx, cy] = k;
    let xs: Vec<f32> = (0..nv).map(|j| ((j as f64 - cx) / fx) as f32).collect();
    let col_terms: Vec<[f32; 3]> = xs.iter().map(|&x| [x * tf.c0[0], x * tf.c0[1], x * tf.c0[2]]).collect();
    let mut n = 0;
    for i in 0..nu {
        let y = ((i as f64 - cy) / fy) as f32;
        let row = [
            y * tf.c1[0] + tf.c2[0],
            y * tf.c1[1] + tf.c2[1],
            y * tf.c1[2] + tf.c2[2],
        ];
        let y2 = y * y + 1.0;
        let ds = &image.data[i * nv..(i + 1) * nv];
        for j in 0..nv {
            let d = ds[j];
            if !is_valid(d) {
                continue;
            }
            let s = if z_depth { d } else { d / (xs[j] * xs[j] + y2).sqrt() };
            let c = &col_terms[j];
            out[n] = [
                tf.t[0] + s * (c[0] + row[0]),
                tf.t[1] + s * (c[1] + row[1]),
                tf.t[2] + s * (c[2] + row[2]),
            ];
            n += 1;
        }
    }
    n
}

/// The generic path: `ray(k)` gives the origin and unit direction of row-major cell `k`.
#[inline(always)]
fn map_rays(
    image: RangeImageView<'_>,
    tf: &Affine32,
    out: &mut [[f32; 3]],
    z_depth: bool,
    ray: impl Fn(usize) -> ([f32; 3], [f32; 3]),
) -> usize {
    let mut n = 0;
    for (k, &d) in image.data.iter().enumerate() {
        if !is_valid(d) {
            continue;
        }
        let (o, r) = ray(k);
        let s = if z_depth { d / r[2] } else { d };
        let p = tf.apply([o[0] + s * r[0], o[1] + s * r[1], o[2] + s * r[2]]);
        if p.iter().all(|v| v.is_finite()) {
            out[n] = p;
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, UnitQuaternion, Vector3};

    fn image(nu: u32, nv: u32, f: impl Fn(u32, u32) -> f32) -> RangeImage {
        let data = (0..nu)
            .flat_map(|i| (0..nv).map(move |j| (i, j)))
            .map(|(i, j)| f(i, j))
            .collect();
        RangeImage::from_vec(nu, nv, data).unwrap()
    }

    fn pose() -> Pose {
        Pose::new(
            Vector3::new(0.5, -1.0, 2.0),
            UnitQuaternion::from_euler_angles(0.2, -0.4, 1.3),
        )
    }

    /// Independent pinhole back-projection in f64 with nalgebra.
    fn reference_pinhole(d: f64, i: u32, j: u32, k: [f64; 4], z_depth: bool, pose: &Pose) -> Point3<f64> {
        let ray = Vector3::new((j as f64 - k[2]) / k[0], (i as f64 - k[3]) / k[1], 1.0);
        let p = if z_depth { ray * d } else { ray.normalize() * d };
        pose.transform_point(&Point3::from(p))
    }

    #[test]
    fn pinhole_matches_independent_computation() {
        let k = [525.0, 520.0, 319.5, 239.5];
        for z_depth in [false, true] {
            let model = RangeModel::Pinhole {
                fx: k[0],
                fy: k[1],
                cx: k[2],
                cy: k[3],
                z_depth,
            };
            let img = image(48, 64, |i, j| {
                if (i + j) % 7 == 0 {
                    f32::NAN
                } else {
                    0.5 + 0.01 * (i as f32) + 0.003 * j as f32
                }
            });
            let mut out = vec![[0.0f32; 3]; 48 * 64];
            let n = map_to_world(&model, img.view(), &pose(), &mut out).unwrap();
            assert_eq!(n, img.view().valid_count());
            let mut m = 0;
            for i in 0..48 {
                for j in 0..64 {
                    let d = img.view().get(i, j).unwrap();
                    if !is_valid(d) {
                        continue;
                    }
                    let r = reference_pinhole(d as f64, i, j, k, z_depth, &pose());
                    let p = out[m];
                    m += 1;
                    let err = ((p[0] as f64 - r.x).powi(2) + (p[1] as f64 - r.y).powi(2) + (p[2] as f64 - r.z).powi(2))
                        .sqrt();
                    assert!(err < 2e-6, "cell {i},{j}: error {err}");
                }
            }
        }
    }

    #[test]
    fn invalid_cells_are_skipped() {
        let model = RangeModel::Pinhole {
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            z_depth: true,
        };
        let img = RangeImage::from_vec(1, 5, vec![1.0, 0.0, -1.0, f32::NAN, f32::INFINITY]).unwrap();
        let mut out = vec![[0.0; 3]; 5];
        assert_eq!(map_to_sensor(&model, img.view(), &mut out).unwrap(), 1);
        let mut small = vec![[0.0; 3]; 4];
        assert!(matches!(
            map_to_sensor(&model, img.view(), &mut small),
            Err(MappingError::OutputTooSmall { .. })
        ));
    }

    #[test]
    fn polar_against_known_geometry() {
        // A scanner 1 m in front of a wall x = 1: the cell at angle a measures 1 / cos(a).
        let step = std::f64::consts::PI / 180.0;
        let angle0 = -45.0 * step;
        let model = RangeModel::Polar { angle0, step };
        let img = image(1, 91, |_, j| (1.0 / (angle0 + j as f64 * step).cos()) as f32);
        let mut out = vec![[0.0; 3]; 91];
        assert_eq!(map_to_sensor(&model, img.view(), &mut out).unwrap(), 91);
        for (j, p) in out.iter().enumerate() {
            let a = angle0 + j as f64 * step;
            assert!((p[0] - 1.0).abs() < 1e-6, "x = {}", p[0]);
            assert!((p[1] as f64 - a.tan()).abs() < 1e-5);
            assert_eq!(p[2], 0.0);
        }
        // The middle ray (0 degrees) hits (1, 0, 0).
        assert!(out[45][1].abs() < 1e-6);
    }

    #[test]
    fn light_plane_points_lie_on_plane_and_on_column_rays() {
        // Laser 0.1 m to the side of the camera, tilted: plane through (0.1, 0, 0) and (0, 0, 1)-ish.
        let normal = [0.0, 1.0, 0.3];
        let offset = 0.05;
        let (fx, cx) = (800.0, 640.0);
        let model = RangeModel::LightPlane { fx, cx, normal, offset };
        let img = image(1, 1280, |_, j| 0.3 + 0.0005 * j as f32);
        let mut out = vec![[0.0; 3]; 1280];
        let n = map_to_sensor(&model, img.view(), &mut out).unwrap();
        assert_eq!(n, 1280);
        for (j, p) in out.iter().enumerate() {
            let p = p.map(f64::from);
            let on_plane = normal[0] * p[0] + normal[1] * p[1] + normal[2] * p[2] - offset;
            assert!(on_plane.abs() < 1e-5, "off plane by {on_plane}");
            // The point projects onto image column j.
            let u = fx * p[0] / p[2] + cx;
            assert!((u - j as f64).abs() < 1e-2, "column {j} projects to {u}");
            assert!(p[2] > 0.0);
        }
        // A column whose plane of rays is parallel to the laser plane has no ray.
        let parallel = RangeModel::LightPlane {
            fx: 1.0,
            cx: 0.0,
            normal: [1.0, 0.0, 0.0],
            offset: 1.0,
        };
        assert!(parallel.ray(0, 0, 1).is_none());
    }

    #[test]
    fn compact_models_equal_their_ray_tables() {
        let models = [
            RangeModel::Pinhole {
                fx: 300.0,
                fy: 310.0,
                cx: 16.0,
                cy: 12.0,
                z_depth: false,
            },
            RangeModel::Pinhole {
                fx: 300.0,
                fy: 310.0,
                cx: 16.0,
                cy: 12.0,
                z_depth: true,
            },
            RangeModel::Polar {
                angle0: -1.0,
                step: 0.01,
            },
            RangeModel::LightPlane {
                fx: 500.0,
                cx: 16.0,
                normal: [0.0, 1.0, 0.5],
                offset: 0.1,
            },
        ];
        for model in models {
            let (nu, nv) = (24, 32);
            let table = RangeModel::RayTable(model.to_ray_table(nu, nv).unwrap());
            let img = image(nu, nv, |i, j| 0.2 + 0.05 * ((i * 7 + j * 3) % 11) as f32);
            let mut a = vec![[0.0; 3]; (nu * nv) as usize];
            let mut b = a.clone();
            let na = map_to_world(&model, img.view(), &pose(), &mut a).unwrap();
            let nb = map_to_world(&table, img.view(), &pose(), &mut b).unwrap();
            assert_eq!(na, nb, "{model:?}");
            for (p, q) in a[..na].iter().zip(&b[..nb]) {
                let err = (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0, f32::max);
                assert!(err < 1e-5, "{model:?}: {p:?} vs {q:?}");
            }
        }
    }

    #[test]
    fn ray_table_size_is_checked() {
        let t = RangeModel::RayTable(RayTable {
            origins: vec![[0.0; 3]; 3],
            dirs: vec![[0.0, 0.0, 1.0]; 4],
            z_depth: false,
        });
        let img = RangeImage::new_invalid(2, 2).unwrap();
        let mut out = vec![[0.0; 3]; 4];
        assert!(matches!(
            map_to_sensor(&t, img.view(), &mut out),
            Err(MappingError::SizeMismatch { .. })
        ));
        assert!(RangeImage::from_vec(2, 2, vec![0.0; 3]).is_err());
        assert!(matches!(
            RangeImage::new_invalid(u32::MAX, u32::MAX),
            Err(MappingError::TooLarge { .. })
        ));
    }
}
