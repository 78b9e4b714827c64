//! Point-cloud helpers on hash grids: [`VoxelDownsampler`] (one centroid per occupied voxel),
//! [`NeighbourIndex`] (nearest neighbour from another frame), and [`consistency`], the median
//! distance from each frame's points to the other frames' points, a check of the whole fusion
//! chain (intrinsics, pose convention, interpolation, calibration).
//!
//! Both structures key voxels by integer coordinates in a `HashMap`; points whose voxel index
//! does not fit comfortably in an `i32` (or that are not finite) are skipped, never wrapped.

use std::collections::HashMap;

type Key = (i32, i32, i32);

fn key(p: &[f32; 3], inv: f64) -> Option<Key> {
    let mut k = [0i32; 3];
    for (c, v) in k.iter_mut().zip(p) {
        let f = (*v as f64 * inv).floor();
        if f.is_nan() || f.abs() >= (1u32 << 30) as f64 {
            return None;
        }
        *c = f as i32;
    }
    Some((k[0], k[1], k[2]))
}

/// Voxel-grid downsampling: accumulates points from any number of frames and yields one
/// centroid per occupied voxel.
#[derive(Clone, Debug)]
pub struct VoxelDownsampler {
    inv: f64,
    cells: HashMap<Key, ([f64; 3], u32)>,
}

impl VoxelDownsampler {
    /// A downsampler with cubic voxels of `size` metres (must be positive and finite; other
    /// values are taken as 1 cm).
    pub fn new(size: f32) -> Self {
        let size = if size.is_finite() && size > 0.0 { size } else { 0.01 };
        VoxelDownsampler {
            inv: 1.0 / size as f64,
            cells: HashMap::new(),
        }
    }

    /// Adds points.
    pub fn add(&mut self, points: &[[f32; 3]]) {
        for p in points {
            if let Some(k) = key(p, self.inv) {
                let e = self.cells.entry(k).or_insert(([0.0; 3], 0));
                for (sum, v) in e.0.iter_mut().zip(p) {
                    *sum += *v as f64;
                }
                e.1 += 1;
            }
        }
    }

    /// Occupied voxels so far.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Whether no point was added.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// The centroids, ordered by voxel index (deterministic output).
    pub fn centroids(&self) -> Vec<[f32; 3]> {
        let mut cells: Vec<(&Key, &([f64; 3], u32))> = self.cells.iter().collect();
        cells.sort_unstable_by_key(|(k, _)| **k);
        cells
            .into_iter()
            .map(|(_, (s, n))| {
                let n = *n as f64;
                [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
            })
            .collect()
    }
}

/// A hash-grid index of tagged points (tag = frame number) answering "nearest point with a
/// different tag" queries.
#[derive(Clone, Debug)]
pub struct NeighbourIndex {
    cell: f64,
    inv: f64,
    cells: HashMap<Key, Vec<([f32; 3], u32)>>,
}

impl NeighbourIndex {
    /// An empty index with grid cells of `cell` metres (positive, finite; else 1 cm).
    pub fn new(cell: f32) -> Self {
        let cell = if cell.is_finite() && cell > 0.0 { cell } else { 0.01 };
        NeighbourIndex {
            cell: cell as f64,
            inv: 1.0 / cell as f64,
            cells: HashMap::new(),
        }
    }

    /// Adds points with `tag`.
    pub fn add(&mut self, points: impl IntoIterator<Item = [f32; 3]>, tag: u32) {
        for p in points {
            if let Some(k) = key(&p, self.inv) {
                self.cells.entry(k).or_default().push((p, tag));
            }
        }
    }

    /// Distance from `p` to the nearest indexed point whose tag is not `tag`, if one is within
    /// `max_dist` metres. Searches shells of cells outwards and stops as soon as no farther
    /// shell can hold a nearer point.
    pub fn nearest_other(&self, p: [f32; 3], tag: u32, max_dist: f32) -> Option<f32> {
        self.nearest_apart(p, tag, 1, max_dist)
    }

    /// Like [`nearest_other`](Self::nearest_other), but only points whose tag differs from
    /// `tag` by at least `min_apart` count (tags as frame numbers: skip the nearest frames).
    pub fn nearest_apart(&self, p: [f32; 3], tag: u32, min_apart: u32, max_dist: f32) -> Option<f32> {
        let (cx, cy, cz) = key(&p, self.inv)?;
        let max_r = (max_dist as f64 * self.inv).ceil() as i32 + 1;
        let mut best = f64::INFINITY;
        for r in 0..=max_r {
            // Only the cells on the surface of the cube of radius r: O(r^2) per shell.
            for dx in -r..=r {
                for dy in -r..=r {
                    // Inside the faces of x and y, only the two z faces.
                    let edge = dx.abs() == r || dy.abs() == r;
                    let step = if edge || r == 0 { 1 } else { 2 * r as usize };
                    for dz in (-r..=r).step_by(step) {
                        let Some(pts) = self.cells.get(&(cx + dx, cy + dy, cz + dz)) else {
                            continue;
                        };
                        for (q, t) in pts {
                            if t.abs_diff(tag) < min_apart {
                                continue;
                            }
                            let d = (0..3).map(|c| (q[c] as f64 - p[c] as f64).powi(2)).sum::<f64>();
                            best = best.min(d);
                        }
                    }
                }
            }
            // Points in shell r + 1 and beyond are at least r cells away.
            if best.sqrt() <= r as f64 * self.cell {
                break;
            }
        }
        let d = best.sqrt();
        (d <= max_dist as f64).then_some(d as f32)
    }
}

/// Options of [`consistency`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct ConsistencyOptions {
    /// Every `reference_stride`-th point of each frame is indexed as a reference.
    pub reference_stride: usize,
    /// About this many query points are taken from each frame.
    pub queries_per_frame: usize,
    /// Query points with no other frame's point within this distance (metres) count as this
    /// distance.
    pub max_dist: f32,
    /// Only frames at least this many places apart in the list are compared (1 = every other
    /// frame). Neighbouring frames of a slow camera see nearly the same thing from nearly the
    /// same place, so they hide errors that grow with the motion; a larger value exposes them.
    pub min_apart: u32,
}

