//! [`Recognizer`]: upright cylinders (bottles, glasses) standing on a table, from a point
//! cloud in the robot frame.
//!
//! # Method (the pipeline of the seed's table-top task, section VIII-C)
//! 1. Keep the points inside the region of interest (robot frame).
//! 2. Find the table: the dominant plane whose normal is near the robot's up axis
//!    ([`fit_plane`], RANSAC and total least squares).
//! 3. Keep the points between `min_height` and `max_height` above the table and split them
//!    into objects by Euclidean clustering ([`euclidean_clusters`]).
//! 4. Per cluster, fit a cylinder whose axis is the table normal: project the points onto the
//!    table plane and fit a circle ([`fit_circle`]: RANSAC, algebraic start, Gauss-Newton on
//!    geometric residuals). Points off the circle (a bottle's shoulder, cap and neck) do not
//!    bias it.
//! 5. Report the axis's foot on the table (the point a grasp planner needs), the radius and the
//!    height above the table, and a class from the height (bottles are taller than glasses).

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::SeedableRng;

use crate::recognize::fit::{euclidean_clusters, fit_circle, fit_plane, CircleOptions, Plane, PlaneOptions};
use crate::recognize::RecognizeError;

/// One cluster seen from above: its points in plane coordinates, its height, and the centre
/// and radius of its first circle.
type Part = (Vec<[f64; 2]>, f64, [f64; 2], f64);

/// Settings of a [`Recognizer`], checked by [`Recognizer::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct RecognizerConfig {
    /// Region of interest, minimum corner (robot frame, metres).
    pub roi_min: [f64; 3],
    /// Region of interest, maximum corner (robot frame, metres).
    pub roi_max: [f64; 3],
    /// The robot's up direction (the table normal is searched within `up_tolerance` of it).
    pub up: [f64; 3],
    /// Largest angle between the table normal and `up` (radians).
    pub up_tolerance: f64,
    /// Plane RANSAC settings (its `normal_hint` is set from `up`).
    pub plane: PlaneOptions,
    /// Points closer to the table than this belong to it (metres).
    pub min_height: f64,
    /// Points higher above the table than this are ignored (metres).
    pub max_height: f64,
    /// Neighbour distance of the clustering (metres).
    pub cluster_radius: f32,
    /// Clusters with fewer points are ignored.
    pub min_cluster_points: usize,
    /// Circle RANSAC settings.
    pub circle: CircleOptions,
    /// Smallest fraction of a cluster's points on its circle for it to count as a cylinder.
    pub min_circle_support: f64,
    /// Objects at least this tall are bottles, shorter ones glasses (metres).
    pub bottle_min_height: f64,
    /// Seed of the RANSAC sampling.
    pub seed: u64,
}

impl Default for RecognizerConfig {
    /// A robot whose frame has z up and x towards a table 0.2 to 1.6 m ahead.
    fn default() -> Self {
        RecognizerConfig {
            roi_min: [0.1, -0.8, 0.3],
            roi_max: [1.8, 0.8, 1.5],
            up: [0.0, 0.0, 1.0],
            up_tolerance: 0.3,
            plane: PlaneOptions::default(),
            min_height: 0.008,
            max_height: 0.5,
            cluster_radius: 0.01,
            min_cluster_points: 150,
            circle: CircleOptions::default(),
            min_circle_support: 0.3,
            bottle_min_height: 0.16,
            seed: 1,
        }
    }
}

/// The class of a detected object.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum ObjectClass {
    /// At least `bottle_min_height` tall.
    Bottle,
    /// Shorter.
    Glass,
}

impl ObjectClass {
    /// `bottle` or `glass` (the class names of `syncscan_scene`'s ground truth).
    pub fn name(self) -> &'static str {
        match self {
            ObjectClass::Bottle => "bottle",
            ObjectClass::Glass => "glass",
        }
    }
}

/// One upright cylinder found on the table (robot frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Bottle or glass, from the height.
    pub class: ObjectClass,
    /// Where the cylinder's axis meets the table plane (metres).
    pub position: [f64; 3],
    /// The axis direction (the table normal, pointing up).
    pub axis: [f64; 3],
    /// Cylinder radius (metres).
    pub radius: f64,
    /// Height of the highest point above the table (metres).
    pub height: f64,
    /// Points in the object's clusters.
    pub points: usize,
    /// Points on the fitted circle.
    pub circle_points: usize,
    /// RMS distance of those points from the circle (metres).
    pub rms: f64,
}

