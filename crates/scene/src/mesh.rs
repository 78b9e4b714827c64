//! [`TriangleMesh`]: indexed triangles, validated on construction, with procedural generators
//! (icosphere, noisy terrain, a lumpy "blob" object) for built-in scenes and benchmarks.

use rand::{Rng, SeedableRng};

use crate::error::MeshError;
use crate::math::{Aabb, Vec3};

/// An indexed triangle mesh in its object frame (metres). Every index is in range and every
/// vertex finite: checked once by [`TriangleMesh::new`], relied on by the BVH.
#[derive(Clone, Debug, PartialEq)]
pub struct TriangleMesh {
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// A mesh from vertices and triangles, validated: at least one triangle, indices in range,
    /// finite coordinates. Degenerate (zero-area) triangles are dropped silently: they can be
    /// neither hit nor sampled.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        if vertices.len() > u32::MAX as usize {
            return Err(MeshError::TooLarge(vertices.len()));
        }
        if triangles.len() > u32::MAX as usize / 2 {
            return Err(MeshError::TooLarge(triangles.len()));
        }
        if let Some(v) = vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NonFinite { vertex: v });
        }
        for (k, t) in triangles.iter().enumerate() {
            for &i in t {
                if i as usize >= vertices.len() {
                    return Err(MeshError::IndexOutOfRange {
                        triangle: k,
                        index: i as u64,
                        vertices: vertices.len(),
                    });
                }
            }
        }
        let triangles: Vec<[u32; 3]> = triangles
            .into_iter()
            .filter(|t| {
                let [a, b, c] = t.map(|i| vertices[i as usize]);
                (b - a).cross(&(c - a)).norm_squared() > 0.0
            })
            .collect();
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        Ok(TriangleMesh { vertices, triangles })
    }

    /// The vertices.
    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }

    /// The triangles, as vertex indices (counter-clockwise = front, by convention only: the
    /// scene treats every surface as two-sided).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The three corners of triangle `k`.
    pub fn corners(&self, k: usize) -> [Vec3; 3] {
        self.triangles[k].map(|i| self.vertices[i as usize])
    }

    /// The unit normal of triangle `k` (right-handed winding).
    pub fn face_normal(&self, k: usize) -> Vec3 {
        let [a, b, c] = self.corners(k);
        (b - a).cross(&(c - a)).normalize()
    }

    /// The area of triangle `k`.
    pub fn triangle_area(&self, k: usize) -> f32 {
        let [a, b, c] = self.corners(k);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// The total surface area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len()).map(|k| self.triangle_area(k) as f64).sum()
    }

    /// The bounding box of the vertices that triangles use.
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::empty();
        for t in &self.triangles {
            for &i in t {
                b.grow(&self.vertices[i as usize]);
            }
        }
        b
    }

    /// This mesh scaled uniformly about the origin.
    pub fn scaled(mut self, s: f32) -> TriangleMesh {
        for v in &mut self.vertices {
            *v *= s;
        }
        self
    }

    /// This mesh moved by `offset`.
    pub fn translated(mut self, offset: Vec3) -> TriangleMesh {
        for v in &mut self.vertices {
            *v += offset;
        }
        self
    }

    /// A geodesic sphere of `radius` about the origin: an icosahedron subdivided `levels`
    /// times (`20 * 4^levels` triangles; 6 levels = 81,920).
    pub fn icosphere(radius: f32, levels: u32) -> TriangleMesh {
        let (v, t) = icosphere_unit(levels);
        TriangleMesh::new(v.into_iter().map(|p| p * radius).collect(), t).expect("the icosphere is a valid mesh")
    }

    /// A closed, lumpy object: an icosphere of `radius` whose vertices are pushed along their
    /// normals by a smooth random field of relative amplitude `bumpiness` (0.2 is clearly
    /// non-convex). Deterministic for a seed.
    pub fn blob(radius: f32, levels: u32, bumpiness: f32, seed: u64) -> TriangleMesh {
        let (v, t) = icosphere_unit(levels);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        // A sum of a few random low-frequency waves on the sphere.
        let waves: Vec<(Vec3, f32, f32)> = (0..6)
            .map(|_| {
                let d = Vec3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .normalize();
                (
                    d,
                    rng.random_range(1.5..4.0),
                    rng.random_range(0.0..std::f32::consts::TAU),
                )
            })
            .collect();
        let v = v
            .into_iter()
            .map(|p| {
                let f: f32 = waves.iter().map(|(d, k, ph)| (k * p.dot(d) + ph).sin()).sum::<f32>() / waves.len() as f32;
                p * radius * (1.0 + bumpiness * f)
            })
            .collect();
        TriangleMesh::new(v, t).expect("the blob is a valid mesh")
    }

    /// A noisy height field of `n x n` vertices over `[-size/2, size/2]^2` in x-y, heights up to
    /// `amplitude` (`2 (n-1)^2` triangles; `n = 225` gives 100,352). Deterministic for a seed.
    pub fn terrain(n: u32, size: f32, amplitude: f32, seed: u64) -> TriangleMesh {
        let n = n.max(2);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let phases: Vec<f32> = (0..8).map(|_| rng.random_range(0.0..std::f32::consts::TAU)).collect();
        let mut vertices = Vec::with_capacity((n * n) as usize);
        for i in 0..n {
            for j in 0..n {
                let x = (j as f32 / (n - 1) as f32 - 0.5) * size;
                let y = (i as f32 / (n - 1) as f32 - 0.5) * size;
                let u = x / size * std::f32::consts::TAU;
                let w = y / size * std::f32::consts::TAU;
                let h = 0.5 * (3.0 * u + phases[0]).sin() * (2.0 * w + phases[1]).cos()
                    + 0.25 * (7.0 * u + phases[2]).sin() * (5.0 * w + phases[3]).sin()
                    + 0.125 * (17.0 * u + 11.0 * w + phases[4]).sin()
                    + 0.06 * rng.random_range(-1.0..1.0);
                vertices.push(Vec3::new(x, y, amplitude * h));
            }
        }
        let mut triangles = Vec::with_capacity(2 * ((n - 1) * (n - 1)) as usize);
        for i in 0..n - 1 {
            for j in 0..n - 1 {
                let a = i * n + j;
                let b = a + 1;
                let c = a + n;
                let d = c + 1;
                triangles.push([a, b, d]);
                triangles.push([a, d, c]);
            }
        }
        TriangleMesh::new(vertices, triangles).expect("the terrain is a valid mesh")
    }
}