impl Default for ConsistencyOptions {
    /// Every 3rd point as reference, 1000 queries per frame, 2 cm cap, every other frame.
    fn default() -> Self {
        ConsistencyOptions {
            reference_stride: 3,
            queries_per_frame: 1000,
            max_dist: 0.02,
            min_apart: 1,
        }
    }
}

/// The median distance (metres) from points of each frame to the nearest point of any *other*
/// frame; `None` with fewer than two non-empty frames. Well-fused overlapping frames of a
/// static scene give a figure near the sensor's noise and sampling distance; a wrong intrinsic,
/// pose convention or time offset makes it grow.
pub fn consistency(frames: &[&[[f32; 3]]], options: &ConsistencyOptions) -> Option<f64> {
    let min_apart = options.min_apart.max(1);
    let nonempty: Vec<usize> = (0..frames.len()).filter(|&k| !frames[k].is_empty()).collect();
    let comparable = nonempty
        .iter()
        .any(|&a| nonempty.iter().any(|&b| a.abs_diff(b) >= min_apart as usize));
    if !comparable {
        return None;
    }
    let stride = options.reference_stride.max(1);
    let mut index = NeighbourIndex::new((options.max_dist / 4.0).clamp(0.002, 0.02));
    for (tag, f) in frames.iter().enumerate() {
        index.add(f.iter().step_by(stride).copied(), tag as u32);
    }
    let mut dists = Vec::new();
    for (tag, f) in frames.iter().enumerate() {
        if f.is_empty() {
            continue;
        }
        // A stride prime to typical image widths spreads the queries over the frame.
        let step = (f.len() / options.queries_per_frame.max(1)).max(1) | 1;
        if !nonempty.iter().any(|&b| b.abs_diff(tag) >= min_apart as usize) {
            continue;
        }
        for p in f.iter().step_by(step) {
            let d = index
                .nearest_apart(*p, tag as u32, min_apart, options.max_dist)
                .unwrap_or(options.max_dist);
            dists.push(d as f64);
        }
    }
    dists.sort_unstable_by(f64::total_cmp);
    Some(dists[dists.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsampling_averages_per_voxel() {
        let mut v = VoxelDownsampler::new(1.0);
        v.add(&[
            [0.1, 0.1, 0.1],
            [0.3, 0.5, 0.9],
            [1.5, 0.0, 0.0],
            [-0.5, 0.0, 0.0],
            [f32::NAN, 0.0, 0.0],
            [1e30, 0.0, 0.0],
        ]);
        assert_eq!(v.len(), 3);
        assert_eq!(v.centroids(), vec![[-0.5, 0.0, 0.0], [0.2, 0.3, 0.5], [1.5, 0.0, 0.0]]);
    }

    #[test]
    fn nearest_other_matches_brute_force() {
        // A deterministic scatter: two tags, pseudo-random positions in a 20 cm cube.
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 33) as f32 / (1u64 << 31) as f32) * 0.2
        };
        let pts: Vec<([f32; 3], u32)> = (0..2000).map(|k| ([rnd(), rnd(), rnd()], (k % 2) as u32)).collect();
        let mut idx = NeighbourIndex::new(0.01);
        for (p, t) in &pts {
            idx.add([*p], *t);
        }
        for (p, t) in pts.iter().take(200) {
            let brute = pts
                .iter()
                .filter(|(_, u)| u != t)
                .map(|(q, _)| (0..3).map(|c| (q[c] - p[c]).powi(2)).sum::<f32>().sqrt())
                .fold(f32::INFINITY, f32::min);
            let got = idx.nearest_other(*p, *t, 0.1).unwrap();
            assert!((got - brute).abs() < 1e-6, "{got} vs {brute}");
        }
        assert_eq!(idx.nearest_other([5.0, 5.0, 5.0], 0, 0.1), None);
    }

    #[test]
    fn consistency_sees_a_shift() {
        // A plane sampled every 2 mm, twice: identical copies give 0, a 5 mm shift along the
        // normal gives 5 mm.
        let plane: Vec<[f32; 3]> = (0..200)
            .flat_map(|i| (0..200).map(move |j| [i as f32 * 0.002, j as f32 * 0.002, 1.0]))
            .collect();
        let shifted: Vec<[f32; 3]> = plane.iter().map(|p| [p[0], p[1], p[2] + 0.005]).collect();
        let opts = ConsistencyOptions {
            reference_stride: 1,
            ..ConsistencyOptions::default()
        };
        assert_eq!(consistency(&[&plane, &plane], &opts), Some(0.0));
        let c = consistency(&[&plane, &shifted], &opts).unwrap();
        assert!((c - 0.005).abs() < 1e-6, "{c}");
        assert_eq!(consistency(&[&plane], &opts), None);
        // Only frames two apart: the shifted middle frame is skipped, the outer ones match.
        let far = ConsistencyOptions { min_apart: 2, ..opts };
        assert_eq!(consistency(&[&plane, &shifted, &plane], &far), Some(0.0));
        assert_eq!(consistency(&[&plane, &shifted], &far), None);
    }
}
