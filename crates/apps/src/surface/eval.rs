//! Scoring a reconstructed mesh against a ground-truth surface.
//!
//! - **Accuracy**: area-uniform samples on the mesh, each one's distance to the true surface;
//!   the mean and the 95th percentile, in millimetres.
//! - **Completeness**: the share of true-surface samples that lie within
//!   [`EvalOptions::threshold_voxels`] voxel sizes (2 by default) of the mesh.
//!
//! Completeness is only meaningful over the part of the truth that the sensors could have
//! measured, so the true samples are restricted by a [`Coverage`]: every surface
//! ([`Coverage::All`]), the surface visible from a set of camera [`View`]s (in the image, in the
//! depth range, nothing in between: the right choice for depth-frame sequences), or the surface
//! within some radius of the measured points ([`Coverage::Points`]: "where the stripes
//! covered it"). An optional crop box restricts both sides.
//!
//! The truth is a [`GroundTruth`] trait object, so that the evaluation does not depend on where
//! it comes from; [`SceneTruth`] implements it for a [`syncscan_scene::Scene`].

use rand::{Rng, SeedableRng};
use syncscan_core::{CameraModel, Pose};
use syncscan_scene::{Bvh, Ray, Scene, SurfaceSampler, TriangleMesh, Vec3};

use super::error::EvalError;
use super::grid::{Frame, KeyMap};
use super::mesh::TriMesh;

/// A true surface to compare with.
pub trait GroundTruth: Sync {
    /// The distance from `p` to the nearest true surface point, metres.
    fn distance(&self, p: [f32; 3]) -> f32;
    /// `n` area-uniform samples of the true surface, reproducible for a seed.
    fn sample(&self, n: usize, seed: u64) -> Result<Vec<[f32; 3]>, EvalError>;
    /// Whether nothing lies strictly between `from` and `to` (`to` is visible from `from`).
    fn visible(&self, from: [f32; 3], to: [f32; 3]) -> bool;
}

/// A [`Scene`] as ground truth.
#[derive(Clone, Copy, Debug)]
pub struct SceneTruth<'a>(pub &'a Scene);

impl GroundTruth for SceneTruth<'_> {
    fn distance(&self, p: [f32; 3]) -> f32 {
        self.0.distance(&Vec3::from(p)).map_or(f32::INFINITY, |d| d.distance)
    }

    fn sample(&self, n: usize, seed: u64) -> Result<Vec<[f32; 3]>, EvalError> {
        let sampler = SurfaceSampler::new(self.0)?;
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        Ok((0..n).map(|_| sampler.sample(&mut rng).point.into()).collect())
    }

    fn visible(&self, from: [f32; 3], to: [f32; 3]) -> bool {
        let (a, b) = (Vec3::from(from), Vec3::from(to));
        let d = (b - a).norm();
        // Stop short of the target so that its own surface does not occlude it.
        d <= 2e-3 || !self.0.occluded(&Ray::new(a, b - a), d - 2e-3)
    }
}

/// A camera view for [`Coverage::Views`].
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// The camera's pose (z forward, x right, y down).
    pub world_t_camera: Pose,
    /// Its intrinsics.
    pub camera: CameraModel,
    /// The z-depths it measures, metres.
    pub depth_range: (f32, f32),
}

/// Which true surface completeness is measured over; see the [module docs](self).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Coverage {
    /// Every surface.
    All,
    /// The surface visible from at least one view.
    Views(Vec<View>),
    /// The surface within `radius` of at least one measured point.
    Points {
        /// Measured world points.
        points: Vec<[f32; 3]>,
        /// Radius, metres.
        radius: f32,
    },
}

/// Parameters of [`evaluate`].
#[derive(Clone, Debug, PartialEq)]
pub struct EvalOptions {
    /// The reconstruction's voxel size, metres (sets the completeness threshold).
    pub voxel_size: f32,
    /// Completeness threshold in voxel sizes (the definition: 2).
    pub threshold_voxels: f32,
    /// Area-uniform samples drawn on the mesh for accuracy.
    pub mesh_samples: usize,
    /// Samples drawn on the true surface before the coverage and crop filters.
    pub truth_draws: usize,
    /// Which true surface counts.
    pub coverage: Coverage,
    /// Only samples inside this box `(min, max)` count, on both sides.
    pub crop: Option<([f32; 3], [f32; 3])>,
    /// Seed of both samplers.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
}

