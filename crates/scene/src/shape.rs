//! [`Shape`]: the surfaces a scene is made of, in their own object frame: finite planes
//! (rectangles), boxes, spheres, cylinders (with or without caps) and triangle meshes.
//!
//! Every shape answers the same four questions, all in its object frame: where does a ray first
//! hit it ([`Shape::intersect`]), what is its area ([`Shape::area`]), where is an area-uniform
//! random point with its normal ([`Shape::sample`]) and what is its nearest point to a query
//! point ([`Shape::closest`]). Surfaces are two-sided: a ray hits the inside of a box or a glass
//! as readily as the outside.

use std::f32::consts::PI;
use std::sync::Arc;

use rand::Rng;

use crate::bvh::Bvh;
use crate::math::{Aabb, Ray, Vec3};
use crate::mesh::TriangleMesh;

/// The smallest ray parameter counted as a hit (avoids self-hits of secondary rays).
pub const T_EPS: f32 = 1e-5;

/// A triangle mesh with its BVH and the cumulative triangle areas for sampling.
#[derive(Debug)]
pub struct MeshShape {
    mesh: TriangleMesh,
    bvh: Bvh,
    cdf: Vec<f64>,
}

impl MeshShape {
    /// Builds the BVH and the sampling table of `mesh`.
    pub fn new(mesh: TriangleMesh) -> MeshShape {
        let bvh = Bvh::build(&mesh);
        let mut acc = 0.0;
        let cdf = (0..mesh.triangles().len())
            .map(|k| {
                acc += mesh.triangle_area(k) as f64;
                acc
            })
            .collect();
        MeshShape { mesh, bvh, cdf }
    }

    /// The mesh.
    pub fn mesh(&self) -> &TriangleMesh {
        &self.mesh
    }

    /// The hierarchy.
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }
}

/// A surface in its object frame. Build through the constructors, which
/// [`Scene`](crate::Scene) validates when the object is added.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub enum Shape {
    /// A rectangle in the object's x-y plane, centred at the origin, normal `+z`.
    Plane {
        /// Half the extent along x.
        half_x: f32,
        /// Half the extent along y.
        half_y: f32,
    },
    /// A box centred at the origin with half extents along x, y, z.
    Cuboid {
        /// Half extents.
        half: Vec3,
    },
    /// A sphere about the origin.
    Sphere {
        /// Radius.
        radius: f32,
    },
    /// A cylinder about the z axis from `-half_height` to `+half_height`; each cap is optional
    /// (a drinking glass has only the bottom one).
    Cylinder {
        /// Radius.
        radius: f32,
        /// Half the height.
        half_height: f32,
        /// Whether the disc at `z = +half_height` is part of the surface.
        top_cap: bool,
        /// Whether the disc at `z = -half_height` is part of the surface.
        bottom_cap: bool,
    },
    /// A triangle mesh with its BVH (shared: cloning a scene does not copy meshes).
    Mesh(Arc<MeshShape>),
}

impl Shape {
    /// A triangle mesh shape (builds the BVH).
    pub fn mesh(mesh: TriangleMesh) -> Shape {
        Shape::Mesh(Arc::new(MeshShape::new(mesh)))
    }

    /// A closed cylinder.
    pub fn cylinder(radius: f32, half_height: f32) -> Shape {
        Shape::Cylinder {
            radius,
            half_height,
            top_cap: true,
            bottom_cap: true,
        }
    }

