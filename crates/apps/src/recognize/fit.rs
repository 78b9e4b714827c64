//! The geometric fits of the recognizer: a RANSAC plane, Euclidean clusters and circles.
//!
//! - Planes, [`fit_plane`]: RANSAC (M. A. Fischler, R. C. Bolles, *Random Sample Consensus*, CACM 1981)
//!   over 3-point hypotheses, each scored on a fixed random subset of the points, then refined
//!   by total least squares on all inliers (the normal is the eigenvector of the inliers'
//!   covariance with the smallest eigenvalue).
//! - Clusters, [`euclidean_clusters`]: connected components of the graph "closer than `radius`"
//!   (R. B. Rusu, *Semantic 3D Object Maps for Everyday Manipulation in Human Living
//!   Environments*, 2009, section 6.2), found by breadth-first search over a hash grid of cell
//!   `radius`, so each neighbour query looks at 27 cells.
//! - Circles, [`fit_circle`]: RANSAC over 3-point circles for robustness (a bottle's neck is a second,
//!   smaller circle on the same axis), then the algebraic fit of Kåsa (I. Kåsa, *A circle
//!   fitting procedure and its error analysis*, IEEE Trans. Instrum. Meas. 1976) on the inliers
//!   as the start of Gauss-Newton on the geometric distances `|p - c| - r`.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};
use rand::Rng;

/// A plane `n . p = d` with unit normal `n`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Offset: points `p` of the plane satisfy `normal . p = offset`.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` from the plane (positive on the normal's side).
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) - self.offset
    }

    /// The plane through three points, `None` when they are (nearly) collinear.
    pub fn through(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> Option<Plane> {
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len.is_nan() || len <= 1e-12 {
            return None;
        }
        let normal = n / len;
        Some(Plane {
            normal,
            offset: normal.dot(a),
        })
    }

    /// Two unit vectors spanning the plane, orthogonal to each other and to the normal.
    pub fn basis(&self) -> (Vector3<f64>, Vector3<f64>) {
        let n = self.normal;
        let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let u = n.cross(&helper).normalize();
        let v = n.cross(&u);
        (u, v)
    }
}

/// The result of [`fit_plane`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlaneFit {
    /// The refined plane.
    pub plane: Plane,
    /// Indices of the inliers (within the tolerance of the refined plane).
    pub inliers: Vec<usize>,
    /// RMS distance of the inliers from the plane (metres).
    pub rms: f64,
}

/// RANSAC options of [`fit_plane`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct PlaneOptions {
    /// Inlier distance (metres).
    pub tolerance: f64,
    /// Hypotheses tried.
    pub iterations: usize,
    /// Points each hypothesis is scored on (a random subset, the same for all).
    pub score_sample: usize,
    /// If set, only planes whose normal is within this angle (radians) of the given direction
    /// are accepted (a table is horizontal).
    pub normal_hint: Option<([f64; 3], f64)>,
}

impl Default for PlaneOptions {
    fn default() -> Self {
        PlaneOptions {
            tolerance: 0.005,
            iterations: 300,
            score_sample: 4000,
            normal_hint: None,
        }
    }
}

