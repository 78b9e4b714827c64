//! Next-best-view planning: candidate sensor poses within the robot's reach, scored by the
//! expected information gain of a view.
//!
//! # Method
//! Volumetric information gain in the sense of Connolly's next best view (C. Connolly, *The
//! determination of next best views*, ICRA 1985) and of the stochastic sensor model used for
//! the 3D-Modeller's exploration (seed, section VIII-B and its reference 13): a view is worth
//! the unknown volume it is expected to observe.
//!
//! - A [`ViewModel`] is a reduced set of the range sensor's rays (every `stride`-th row and
//!   column of its [`RangeModel`]) with its usable range.
//! - [`NbvPlanner::gain`] casts these rays from a candidate pose through the current map with
//!   the same 3D DDA as insertion, and sums, over the distinct unknown voxels passed before the
//!   first occupied one, the probability that the sensor measures at that distance
//!   ([`ViewModel::detection`]: 1 inside the working range, falling linearly to 0 over the last
//!   `falloff` part of it). Rays stop at the first occupied voxel (occlusion) and at the end of
//!   the range. Each voxel counts once per candidate, so overlapping rays near the sensor do
//!   not inflate the score. The result is in m³.
//! - [`Reach`] is the set of sensor positions the robot can take (a spherical shell around its
//!   shoulder, cut by height limits); [`Reach::sample`] draws candidate poses there, each
//!   looking at a random point of the work cell, and drops those whose position is not known
//!   free in the map (the robot only moves through space it has seen empty).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::Rng;
use syncscan_core::{Pose, RangeModel};

use crate::explore::map::{Occupancy, OccupancyMap, VoxelSet};
use crate::explore::ExploreError;

/// The rays a planner casts for one view, in the sensor frame, with the sensor's range.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewModel {
    rays: Vec<[f64; 3]>,
    min_range: f64,
    max_range: f64,
    falloff: f64,
}

impl ViewModel {
    /// Every `stride`-th row and column of an `nu x nv` sensor described by `model`, usable
    /// from `min_range` to `max_range` metres, with detection falling off linearly over the last
    /// `falloff` fraction (in `[0, 1]`) of the range.
    pub fn from_range_model(
        model: &RangeModel,
        nu: u32,
        nv: u32,
        stride: u32,
        min_range: f64,
        max_range: f64,
        falloff: f64,
    ) -> Result<ViewModel, ExploreError> {
        model.validate(nu, nv)?;
        if stride == 0 {
            return Err(ExploreError::InvalidOption("ray stride must be at least 1"));
        }
        if !(min_range >= 0.0 && max_range > min_range && max_range.is_finite()) {
            return Err(ExploreError::InvalidOption("need 0 <= min_range < max_range < inf"));
        }
        if !(0.0..=1.0).contains(&falloff) {
            return Err(ExploreError::InvalidOption("falloff must lie in [0, 1]"));
        }
        let mut rays = Vec::new();
        for i in (0..nu).step_by(stride as usize) {
            for j in (0..nv).step_by(stride as usize) {
                if let Some((_, d)) = model.ray(i, j, nv) {
                    if d.iter().all(|v| v.is_finite()) {
                        rays.push(d);
                    }
                }
            }
        }
        if rays.is_empty() {
            return Err(ExploreError::InvalidOption("the sensor model has no usable rays"));
        }
        Ok(ViewModel {
            rays,
            min_range,
            max_range,
            falloff,
        })
    }

    /// The unit ray directions in the sensor frame.
    pub fn rays(&self) -> &[[f64; 3]] {
        &self.rays
    }

    /// The far end of the working range (metres).
    pub fn max_range(&self) -> f64 {
        self.max_range
    }

    /// The probability that the sensor returns a measurement at distance `d` (metres): 0
    /// below `min_range` and beyond `max_range`, 1 in between except for a linear fall-off
    /// over the last `falloff` fraction of the range.
    pub fn detection(&self, d: f64) -> f64 {
        if d < self.min_range || d > self.max_range {
            return 0.0;
        }
        let knee = self.max_range - self.falloff * (self.max_range - self.min_range);
        if d <= knee || self.max_range <= knee {
            1.0
        } else {
            (self.max_range - d) / (self.max_range - knee)
        }
    }
}

