//! [`Bvh`]: a bounding volume hierarchy over the triangles of a [`TriangleMesh`], for closest-hit
//! and any-hit ray casts and nearest-point queries.
//!
//! # Why our own
//! The `bvh` crate is generic over shapes and its traversal returns a `Vec` of candidate shapes
//! per ray, which allocates and tests every candidate in a second pass: it does not reach the
//! 5 M rays/s per core this crate promises on a 100k-triangle mesh. The hierarchy here is small
//! (about 200 lines) and tuned for that one job.
//!
//! # Layout
//! Built top-down with a binned surface-area heuristic (16 bins on the centroid bounds of the
//! longest axis, leaves of at most [`MAX_LEAF`] triangles). Nodes are 32 bytes, flattened into
//! one `Vec` with both children of a node stored next to each other, so a node only stores its
//! first child's index. Triangles are copied in leaf order as `(v0, e1, e2)` for the
//! Möller–Trumbore test, with the original triangle index beside them. Traversal is iterative
//! with a fixed stack, visits the nearer child first and prunes by the best hit so far.

use crate::math::{Aabb, Ray, Vec3};
use crate::mesh::TriangleMesh;

/// The most triangles a leaf holds.
pub const MAX_LEAF: usize = 4;
const BINS: usize = 16;
const STACK: usize = 64;

/// A node: bounds, and either two children (`count == 0`, children at `first` and `first + 1`)
/// or a leaf of `count` triangles starting at `first` in leaf order.
#[derive(Copy, Clone, Debug)]
#[repr(C, align(32))]
struct Node {
    min: [f32; 3],
    first: u32,
    max: [f32; 3],
    count: u32,
}

/// A triangle prepared for intersection.
#[derive(Copy, Clone, Debug)]
#[repr(C)]
struct Tri {
    v0: [f32; 3],
    e1: [f32; 3],
    e2: [f32; 3],
}

/// The closest intersection of a ray with a mesh.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct MeshHit {
    /// Ray parameter of the hit (metres for a unit direction).
    pub t: f32,
    /// Index of the triangle in the mesh.
    pub triangle: u32,
    /// Barycentric coordinate along `v1 - v0`.
    pub u: f32,
    /// Barycentric coordinate along `v2 - v0`.
    pub v: f32,
}

/// A bounding volume hierarchy over one mesh's triangles (see the module docs).
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    tris: Vec<Tri>,
    ids: Vec<u32>,
}

struct BuildTri {
    bounds: Aabb,
    centroid: Vec3,
}

impl Bvh {
    /// Builds the hierarchy for `mesh`.
    pub fn build(mesh: &TriangleMesh) -> Bvh {
        let n = mesh.triangles().len();
        let info: Vec<BuildTri> = (0..n)
            .map(|k| {
                let c = mesh.corners(k);
                let mut b = Aabb::empty();
                c.iter().for_each(|p| b.grow(p));
                BuildTri {
                    bounds: b,
                    centroid: (c[0] + c[1] + c[2]) / 3.0,
                }
            })
            .collect();
        let mut ids: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::with_capacity(2 * n / MAX_LEAF.max(1) + 1);
        // The root, then an unused node so that every sibling pair starts at an even index: with
        // 32-byte aligned nodes (and the allocator's larger alignment for big arrays) a pair then
        // shares one 64-byte cache line, and one visit loads one line.
        for _ in 0..2 {
            nodes.push(Node {
                min: [0.0; 3],
                first: 0,
                max: [0.0; 3],
                count: 0,
            });
        }
        // Work list of (node index, start, end) into `ids`.
        let mut work = vec![(0usize, 0usize, n)];
        while let Some((node, start, end)) = work.pop() {
            let mut bounds = Aabb::empty();
            let mut cb = Aabb::empty();
            for &id in &ids[start..end] {
                bounds = bounds.union(&info[id as usize].bounds);
                cb.grow(&info[id as usize].centroid);
            }
            nodes[node].min = bounds.min.into();
            nodes[node].max = bounds.max.into();
            let count = end - start;
            let split = if count <= 1 {
                None
            } else {
                sah_split(&info, &mut ids[start..end], &cb, &bounds)
            };
            let mid = match split {
                Some(m) => start + m,
                None if count > MAX_LEAF => {
                    // No useful SAH split (all centroids equal, say): halve by index.
                    start + count / 2
                }
                None => {
                    nodes[node].first = start as u32;
                    nodes[node].count = count as u32;
                    continue;
                }
            };
            let left = nodes.len();
            nodes[node].first = left as u32;
            nodes[node].count = 0;
            for _ in 0..2 {
                nodes.push(Node {
                    min: [0.0; 3],
                    first: 0,
                    max: [0.0; 3],
                    count: 0,
                });
            }
            work.push((left, start, mid));
            work.push((left + 1, mid, end));
        }
        let tris = ids
            .iter()
            .map(|&id| {
                let [a, b, c] = mesh.corners(id as usize);
                Tri {
                    v0: a.into(),
                    e1: (b - a).into(),
                    e2: (c - a).into(),
                }
            })
            .collect();
        Bvh { nodes, tris, ids }
    }