fn v(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// Fits the dominant plane of `points` by RANSAC plus total least squares; `None` when fewer
/// than three points or no hypothesis (satisfying the normal hint) has inliers.
pub fn fit_plane<R: Rng + ?Sized>(points: &[[f32; 3]], options: &PlaneOptions, rng: &mut R) -> Option<PlaneFit> {
    if points.len() < 3 {
        return None;
    }
    let sample: Vec<Vector3<f64>> = (0..options.score_sample.min(points.len()).max(3))
        .map(|_| v(&points[rng.random_range(0..points.len())]))
        .collect();
    let hint = options
        .normal_hint
        .map(|(d, a)| (Vector3::from(d).normalize(), a.cos()));
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..options.iterations {
        let pick = |rng: &mut R| v(&points[rng.random_range(0..points.len())]);
        let (a, b, c) = (pick(rng), pick(rng), pick(rng));
        let Some(mut plane) = Plane::through(&a, &b, &c) else {
            continue;
        };
        if let Some((dir, cos_max)) = hint {
            let cos = plane.normal.dot(&dir);
            if cos.abs() < cos_max {
                continue;
            }
            if cos < 0.0 {
                plane = Plane {
                    normal: -plane.normal,
                    offset: -plane.offset,
                };
            }
        }
        let score = sample
            .iter()
            .filter(|p| plane.distance(p).abs() <= options.tolerance)
            .count();
        if best.is_none_or(|(s, _)| score > s) {
            best = Some((score, plane));
        }
    }
    let (_, mut plane) = best?;
    // Refine twice: total least squares on the inliers, then re-select inliers.
    for _ in 0..2 {
        let inliers: Vec<usize> = (0..points.len())
            .filter(|&k| plane.distance(&v(&points[k])).abs() <= options.tolerance)
            .collect();
        if inliers.len() < 3 {
            return None;
        }
        let mean = inliers.iter().map(|&k| v(&points[k])).sum::<Vector3<f64>>() / inliers.len() as f64;
        let mut cov = Matrix3::zeros();
        for &k in &inliers {
            let d = v(&points[k]) - mean;
            cov += d * d.transpose();
        }
        let eig = cov.symmetric_eigen();
        let (imin, _) = eig
            .eigenvalues
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .expect("three eigenvalues");
        let mut n: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
        if n.dot(&plane.normal) < 0.0 {
            n = -n;
        }
        plane = Plane {
            normal: n,
            offset: n.dot(&mean),
        };
    }
    let inliers: Vec<usize> = (0..points.len())
        .filter(|&k| plane.distance(&v(&points[k])).abs() <= options.tolerance)
        .collect();
    let rms = (inliers
        .iter()
        .map(|&k| plane.distance(&v(&points[k])).powi(2))
        .sum::<f64>()
        / inliers.len().max(1) as f64)
        .sqrt();
    Some(PlaneFit { plane, inliers, rms })
}

/// Groups `points` into clusters whose members are linked by chains of neighbours closer than
/// `radius`; returns clusters of at least `min_points` points (as indices into `points`),
/// largest first.
pub fn euclidean_clusters(points: &[[f32; 3]], radius: f32, min_points: usize) -> Vec<Vec<usize>> {
    if radius.is_nan() || radius <= 0.0 || points.is_empty() {
        return Vec::new();
    }
    let key = |p: &[f32; 3]| -> [i32; 3] { std::array::from_fn(|a| (p[a] / radius).floor() as i32) };
    let mut grid: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
    for (k, p) in points.iter().enumerate() {
        if p.iter().all(|c| c.is_finite()) {
            grid.entry(key(p)).or_default().push(k as u32);
        }
    }
    let r2 = radius * radius;
    let mut label = vec![false; points.len()];
    let mut clusters = Vec::new();
    let mut queue = Vec::new();
    for seed in 0..points.len() {
        if label[seed] || !points[seed].iter().all(|c| c.is_finite()) {
            continue;
        }
        label[seed] = true;
        queue.clear();
        queue.push(seed as u32);
        let mut head = 0;
        while head < queue.len() {
            let p = points[queue[head] as usize];
            head += 1;
            let c = key(&p);
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let Some(cell) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                            continue;
                        };
                        for &q in cell {
                            if label[q as usize] {
                                continue;
                            }
                            let o = points[q as usize];
                            let d2 = (o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2) + (o[2] - p[2]).powi(2);
                            if d2 <= r2 {
                                label[q as usize] = true;
                                queue.push(q);
                            }
                        }
                    }
                }
            }
        }
        if queue.len() >= min_points {
            clusters.push(queue.iter().map(|&q| q as usize).collect::<Vec<_>>());
        }
    }
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    clusters
}

/// A circle in a plane's 2D coordinates.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Circle {
    /// Centre.
    pub center: [f64; 2],
    /// Radius.
    pub radius: f64,
    /// RMS geometric residual of the inliers.
    pub rms: f64,
    /// Inliers used in the final fit.
    pub inliers: usize,
}

/// The circle through three points, `None` when collinear.
fn circle3(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<([f64; 2], f64)> {
    let d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]));
    if d.abs() < 1e-15 {
        return None;
    }
    let (a2, b2, c2) = (
        a[0] * a[0] + a[1] * a[1],
        b[0] * b[0] + b[1] * b[1],
        c[0] * c[0] + c[1] * c[1],
    );
    let ux = (a2 * (b[1] - c[1]) + b2 * (c[1] - a[1]) + c2 * (a[1] - b[1])) / d;
    let uy = (a2 * (c[0] - b[0]) + b2 * (a[0] - c[0]) + c2 * (b[0] - a[0])) / d;
    let r = ((a[0] - ux).powi(2) + (a[1] - uy).powi(2)).sqrt();
    Some(([ux, uy], r))
}

