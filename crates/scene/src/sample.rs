//! [`SurfaceSampler`]: area-uniform random points with normals on a scene's surfaces, the
//! ground truth that reconstructions are compared with (together with
//! [`Scene::distance`](crate::Scene::distance) for the other direction).

use rand::Rng;

use crate::error::SceneError;
use crate::math::Vec3;
use crate::scene::Scene;

/// One ground-truth surface point.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct SurfacePoint {
    /// World point.
    pub point: Vec3,
    /// Outward unit normal (world).
    pub normal: Vec3,
    /// Index of the object in [`Scene::objects`].
    pub object: usize,
}

/// Draws area-uniform points from some or all surfaces of a scene.
#[derive(Clone, Debug)]
pub struct SurfaceSampler<'s> {
    scene: &'s Scene,
    objects: Vec<usize>,
    cdf: Vec<f64>,
}

impl<'s> SurfaceSampler<'s> {
    /// A sampler over every surface of `scene`.
    pub fn new(scene: &'s Scene) -> Result<Self, SceneError> {
        Self::filtered(scene, |_| true)
    }

    /// A sampler over the surfaces whose index satisfies `keep` (for example one instance's
    /// parts, or everything but the floor).
    pub fn filtered(scene: &'s Scene, keep: impl Fn(usize) -> bool) -> Result<Self, SceneError> {
        let objects: Vec<usize> = (0..scene.objects().len()).filter(|k| keep(*k)).collect();
        let mut acc = 0.0;
        let cdf: Vec<f64> = objects
            .iter()
            .map(|&k| {
                acc += scene.objects()[k].area();
                acc
            })
            .collect();
        if acc <= 0.0 {
            return Err(SceneError::NoSurface);
        }
        Ok(SurfaceSampler { scene, objects, cdf })
    }

    /// The total sampled area, m².
    pub fn area(&self) -> f64 {
        self.cdf.last().copied().unwrap_or(0.0)
    }

    /// One area-uniform point.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> SurfacePoint {
        let r = rng.random_range(0.0..self.area());
        let i = self.cdf.partition_point(|c| *c <= r).min(self.cdf.len() - 1);
        let k = self.objects[i];
        let o = &self.scene.objects()[k];
        let (p, n) = o.shape.sample(rng);
        SurfacePoint {
            point: o.to_world(&p),
            normal: o.dir_to_world(&n),
            object: k,
        }
    }

    /// `n` area-uniform points.
    pub fn sample_n<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<SurfacePoint> {
        (0..n).map(|_| self.sample(rng)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Material, Shape};
    use nalgebra::{UnitQuaternion, Vector3};
    use rand::SeedableRng;
    use syncscan_core::Pose;

    #[test]
    fn objects_get_points_in_proportion_to_their_area() {
        let mut s = Scene::new();
        let at = |x: f64| Pose::new(Vector3::new(x, 0.0, 0.0), UnitQuaternion::identity());
        s.add(
            "big",
            "ball",
            Shape::Sphere { radius: 2.0 },
            at(0.0),
            Material::default(),
        )
        .unwrap();
        s.add(
            "small",
            "ball",
            Shape::Sphere { radius: 1.0 },
            at(5.0),
            Material::default(),
        )
        .unwrap();
        let sampler = SurfaceSampler::new(&s).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        let pts = sampler.sample_n(10000, &mut rng);
        let small = pts.iter().filter(|p| p.object == 1).count() as f64 / 1e4;
        assert!((small - 0.2).abs() < 0.02, "{small}");
        for p in &pts {
            assert!(s.distance(&p.point).unwrap().distance < 1e-4);
        }
        assert!(matches!(
            SurfaceSampler::filtered(&s, |_| false),
            Err(SceneError::NoSurface)
        ));
    }
}