/// What [`Recognizer::recognize`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Recognition {
    /// The table plane (robot frame; normal up).
    pub table: Plane,
    /// Points on the table plane.
    pub table_points: usize,
    /// Points inside the region of interest.
    pub roi_points: usize,
    /// Clusters above the table (before merging those on one axis), including those rejected
    /// as non-cylinders.
    pub clusters: usize,
    /// The cylinders, most points first.
    pub detections: Vec<Detection>,
}

/// Finds upright cylinders on a table; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct Recognizer {
    config: RecognizerConfig,
}

impl Recognizer {
    /// A recognizer with checked settings.
    pub fn new(config: RecognizerConfig) -> Result<Recognizer, RecognizeError> {
        let c = &config;
        if (0..3).any(|a| c.roi_min[a].is_nan() || c.roi_max[a].is_nan() || c.roi_min[a] >= c.roi_max[a]) {
            return Err(RecognizeError::InvalidConfig(
                "roi_min must be below roi_max on every axis",
            ));
        }
        if Vector3::from(c.up).norm() < 1e-9 || !c.up.iter().all(|v| v.is_finite()) {
            return Err(RecognizeError::InvalidConfig("up must be a finite non-zero vector"));
        }
        if !(c.min_height >= 0.0 && c.max_height > c.min_height) {
            return Err(RecognizeError::InvalidConfig("need 0 <= min_height < max_height"));
        }
        if c.cluster_radius.is_nan() || c.cluster_radius <= 0.0 || c.plane.iterations == 0 || c.circle.iterations == 0 {
            return Err(RecognizeError::InvalidConfig(
                "cluster radius must be positive and RANSAC needs iterations",
            ));
        }
        if !(c.plane.tolerance > 0.0 && c.circle.tolerance > 0.0) {
            return Err(RecognizeError::InvalidConfig("RANSAC tolerances must be positive"));
        }
        Ok(Recognizer { config })
    }

    /// The settings.
    pub fn config(&self) -> &RecognizerConfig {
        &self.config
    }

