//! [`Scene`]: named objects (a [`Shape`] at a pose with a [`Material`]), with closest-hit ray
//! casts, occlusion tests, point-to-surface distances and the list of ground-truth objects.
//!
//! The world frame is z-up, in metres, the floor at `z = 0` in the built-in scenes.

use nalgebra::{Isometry3, Point3};
use syncscan_core::Pose;

use crate::error::SceneError;
use crate::math::{iso32, safe_inv, Aabb, Ray, Vec3};
use crate::shape::Shape;

/// How a surface responds to light.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Material {
    /// Diffuse reflectance at the range sensors' (near-infrared) wavelength, in `[0, 1]`.
    /// Range sensors drop cells whose returned signal (albedo times the cosine of incidence) is
    /// below their threshold: dark surfaces drop out.
    pub albedo: f32,
    /// Visible colour (sRGB) for the RGB camera.
    pub color: [u8; 3],
}

impl Material {
    /// A material from an albedo and a colour.
    pub const fn new(albedo: f32, color: [u8; 3]) -> Material {
        Material { albedo, color }
    }

    /// A neutral grey of the given albedo.
    pub fn grey(albedo: f32) -> Material {
        let c = (albedo.clamp(0.0, 1.0) * 255.0) as u8;
        Material::new(albedo, [c, c, c])
    }
}

impl Default for Material {
    fn default() -> Self {
        Material::grey(0.6)
    }
}

/// One surface of a scene.
#[derive(Clone, Debug)]
pub struct SceneObject {
    /// Unique name of this surface (`table`, `bottle_1_neck`).
    pub name: String,
    /// The ground-truth object it belongs to (`bottle_1`); several surfaces may share one.
    pub instance: String,
    /// The object's class for recognition (`bottle`, `glass`, `table`).
    pub class: String,
    /// The surface in its object frame.
    pub shape: Shape,
    /// `world_T_object`.
    pub pose: Pose,
    /// Its material.
    pub material: Material,
    iso: Isometry3<f32>,
    inv: Isometry3<f32>,
    bounds: Aabb,
}

impl SceneObject {
    /// The world-frame bounds.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The surface area, m².
    pub fn area(&self) -> f64 {
        self.shape.area()
    }

    /// Maps an object-frame point to the world.
    pub fn to_world(&self, p: &Vec3) -> Vec3 {
        self.iso.transform_point(&Point3::from(*p)).coords
    }

    /// Rotates an object-frame direction into the world.
    pub fn dir_to_world(&self, v: &Vec3) -> Vec3 {
        self.iso.transform_vector(v)
    }

    /// Maps a world point to the object frame.
    pub fn to_object(&self, p: &Vec3) -> Vec3 {
        self.inv.transform_point(&Point3::from(*p)).coords
    }
}

/// The closest hit of a ray with a scene.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter (metres along a unit ray).
    pub t: f32,
    /// World point.
    pub point: Vec3,
    /// Unit surface normal in the world, turned to face the ray's origin.
    pub normal: Vec3,
    /// Cosine of the angle between the ray and the surface normal, in `[0, 1]` (1 = head on).
    pub cos_incidence: f32,
    /// Index of the object in [`Scene::objects`].
    pub object: usize,
    /// The object's material.
    pub material: Material,
}

/// The nearest surface point of a scene to a query point.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct SurfaceDistance {
    /// Euclidean distance, metres.
    pub distance: f32,
    /// The nearest surface point (world).
    pub point: Vec3,
    /// The outward surface normal there (world).
    pub normal: Vec3,
    /// Index of the object in [`Scene::objects`].
    pub object: usize,
}

/// A ground-truth object: an instance made of one or more surfaces.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundTruthObject {
    /// Instance name (`bottle_1`).
    pub instance: String,
    /// Class (`bottle`).
    pub class: String,
    /// `world_T_object` of its first surface (for a bottle: the body, whose z axis is the
    /// bottle's axis and whose origin is the body's centre).
    pub pose: Pose,
    /// World bounds of all its surfaces.
    pub bounds: Aabb,
    /// Indices of its surfaces in [`Scene::objects`].
    pub parts: Vec<usize>,
}

/// A set of objects to cast rays at. Cloning is cheap for meshes (shared).
#[derive(Clone, Debug)]
pub struct Scene {
    objects: Vec<SceneObject>,
    bounds: Aabb,
}

