//! [`OccupancyMap`]: a dense log-odds occupancy grid updated by ray insertion.
//!
//! # Method
//! Probabilistic occupancy mapping as in OctoMap (A. Hornung, K. M. Wurm, M. Bennewitz,
//! C. Stachniss, W. Burgard, *OctoMap: An Efficient Probabilistic 3D Mapping Framework Based on
//! Octrees*, Autonomous Robots 2013), on a dense grid instead of an octree: the seed's work
//! cell (4 x 4 x 2 m at 20 mm, 4 million voxels) is 8 MB of `i16`, and a dense array turns
//! every voxel access into one indexed load.
//!
//! - Each voxel holds the log-odds `l = log(p / (1 - p))` of being occupied, as fixed point
//!   (`i16`, 1/1000 per unit, so [-32.7, 32.7] is representable), or *unknown* (never
//!   observed, a sentinel).
//! - A measurement adds `hit` (default 0.85, OctoMap's `prob_hit = 0.7`) to the end voxel of a
//!   ray and `miss` (default -0.4, `prob_miss = 0.4`) to every voxel the ray crosses before it,
//!   and clamps the result to `[clamp_min, clamp_max]` (default [-2, 3.5], OctoMap's 0.12 and
//!   0.97), so that the map stays able to change its mind.
//! - A known voxel is occupied when `l >= occupied_threshold` (default 0, probability 0.5, as
//!   OctoMap's `isNodeOccupied`) and free otherwise.
//!
//! # Per-frame update (the same rule as OctoMap's `computeUpdate`)
//! [`OccupancyMap::insert_points`] inserts one frame (a point cloud with one sensor origin) so
//! that every voxel is updated at most once per frame: first the end voxels of all rays are
//! collected (occupied set), then the voxels crossed by the rays (free set, 3D DDA, see
//! [`grid`](crate::explore::grid)); voxels in both sets count as occupied only. This is what
//! OctoMap's `insertPointCloud` does, so the peer comparison (`bench/peers/occupancy.py`)
//! compares like with like. Rays longer than `max_range` mark free space up to `max_range`
//! and no hit, as in OctoMap. The sets live in bitsets owned by the map and are cleared
//! through their index lists, so a frame costs nothing proportional to the grid size.

use syncscan_core::range::{self, RangeImageView, RangeModel};
use syncscan_core::{PointBatchView, Pose};

use crate::explore::grid::GridSpec;
use crate::explore::ExploreError;

/// Log-odds units per stored `i16` step.
const SCALE: f32 = 1000.0;
/// The stored value of a voxel never observed.
const UNKNOWN: i16 = i16::MIN;

/// The state of one voxel.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum Occupancy {
    /// Never observed.
    Unknown,
    /// Observed, log-odds below the occupied threshold.
    Free,
    /// Observed, log-odds at or above the occupied threshold.
    Occupied,
}

/// The sensor model in log-odds; see the [module docs](self) for the defaults and their
/// OctoMap equivalents.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct OccupancyParams {
    /// Added to the end voxel of a ray (positive).
    pub hit: f32,
    /// Added to each voxel a ray crosses before its end (negative).
    pub miss: f32,
    /// Lower clamp of a voxel's log-odds.
    pub clamp_min: f32,
    /// Upper clamp of a voxel's log-odds.
    pub clamp_max: f32,
    /// A known voxel with log-odds at or above this is occupied, below it free.
    pub occupied_threshold: f32,
    /// Rays longer than this (metres) insert free space up to it and no hit; `None`: no limit.
    pub max_range: Option<f64>,
}

impl Default for OccupancyParams {
    fn default() -> Self {
        OccupancyParams {
            hit: 0.85,
            miss: -0.4,
            clamp_min: -2.0,
            clamp_max: 3.5,
            occupied_threshold: 0.0,
            max_range: None,
        }
    }
}

impl OccupancyParams {
    /// The log-odds of a probability, `log(p / (1 - p))`.
    pub fn log_odds(p: f64) -> f64 {
        (p / (1.0 - p)).ln()
    }