    /// A short name of the shape's kind (`plane`, `box`, `sphere`, `cylinder`, `mesh`).
    pub fn kind_name(&self) -> &'static str {
        match self {
            Shape::Plane { .. } => "plane",
            Shape::Cuboid { .. } => "box",
            Shape::Sphere { .. } => "sphere",
            Shape::Cylinder { .. } => "cylinder",
            Shape::Mesh(_) => "mesh",
        }
    }

    /// Checks the parameters: sizes finite and positive.
    pub fn validate(&self) -> Result<(), &'static str> {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        let ok = match self {
            Shape::Plane { half_x, half_y } => pos(*half_x) && pos(*half_y),
            Shape::Cuboid { half } => half.iter().all(|v| pos(*v)),
            Shape::Sphere { radius } => pos(*radius),
            Shape::Cylinder {
                radius, half_height, ..
            } => pos(*radius) && pos(*half_height),
            Shape::Mesh(_) => true,
        };
        if ok {
            Ok(())
        } else {
            Err("sizes must be finite and positive")
        }
    }

    /// The bounds in the object frame.
    pub fn bounds(&self) -> Aabb {
        let b = |h: Vec3| Aabb { min: -h, max: h };
        match self {
            Shape::Plane { half_x, half_y } => b(Vec3::new(*half_x, *half_y, 0.0)),
            Shape::Cuboid { half } => b(*half),
            Shape::Sphere { radius } => b(Vec3::repeat(*radius)),
            Shape::Cylinder {
                radius, half_height, ..
            } => b(Vec3::new(*radius, *radius, *half_height)),
            Shape::Mesh(m) => m.bvh.bounds(),
        }
    }

    /// The surface area (m²).
    pub fn area(&self) -> f64 {
        match self {
            Shape::Plane { half_x, half_y } => 4.0 * (*half_x as f64) * (*half_y as f64),
            Shape::Cuboid { half } => {
                let [x, y, z] = [half.x as f64, half.y as f64, half.z as f64];
                8.0 * (x * y + y * z + z * x)
            }
            Shape::Sphere { radius } => 4.0 * std::f64::consts::PI * (*radius as f64).powi(2),
            Shape::Cylinder {
                radius,
                half_height,
                top_cap,
                bottom_cap,
            } => {
                let r = *radius as f64;
                let caps = (*top_cap as u8 + *bottom_cap as u8) as f64;
                2.0 * std::f64::consts::PI * r * 2.0 * (*half_height as f64) + caps * std::f64::consts::PI * r * r
            }
            Shape::Mesh(m) => m.cdf.last().copied().unwrap_or(0.0),
        }
    }

    /// The first hit of `ray` (object frame) with `t` in `(T_EPS, t_max)`: `(t, normal)`, the
    /// normal unit length and outward (not yet turned towards the ray).
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<(f32, Vec3)> {
        let o = &ray.origin;
        let d = &ray.dir;
        let valid = |t: f32| t > T_EPS && t < t_max;
        match self {
            Shape::Plane { half_x, half_y } => {
                if d.z == 0.0 {
                    return None;
                }
                let t = -o.z / d.z;
                if !valid(t) {
                    return None;
                }
                let p = ray.at(t);
                (p.x.abs() <= *half_x && p.y.abs() <= *half_y).then_some((t, Vec3::z()))
            }
            Shape::Cuboid { half } => {
                let inv = crate::math::safe_inv(d);
                let t1 = (-half - o).component_mul(&inv);
                let t2 = (half - o).component_mul(&inv);
                let lo = t1.inf(&t2);
                let hi = t1.sup(&t2);
                let tmin = lo.max();
                let tmax = hi.min();
                if tmin > tmax {
                    return None;
                }
                let (t, axis_of) = if valid(tmin) {
                    (tmin, lo)
                } else if valid(tmax) {
                    (tmax, hi)
                } else {
                    return None;
                };
                let axis = (0..3)
                    .min_by(|&a, &b| {
                        (axis_of[a] - t)
                            .abs()
                            .partial_cmp(&(axis_of[b] - t).abs())
                            .unwrap_or(std::cmp::Ordering::Equal)
                    })
                    .unwrap_or(0);
                let mut n = Vec3::zeros();
                n[axis] = ray.at(t)[axis].signum();
                Some((t, n))
            }
            Shape::Sphere { radius } => {
                let b = o.dot(d);
                let c = o.norm_squared() - radius * radius;
                let a = d.norm_squared();
                let disc = b * b - a * c;
                if disc < 0.0 || a == 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                let t = [(-b - s) / a, (-b + s) / a].into_iter().find(|t| valid(*t))?;
                Some((t, ray.at(t) / *radius))
            }
            Shape::Cylinder {
                radius,
                half_height,
                top_cap,
                bottom_cap,
            } => {
                let mut best: Option<(f32, Vec3)> = None;
                let mut consider = |t: f32, n: Vec3| {
                    if valid(t) && best.is_none_or(|b| t < b.0) {
                        best = Some((t, n));
                    }
                };
                let a = d.x * d.x + d.y * d.y;
                if a > 0.0 {
                    let b = o.x * d.x + o.y * d.y;
                    let c = o.x * o.x + o.y * o.y - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let s = disc.sqrt();
                        for t in [(-b - s) / a, (-b + s) / a] {
                            let p = ray.at(t);
                            if p.z.abs() <= *half_height {
                                consider(t, Vec3::new(p.x / radius, p.y / radius, 0.0));
                            }
                        }
                    }
                }
                if d.z != 0.0 {
                    for (on, z) in [(*top_cap, *half_height), (*bottom_cap, -*half_height)] {
                        if !on {
                            continue;
                        }
                        let t = (z - o.z) / d.z;
                        let p = ray.at(t);
                        if p.x * p.x + p.y * p.y <= radius * radius {
                            consider(t, Vec3::new(0.0, 0.0, z.signum()));
                        }
                    }
                }
                best
            }
            Shape::Mesh(m) => {
                let h = m.bvh.cast(ray, t_max)?;
                (h.t > T_EPS).then(|| (h.t, m.mesh.face_normal(h.triangle as usize)))
            }
        }
    }

    /// Whether `ray` hits the shape with `t` in `(T_EPS, t_max)`.
    pub fn occludes(&self, ray: &Ray, t_max: f32) -> bool {
        match self {
            Shape::Mesh(m) => m.bvh.occluded(ray, t_max),
            _ => self.intersect(ray, t_max).is_some(),
        }
    }

    /// An area-uniform random point of the surface with its outward unit normal.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> (Vec3, Vec3) {
        match self {
            Shape::Plane { half_x, half_y } => (
                Vec3::new(
                    rng.random_range(-*half_x..=*half_x),
                    rng.random_range(-*half_y..=*half_y),
                    0.0,
                ),
                Vec3::z(),
            ),
            Shape::Cuboid { half } => {
                // Faces by area: pairs normal to x, y, z.
                let areas = [half.y * half.z, half.x * half.z, half.x * half.y];
                let total: f32 = areas.iter().sum();
                let mut r = rng.random_range(0.0..total);
                let mut axis = 2;
                for (k, a) in areas.iter().enumerate() {
                    if r < *a {
                        axis = k;
                        break;
                    }
                    r -= a;
                }
                let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                let mut p = Vec3::zeros();
                for k in 0..3 {
                    p[k] = if k == axis {
                        sign * half[k]
                    } else {
                        rng.random_range(-half[k]..=half[k])
                    };
                }
                let mut n = Vec3::zeros();
                n[axis] = sign;
                (p, n)
            }
            Shape::Sphere { radius } => {
                let z: f32 = rng.random_range(-1.0..=1.0);
                let phi: f32 = rng.random_range(0.0..2.0 * PI);
                let s = (1.0 - z * z).max(0.0).sqrt();
                let n = Vec3::new(s * phi.cos(), s * phi.sin(), z);
                (n * *radius, n)
            }
            Shape::Cylinder {
                radius,
                half_height,
                top_cap,
                bottom_cap,
            } => {
                let r = *radius;
                let side = 2.0 * PI * r * 2.0 * half_height;
                let cap = PI * r * r;
                let total = side + cap * (*top_cap as u8 + *bottom_cap as u8) as f32;
                let pick = rng.random_range(0.0..total);
                if pick < side {
                    let phi: f32 = rng.random_range(0.0..2.0 * PI);
                    let n = Vec3::new(phi.cos(), phi.sin(), 0.0);
                    let z = rng.random_range(-*half_height..=*half_height);
                    (Vec3::new(r * n.x, r * n.y, z), n)
                } else {
                    let top = *top_cap && (!*bottom_cap || pick < side + cap);
                    let z = if top { *half_height } else { -*half_height };
                    let rr = r * rng.random_range(0.0f32..=1.0).sqrt();
                    let phi: f32 = rng.random_range(0.0..2.0 * PI);
                    (
                        Vec3::new(rr * phi.cos(), rr * phi.sin(), z),
                        Vec3::new(0.0, 0.0, z.signum()),
                    )
                }
            }
            Shape::Mesh(m) => {
                let total = m.cdf.last().copied().unwrap_or(0.0);
                let r = rng.random_range(0.0..total.max(f64::MIN_POSITIVE));
                let k = m.cdf.partition_point(|c| *c <= r).min(m.cdf.len() - 1);
                let [a, b, c] = m.mesh.corners(k);
                let s1: f32 = rng.random_range(0.0f32..=1.0).sqrt();
                let s2: f32 = rng.random_range(0.0..=1.0);
                let p = a * (1.0 - s1) + b * (s1 * (1.0 - s2)) + c * (s1 * s2);
                (p, m.mesh.face_normal(k))
            }
        }
    }

    /// The nearest surface point to `p` (object frame): `(distance, point, outward normal)`.
    pub fn closest(&self, p: &Vec3) -> (f32, Vec3, Vec3) {
        let done = |q: Vec3, n: Vec3| ((q - p).norm(), q, n);
        match self {
            Shape::Plane { half_x, half_y } => done(
                Vec3::new(p.x.clamp(-*half_x, *half_x), p.y.clamp(-*half_y, *half_y), 0.0),
                Vec3::z(),
            ),
            Shape::Cuboid { half } => {
                let inside = (0..3).all(|k| p[k].abs() <= half[k]);
                if inside {
                    // Nearest face.
                    let axis = (0..3)
                        .min_by(|&a, &b| {
                            (half[a] - p[a].abs())
                                .partial_cmp(&(half[b] - p[b].abs()))
                                .unwrap_or(std::cmp::Ordering::Equal)
                        })
                        .unwrap_or(0);
                    let mut q = *p;
                    let s = if p[axis] >= 0.0 { 1.0 } else { -1.0 };
                    q[axis] = s * half[axis];
                    let mut n = Vec3::zeros();
                    n[axis] = s;
                    done(q, n)
                } else {
                    let q = p.sup(&-half).inf(half);
                    // The normal of the face (or edge/corner, averaged) the point lies outside of.
                    let n = (p - q).try_normalize(0.0).unwrap_or(Vec3::z());
                    done(q, n)
                }
            }
            Shape::Sphere { radius } => {
                let n = p.try_normalize(0.0).unwrap_or(Vec3::z());
                done(n * *radius, n)
            }
            Shape::Cylinder {
                radius,
                half_height,
                top_cap,
                bottom_cap,
            } => {
                let rxy = (p.x * p.x + p.y * p.y).sqrt();
                let radial = if rxy > 0.0 {
                    Vec3::new(p.x / rxy, p.y / rxy, 0.0)
                } else {
                    Vec3::x()
                };
                let side = Vec3::new(
                    radial.x * radius,
                    radial.y * radius,
                    p.z.clamp(-*half_height, *half_height),
                );
                let mut best = done(side, radial);
                for (on, z) in [(*top_cap, *half_height), (*bottom_cap, -*half_height)] {
                    if on {
                        let rr = rxy.min(*radius);
                        let q = Vec3::new(radial.x * rr, radial.y * rr, z);
                        let cand = done(q, Vec3::new(0.0, 0.0, z.signum()));
                        if cand.0 < best.0 {
                            best = cand;
                        }
                    }
                }
                best
            }
            Shape::Mesh(m) => match m.bvh.nearest(p, f32::INFINITY) {
                Some((d, q, tri)) => (d, q, m.mesh.face_normal(tri as usize)),
                None => (f32::INFINITY, *p, Vec3::z()),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn shapes() -> Vec<Shape> {
        vec![
            Shape::Plane {
                half_x: 0.5,
                half_y: 0.25,
            },
            Shape::Cuboid {
                half: Vec3::new(0.3, 0.2, 0.1),
            },
            Shape::Sphere { radius: 0.4 },
            Shape::cylinder(0.2, 0.3),
            Shape::Cylinder {
                radius: 0.2,
                half_height: 0.3,
                top_cap: false,
                bottom_cap: true,
            },
            Shape::mesh(TriangleMesh::blob(0.3, 3, 0.2, 9)),
        ]
    }

    #[test]
    fn samples_lie_on_the_surface_and_rays_find_them() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        for shape in shapes() {
            for _ in 0..500 {
                let (p, n) = shape.sample(&mut rng);
                assert!((n.norm() - 1.0).abs() < 1e-4, "{}", shape.kind_name());
                let (d, _, _) = shape.closest(&p);
                assert!(d < 1e-4, "{}: sample {p:?} is {d} off", shape.kind_name());
                // A ray towards the sample from outside along its normal hits at or before it.
                let o = p + n * 2.0;
                let ray = Ray::new(o, p - o);
                let (t, _) = shape.intersect(&ray, f32::INFINITY).expect("hit");
                assert!(t <= 2.0 + 1e-3, "{}: t = {t}", shape.kind_name());
            }
        }
    }

    #[test]
    fn sample_areas_match_analytic_areas() {
        // A box sampled area-uniformly puts the expected share of points on each face pair.
        let shape = Shape::Cuboid {
            half: Vec3::new(0.3, 0.2, 0.1),
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let n = 20000;
        let on_z = (0..n).filter(|_| shape.sample(&mut rng).1.z != 0.0).count();
        let expected = (0.3 * 0.2) / (0.2 * 0.1 + 0.3 * 0.1 + 0.3 * 0.2);
        let share = on_z as f64 / n as f64;
        assert!((share - expected).abs() < 0.02, "{share} vs {expected}");
        assert!((shape.area() - 8.0 * (0.02 + 0.03 + 0.06)).abs() < 1e-6);
    }

    #[test]
    fn closest_points_and_hits_are_exact_for_simple_cases() {
        let s = Shape::Sphere { radius: 1.0 };
        let (d, q, _) = s.closest(&Vec3::new(3.0, 0.0, 0.0));
        assert!((d - 2.0).abs() < 1e-6 && (q.x - 1.0).abs() < 1e-6);
        let ray = Ray::new(Vec3::new(-5.0, 0.0, 0.0), Vec3::x());
        assert!((s.intersect(&ray, 100.0).unwrap().0 - 4.0).abs() < 1e-5);
        // From inside, the far wall.
        let inside = Ray::new(Vec3::zeros(), Vec3::x());
        assert!((s.intersect(&inside, 100.0).unwrap().0 - 1.0).abs() < 1e-5);
        // An open-top glass: a ray straight down into it hits the bottom.
        let glass = Shape::Cylinder {
            radius: 0.2,
            half_height: 0.3,
            top_cap: false,
            bottom_cap: true,
        };
        let down = Ray::new(Vec3::new(0.0, 0.0, 1.0), -Vec3::z());
        let (t, n) = glass.intersect(&down, 10.0).unwrap();
        assert!((t - 1.3).abs() < 1e-5 && n.z < 0.0);
        let b = Shape::Cuboid {
            half: Vec3::new(1.0, 1.0, 1.0),
        };
        let (d, _, n) = b.closest(&Vec3::new(0.0, 0.0, 0.9));
        assert!((d - 0.1).abs() < 1e-6 && n.z == 1.0);
        assert!(b
            .intersect(&Ray::new(Vec3::new(0.0, 3.0, 0.0), Vec3::x()), 10.0)
            .is_none());
        assert!(Shape::Sphere { radius: -1.0 }.validate().is_err());
    }
}