impl Default for Scene {
    fn default() -> Self {
        Scene::new()
    }
}

impl Scene {
    /// An empty scene.
    pub fn new() -> Scene {
        Scene {
            objects: Vec::new(),
            bounds: Aabb::empty(),
        }
    }

    /// Adds a surface that is its own ground-truth object (instance = name). Returns its index.
    pub fn add(
        &mut self,
        name: &str,
        class: &str,
        shape: Shape,
        pose: Pose,
        material: Material,
    ) -> Result<usize, SceneError> {
        self.add_part(name, name, class, shape, pose, material)
    }

    /// Adds a surface that belongs to the ground-truth object `instance`. Returns its index.
    pub fn add_part(
        &mut self,
        name: &str,
        instance: &str,
        class: &str,
        shape: Shape,
        pose: Pose,
        material: Material,
    ) -> Result<usize, SceneError> {
        shape.validate().map_err(|detail| SceneError::BadShape {
            object: name.to_string(),
            detail,
        })?;
        if !(0.0..=1.0).contains(&material.albedo) {
            return Err(SceneError::BadMaterial {
                object: name.to_string(),
                albedo: material.albedo,
            });
        }
        if self.objects.iter().any(|o| o.name == name) {
            return Err(SceneError::DuplicateName(name.to_string()));
        }
        let iso = iso32(&pose);
        let bounds = shape.bounds().transformed(&iso);
        self.bounds = self.bounds.union(&bounds);
        self.objects.push(SceneObject {
            name: name.to_string(),
            instance: instance.to_string(),
            class: class.to_string(),
            shape,
            pose,
            material,
            iso,
            inv: iso.inverse(),
            bounds,
        });
        Ok(self.objects.len() - 1)
    }

    /// The surfaces.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }

    /// The surface named `name`.
    pub fn object(&self, name: &str) -> Option<&SceneObject> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// The ground-truth objects (instances), in order of first appearance.
    pub fn ground_truth(&self) -> Vec<GroundTruthObject> {
        let mut out: Vec<GroundTruthObject> = Vec::new();
        for (k, o) in self.objects.iter().enumerate() {
            match out.iter_mut().find(|g| g.instance == o.instance) {
                Some(g) => {
                    g.bounds = g.bounds.union(&o.bounds);
                    g.parts.push(k);
                }
                None => out.push(GroundTruthObject {
                    instance: o.instance.clone(),
                    class: o.class.clone(),
                    pose: o.pose,
                    bounds: o.bounds,
                    parts: vec![k],
                }),
            }
        }
        out
    }

    /// The world bounds of everything.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The total surface area, m².
    pub fn area(&self) -> f64 {
        self.objects.iter().map(|o| o.area()).sum()
    }

    /// The closest hit of a world ray with `t` below `t_max`.
    pub fn cast(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        let inv_dir = safe_inv(&ray.dir);
        let mut best = t_max;
        let mut found: Option<(f32, Vec3, usize)> = None;
        for (k, o) in self.objects.iter().enumerate() {
            if o.bounds.slab(&ray.origin, &inv_dir, best).is_none() {
                continue;
            }
            let local = ray.transformed(&o.inv);
            if let Some((t, n)) = o.shape.intersect(&local, best) {
                best = t;
                found = Some((t, n, k));
            }
        }
        let (t, n_local, k) = found?;
        let o = &self.objects[k];
        let mut normal = o.iso.transform_vector(&n_local);
        let mut cos = -normal.dot(&ray.dir);
        if cos < 0.0 {
            normal = -normal;
            cos = -cos;
        }
        Some(Hit {
            t,
            point: ray.at(t),
            normal,
            cos_incidence: cos.min(1.0),
            object: k,
            material: o.material,
        })
    }

