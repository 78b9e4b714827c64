//! [`GridSpec`]: the geometry of a dense voxel grid, and 3D DDA ray traversal through it.
//!
//! The traversal is Amanatides and Woo's "fast voxel traversal" (J. Amanatides, A. Woo, *A Fast
//! Voxel Traversal Algorithm for Ray Tracing*, Eurographics 1987): after a constant-time setup,
//! each step moves to the face-adjacent voxel whose boundary the ray crosses first, by comparing
//! three running parameters `t_max` and adding a constant `t_delta`. Two details keep it exact
//! and always terminating here:
//! - the segment is first clipped to the grid box (slab test), so origins outside the work cell
//!   are fine;
//! - the number of steps per axis is known in advance (`|end - start|` voxels), and an axis
//!   with no steps left is never chosen, so the walk ends exactly in the end voxel whatever
//!   rounding did to `t_max`.

use crate::explore::ExploreError;

/// The largest grid accepted: 2^28 voxels (512 MiB of `i16` log-odds).
pub const MAX_VOXELS: usize = 1 << 28;

/// An axis-aligned dense grid: `dims` voxels of edge `resolution` metres, starting at the
/// minimum corner `origin` (world frame). Voxel `[x, y, z]` has linear index
/// `x + dims[0] * (y + dims[1] * z)` (x fastest).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GridSpec {
    origin: [f64; 3],
    resolution: f64,
    dims: [u32; 3],
}