/// The expected information of one view.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct ViewGain {
    /// Distinct unknown voxels the rays reach before an occupied one.
    pub unknown_voxels: usize,
    /// Their volume weighted by the detection probability, m³: the score.
    pub expected_volume: f64,
}

/// Scores candidate views against a map; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct NbvPlanner {
    view: ViewModel,
    seen: Option<VoxelSet>,
}

impl NbvPlanner {
    /// A planner for a sensor with this reduced ray set.
    pub fn new(view: ViewModel) -> NbvPlanner {
        NbvPlanner { view, seen: None }
    }

    /// The ray set.
    pub fn view(&self) -> &ViewModel {
        &self.view
    }

    /// The expected information gain of placing the sensor at `world_t_sensor`.
    pub fn gain(&mut self, map: &OccupancyMap, world_t_sensor: &Pose) -> ViewGain {
        let spec = *map.spec();
        let seen = match &mut self.seen {
            Some(s) if s.capacity_voxels() >= spec.voxel_count() => s,
            slot => slot.insert(VoxelSet::new(spec.voxel_count())),
        };
        let o = world_t_sensor.translation();
        let origin = [o.x, o.y, o.z];
        let res = spec.resolution();
        let mut weighted = 0.0;
        for r in &self.view.rays {
            let d = world_t_sensor.transform_vector(&Vector3::new(r[0], r[1], r[2]));
            let end = [
                origin[0] + self.view.max_range * d.x,
                origin[1] + self.view.max_range * d.y,
                origin[2] + self.view.max_range * d.z,
            ];
            spec.walk(origin, end, |i| match map.state_at(i) {
                Occupancy::Occupied => false,
                Occupancy::Free => true,
                Occupancy::Unknown => {
                    if seen.insert(i) {
                        let c = spec.center(spec.voxel(i));
                        let dist =
                            ((c[0] - origin[0]).powi(2) + (c[1] - origin[1]).powi(2) + (c[2] - origin[2]).powi(2))
                                .sqrt();
                        weighted += self.view.detection(dist);
                    }
                    true
                }
            });
        }
        let gain = ViewGain {
            unknown_voxels: seen.len(),
            expected_volume: weighted * res * res * res,
        };
        seen.clear();
        gain
    }

    /// The candidates that gain something (expected volume above 0), best first, as
    /// `(index into candidates, gain)`; ties keep the candidates' order. The first is what
    /// [`NbvPlanner::best`] picks; a robot that refuses it is sent the next.
    pub fn rank(&mut self, map: &OccupancyMap, candidates: &[Pose]) -> Vec<(usize, ViewGain)> {
        let mut scored: Vec<(usize, ViewGain)> = candidates
            .iter()
            .enumerate()
            .map(|(k, c)| (k, self.gain(map, c)))
            .filter(|(_, g)| g.expected_volume > 0.0)
            .collect();
        // Stable: equal gains stay in candidate order.
        scored.sort_by(|a, b| b.1.expected_volume.total_cmp(&a.1.expected_volume));
        scored
    }

    /// The candidate with the largest expected gain and that gain; `None` for no candidates.
    /// Ties go to the earlier candidate.
    pub fn best(&mut self, map: &OccupancyMap, candidates: &[Pose]) -> Option<(usize, ViewGain)> {
        let mut best: Option<(usize, ViewGain)> = None;
        for (k, c) in candidates.iter().enumerate() {
            let g = self.gain(map, c);
            if best.is_none_or(|(_, b)| g.expected_volume > b.expected_volume) {
                best = Some((k, g));
            }
        }
        best
    }
}