    fn validate(&self) -> Result<Fixed, ExploreError> {
        let all = [
            self.hit,
            self.miss,
            self.clamp_min,
            self.clamp_max,
            self.occupied_threshold,
        ];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(ExploreError::InvalidParams("every parameter must be finite"));
        }
        if all.iter().any(|v| v.abs() > 30.0) {
            return Err(ExploreError::InvalidParams("log-odds must lie within [-30, 30]"));
        }
        if self.hit <= 0.0 || self.miss >= 0.0 {
            return Err(ExploreError::InvalidParams("hit must be positive and miss negative"));
        }
        if self.clamp_min >= self.clamp_max {
            return Err(ExploreError::InvalidParams("clamp_min must be below clamp_max"));
        }
        if let Some(r) = self.max_range {
            if r.is_nan() || r <= 0.0 {
                return Err(ExploreError::InvalidParams("max_range must be positive"));
            }
        }
        let q = |v: f32| (v * SCALE).round() as i16;
        Ok(Fixed {
            hit: q(self.hit),
            miss: q(self.miss),
            min: q(self.clamp_min),
            max: q(self.clamp_max),
            threshold: q(self.occupied_threshold),
        })
    }
}

/// The parameters in storage units.
#[derive(Copy, Clone, Debug)]
struct Fixed {
    hit: i16,
    miss: i16,
    min: i16,
    max: i16,
    threshold: i16,
}

/// What one [`OccupancyMap::insert_points`] call did.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct InsertStats {
    /// Points offered.
    pub points: usize,
    /// Points skipped because they are not finite.
    pub skipped: usize,
    /// Rays whose end voxel was inside the grid and within range (hits).
    pub hits: usize,
    /// Distinct voxels updated as occupied.
    pub occupied_updates: usize,
    /// Distinct voxels updated as free.
    pub free_updates: usize,
}

/// How many voxels are in each state.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct MapCounts {
    /// Never observed.
    pub unknown: usize,
    /// Known free.
    pub free: usize,
    /// Known occupied.
    pub occupied: usize,
}

impl MapCounts {
    /// All voxels.
    pub fn total(&self) -> usize {
        self.unknown + self.free + self.occupied
    }

    /// The fraction of voxels observed (free or occupied), in `[0, 1]`.
    pub fn explored_fraction(&self) -> f64 {
        let t = self.total();
        if t == 0 {
            0.0
        } else {
            (self.free + self.occupied) as f64 / t as f64
        }
    }
}

/// A voxel set for one frame: a bitset plus the list of set indices (to clear it cheaply).
#[derive(Clone, Debug)]
pub(crate) struct VoxelSet {
    bits: Vec<u64>,
    list: Vec<u32>,
}

impl VoxelSet {
    pub(crate) fn new(voxels: usize) -> VoxelSet {
        VoxelSet {
            bits: vec![0; voxels.div_ceil(64)],
            list: Vec::new(),
        }
    }

    /// Inserts `i`; returns whether it was new.
    #[inline(always)]
    pub(crate) fn insert(&mut self, i: usize) -> bool {
        let (w, b) = (i >> 6, 1u64 << (i & 63));
        // `i` comes from a walk or a voxel lookup of the same grid: always in range.
        let word = &mut self.bits[w];
        if *word & b == 0 {
            *word |= b;
            self.list.push(i as u32);
            true
        } else {
            false
        }
    }

    #[inline(always)]
    pub(crate) fn contains(&self, i: usize) -> bool {
        self.bits[i >> 6] & (1u64 << (i & 63)) != 0
    }

    pub(crate) fn indices(&self) -> &[u32] {
        &self.list
    }

    pub(crate) fn len(&self) -> usize {
        self.list.len()
    }

    /// The largest index + 1 this set can hold.
    pub(crate) fn capacity_voxels(&self) -> usize {
        self.bits.len() * 64
    }

    pub(crate) fn clear(&mut self) {
        for &i in &self.list {
            self.bits[i as usize >> 6] = 0;
        }
        self.list.clear();
    }
}

/// A dense log-odds occupancy grid; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct OccupancyMap {
    spec: GridSpec,
    params: OccupancyParams,
    fixed: Fixed,
    cells: Vec<i16>,
    occupied_set: VoxelSet,
    free_set: VoxelSet,
    world_points: Vec<[f32; 3]>,
}