/// Unit icosphere vertices and triangles.
fn icosphere_unit(levels: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let p = (1.0 + 5f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        [-1.0, p, 0.0],
        [1.0, p, 0.0],
        [-1.0, -p, 0.0],
        [1.0, -p, 0.0],
        [0.0, -1.0, p],
        [0.0, 1.0, p],
        [0.0, -1.0, -p],
        [0.0, 1.0, -p],
        [p, 0.0, -1.0],
        [p, 0.0, 1.0],
        [-p, 0.0, -1.0],
        [-p, 0.0, 1.0],
    ]
    .iter()
    .map(|c| Vec3::new(c[0], c[1], c[2]).normalize())
    .collect();
    let mut t: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, v: &mut Vec<Vec3>| -> u32 {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                (v.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(t.len() * 4);
        for [a, b, c] in t {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        t = next;
    }
    (v, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_rejects_bad_meshes() {
        let v = vec![Vec3::zeros(), Vec3::x(), Vec3::y()];
        assert!(matches!(
            TriangleMesh::new(v.clone(), vec![[0, 1, 3]]),
            Err(MeshError::IndexOutOfRange { index: 3, .. })
        ));
        assert_eq!(TriangleMesh::new(v.clone(), vec![]), Err(MeshError::Empty));
        // Only a degenerate triangle: nothing left.
        assert_eq!(TriangleMesh::new(v.clone(), vec![[0, 0, 1]]), Err(MeshError::Empty));
        let mut bad = v.clone();
        bad[1].x = f32::NAN;
        assert_eq!(
            TriangleMesh::new(bad, vec![[0, 1, 2]]),
            Err(MeshError::NonFinite { vertex: 1 })
        );
        assert_eq!(TriangleMesh::new(v, vec![[0, 1, 2]]).unwrap().area(), 0.5);
    }

    #[test]
    fn generators_have_the_documented_sizes() {
        let s = TriangleMesh::icosphere(2.0, 3);
        assert_eq!(s.triangles().len(), 20 * 64);
        let area = s.area();
        let exact = 4.0 * std::f64::consts::PI * 4.0;
        assert!(area < exact && area > 0.98 * exact, "{area}");
        assert_eq!(TriangleMesh::terrain(225, 1.0, 0.1, 1).triangles().len(), 100_352);
        let b = TriangleMesh::blob(0.1, 3, 0.2, 7);
        assert_eq!(b, TriangleMesh::blob(0.1, 3, 0.2, 7));
        assert!(b.bounds().max.x < 0.13 && b.bounds().max.x > 0.07);
    }
}