    /// Tree statistics for diagnostics: `(depth, mean triangles per leaf, leaves)`.
    pub fn stats(&self) -> (usize, f64, usize) {
        let mut maxd = 0;
        let mut leaves = 0;
        let mut tris = 0;
        let mut st = vec![(0usize, 1usize)];
        while let Some((n, d)) = st.pop() {
            maxd = maxd.max(d);
            let node = &self.nodes[n];
            if node.count > 0 {
                leaves += 1;
                tris += node.count as usize;
            } else {
                st.push((node.first as usize, d + 1));
                st.push((node.first as usize + 1, d + 1));
            }
        }
        (maxd, tris as f64 / leaves as f64, leaves)
    }

    /// Number of nodes (for diagnostics).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The bounds of everything.
    pub fn bounds(&self) -> Aabb {
        let n = &self.nodes[0];
        Aabb {
            min: n.min.into(),
            max: n.max.into(),
        }
    }

    /// The closest hit of `ray` with `t` in `(0, t_max)`.
    pub fn cast(&self, ray: &Ray, t_max: f32) -> Option<MeshHit> {
        self.traverse::<false>(ray, t_max)
    }

    /// Whether `ray` hits anything with `t` in `(0, t_max)` (stops at the first hit found).
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        self.traverse::<true>(ray, t_max).is_some()
    }

    #[inline(always)]
    fn traverse<const ANY: bool>(&self, ray: &Ray, t_max: f32) -> Option<MeshHit> {
        let o = [ray.origin.x, ray.origin.y, ray.origin.z];
        let d = [ray.dir.x, ray.dir.y, ray.dir.z];
        let inv = crate::math::safe_inv(&ray.dir);
        let inv = [inv.x, inv.y, inv.z];
        let oi = [o[0] * inv[0], o[1] * inv[1], o[2] * inv[2]];
        let mut best = t_max;
        let mut hit: Option<MeshHit> = None;
        // Pending far children with their entry distance: a popped node is skipped when a hit
        // closer than its entry was found meanwhile, without a second slab test.
        let mut stack = [(0u32, 0f32); STACK];
        let mut sp = 0usize;
        let mut node = 0usize;
        slab(&self.nodes[0], &oi, &inv, best)?;
        loop {
            let n = &self.nodes[node];
            if n.count > 0 {
                let first = n.first as usize;
                for k in first..first + n.count as usize {
                    if let Some((t, u, v)) = intersect(&self.tris[k], &o, &d, best) {
                        best = t;
                        hit = Some(MeshHit {
                            t,
                            triangle: self.ids[k],
                            u,
                            v,
                        });
                        if ANY {
                            return hit;
                        }
                    }
                }
            } else {
                let l = n.first as usize;
                let tl = slab(&self.nodes[l], &oi, &inv, best);
                let tr = slab(&self.nodes[l + 1], &oi, &inv, best);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far, t_far) = if a <= b { (l, l + 1, b) } else { (l + 1, l, a) };
                        // The stack depth is bounded by the tree depth; a degenerate tree deeper
                        // than the stack falls back to visiting the near side only.
                        if sp < STACK {
                            stack[sp] = (far as u32, t_far);
                            sp += 1;
                        }
                        node = near;
                        continue;
                    }
                    (Some(_), None) => {
                        node = l;
                        continue;
                    }
                    (None, Some(_)) => {
                        node = l + 1;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the next node that can still hold a closer hit.
            loop {
                if sp == 0 {
                    return hit;
                }
                sp -= 1;
                let (cand, t_entry) = stack[sp];
                if t_entry <= best {
                    node = cand as usize;
                    break;
                }
            }
        }
    }

    /// The nearest point of the mesh to `p` within `max_dist`: `(distance, point, triangle)`.
    pub fn nearest(&self, p: &Vec3, max_dist: f32) -> Option<(f32, Vec3, u32)> {
        let mut best_sq = max_dist * max_dist;
        let mut best: Option<(Vec3, u32)> = None;
        let mut stack = Vec::with_capacity(STACK);
        stack.push(0usize);
        while let Some(node) = stack.pop() {
            let n = &self.nodes[node];
            let b = Aabb {
                min: n.min.into(),
                max: n.max.into(),
            };
            if b.distance_sq(p) > best_sq {
                continue;
            }
            if n.count > 0 {
                let first = n.first as usize;
                for k in first..first + n.count as usize {
                    let t = &self.tris[k];
                    let a: Vec3 = t.v0.into();
                    let q = closest_on_triangle(p, &a, &(a + Vec3::from(t.e1)), &(a + Vec3::from(t.e2)));
                    let dsq = (q - p).norm_squared();
                    if dsq <= best_sq {
                        best_sq = dsq;
                        best = Some((q, self.ids[k]));
                    }
                }
            } else {
                let l = n.first as usize;
                let dl = node_aabb(&self.nodes[l]).distance_sq(p);
                let dr = node_aabb(&self.nodes[l + 1]).distance_sq(p);
                // Push the farther first so the nearer is searched first.
                if dl <= dr {
                    stack.push(l + 1);
                    stack.push(l);
                } else {
                    stack.push(l);
                    stack.push(l + 1);
                }
            }
        }
        best.map(|(q, id)| (best_sq.sqrt(), q, id))
    }
}