impl EvalOptions {
    /// Defaults: threshold 2 voxels, 200,000 mesh samples, 1,000,000 truth draws, every surface.
    pub fn new(voxel_size: f32) -> EvalOptions {
        EvalOptions {
            voxel_size,
            threshold_voxels: 2.0,
            mesh_samples: 200_000,
            truth_draws: 1_000_000,
            coverage: Coverage::All,
            crop: None,
            seed: 7,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }
}

/// The scores of one mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalReport {
    /// Mean distance from the mesh to the truth, mm.
    pub accuracy_mm: f64,
    /// 95th percentile of that distance, mm.
    pub accuracy_p95_mm: f64,
    /// Share of covered true samples within the threshold of the mesh, `[0, 1]`.
    pub completeness: f64,
    /// The completeness threshold, mm.
    pub threshold_mm: f64,
    /// Mesh samples used for accuracy.
    pub mesh_samples: usize,
    /// True samples in the covered region.
    pub truth_samples: usize,
    /// Vertices of the mesh.
    pub vertices: usize,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Area of the mesh, m².
    pub area_m2: f64,
}

fn in_crop(crop: &Option<([f32; 3], [f32; 3])>, p: &[f32; 3]) -> bool {
    crop.as_ref()
        .is_none_or(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]))
}

/// Runs `f` over `items` on `threads` threads, keeping the order of results.
fn par_map<T: Sync, R: Send>(items: &[T], threads: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    if threads <= 1 || items.len() < 1024 {
        return items.iter().map(f).collect();
    }
    let per = items.len().div_ceil(threads);
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .chunks(per)
            .map(|c| {
                let f = &f;
                s.spawn(move || c.iter().map(f).collect::<Vec<R>>())
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("evaluation thread panicked"))
            .collect()
    })
}