/// A sensor pose at `eye` whose optical axis (`z`) points at `target`, with image rows (`y`)
/// pointing down as far as possible (the camera convention of [`RangeModel::Pinhole`]).
/// `None` when `eye == target` or either is not finite.
pub fn look_at(eye: [f64; 3], target: [f64; 3]) -> Option<Pose> {
    let e = Vector3::from(eye);
    let z = Vector3::from(target) - e;
    let n = z.norm();
    if !(n > 1e-9 && n.is_finite()) {
        return None;
    }
    let z = z / n;
    let up = if z.z.abs() > 0.99 { Vector3::y() } else { Vector3::z() };
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(Pose::new(e, UnitQuaternion::from_rotation_matrix(&rot)))
}

/// Where the robot can put the sensor: positions at a distance in `[min_reach, max_reach]`
/// from `shoulder`, with height in `[min_z, max_z]` (world metres).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Reach {
    /// Centre of the reachable shell (the arm's shoulder), world.
    pub shoulder: [f64; 3],
    /// Nearest reachable distance from the shoulder.
    pub min_reach: f64,
    /// Farthest reachable distance from the shoulder.
    pub max_reach: f64,
    /// Lowest sensor height.
    pub min_z: f64,
    /// Highest sensor height.
    pub max_z: f64,
}

impl Reach {
    /// A robot arm standing beside the table of the built-in `workcell` scene: shoulder at
    /// (0, -0.9, 0.9) m, reach 0.3 to 1.2 m, sensor between 0.3 and 1.9 m high.
    pub fn workcell_arm() -> Reach {
        Reach {
            shoulder: [0.0, -0.9, 0.9],
            min_reach: 0.3,
            max_reach: 1.2,
            min_z: 0.3,
            max_z: 1.9,
        }
    }

    /// Checks the limits.
    pub fn validate(&self) -> Result<(), ExploreError> {
        let all = [self.min_reach, self.max_reach, self.min_z, self.max_z];
        if all.iter().chain(self.shoulder.iter()).any(|v| !v.is_finite()) {
            return Err(ExploreError::InvalidOption("reach limits must be finite"));
        }
        if !(0.0 <= self.min_reach && self.min_reach < self.max_reach && self.min_z < self.max_z) {
            return Err(ExploreError::InvalidOption(
                "need 0 <= min_reach < max_reach and min_z < max_z",
            ));
        }
        Ok(())
    }