fn node_aabb(n: &Node) -> Aabb {
    Aabb {
        min: n.min.into(),
        max: n.max.into(),
    }
}

/// Finds a binned-SAH split of `ids` (reordering it) over all three axes and returns the size
/// of the left part, or `None` when a leaf is cheaper (and allowed).
fn sah_split(info: &[BuildTri], ids: &mut [u32], cb: &Aabb, bounds: &Aabb) -> Option<usize> {
    let ext = cb.max - cb.min;
    // (cost, axis, split bin)
    let mut best = (f32::INFINITY, 0usize, 0usize);
    for axis in 0..3 {
        if ext[axis] <= 0.0 {
            continue;
        }
        let scale = BINS as f32 / ext[axis];
        let mut bin_bounds = [Aabb::empty(); BINS];
        let mut bin_count = [0usize; BINS];
        for &id in ids.iter() {
            let t = &info[id as usize];
            let b = (((t.centroid[axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
            bin_bounds[b] = bin_bounds[b].union(&t.bounds);
            bin_count[b] += 1;
        }
        // Sweep: cost of splitting before bin i (left = bins 0..i).
        let mut left_area = [0f32; BINS];
        let mut left_count = [0usize; BINS];
        let mut acc = Aabb::empty();
        let mut cnt = 0;
        for i in 0..BINS - 1 {
            acc = acc.union(&bin_bounds[i]);
            cnt += bin_count[i];
            left_area[i + 1] = acc.area();
            left_count[i + 1] = cnt;
        }
        let mut acc = Aabb::empty();
        let mut cnt = 0;
        for i in (1..BINS).rev() {
            acc = acc.union(&bin_bounds[i]);
            cnt += bin_count[i];
            let l = left_count[i];
            if l == 0 || cnt == 0 {
                continue;
            }
            let cost = left_area[i] * l as f32 + acc.area() * cnt as f32;
            if cost < best.0 {
                best = (cost, axis, i);
            }
        }
    }
    let n = ids.len();
    // Traversal costs about one triangle test per node visit; a leaf costs n tests.
    let leaf_cost = bounds.area() * n as f32;
    let split_cost = bounds.area() + best.0;
    if best.0.is_infinite() || (n <= MAX_LEAF && split_cost >= leaf_cost) {
        return None;
    }
    let (_, axis, split_bin) = best;
    let scale = BINS as f32 / ext[axis];
    let bin_of = |c: &Vec3| (((c[axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
    // Partition in place.
    let mut i = 0;
    let mut j = n;
    while i < j {
        if bin_of(&info[ids[i] as usize].centroid) < split_bin {
            i += 1;
        } else {
            j -= 1;
            ids.swap(i, j);
        }
    }
    (i > 0 && i < n).then_some(i)
}

#[inline(always)]
fn slab(n: &Node, oi: &[f32; 3], inv: &[f32; 3], t_max: f32) -> Option<f32> {
    // `oi` is `origin * inv`, so each plane costs one multiply-subtract.
    let tx1 = n.min[0] * inv[0] - oi[0];
    let tx2 = n.max[0] * inv[0] - oi[0];
    let ty1 = n.min[1] * inv[1] - oi[1];
    let ty2 = n.max[1] * inv[1] - oi[1];
    let tz1 = n.min[2] * inv[2] - oi[2];
    let tz2 = n.max[2] * inv[2] - oi[2];
    let tmin = fmax(fmax(fmin(tx1, tx2), fmin(ty1, ty2)), fmax(fmin(tz1, tz2), 0.0));
    let tmax = fmin(fmin(fmax(tx1, tx2), fmax(ty1, ty2)), fmin(fmax(tz1, tz2), t_max));
    (tmin <= tmax).then_some(tmin)
}

/// `min` without NaN handling (one `minss`): the slab inputs are never NaN (see
/// [`safe_inv`](crate::math::safe_inv)).
#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// `max` without NaN handling (one `maxss`).
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// Möller–Trumbore, two-sided: `(t, u, v)` with `t` in `(eps, t_max)`.
#[inline(always)]
fn intersect(tri: &Tri, o: &[f32; 3], d: &[f32; 3], t_max: f32) -> Option<(f32, f32, f32)> {
    let [e1x, e1y, e1z] = tri.e1;
    let [e2x, e2y, e2z] = tri.e2;
    let px = d[1] * e2z - d[2] * e2y;
    let py = d[2] * e2x - d[0] * e2z;
    let pz = d[0] * e2y - d[1] * e2x;
    let det = e1x * px + e1y * py + e1z * pz;
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let tx = o[0] - tri.v0[0];
    let ty = o[1] - tri.v0[1];
    let tz = o[2] - tri.v0[2];
    let u = (tx * px + ty * py + tz * pz) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qx = ty * e1z - tz * e1y;
    let qy = tz * e1x - tx * e1z;
    let qz = tx * e1y - ty * e1x;
    let v = (d[0] * qx + d[1] * qy + d[2] * qz) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = (e2x * qx + e2y * qy + e2z * qz) * inv;
    (t > 1e-6 && t < t_max).then_some((t, u, v))
}

/// The point of triangle `abc` nearest to `p` (Ericson, Real-Time Collision Detection 5.1.5).
pub(crate) fn closest_on_triangle(p: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> Vec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Brute force closest hit, the reference for the BVH.
    fn brute(mesh: &TriangleMesh, ray: &Ray) -> Option<(f32, u32)> {
        let o = ray.origin.into();
        let d = ray.dir.into();
        let mut best: Option<(f32, u32)> = None;
        for k in 0..mesh.triangles().len() {
            let [a, b, c] = mesh.corners(k);
            let tri = Tri {
                v0: a.into(),
                e1: (b - a).into(),
                e2: (c - a).into(),
            };
            let limit = best.map_or(f32::INFINITY, |b| b.0);
            if let Some((t, _, _)) = intersect(&tri, &o, &d, limit) {
                best = Some((t, k as u32));
            }
        }
        best
    }

    #[test]
    fn bvh_agrees_with_brute_force() {
        let mesh = TriangleMesh::blob(1.0, 3, 0.3, 3);
        let bvh = Bvh::build(&mesh);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut hits = 0;
        for _ in 0..2000 {
            let o = Vec3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            let target = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let ray = Ray::new(o, target - o);
            let a = bvh.cast(&ray, f32::INFINITY).map(|h| (h.t, h.triangle));
            let b = brute(&mesh, &ray);
            match (a, b) {
                (Some(a), Some(b)) => {
                    assert!((a.0 - b.0).abs() < 1e-5, "{a:?} vs {b:?}");
                    hits += 1;
                }
                (None, None) => {}
                other => panic!("mismatch {other:?} for {ray:?}"),
            }
            assert_eq!(bvh.occluded(&ray, f32::INFINITY), b.is_some());
        }
        assert!(hits > 500, "{hits}");
    }

    #[test]
    fn axis_aligned_rays_through_vertices_hit() {
        // An icosphere has vertices and node faces exactly on the coordinate planes: a ray along
        // z through x = y = 0 lies in those planes (a 0 * inf slab case).
        let mesh = TriangleMesh::icosphere(1.0, 3);
        let bvh = Bvh::build(&mesh);
        let ray = Ray::new(Vec3::new(0.0, 0.0, 5.0), -Vec3::z());
        let h = bvh.cast(&ray, f32::INFINITY).expect("hit");
        assert!((h.t - 4.0).abs() < 1e-4, "{h:?}");
        let ray = Ray::new(Vec3::new(5.0, 0.0, 0.0), -Vec3::x());
        assert!(bvh.cast(&ray, f32::INFINITY).is_some());
    }

    #[test]
    fn nearest_agrees_with_brute_force() {
        let mesh = TriangleMesh::blob(1.0, 2, 0.3, 5);
        let bvh = Bvh::build(&mesh);
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        for _ in 0..300 {
            let p = Vec3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            let (d, q, _) = bvh.nearest(&p, f32::INFINITY).unwrap();
            let brute = (0..mesh.triangles().len())
                .map(|k| {
                    let [a, b, c] = mesh.corners(k);
                    (closest_on_triangle(&p, &a, &b, &c) - p).norm()
                })
                .fold(f32::INFINITY, f32::min);
            assert!((d - brute).abs() < 1e-5, "{d} vs {brute}");
            assert!(((q - p).norm() - d).abs() < 1e-5);
        }
        // Beyond max_dist there is nothing.
        assert!(bvh.nearest(&Vec3::new(10.0, 0.0, 0.0), 1.0).is_none());
    }
}
