//! Small f32 geometry used by the ray caster: [`Vec3`], [`Ray`] and [`Aabb`].
//!
//! The scene works in f32 metres: a scene spans a few metres, where f32 resolves well below a
//! micrometre, and f32 halves the memory traffic of the BVH. Poses come in as the core crate's
//! f64 [`Pose`] and are converted once per object or per sensor reading.

use nalgebra::{Isometry3, Point3, Vector3};
use syncscan_core::Pose;

/// A 3-vector of f32 (nalgebra).
pub type Vec3 = Vector3<f32>;

/// A ray `origin + t * dir`, `t >= 0`. `dir` should be unit length so that `t` is metres.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Ray {
    /// Start point.
    pub origin: Vec3,
    /// Direction (unit length for metric `t`).
    pub dir: Vec3,
}

impl Ray {
    /// A ray from an origin and a direction (normalized here; a zero direction stays zero and
    /// hits nothing).
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        let n = dir.norm();
        let dir = if n > 0.0 { dir / n } else { dir };
        Ray { origin, dir }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }

    /// This ray mapped by a rigid transform.
    pub fn transformed(&self, iso: &Isometry3<f32>) -> Ray {
        Ray {
            origin: iso.transform_point(&Point3::from(self.origin)).coords,
            dir: iso.transform_vector(&self.dir),
        }
    }
}

/// An axis-aligned bounding box; `min > max` on some axis means empty.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (the identity of [`Aabb::union`]).
    pub fn empty() -> Aabb {
        Aabb {
            min: Vec3::repeat(f32::INFINITY),
            max: Vec3::repeat(f32::NEG_INFINITY),
        }
    }

    /// Whether the box contains no point.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y || self.min.z > self.max.z
    }

    /// The box grown to contain `p`.
    pub fn grow(&mut self, p: &Vec3) {
        self.min = self.min.inf(p);
        self.max = self.max.sup(p);
    }

    /// The smallest box holding both.
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.inf(&o.min),
            max: self.max.sup(&o.max),
        }
    }

    /// Surface area (0 for an empty box).
    pub fn area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let d = self.max - self.min;
        2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
    }

    /// The centre.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// The box of this box's eight corners mapped by `iso`.
    pub fn transformed(&self, iso: &Isometry3<f32>) -> Aabb {
        let mut out = Aabb::empty();
        if self.is_empty() {
            return out;
        }
        for k in 0..8 {
            let c = Vec3::new(
                if k & 1 == 0 { self.min.x } else { self.max.x },
                if k & 2 == 0 { self.min.y } else { self.max.y },
                if k & 4 == 0 { self.min.z } else { self.max.z },
            );
            out.grow(&iso.transform_point(&Point3::from(c)).coords);
        }
        out
    }

    /// Entry and exit parameters of `ray` (with `inv_dir = 1 / ray.dir`) within `[0, t_max]`.
    #[inline(always)]
    pub fn slab(&self, origin: &Vec3, inv_dir: &Vec3, t_max: f32) -> Option<(f32, f32)> {
        let t1 = (self.min - origin).component_mul(inv_dir);
        let t2 = (self.max - origin).component_mul(inv_dir);
        let tmin = t1.inf(&t2).max().max(0.0);
        let tmax = t1.sup(&t2).min().min(t_max);
        (tmin <= tmax).then_some((tmin, tmax))
    }

    /// Squared distance from `p` to the box (0 inside).
    pub fn distance_sq(&self, p: &Vec3) -> f32 {
        let d = (self.min - p).sup(&(p - self.max)).sup(&Vec3::zeros());
        d.norm_squared()
    }
}

/// `1 / c` per component, with magnitudes capped at `1e30` instead of reaching infinity, so
/// that slab tests never compute `0 * inf = NaN` for a ray lying exactly in a box's face plane,
/// and `origin * inv` cannot overflow for any scene within 1e8 m.
#[inline(always)]
pub fn safe_inv(d: &Vec3) -> Vec3 {
    d.map(|c| if c.abs() < 1e-30 { 1e30f32.copysign(c) } else { 1.0 / c })
}

/// A core [`Pose`] as an f32 isometry.
pub fn iso32(pose: &Pose) -> Isometry3<f32> {
    pose.0.cast::<f32>()
}