impl OccupancyMap {
    /// An all-unknown map over `spec` with the sensor model `params` (validated here).
    pub fn new(spec: GridSpec, params: OccupancyParams) -> Result<OccupancyMap, ExploreError> {
        let fixed = params.validate()?;
        let n = spec.voxel_count();
        Ok(OccupancyMap {
            spec,
            params,
            fixed,
            cells: vec![UNKNOWN; n],
            occupied_set: VoxelSet::new(n),
            free_set: VoxelSet::new(n),
            world_points: Vec::new(),
        })
    }

    /// The seed's work cell ([`GridSpec::work_cell`]) with OctoMap's default sensor model.
    pub fn work_cell() -> OccupancyMap {
        OccupancyMap::new(GridSpec::work_cell(), OccupancyParams::default()).expect("the defaults are valid")
    }

    /// The grid geometry.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// The sensor model.
    pub fn params(&self) -> &OccupancyParams {
        &self.params
    }

    /// Forgets every observation.
    pub fn clear(&mut self) {
        self.cells.fill(UNKNOWN);
    }

    /// The log-odds of the voxel with linear index `index`, `None` when unknown or outside.
    pub fn log_odds_at(&self, index: usize) -> Option<f32> {
        match self.cells.get(index) {
            Some(&v) if v != UNKNOWN => Some(v as f32 / SCALE),
            _ => None,
        }
    }

    /// The state of the voxel with linear index `index` (outside the grid: unknown).
    #[inline(always)]
    pub fn state_at(&self, index: usize) -> Occupancy {
        match self.cells.get(index) {
            None | Some(&UNKNOWN) => Occupancy::Unknown,
            Some(&v) if v >= self.fixed.threshold => Occupancy::Occupied,
            Some(_) => Occupancy::Free,
        }
    }

    /// The state of voxel `v` (outside the grid: unknown).
    pub fn state(&self, v: [u32; 3]) -> Occupancy {
        if (0..3).any(|a| v[a] >= self.spec.dims()[a]) {
            return Occupancy::Unknown;
        }
        self.state_at(self.spec.index(v))
    }

    /// The state of the voxel holding world point `p` (outside the grid: unknown).
    pub fn state_of_point(&self, p: [f64; 3]) -> Occupancy {
        match self.spec.voxel_of(p) {
            Some(v) => self.state_at(self.spec.index(v)),
            None => Occupancy::Unknown,
        }
    }

    /// Counts the voxels in each state (one pass over the grid).
    pub fn counts(&self) -> MapCounts {
        let t = self.fixed.threshold;
        let mut c = MapCounts::default();
        for &v in &self.cells {
            if v == UNKNOWN {
                c.unknown += 1;
            } else if v >= t {
                c.occupied += 1;
            } else {
                c.free += 1;
            }
        }
        c
    }

    /// The fraction of voxels observed, [`MapCounts::explored_fraction`].
    pub fn explored_fraction(&self) -> f64 {
        self.counts().explored_fraction()
    }

    /// The centres of the occupied voxels (world, metres).
    pub fn occupied_centers(&self) -> Vec<[f64; 3]> {
        let t = self.fixed.threshold;
        (0..self.cells.len())
            .filter(|&i| self.cells[i] != UNKNOWN && self.cells[i] >= t)
            .map(|i| self.spec.center(self.spec.voxel(i)))
            .collect()
    }

    /// Inserts one frame: the world `points` measured from the sensor at `origin`. Each voxel
    /// is updated at most once (see the [module docs](self)); non-finite points are skipped
    /// and counted. Fails only for a non-finite origin.
    pub fn insert_points(&mut self, origin: [f64; 3], points: &[[f32; 3]]) -> Result<InsertStats, ExploreError> {
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(ExploreError::NonFiniteOrigin { origin });
        }
        let spec = self.spec;
        let max_range = self.params.max_range;
        let mut stats = InsertStats {
            points: points.len(),
            ..InsertStats::default()
        };
        let to_f64 = |p: &[f32; 3]| [p[0] as f64, p[1] as f64, p[2] as f64];