/// Scores `mesh` against `truth`; see the [module docs](self).
pub fn evaluate(mesh: &TriMesh, truth: &dyn GroundTruth, opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    if !(opts.voxel_size.is_finite() && opts.voxel_size > 0.0) {
        return Err(super::error::ConfigError::NotPositive {
            name: "voxel_size",
            value: opts.voxel_size as f64,
        }
        .into());
    }
    let tm = TriangleMesh::new(
        mesh.positions.iter().map(|p| Vec3::from(*p)).collect(),
        mesh.triangles.clone(),
    )
    .map_err(|e| match e {
        syncscan_scene::MeshError::Empty => EvalError::EmptyMesh,
        e => EvalError::Mesh(e),
    })?;
    let threads = opts.threads.max(1);

    // Accuracy: area-uniform samples on the mesh.
    let mut cdf = Vec::with_capacity(tm.triangles().len());
    let mut acc = 0.0f64;
    for k in 0..tm.triangles().len() {
        acc += tm.triangle_area(k) as f64;
        cdf.push(acc);
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(opts.seed);
    let mut samples = Vec::with_capacity(opts.mesh_samples);
    for _ in 0..opts.mesh_samples {
        let r = rng.random_range(0.0..acc);
        let k = cdf.partition_point(|c| *c <= r).min(cdf.len() - 1);
        let [a, b, c] = tm.corners(k);
        let (mut u, mut v): (f32, f32) = (rng.random(), rng.random());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let p: [f32; 3] = (a + (b - a) * u + (c - a) * v).into();
        if in_crop(&opts.crop, &p) {
            samples.push(p);
        }
    }
    if samples.is_empty() {
        return Err(EvalError::EmptyMesh);
    }
    let mut dist: Vec<f32> = par_map(&samples, threads, |p| truth.distance(*p));
    dist.sort_by(f32::total_cmp);
    let mean = dist.iter().map(|&d| d as f64).sum::<f64>() / dist.len() as f64;
    let p95 = dist[((dist.len() as f64 * 0.95) as usize).min(dist.len() - 1)] as f64;

    // Completeness: covered true samples near the mesh.
    let draws = truth.sample(opts.truth_draws, opts.seed ^ 0x5eed)?;
    let draws: Vec<[f32; 3]> = draws.into_iter().filter(|p| in_crop(&opts.crop, p)).collect();
    let covered: Vec<[f32; 3]> = match &opts.coverage {
        Coverage::All => draws,
        Coverage::Views(views) => {
            let prepared: Vec<(Frame, &View, [f32; 3])> = views
                .iter()
                .map(|v| {
                    let t = v.world_t_camera.translation();
                    (
                        Frame::new(&v.world_t_camera).inverse(),
                        v,
                        [t.x as f32, t.y as f32, t.z as f32],
                    )
                })
                .collect();
            let keep = par_map(&draws, threads, |p| {
                prepared.iter().any(|(inv, v, o)| {
                    let c = inv.apply(*p);
                    if !(c[2] >= v.depth_range.0 && c[2] <= v.depth_range.1) {
                        return false;
                    }
                    let cam = &v.camera;
                    let u = cam.fx as f32 * c[0] / c[2] + cam.cx as f32;
                    let w = cam.fy as f32 * c[1] / c[2] + cam.cy as f32;
                    u >= -0.5
                        && u < cam.width as f32 - 0.5
                        && w >= -0.5
                        && w < cam.height as f32 - 0.5
                        && truth.visible(*o, *p)
                })
            });
            draws
                .into_iter()
                .zip(keep)
                .filter_map(|(p, k)| k.then_some(p))
                .collect()
        }
        Coverage::Points { points, radius } => {
            let r = radius.max(1e-6);
            let cell = |p: &[f32; 3]| p.map(|v| (v / r).floor() as i32);
            let mut grid: KeyMap<[i32; 3], Vec<u32>> = KeyMap::default();
            for (k, p) in points.iter().enumerate() {
                grid.entry(cell(p)).or_default().push(k as u32);
            }
            let keep = par_map(&draws, threads, |p| {
                let c = cell(p);
                (-1..=1).any(|dz| {
                    (-1..=1).any(|dy| {
                        (-1..=1).any(|dx| {
                            grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]).is_some_and(|ids| {
                                ids.iter().any(|&i| {
                                    let q = points[i as usize];
                                    let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                                    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= r * r
                                })
                            })
                        })
                    })
                })
            });
            draws
                .into_iter()
                .zip(keep)
                .filter_map(|(p, k)| k.then_some(p))
                .collect()
        }
    };
    if covered.is_empty() {
        return Err(EvalError::NoTruth);
    }
    let bvh = Bvh::build(&tm);
    let threshold = opts.threshold_voxels * opts.voxel_size;
    let near = par_map(&covered, threads, |p| bvh.nearest(&Vec3::from(*p), threshold).is_some());
    let hits = near.iter().filter(|&&b| b).count();
    Ok(EvalReport {
        accuracy_mm: mean * 1e3,
        accuracy_p95_mm: p95 * 1e3,
        completeness: hits as f64 / covered.len() as f64,
        threshold_mm: threshold as f64 * 1e3,
        mesh_samples: samples.len(),
        truth_samples: covered.len(),
        vertices: mesh.positions.len(),
        triangles: tm.triangles().len(),
        area_m2: tm.area(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plane z = 0, x and y in [-1, 1], as ground truth.
    struct Plane;

    impl GroundTruth for Plane {
        fn distance(&self, p: [f32; 3]) -> f32 {
            let dx = (p[0].abs() - 1.0).max(0.0);
            let dy = (p[1].abs() - 1.0).max(0.0);
            (dx * dx + dy * dy + p[2] * p[2]).sqrt()
        }
        fn sample(&self, n: usize, seed: u64) -> Result<Vec<[f32; 3]>, EvalError> {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            Ok((0..n)
                .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0])
                .collect())
        }
        fn visible(&self, _: [f32; 3], _: [f32; 3]) -> bool {
            true
        }
    }

    fn square(half: f32, z: f32) -> TriMesh {
        TriMesh {
            positions: vec![[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]],
            colors: vec![[0; 3]; 4],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    fn opts() -> EvalOptions {
        EvalOptions {
            mesh_samples: 20_000,
            truth_draws: 20_000,
            ..EvalOptions::new(0.01)
        }
    }

    #[test]
    fn offset_half_plane() {
        // A square covering the middle quarter of the plane, 5 mm above it.
        let r = evaluate(&square(0.5, 0.005), &Plane, &opts()).unwrap();
        assert!(
            (r.accuracy_mm - 5.0).abs() < 1e-3 && (r.accuracy_p95_mm - 5.0).abs() < 1e-3,
            "{r:?}"
        );
        // Within 20 mm of the 1 m square: a 1.04 m square of the 2 m plane.
        assert!((r.completeness - 1.04f64.powi(2) / 4.0).abs() < 0.01, "{r:?}");
        // 25 mm above: nothing within 20 mm.
        let far = evaluate(&square(1.0, 0.025), &Plane, &opts()).unwrap();
        assert_eq!(far.completeness, 0.0);
        // Coverage by points: only the truth near the measured points counts.
        let pts: Vec<[f32; 3]> = (0..100).map(|k| [-0.4 + k as f32 * 0.008, 0.0, 0.0]).collect();
        let o = EvalOptions {
            coverage: Coverage::Points {
                points: pts,
                radius: 0.05,
            },
            ..opts()
        };
        let r = evaluate(&square(0.5, 0.005), &Plane, &o).unwrap();
        assert!(r.completeness > 0.99 && r.truth_samples > 100, "{r:?}");
    }

    #[test]
    fn errors() {
        assert!(matches!(
            evaluate(&TriMesh::default(), &Plane, &opts()),
            Err(EvalError::EmptyMesh)
        ));
        let o = EvalOptions {
            crop: Some(([5.0; 3], [6.0; 3])),
            ..opts()
        };
        assert!(evaluate(&square(0.5, 0.0), &Plane, &o).is_err());
    }
}