    /// Recognizes the objects in `points` (robot frame; several fused frames may be
    /// concatenated). Fails when no table plane is found.
    pub fn recognize(&self, points: &[[f32; 3]]) -> Result<Recognition, RecognizeError> {
        let c = &self.config;
        let mut rng = StdRng::seed_from_u64(c.seed);
        let roi: Vec<[f32; 3]> = points
            .iter()
            .copied()
            .filter(|p| (0..3).all(|a| (p[a] as f64) >= c.roi_min[a] && (p[a] as f64) <= c.roi_max[a]))
            .collect();
        let options = PlaneOptions {
            normal_hint: Some((c.up, c.up_tolerance)),
            ..c.plane
        };
        let fit = fit_plane(&roi, &options, &mut rng).ok_or(RecognizeError::NoTable { points: roi.len() })?;
        let table = fit.plane;
        let above: Vec<[f32; 3]> = roi
            .iter()
            .copied()
            .filter(|p| {
                let h = table.distance(&Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                h > c.min_height && h < c.max_height
            })
            .collect();
        let clusters = euclidean_clusters(&above, c.cluster_radius, c.min_cluster_points);
        let (u, v) = table.basis();
        // Per cluster: points in plane coordinates, height and a first circle.
        let mut parts: Vec<Part> = Vec::new();
        for cluster in &clusters {
            let mut flat = Vec::with_capacity(cluster.len());
            let mut height: f64 = 0.0;
            for &k in cluster {
                let p = above[k];
                let p = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                flat.push([p.dot(&u), p.dot(&v)]);
                height = height.max(table.distance(&p));
            }
            if let Some(circle) = fit_circle(&flat, &c.circle, &mut rng) {
                parts.push((flat, height, circle.center, circle.radius));
            }
        }
        // One object may fall apart into several clusters on the same axis: the front and the
        // inner back wall of an open glass, or a bottle's neck above a body whose top drops out.
        // Merge clusters whose circles' centres lie within the larger radius, then fit again.
        let mut group: Vec<usize> = (0..parts.len()).collect();
        for i in 0..parts.len() {
            for j in 0..i {
                let d = ((parts[i].2[0] - parts[j].2[0]).powi(2) + (parts[i].2[1] - parts[j].2[1]).powi(2)).sqrt();
                if d < parts[i].3.max(parts[j].3) && group[j] == j {
                    group[i] = j;
                    break;
                }
            }
        }
        let mut detections = Vec::new();
        for root in 0..parts.len() {
            if group[root] != root {
                continue;
            }
            let members: Vec<usize> = (0..parts.len()).filter(|&k| group[k] == root).collect();
            let flat: Vec<[f64; 2]> = members.iter().flat_map(|&k| parts[k].0.iter().copied()).collect();
            let height = members.iter().map(|&k| parts[k].1).fold(0.0, f64::max);
            let Some(circle) = fit_circle(&flat, &c.circle, &mut rng) else {
                continue;
            };
            if (circle.inliers as f64) < c.min_circle_support * flat.len() as f64 {
                continue;
            }
            let foot = u * circle.center[0] + v * circle.center[1] + table.normal * table.offset;
            detections.push(Detection {
                class: if height >= c.bottle_min_height {
                    ObjectClass::Bottle
                } else {
                    ObjectClass::Glass
                },
                position: [foot.x, foot.y, foot.z],
                axis: [table.normal.x, table.normal.y, table.normal.z],
                radius: circle.radius,
                height,
                points: flat.len(),
                circle_points: circle.inliers,
                rms: circle.rms,
            });
        }
        detections.sort_by_key(|d| std::cmp::Reverse(d.points));
        Ok(Recognition {
            table,
            table_points: fit.inliers.len(),
            roi_points: roi.len(),
            clusters: clusters.len(),
            detections,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// A table at z = 0.7 with two cylinders, sampled on their visible halves.
    fn cloud() -> Vec<[f32; 3]> {
        let mut r = StdRng::seed_from_u64(5);
        let mut pts = Vec::new();
        for _ in 0..20_000 {
            pts.push([r.random_range(0.3..1.3f32), r.random_range(-0.4..0.4f32), 0.7]);
        }
        for (cx, cy, rad, h) in [(0.8f32, 0.1f32, 0.035f32, 0.27f32), (0.9, -0.2, 0.04, 0.1)] {
            for _ in 0..3000 {
                // The half facing the robot (-x).
                let a = r.random_range(std::f32::consts::FRAC_PI_2..3.0 * std::f32::consts::FRAC_PI_2);
                pts.push([cx + rad * a.cos(), cy + rad * a.sin(), 0.7 + r.random_range(0.0..h)]);
            }
        }
        pts
    }

    #[test]
    fn finds_both_cylinders_on_the_table() {
        let rec = Recognizer::new(RecognizerConfig::default()).unwrap();
        let out = rec.recognize(&cloud()).unwrap();
        assert!((out.table.offset - 0.7).abs() < 1e-4 && out.table.normal.z > 0.9999);
        assert_eq!(out.detections.len(), 2);
        let bottle = out.detections.iter().find(|d| d.class == ObjectClass::Bottle).unwrap();
        assert!((bottle.position[0] - 0.8).abs() < 1e-3 && (bottle.position[1] - 0.1).abs() < 1e-3);
        assert!((bottle.position[2] - 0.7).abs() < 1e-3);
        assert!((bottle.radius - 0.035).abs() < 1e-3);
        let glass = out.detections.iter().find(|d| d.class == ObjectClass::Glass).unwrap();
        assert!((glass.radius - 0.04).abs() < 1e-3 && (glass.height - 0.1).abs() < 0.01);
    }

    #[test]
    fn no_table_and_bad_config_are_errors() {
        let rec = Recognizer::new(RecognizerConfig::default()).unwrap();
        assert!(matches!(rec.recognize(&[]), Err(RecognizeError::NoTable { points: 0 })));
        let bad = RecognizerConfig {
            roi_min: [2.0, 0.0, 0.0],
            ..RecognizerConfig::default()
        };
        assert!(Recognizer::new(bad).is_err());
        let bad = RecognizerConfig {
            up: [0.0; 3],
            ..RecognizerConfig::default()
        };
        assert!(Recognizer::new(bad).is_err());
    }
}