        // Pass 1: the end voxels (occupied set).
        for p in points {
            let p = to_f64(p);
            if p.iter().any(|v| !v.is_finite()) {
                stats.skipped += 1;
                continue;
            }
            if let Some(r) = max_range {
                if dist(origin, p) > r {
                    continue;
                }
            }
            if let Some(v) = spec.voxel_of(p) {
                stats.hits += 1;
                self.occupied_set.insert(spec.index(v));
            }
        }
        // Pass 2: the voxels crossed (free set); a hit's own end voxel is left out by the
        // occupied-wins rule below.
        let free = &mut self.free_set;
        for p in points {
            let mut p = to_f64(p);
            if p.iter().any(|v| !v.is_finite()) {
                continue;
            }
            if let Some(r) = max_range {
                let d = dist(origin, p);
                if d > r {
                    let s = r / d;
                    p = std::array::from_fn(|a| origin[a] + s * (p[a] - origin[a]));
                }
            }
            spec.walk(origin, p, |i| {
                free.insert(i);
                true
            });
        }
        // Apply: occupied wins over free; each voxel once.
        let f = self.fixed;
        let cells = &mut self.cells;
        for &i in self.occupied_set.indices() {
            let c = &mut cells[i as usize];
            let cur = if *c == UNKNOWN { 0 } else { *c };
            *c = cur.saturating_add(f.hit).clamp(f.min, f.max);
        }
        for &i in self.free_set.indices() {
            if self.occupied_set.contains(i as usize) {
                continue;
            }
            stats.free_updates += 1;
            let c = &mut cells[i as usize];
            let cur = if *c == UNKNOWN { 0 } else { *c };
            *c = cur.saturating_add(f.miss).clamp(f.min, f.max);
        }
        stats.occupied_updates = self.occupied_set.len();
        self.occupied_set.clear();
        self.free_set.clear();
        Ok(stats)
    }

    /// Inserts one frame given as a [`PointBatchView`] (world points and the sensor origin,
    /// as the fuser delivers them).
    pub fn insert_batch(&mut self, batch: PointBatchView<'_>) -> Result<InsertStats, ExploreError> {
        self.insert_points(batch.origin, batch.points)
    }

    /// Inserts one range image: maps its valid cells to the world with `model` at
    /// `world_t_sensor` (the unified mapping of `syncscan_core::range`), then inserts them from
    /// the sensor's origin. Invalid cells (no return) insert nothing.
    pub fn insert_range_image(
        &mut self,
        model: &RangeModel,
        image: RangeImageView<'_>,
        world_t_sensor: &Pose,
    ) -> Result<InsertStats, ExploreError> {
        let mut pts = std::mem::take(&mut self.world_points);
        pts.resize(image.data().len(), [0.0; 3]);
        let n = range::map_to_world(model, image, world_t_sensor, &mut pts);
        let result = match n {
            Ok(n) => {
                let t = world_t_sensor.translation();
                self.insert_points([t.x, t.y, t.z], &pts[..n])
            }
            Err(e) => Err(e.into()),
        };
        self.world_points = pts;
        result
    }

    /// Copies the stored log-odds of another map over the same grid into this one (used to
    /// reset a planner's scratch map without reallocating).
    pub fn copy_from(&mut self, other: &OccupancyMap) -> Result<(), ExploreError> {
        if self.spec != other.spec {
            return Err(ExploreError::GridMismatch("copy_from needs the same grid"));
        }
        self.cells.copy_from_slice(&other.cells);
        Ok(())
    }
}