    /// Whether anything lies on `ray` with `t` in `(T_EPS, t_max)` (a shadow or visibility test).
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        let inv_dir = safe_inv(&ray.dir);
        self.objects.iter().any(|o| {
            o.bounds.slab(&ray.origin, &inv_dir, t_max).is_some() && o.shape.occludes(&ray.transformed(&o.inv), t_max)
        })
    }

    /// The nearest surface point to a world point (ground truth for evaluating reconstructed
    /// points). `None` only for an empty scene.
    pub fn distance(&self, p: &Vec3) -> Option<SurfaceDistance> {
        let mut order: Vec<(f32, usize)> = self
            .objects
            .iter()
            .enumerate()
            .map(|(k, o)| (o.bounds.distance_sq(p), k))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best: Option<SurfaceDistance> = None;
        for (lb, k) in order {
            if let Some(b) = &best {
                if lb > b.distance * b.distance {
                    break;
                }
            }
            let o = &self.objects[k];
            let (d, q, n) = o.shape.closest(&o.to_object(p));
            if best.as_ref().is_none_or(|b| d < b.distance) {
                best = Some(SurfaceDistance {
                    distance: d,
                    point: o.to_world(&q),
                    normal: o.dir_to_world(&n),
                    object: k,
                });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn two_spheres() -> Scene {
        let mut s = Scene::new();
        s.add(
            "a",
            "ball",
            Shape::Sphere { radius: 1.0 },
            Pose::new(Vector3::new(0.0, 0.0, 0.0), UnitQuaternion::identity()),
            Material::grey(0.5),
        )
        .unwrap();
        s.add(
            "b",
            "ball",
            Shape::Sphere { radius: 0.5 },
            Pose::new(Vector3::new(3.0, 0.0, 0.0), UnitQuaternion::identity()),
            Material::new(0.1, [200, 0, 0]),
        )
        .unwrap();
        s
    }

    #[test]
    fn cast_returns_the_nearest_object_with_a_facing_normal() {
        let s = two_spheres();
        let r = Ray::new(Vec3::new(10.0, 0.0, 0.0), -Vec3::x());
        let h = s.cast(&r, 100.0).unwrap();
        assert_eq!(h.object, 1);
        assert!((h.t - 6.5).abs() < 1e-5);
        assert!(h.normal.x > 0.99 && (h.cos_incidence - 1.0).abs() < 1e-5);
        assert_eq!(h.material.color, [200, 0, 0]);
        // t_max in front of the first object: no hit.
        assert!(s.cast(&r, 6.0).is_none());
        assert!(s.occluded(&r, 100.0));
        assert!(!s.occluded(&r, 6.0));
    }

    #[test]
    fn rotated_objects_are_hit_where_they_are() {
        let mut s = Scene::new();
        // A 1 x 0.1 plane rotated 90 degrees about z: long along world y.
        s.add(
            "p",
            "plane",
            Shape::Plane {
                half_x: 0.5,
                half_y: 0.05,
            },
            Pose::new(
                Vector3::new(0.0, 0.0, 1.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            ),
            Material::default(),
        )
        .unwrap();
        let down = |x: f32, y: f32| Ray::new(Vec3::new(x, y, 2.0), -Vec3::z());
        assert!(s.cast(&down(0.0, 0.4), 10.0).is_some());
        assert!(s.cast(&down(0.4, 0.0), 10.0).is_none());
        let d = s.distance(&Vec3::new(0.0, 0.4, 1.5)).unwrap();
        assert!((d.distance - 0.5).abs() < 1e-5);
    }

    #[test]
    fn bad_objects_are_rejected_with_their_name() {
        let mut s = two_spheres();
        let e = s
            .add(
                "a",
                "ball",
                Shape::Sphere { radius: 1.0 },
                Pose::identity(),
                Material::default(),
            )
            .unwrap_err();
        assert_eq!(e, SceneError::DuplicateName("a".into()));
        let e = s
            .add(
                "c",
                "ball",
                Shape::Sphere { radius: 0.0 },
                Pose::identity(),
                Material::default(),
            )
            .unwrap_err();
        assert!(matches!(e, SceneError::BadShape { .. }));
        let e = s
            .add(
                "d",
                "ball",
                Shape::Sphere { radius: 1.0 },
                Pose::identity(),
                Material::grey(1.5),
            )
            .unwrap_err();
        assert!(matches!(e, SceneError::BadMaterial { .. }));
    }

    #[test]
    fn distance_finds_the_nearest_of_several_objects() {
        let s = two_spheres();
        let d = s.distance(&Vec3::new(2.0, 0.0, 0.0)).unwrap();
        assert_eq!(d.object, 1);
        assert!((d.distance - 0.5).abs() < 1e-5);
        assert!(Scene::new().distance(&Vec3::zeros()).is_none());
    }
}