impl GridSpec {
    /// A grid with minimum corner `origin`, voxel edge `resolution` (metres) and `dims` voxels
    /// per axis. Fails on a non-finite origin, a resolution that is not positive and finite, a
    /// zero dimension, or more than [`MAX_VOXELS`] voxels.
    pub fn new(origin: [f64; 3], resolution: f64, dims: [u32; 3]) -> Result<GridSpec, ExploreError> {
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(ExploreError::InvalidGrid("origin must be finite"));
        }
        if !(resolution > 0.0 && resolution.is_finite()) {
            return Err(ExploreError::InvalidGrid("resolution must be positive and finite"));
        }
        if dims.contains(&0) {
            return Err(ExploreError::InvalidGrid("every dimension needs at least one voxel"));
        }
        let n = (dims[0] as usize)
            .checked_mul(dims[1] as usize)
            .and_then(|v| v.checked_mul(dims[2] as usize));
        match n {
            Some(n) if n <= MAX_VOXELS => Ok(GridSpec {
                origin,
                resolution,
                dims,
            }),
            _ => Err(ExploreError::GridTooLarge { dims, max: MAX_VOXELS }),
        }
    }

    /// The seed paper's work cell: 4000 x 4000 x 2000 mm at 20 mm resolution (200 x 200 x 100
    /// = 4 million voxels), centred on the world origin in x and y, from the floor (`z = 0`) up.
    pub fn work_cell() -> GridSpec {
        GridSpec {
            origin: [-2.0, -2.0, 0.0],
            resolution: 0.02,
            dims: [200, 200, 100],
        }
    }

    /// A grid covering the box `[min, max]` at `resolution` (rounded up to whole voxels).
    pub fn covering(min: [f64; 3], max: [f64; 3], resolution: f64) -> Result<GridSpec, ExploreError> {
        if !(resolution > 0.0 && resolution.is_finite()) {
            return Err(ExploreError::InvalidGrid("resolution must be positive and finite"));
        }
        let mut dims = [0u32; 3];
        for a in 0..3 {
            let n = ((max[a] - min[a]) / resolution - 1e-9).ceil();
            if !(n.is_finite() && n >= 1.0 && n <= u32::MAX as f64) {
                return Err(ExploreError::InvalidGrid("box must have a positive, finite extent"));
            }
            dims[a] = n as u32;
        }
        GridSpec::new(min, resolution, dims)
    }

    /// The minimum corner (world, metres).
    pub fn origin(&self) -> [f64; 3] {
        self.origin
    }

    /// The voxel edge (metres).
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Voxels per axis.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// The maximum corner (world, metres).
    pub fn max_corner(&self) -> [f64; 3] {
        std::array::from_fn(|a| self.origin[a] + self.dims[a] as f64 * self.resolution)
    }

    /// The number of voxels.
    pub fn voxel_count(&self) -> usize {
        self.dims[0] as usize * self.dims[1] as usize * self.dims[2] as usize
    }

    /// The volume of one voxel (m³).
    pub fn voxel_volume(&self) -> f64 {
        self.resolution * self.resolution * self.resolution
    }

    /// The linear index of voxel `v` (which must be inside the grid).
    #[inline(always)]
    pub fn index(&self, v: [u32; 3]) -> usize {
        v[0] as usize + self.dims[0] as usize * (v[1] as usize + self.dims[1] as usize * v[2] as usize)
    }

    /// The voxel of a linear index.
    pub fn voxel(&self, index: usize) -> [u32; 3] {
        let nx = self.dims[0] as usize;
        let ny = self.dims[1] as usize;
        [
            (index % nx) as u32,
            ((index / nx) % ny) as u32,
            (index / (nx * ny)) as u32,
        ]
    }

    /// The voxel holding world point `p`, or `None` outside the grid (or for non-finite `p`).
    pub fn voxel_of(&self, p: [f64; 3]) -> Option<[u32; 3]> {
        let mut v = [0u32; 3];
        for a in 0..3 {
            let g = (p[a] - self.origin[a]) / self.resolution;
            if !(g >= 0.0 && g < self.dims[a] as f64) {
                return None;
            }
            v[a] = g as u32;
        }
        Some(v)
    }

    /// The centre of voxel `v` (world, metres).
    pub fn center(&self, v: [u32; 3]) -> [f64; 3] {
        std::array::from_fn(|a| self.origin[a] + (v[a] as f64 + 0.5) * self.resolution)
    }

    /// Whether world point `p` is inside the grid.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        self.voxel_of(p).is_some()
    }

    /// World point to continuous grid coordinates (voxel units from the minimum corner).
    #[inline(always)]
    pub(crate) fn grid_coords(&self, p: [f64; 3]) -> [f64; 3] {
        let inv = 1.0 / self.resolution;
        std::array::from_fn(|a| (p[a] - self.origin[a]) * inv)
    }

    /// Walks the voxels of the segment `a -> b` (world, metres) in order, calling
    /// `visit(index)` for each voxel inside the grid. The parts of the segment outside the grid
    /// are skipped. `visit` returns `false` to stop early. Returns what the walk found; see
    /// [`Walk`].
    #[inline]
    pub fn walk(&self, a: [f64; 3], b: [f64; 3], visit: impl FnMut(usize) -> bool) -> Walk {
        walk_grid(self, self.grid_coords(a), self.grid_coords(b), visit)
    }
}

/// How a [`GridSpec::walk`] ended.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Walk {
    /// The segment does not touch the grid (or is not finite); nothing was visited.
    Outside,
    /// Every voxel up to the segment's end was visited, and the end point itself is inside the
    /// grid: the last voxel visited is the end point's voxel.
    EndInside,
    /// Every voxel inside the grid was visited, but the end point lies outside it.
    EndOutside,
    /// `visit` returned `false`.
    Stopped,
}