#[inline(always)]
fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> OccupancyMap {
        OccupancyMap::new(
            GridSpec::new([0.0; 3], 0.1, [20, 10, 10]).unwrap(),
            OccupancyParams::default(),
        )
        .unwrap()
    }

    #[test]
    fn one_ray_marks_free_then_occupied() {
        let mut m = small();
        let st = m.insert_points([0.05, 0.55, 0.55], &[[1.55, 0.55, 0.55]]).unwrap();
        assert_eq!(st.hits, 1);
        assert_eq!(st.free_updates, 15);
        assert_eq!(st.occupied_updates, 1);
        for x in 0..15 {
            assert_eq!(m.state([x, 5, 5]), Occupancy::Free, "x = {x}");
            assert!((m.log_odds_at(m.spec().index([x, 5, 5])).unwrap() + 0.4).abs() < 1e-6);
        }
        assert_eq!(m.state([15, 5, 5]), Occupancy::Occupied);
        assert_eq!(m.state([16, 5, 5]), Occupancy::Unknown);
        let c = m.counts();
        assert_eq!((c.free, c.occupied, c.total()), (15, 1, 2000));
    }

    #[test]
    fn clamping_and_change_of_mind() {
        let mut m = small();
        let end = [[1.05f32, 0.55, 0.55]];
        for _ in 0..20 {
            m.insert_points([0.05, 0.55, 0.55], &end).unwrap();
        }
        let i = m.spec().index([10, 5, 5]);
        assert_eq!(m.log_odds_at(i), Some(3.5));
        assert_eq!(m.log_odds_at(m.spec().index([3, 5, 5])), Some(-2.0));
        // The obstacle goes away: rays now pass through to x = 1.85. From 3.5, nine misses of
        // -0.4 bring it to -0.1 (free).
        for k in 0..9 {
            assert_eq!(m.state_at(i), Occupancy::Occupied, "after {k} misses");
            m.insert_points([0.05, 0.55, 0.55], &[[1.85, 0.55, 0.55]]).unwrap();
        }
        assert_eq!(m.state_at(i), Occupancy::Free);
    }

    #[test]
    fn each_voxel_updated_once_per_frame_and_occupied_wins() {
        let mut m = small();
        // Two rays along the same line: the first ends where the second passes through.
        let st = m
            .insert_points(
                [0.05, 0.55, 0.55],
                &[[0.55, 0.55, 0.55], [1.05, 0.55, 0.55], [1.05, 0.55, 0.55]],
            )
            .unwrap();
        assert_eq!(st.hits, 3);
        assert_eq!(st.occupied_updates, 2);
        assert_eq!(st.free_updates, 9); // x = 0..=10 minus the two end voxels
        assert_eq!(m.log_odds_at(m.spec().index([5, 5, 5])), Some(0.85));
        assert_eq!(m.log_odds_at(m.spec().index([2, 5, 5])), Some(-0.4));
    }

    #[test]
    fn max_range_outside_points_and_bad_input() {
        let params = OccupancyParams {
            max_range: Some(0.5),
            ..OccupancyParams::default()
        };
        let mut m = OccupancyMap::new(GridSpec::new([0.0; 3], 0.1, [20, 10, 10]).unwrap(), params).unwrap();
        let st = m
            .insert_points([0.05, 0.55, 0.55], &[[1.55, 0.55, 0.55], [f32::NAN, 0.0, 0.0]])
            .unwrap();
        assert_eq!((st.hits, st.skipped), (0, 1));
        assert_eq!(m.state([5, 5, 5]), Occupancy::Free);
        assert_eq!(m.state([6, 5, 5]), Occupancy::Unknown);
        assert_eq!(m.counts().occupied, 0);
        // An end point outside the grid: free up to the border, no hit.
        let mut m = small();
        let st = m.insert_points([0.05, 0.55, 0.55], &[[5.0, 0.55, 0.55]]).unwrap();
        assert_eq!((st.hits, st.free_updates), (0, 20));
        assert!(matches!(
            m.insert_points([f64::NAN, 0.0, 0.0], &[]),
            Err(ExploreError::NonFiniteOrigin { .. })
        ));
        let bad = OccupancyParams {
            hit: -1.0,
            ..OccupancyParams::default()
        };
        assert!(OccupancyMap::new(*m.spec(), bad).is_err());
        let bad = OccupancyParams {
            clamp_min: 4.0,
            ..OccupancyParams::default()
        };
        assert!(OccupancyMap::new(*m.spec(), bad).is_err());
    }

    #[test]
    fn range_image_insertion_uses_the_unified_mapping() {
        let mut m = small();
        let model = RangeModel::Pinhole {
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            z_depth: false,
        };
        // Sensor at (0.05, 0.55, 0.55) looking along +x (z of the sensor = world x).
        let pose = Pose::new(
            nalgebra::Vector3::new(0.05, 0.55, 0.55),
            nalgebra::UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
        );
        let img = syncscan_core::RangeImage::from_vec(1, 2, vec![1.0, f32::NAN]).unwrap();
        let st = m.insert_range_image(&model, img.view(), &pose).unwrap();
        assert_eq!(st.points, 1);
        assert_eq!(m.state_of_point([1.05, 0.55, 0.55]), Occupancy::Occupied);
        assert_eq!(m.state_of_point([0.55, 0.55, 0.55]), Occupancy::Free);
        let bad = RangeModel::Pinhole {
            fx: 0.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            z_depth: false,
        };
        assert!(matches!(
            m.insert_range_image(&bad, img.view(), &pose),
            Err(ExploreError::Mapping(_))
        ));
    }
}