/// Kåsa's algebraic fit: least squares of `x² + y² + D x + E y + F = 0`.
pub fn fit_circle_algebraic(points: &[[f64; 2]]) -> Option<([f64; 2], f64)> {
    if points.len() < 3 {
        return None;
    }
    // Centre the data for conditioning.
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for p in points {
        let (x, y) = (p[0] - mx, p[1] - my);
        let row = Vector3::new(x, y, 1.0);
        ata += row * row.transpose();
        atb += row * (-(x * x + y * y));
    }
    let sol = ata.lu().solve(&atb)?;
    let (cx, cy) = (-sol[0] / 2.0, -sol[1] / 2.0);
    let r2 = cx * cx + cy * cy - sol[2];
    if r2.is_nan() || r2 <= 0.0 {
        return None;
    }
    Some(([cx + mx, cy + my], r2.sqrt()))
}

/// Gauss-Newton on the geometric residuals `|p - c| - r` from a start circle.
pub fn refine_circle(points: &[[f64; 2]], start: ([f64; 2], f64), iterations: usize) -> ([f64; 2], f64) {
    let (mut c, mut r) = start;
    for _ in 0..iterations {
        let mut jtj = Matrix3::<f64>::zeros();
        let mut jtr = Vector3::<f64>::zeros();
        for p in points {
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            let d = (dx * dx + dy * dy).sqrt();
            if d < 1e-12 {
                continue;
            }
            let res = d - r;
            let j = Vector3::new(-dx / d, -dy / d, -1.0);
            jtj += j * j.transpose();
            jtr += j * res;
        }
        let Some(step) = jtj.lu().solve(&(-jtr)) else {
            break;
        };
        c = [c[0] + step[0], c[1] + step[1]];
        r += step[2];
        if step.norm() < 1e-10 {
            break;
        }
    }
    (c, r)
}

/// RANSAC options of [`fit_circle`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct CircleOptions {
    /// Inlier distance from the circle (metres).
    pub tolerance: f64,
    /// Hypotheses tried.
    pub iterations: usize,
    /// Smallest radius accepted.
    pub min_radius: f64,
    /// Largest radius accepted.
    pub max_radius: f64,
}

impl Default for CircleOptions {
    fn default() -> Self {
        CircleOptions {
            tolerance: 0.003,
            iterations: 300,
            min_radius: 0.005,
            max_radius: 0.2,
        }
    }
}