/// Clips the segment `a -> b` (grid coordinates) to the box `[0, dims]`: returns the parameter
/// range `[t0, t1]` within `[0, 1]`, or `None` when it misses.
#[inline(always)]
fn clip(a: [f64; 3], b: [f64; 3], dims: [u32; 3]) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for ax in 0..3 {
        let d = b[ax] - a[ax];
        let hi = dims[ax] as f64;
        if d == 0.0 {
            if !(a[ax] >= 0.0 && a[ax] <= hi) {
                return None;
            }
        } else {
            let inv = 1.0 / d;
            let (mut ta, mut tb) = ((0.0 - a[ax]) * inv, (hi - a[ax]) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

#[inline(always)]
fn walk_grid(spec: &GridSpec, a: [f64; 3], b: [f64; 3], mut visit: impl FnMut(usize) -> bool) -> Walk {
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Walk::Outside;
    }
    let dims = spec.dims;
    let Some((t0, t1)) = clip(a, b, dims) else {
        return Walk::Outside;
    };
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let end_inside = t1 >= 1.0 && (0..3).all(|ax| b[ax] < dims[ax] as f64);
    let p0 = [a[0] + t0 * d[0], a[1] + t0 * d[1], a[2] + t0 * d[2]];
    let p1 = if t1 >= 1.0 {
        b
    } else {
        [a[0] + t1 * d[0], a[1] + t1 * d[1], a[2] + t1 * d[2]]
    };
    let cell = |p: f64, ax: usize| -> i64 { (p.floor() as i64).clamp(0, dims[ax] as i64 - 1) };
    let start = [cell(p0[0], 0), cell(p0[1], 1), cell(p0[2], 2)];
    let end = [cell(p1[0], 0), cell(p1[1], 1), cell(p1[2], 2)];
    let stride = [1i64, dims[0] as i64, dims[0] as i64 * dims[1] as i64];

    // Per axis: steps left, signed index stride per step, t of the next boundary, t per voxel.
    let mut left = [0u32; 3];
    let mut step = [0i64; 3];
    let mut t_max = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    for ax in 0..3 {
        let n = end[ax] - start[ax];
        left[ax] = n.unsigned_abs() as u32;
        if n != 0 {
            // n != 0 implies d[ax] != 0 with the same sign (floor is monotone).
            let inv = 1.0 / d[ax].abs();
            t_delta[ax] = inv;
            let boundary = if n > 0 {
                start[ax] as f64 + 1.0
            } else {
                start[ax] as f64
            };
            t_max[ax] = (boundary - a[ax]).abs() * inv;
            step[ax] = if n > 0 { stride[ax] } else { -stride[ax] };
        }
    }
    let mut index = start[0] + stride[1] * start[1] + stride[2] * start[2];
    let total = left[0] + left[1] + left[2];
    for _ in 0..total {
        if !visit(index as usize) {
            return Walk::Stopped;
        }
        // The axis whose boundary comes first (branch-free: two conditional moves); axes
        // without steps left sit at infinity and are never chosen while another has steps.
        let mut ax = (t_max[1] < t_max[0]) as usize;
        ax = if t_max[2] < t_max[ax] { 2 } else { ax };
        index += step[ax];
        left[ax] -= 1;
        t_max[ax] = if left[ax] == 0 {
            f64::INFINITY
        } else {
            t_max[ax] + t_delta[ax]
        };
    }
    if !visit(index as usize) {
        return Walk::Stopped;
    }
    if end_inside {
        Walk::EndInside
    } else {
        Walk::EndOutside
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(spec: &GridSpec, a: [f64; 3], b: [f64; 3]) -> (Vec<[u32; 3]>, Walk) {
        let mut out = Vec::new();
        let w = spec.walk(a, b, |i| {
            out.push(spec.voxel(i));
            true
        });
        (out, w)
    }

    #[test]
    fn validation() {
        assert!(GridSpec::new([0.0; 3], 0.0, [1, 1, 1]).is_err());
        assert!(GridSpec::new([f64::NAN, 0.0, 0.0], 0.1, [1, 1, 1]).is_err());
        assert!(GridSpec::new([0.0; 3], 0.1, [0, 1, 1]).is_err());
        assert!(matches!(
            GridSpec::new([0.0; 3], 0.1, [100_000, 100_000, 100]),
            Err(ExploreError::GridTooLarge { .. })
        ));
        let w = GridSpec::work_cell();
        assert_eq!(w.voxel_count(), 4_000_000);
        assert_eq!(w.max_corner(), [2.0, 2.0, 2.0]);
        let c = GridSpec::covering([0.0; 3], [1.0, 0.5, 0.21], 0.1).unwrap();
        assert_eq!(c.dims(), [10, 5, 3]);
    }

    #[test]
    fn index_round_trip() {
        let s = GridSpec::new([0.0; 3], 1.0, [3, 4, 5]).unwrap();
        for i in 0..s.voxel_count() {
            assert_eq!(s.index(s.voxel(i)), i);
        }
        assert_eq!(s.voxel_of([2.5, 3.5, 4.5]), Some([2, 3, 4]));
        assert_eq!(s.voxel_of([3.0, 0.0, 0.0]), None);
        assert_eq!(s.voxel_of([-0.1, 0.0, 0.0]), None);
    }

    #[test]
    fn axis_aligned_walk_visits_each_voxel_once() {
        let s = GridSpec::new([0.0; 3], 1.0, [10, 3, 3]).unwrap();
        let (c, w) = cells(&s, [0.5, 1.5, 1.5], [7.5, 1.5, 1.5]);
        assert_eq!(w, Walk::EndInside);
        assert_eq!(c.len(), 8);
        for (k, v) in c.iter().enumerate() {
            assert_eq!(*v, [k as u32, 1, 1]);
        }
        // Backwards.
        let (c, _) = cells(&s, [7.5, 1.5, 1.5], [0.5, 1.5, 1.5]);
        assert_eq!(c.first(), Some(&[7, 1, 1]));
        assert_eq!(c.last(), Some(&[0, 1, 1]));
    }

    #[test]
    fn diagonal_walk_is_face_connected_and_matches_sampling() {
        let s = GridSpec::new([-1.0, -1.0, -1.0], 0.1, [40, 40, 40]).unwrap();
        let a = [-0.93, 0.31, -0.52];
        let b = [3.4, -0.77, 1.9]; // leaves the grid (x > 3)
        let (c, w) = cells(&s, a, b);
        assert_eq!(w, Walk::EndOutside);
        for pair in c.windows(2) {
            let dist: i64 = (0..3).map(|k| (pair[0][k] as i64 - pair[1][k] as i64).abs()).sum();
            assert_eq!(dist, 1, "steps move to a face neighbour");
        }
        // Every voxel holding a densely sampled point of the clipped segment is visited.
        for k in 0..=10_000 {
            let t = k as f64 / 10_000.0;
            let p = [
                a[0] + t * (b[0] - a[0]),
                a[1] + t * (b[1] - a[1]),
                a[2] + t * (b[2] - a[2]),
            ];
            if let Some(v) = s.voxel_of(p) {
                assert!(c.contains(&v), "{v:?} at t = {t}");
            }
        }
    }

    #[test]
    fn outside_origin_is_clipped_and_misses_are_reported() {
        let s = GridSpec::new([0.0; 3], 1.0, [4, 4, 4]).unwrap();
        let (c, w) = cells(&s, [-3.0, 0.5, 0.5], [2.5, 0.5, 0.5]);
        assert_eq!(w, Walk::EndInside);
        assert_eq!(c, vec![[0, 0, 0], [1, 0, 0], [2, 0, 0]]);
        let (c, w) = cells(&s, [-3.0, 5.0, 0.5], [-1.0, 6.0, 0.5]);
        assert_eq!((c.len(), w), (0, Walk::Outside));
        let (c, w) = cells(&s, [f64::NAN, 0.0, 0.0], [1.0, 1.0, 1.0]);
        assert_eq!((c.len(), w), (0, Walk::Outside));
        // A point segment inside one voxel.
        let (c, w) = cells(&s, [1.5, 1.5, 1.5], [1.5, 1.5, 1.5]);
        assert_eq!((c, w), (vec![[1, 1, 1]], Walk::EndInside));
        // Stopping early.
        let mut n = 0;
        let w = s.walk([0.5, 0.5, 0.5], [3.5, 3.5, 3.5], |_| {
            n += 1;
            n < 3
        });
        assert_eq!((n, w), (3, Walk::Stopped));
    }
}