    /// Whether `p` is reachable.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let d =
            ((p[0] - self.shoulder[0]).powi(2) + (p[1] - self.shoulder[1]).powi(2) + (p[2] - self.shoulder[2]).powi(2))
                .sqrt();
        d >= self.min_reach && d <= self.max_reach && p[2] >= self.min_z && p[2] <= self.max_z
    }

    /// Draws up to `count` candidate sensor poses: positions uniform in the reachable set whose
    /// voxel is known free in `map` (positions outside the map are refused), each looking at a
    /// point drawn uniformly in the map's lower `look_height` metres. Gives up after
    /// `50 * count` draws, so the result may be shorter (empty when nothing reachable is free).
    pub fn sample<R: Rng + ?Sized>(
        &self,
        map: &OccupancyMap,
        count: usize,
        look_height: f64,
        rng: &mut R,
    ) -> Result<Vec<Pose>, ExploreError> {
        self.validate()?;
        if look_height.is_nan() || look_height <= 0.0 {
            return Err(ExploreError::InvalidOption("look_height must be positive"));
        }
        let (lo, hi) = (map.spec().origin(), map.spec().max_corner());
        let r = self.max_reach;
        let mut out = Vec::with_capacity(count);
        for _ in 0..count.saturating_mul(50) {
            if out.len() >= count {
                break;
            }
            let p = [
                self.shoulder[0] + rng.random_range(-r..=r),
                self.shoulder[1] + rng.random_range(-r..=r),
                self.shoulder[2] + rng.random_range(-r..=r),
            ];
            if !self.contains(p) || map.state_of_point(p) != Occupancy::Free {
                continue;
            }
            let top = (lo[2] + look_height).min(hi[2]);
            let target = [
                rng.random_range(lo[0]..hi[0]),
                rng.random_range(lo[1]..hi[1]),
                rng.random_range(lo[2]..top),
            ];
            if let Some(pose) = look_at(p, target) {
                out.push(pose);
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::grid::GridSpec;
    use crate::explore::map::OccupancyParams;
    use nalgebra::Point3;

    fn camera() -> ViewModel {
        let model = RangeModel::Pinhole {
            fx: 20.0,
            fy: 20.0,
            cx: 15.5,
            cy: 11.5,
            z_depth: false,
        };
        ViewModel::from_range_model(&model, 24, 32, 2, 0.1, 3.0, 0.2).unwrap()
    }

    #[test]
    fn look_at_points_the_optical_axis_and_keeps_rows_down() {
        let p = look_at([1.0, 2.0, 1.0], [3.0, 2.0, 1.0]).unwrap();
        let z = p.transform_vector(&Vector3::z());
        assert!((z - Vector3::x()).norm() < 1e-12);
        let y = p.transform_vector(&Vector3::y());
        assert!((y + Vector3::z()).norm() < 1e-12, "rows point down: {y:?}");
        let q = p.inverse().transform_point(&Point3::new(3.0, 2.0, 1.0));
        assert!((q.coords - Vector3::new(0.0, 0.0, 2.0)).norm() < 1e-12);
        // Straight down still works.
        let d = look_at([0.0, 0.0, 2.0], [0.0, 0.0, 0.0]).unwrap();
        assert!((d.transform_vector(&Vector3::z()) + Vector3::z()).norm() < 1e-12);
        assert!(look_at([0.0; 3], [0.0; 3]).is_none());
    }

    #[test]
    fn detection_model() {
        let v = camera();
        assert_eq!(v.detection(0.05), 0.0);
        assert_eq!(v.detection(1.0), 1.0);
        assert!((v.detection(2.71) - 0.5).abs() < 1e-9);
        assert_eq!(v.detection(3.1), 0.0);
        let m = RangeModel::Pinhole {
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            z_depth: false,
        };
        assert!(ViewModel::from_range_model(&m, 2, 2, 0, 0.1, 1.0, 0.0).is_err());
        assert!(ViewModel::from_range_model(&m, 2, 2, 1, 1.0, 0.5, 0.0).is_err());
    }

    #[test]
    fn gain_prefers_unknown_space_and_respects_occlusion() {
        let spec = GridSpec::new([0.0; 3], 0.05, [80, 80, 20]).unwrap();
        let eye = [1.0, 2.0, 0.5];
        let mut planner = NbvPlanner::new(camera());
        let look_back = look_at(eye, [0.0, 2.0, 0.5]).unwrap();
        let look_ahead = look_at(eye, [3.0, 2.0, 0.5]).unwrap();
        let fresh = OccupancyMap::new(spec, OccupancyParams::default()).unwrap();
        let g_fresh = planner.gain(&fresh, &look_ahead);
        assert!(
            g_fresh.unknown_voxels > 1000 && g_fresh.expected_volume > 0.0,
            "{g_fresh:?}"
        );
        // Repeatable: the scratch set is cleared between calls.
        assert_eq!(planner.gain(&fresh, &look_ahead), g_fresh);
        let (k, _) = planner.best(&fresh, &[look_back, look_ahead]).unwrap();
        assert_eq!(k, 1, "1 m of cell behind the eye, 3 m ahead");

        // Map A: everything behind the eye (x < 1) observed free by rays that leave the grid.
        let mut seen_back = OccupancyMap::new(spec, OccupancyParams::default()).unwrap();
        let mut pts = Vec::new();
        for a in 0..360 {
            for e in 0..180 {
                let (az, el) = ((a as f64 * 0.5 + 90.0).to_radians(), (e as f64 - 90.0).to_radians());
                let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
                pts.push([
                    (eye[0] + 4.0 * d[0]) as f32,
                    (eye[1] + 4.0 * d[1]) as f32,
                    (eye[2] + 4.0 * d[2]) as f32,
                ]);
            }
        }
        seen_back.insert_points(eye, &pts).unwrap();
        let g_back = planner.gain(&seen_back, &look_back);
        let g_ahead = planner.gain(&seen_back, &look_ahead);
        assert!(
            g_back.unknown_voxels * 20 < g_ahead.unknown_voxels,
            "{g_back:?} vs {g_ahead:?}"
        );
        let (k, _) = planner.best(&seen_back, &[look_back, look_ahead]).unwrap();
        assert_eq!(k, 1);

        // Map B: a wall 0.3 m ahead occludes what lies behind it.
        let mut walled = OccupancyMap::new(spec, OccupancyParams::default()).unwrap();
        let wall: Vec<[f32; 3]> = (0..200)
            .flat_map(|y| (0..100).map(move |z| [1.3f32, 1.0 + 0.01 * y as f32, 0.01 * z as f32]))
            .collect();
        walled.insert_points(eye, &wall).unwrap();
        let g_walled = planner.gain(&walled, &look_ahead);
        assert!(
            g_walled.unknown_voxels * 5 < g_fresh.unknown_voxels,
            "{g_walled:?} vs {g_fresh:?}"
        );
    }

    #[test]
    fn ranking_is_best_first_and_agrees_with_best() {
        let spec = GridSpec::new([0.0; 3], 0.05, [80, 80, 20]).unwrap();
        let map = OccupancyMap::new(spec, OccupancyParams::default()).unwrap();
        let eye = [1.0, 2.0, 0.5];
        let mut planner = NbvPlanner::new(camera());
        let back = look_at(eye, [0.0, 2.0, 0.5]).unwrap();
        let ahead = look_at(eye, [3.0, 2.0, 0.5]).unwrap();
        // Outside the grid, looking away from it: nothing to gain, left out.
        let away = look_at([10.0, 10.0, 10.0], [20.0, 20.0, 20.0]).unwrap();
        let c = [back, away, ahead, back];
        let r = planner.rank(&map, &c);
        let order: Vec<usize> = r.iter().map(|x| x.0).collect();
        assert_eq!(order, vec![2, 0, 3], "ahead first, then the two equal views in order");
        assert!(r.windows(2).all(|w| w[0].1.expected_volume >= w[1].1.expected_volume));
        assert_eq!(planner.best(&map, &c).map(|b| b.0), Some(r[0].0));
        assert_eq!(r[0].1, planner.gain(&map, &ahead));
        assert!(planner.rank(&map, &[away]).is_empty());
    }

    #[test]
    fn candidates_are_reachable_free_and_look_into_the_cell() {
        let spec = GridSpec::new([-2.0, -2.0, 0.0], 0.05, [80, 80, 40]).unwrap();
        let mut map = OccupancyMap::new(spec, OccupancyParams::default()).unwrap();
        let reach = Reach::workcell_arm();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        // Nothing is known free yet: no candidates.
        assert!(reach.sample(&map, 10, 1.5, &mut rng).unwrap().is_empty());
        // Sweep free space around the shoulder.
        let mut pts = Vec::new();
        for a in 0..360 {
            for e in -8..=8 {
                let (az, el) = ((a as f64).to_radians(), (e as f64 * 10.0).to_radians());
                let d = 1.8;
                pts.push([
                    (0.0 + d * el.cos() * az.cos()) as f32,
                    (-0.9 + d * el.cos() * az.sin()) as f32,
                    (0.9 + d * el.sin()) as f32,
                ]);
            }
        }
        map.insert_points([0.0, -0.9, 0.9], &pts).unwrap();
        let c = reach.sample(&map, 50, 1.5, &mut rng).unwrap();
        assert_eq!(c.len(), 50);
        for p in &c {
            let t = p.translation();
            assert!(reach.contains([t.x, t.y, t.z]));
            assert_eq!(map.state_of_point([t.x, t.y, t.z]), Occupancy::Free);
        }
        let bad = Reach {
            min_reach: 2.0,
            ..reach
        };
        assert!(bad.sample(&map, 1, 1.5, &mut rng).is_err());
    }

    use rand::SeedableRng;
}