/// Fits the circle with the most support in `points` (see the [module docs](self)); `None`
/// for fewer than three points or when no circle within the radius limits has support.
pub fn fit_circle<R: Rng + ?Sized>(points: &[[f64; 2]], options: &CircleOptions, rng: &mut R) -> Option<Circle> {
    if points.len() < 3 {
        return None;
    }
    let mut best: Option<(usize, ([f64; 2], f64))> = None;
    for _ in 0..options.iterations {
        let pick = |rng: &mut R| points[rng.random_range(0..points.len())];
        let Some((c, r)) = circle3(pick(rng), pick(rng), pick(rng)) else {
            continue;
        };
        if !(r >= options.min_radius && r <= options.max_radius) {
            continue;
        }
        let score = points
            .iter()
            .filter(|p| (((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() - r).abs() <= options.tolerance)
            .count();
        if best.is_none_or(|(s, _)| score > s) {
            best = Some((score, (c, r)));
        }
    }
    let (_, mut circle) = best?;
    let mut used = Vec::new();
    for _ in 0..3 {
        used = points
            .iter()
            .copied()
            .filter(|p| {
                (((p[0] - circle.0[0]).powi(2) + (p[1] - circle.0[1]).powi(2)).sqrt() - circle.1).abs()
                    <= options.tolerance
            })
            .collect();
        let start = fit_circle_algebraic(&used).unwrap_or(circle);
        circle = refine_circle(&used, start, 20);
    }
    let (c, r) = circle;
    if !(r >= options.min_radius && r <= options.max_radius) || used.len() < 3 {
        return None;
    }
    let rms = (used
        .iter()
        .map(|p| (((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() - r).powi(2))
        .sum::<f64>()
        / used.len() as f64)
        .sqrt();
    Some(Circle {
        center: c,
        radius: r,
        rms,
        inliers: used.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn rng() -> rand::rngs::StdRng {
        rand::rngs::StdRng::seed_from_u64(7)
    }

    #[test]
    fn plane_with_outliers() {
        let mut r = rng();
        let noise = Normal::new(0.0, 0.001).unwrap();
        let mut pts = Vec::new();
        for _ in 0..5000 {
            let (x, y): (f64, f64) = (r.random_range(-1.0..1.0), r.random_range(-1.0..1.0));
            pts.push([x as f32, y as f32, (0.74 + 0.01 * x + noise.sample(&mut r)) as f32]);
        }
        for _ in 0..2000 {
            pts.push([
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(0.0..2.0),
            ]);
        }
        let fit = fit_plane(&pts, &PlaneOptions::default(), &mut r).unwrap();
        let truth = Vector3::new(-0.01, 0.0, 1.0).normalize();
        // Without a hint the normal's sign is arbitrary.
        let sign = fit.plane.normal.dot(&truth).signum();
        assert!(sign * fit.plane.normal.dot(&truth) > 0.99999, "{:?}", fit.plane);
        assert!((sign * fit.plane.offset - 0.74 * truth.z).abs() < 5e-4);
        assert!(fit.inliers.len() >= 5000 && fit.inliers.len() < 5200);
        assert!(fit.rms < 0.0015);
        // A vertical-only hint rejects the horizontal plane.
        let wall = PlaneOptions {
            normal_hint: Some(([1.0, 0.0, 0.0], 0.2)),
            ..PlaneOptions::default()
        };
        if let Some(f) = fit_plane(&pts, &wall, &mut r) {
            assert!(f.plane.normal.x.abs() > 0.98);
        }
        assert!(fit_plane(&pts[..2], &PlaneOptions::default(), &mut r).is_none());
    }

    #[test]
    fn clusters_split_by_gaps() {
        let mut pts = Vec::new();
        for k in 0..100 {
            pts.push([0.005 * k as f32, 0.0, 0.0]); // a 0.5 m line, 5 mm spacing
        }
        for k in 0..50 {
            pts.push([2.0 + 0.005 * k as f32, 0.0, 0.0]);
        }
        pts.push([5.0, 5.0, 5.0]); // a lone point
        pts.push([f32::NAN, 0.0, 0.0]);
        let c = euclidean_clusters(&pts, 0.01, 10);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].len(), 100);
        assert_eq!(c[1].len(), 50);
        assert!(c[1].iter().all(|&k| (100..150).contains(&k)));
        assert!(euclidean_clusters(&pts, 0.0, 1).is_empty());
    }

    #[test]
    fn circle_on_an_arc_with_a_concentric_distractor() {
        let mut r = rng();
        let noise = Normal::new(0.0, 0.0007).unwrap();
        let (c, rad) = ([0.3, -0.2], 0.035);
        let mut pts = Vec::new();
        // A 150-degree arc (what one view sees of a bottle) ...
        for k in 0..600 {
            let a = (-75.0 + 150.0 * k as f64 / 599.0).to_radians();
            let rr = rad + noise.sample(&mut r);
            pts.push([c[0] + rr * a.cos(), c[1] + rr * a.sin()]);
        }
        // ... and its neck, a smaller concentric arc with fewer points.
        for k in 0..150 {
            let a = (-75.0 + 150.0 * k as f64 / 149.0).to_radians();
            pts.push([c[0] + 0.013 * a.cos(), c[1] + 0.013 * a.sin()]);
        }
        let fit = fit_circle(&pts, &CircleOptions::default(), &mut r).unwrap();
        let err = ((fit.center[0] - c[0]).powi(2) + (fit.center[1] - c[1]).powi(2)).sqrt();
        assert!(err < 0.001, "centre error {err}");
        assert!((fit.radius - rad).abs() < 0.001, "{}", fit.radius);
        assert!(fit.inliers >= 550 && fit.inliers <= 600);
        // Algebraic then Gauss-Newton on exact points is exact.
        let exact: Vec<[f64; 2]> = (0..20)
            .map(|k| {
                let a = k as f64 * 0.1;
                [1.0 + 0.5 * a.cos(), 2.0 + 0.5 * a.sin()]
            })
            .collect();
        let (cc, rr) = refine_circle(&exact, fit_circle_algebraic(&exact).unwrap(), 10);
        assert!((cc[0] - 1.0).abs() < 1e-9 && (cc[1] - 2.0).abs() < 1e-9 && (rr - 0.5).abs() < 1e-9);
        assert!(fit_circle(&exact[..2], &CircleOptions::default(), &mut r).is_none());
    }
}
