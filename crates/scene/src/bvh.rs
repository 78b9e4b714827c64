//! [`Bvh`]: a bounding volume hierarchy over the triangles of a [`TriangleMesh`], for closest-hit
//! and any-hit ray casts and nearest-point queries.
//!
//! # Why our own
//! The `bvh` crate is generic over shapes and its traversal returns a `Vec` of candidate shapes
//! per ray, which allocates and tests every candidate in a second pass: it does not reach the
//! 5 M rays/s per core this crate promises on a 100k-triangle mesh. The hierarchy here is small
//! and tuned for that one job: a 4-wide tree whose node tests four child boxes, and whose leaves
//! test four triangles, in one pass of SSE2 arithmetic (the x86_64 baseline: no `target-cpu`
//! flag, no nightly; other architectures run the same lane-wise code on plain arrays, see
//! `f32x4`).
//!
//! # Layout
//! Built in two steps. First a binary tree, top-down with a binned surface-area heuristic (32
//! bins on each of the three axes, a leaf costing one test per group of four triangles, leaves
//! of at most [`MAX_LEAF`] triangles; see `build`). Then that tree is collapsed into a 4-wide
//! one: a node takes its two binary children and keeps replacing the inner child of largest
//! surface area by its two children until it has four (or only leaves are left).
//!
//! A 4-wide node is 128 bytes (two cache lines): the child boxes in structure-of-arrays form,
//! one `[f32; 4]` per axis for the minima and one for the maxima, then per child either an inner
//! node index or a leaf's first triangle group and group count (unused slots hold an empty box,
//! which no ray enters). A leaf is one or more groups of four triangles, also structure of
//! arrays: `v0`, `e1 = v1 - v0` and `e2 = v2 - v0` as one `[f32; 4]` per coordinate (144
//! bytes), padded with zero triangles that no ray hits; the original triangle indices are in a
//! parallel array, read only for the final hit.
//!
//! Inner children are stored first in a node and as consecutive nodes, so the next node's
//! index is `child[0] + k` as soon as the slab mask says "child `k`".
//!
//! Traversal is iterative with an explicit stack, sized at build time to the tree (the deepest
//! path's pending siblings; the machine stack holds it for any tree of sensible depth, and the
//! build bounds the depth, see `build`). A ray precomputes, per axis, which of a box's two
//! planes it enters through (by the sign of its direction), so the slab test of four boxes is a
//! subtraction and a multiplication per axis and plane, then a max/min reduction, with no
//! per-lane swaps. The exit distances are widened by `1 + 4 ε` (Ize, "Robust BVH ray
//! traversal", 2013) so that rounding never culls a box the ray touches, and boxes are closed:
//! a ray with a zero direction component lying exactly in a box's face plane (`0 * inf`) enters
//! it. Hence every triangle a ray hits is tested, which the brute-force tests in
//! `tests/bvh_brute_force.rs` check on rays along grid planes and through shared vertices.
//! Children that are entered are visited nearest first (sorted by entry distance); the others
//! wait on the stack with their entry distance, and a popped entry beyond the best hit so far
//! is skipped. The four-triangle test is Möller–Trumbore with the same operations, in the same
//! order, as the scalar version, so it gives bit-identical `t`, `u` and `v`.
//!
//! In `benches/raycast.rs` (one core, the 100k-triangle terrain) this tree casts about 1.5
//! times as many camera rays per second as the binary tree it replaced, and twice as many
//! random rays.

mod build;
mod f32x4;

use std::mem::MaybeUninit;

use crate::math::{Aabb, Ray, Vec3};
use crate::mesh::TriangleMesh;
use f32x4::F4;

/// The most triangles a leaf holds (two groups of four).
pub const MAX_LEAF: usize = 8;

/// Ray-independent widening of a box's exit distance: `1 + 2 γ(3)` (where
/// `γ(n) = n u / (1 - n u)` bounds the relative error of the slab arithmetic), rounded up with
/// room for the one rounding of folding it into the reciprocal direction.
const ROBUST_EXIT: f32 = 1.0 + 4.0 * f32::EPSILON;

/// `groups` value of an unused child slot.
const EMPTY: u32 = u32::MAX;

/// Triangle index of a padding lane.
const PAD: u32 = u32::MAX;

/// A 4-wide node.
#[derive(Copy, Clone, Debug)]
#[repr(C, align(64))]
struct Node4 {
    /// `planes[axis][0]` holds the four children's minima on `axis`, `planes[axis][1]` the
    /// maxima. An unused slot has minimum `+inf` and maximum `-inf`.
    planes: [[F4; 2]; 3],
    /// Per child: an inner node index (`groups == 0`) or a leaf's first triangle group. Inner
    /// children come first and are consecutive nodes: `child[k] == child[0] + k` for them.
    child: [u32; 4],
    /// Per child: 0 for an inner node, the leaf's number of triangle groups, or [`EMPTY`].
    groups: [u32; 4],
}

// The sizes the module docs promise: two cache lines per node, 144 bytes per triangle group.
const _: () = assert!(std::mem::size_of::<Node4>() == 128 && std::mem::size_of::<Tri4>() == 144);

/// Four triangles prepared for intersection (structure of arrays; padding lanes are zero).
#[derive(Copy, Clone, Debug)]
#[repr(C, align(16))]
struct Tri4 {
    v0: [F4; 3],
    e1: [F4; 3],
    e2: [F4; 3],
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
    /// 4-wide nodes; the root is node 0.
    nodes: Vec<Node4>,
    /// Triangle groups in leaf order.
    tris: Vec<Tri4>,
    /// Mesh triangle index of each lane of `tris` ([`PAD`] for padding).
    ids: Vec<[u32; 4]>,
    /// Bounds of all triangles.
    bounds: Aabb,
    /// The most entries the traversal stack can hold at once.
    stack_need: usize,
}

/// A pending child: what [`Node4::child`] and [`Node4::groups`] say, and its entry distance.
#[derive(Copy, Clone, Debug, Default)]
struct Entry {
    child: u32,
    groups: u32,
    t: f32,
}

/// A ray broadcast to four lanes, with its reciprocal direction and entry planes.
struct RayData {
    o: [F4; 3],
    d: [F4; 3],
    /// `1 / d`, for the planes a box is entered through (infinite for a zero component).
    inv: [F4; 3],
    /// `1 / d` widened by [`ROBUST_EXIT`], for the planes a box is left through.
    inv_exit: [F4; 3],
    /// Per axis: 0 when the ray enters a box through its minimum plane (non-negative
    /// direction), 1 through its maximum.
    near: [usize; 3],
    /// Whether some `1 / d` is infinite, so that a slab distance can be `0 * inf = NaN` (the
    /// ray lying in a box's plane).
    in_plane: bool,
}

impl RayData {
    #[inline(always)]
    fn new(ray: &Ray) -> RayData {
        let inv = ray.dir.map(|c| 1.0 / c);
        let near = [0, 1, 2].map(|a| (inv[a] < 0.0) as usize);
        RayData {
            o: [0, 1, 2].map(|a| F4::splat(ray.origin[a])),
            d: [0, 1, 2].map(|a| F4::splat(ray.dir[a])),
            inv: [0, 1, 2].map(|a| F4::splat(inv[a])),
            inv_exit: [0, 1, 2].map(|a| F4::splat(inv[a] * ROBUST_EXIT)),
            near,
            in_plane: !inv.iter().all(|c| c.is_finite()),
        }
    }
}

/// Child slots sorted by entry distance, at most four.
struct Hits {
    e: [Entry; 4],
    n: usize,
}

impl Bvh {
    /// Builds the hierarchy for `mesh`.
    pub fn build(mesh: &TriangleMesh) -> Bvh {
        let bin = build::build_binary(mesh, MAX_LEAF);
        let mut bvh = Bvh {
            nodes: vec![empty_node()],
            tris: Vec::with_capacity(bin.ids.len().div_ceil(3)),
            ids: Vec::with_capacity(bin.ids.len().div_ceil(3)),
            bounds: bin.nodes[0].bounds,
            stack_need: 0,
        };
        // Work list of (binary node, its 4-wide node, stack entries pending above it).
        let mut work = vec![(0usize, 0usize, 0usize)];
        while let Some((b, n4, pending)) = work.pop() {
            let mut kids = [0u32; 4];
            let mut len = match bin.nodes[b].children {
                Some((l, r)) => {
                    kids[0] = l;
                    kids[1] = r;
                    2
                }
                // Only a root can be a leaf here (a mesh of at most MAX_LEAF triangles).
                None => {
                    kids[0] = b as u32;
                    1
                }
            };
            while len < 4 {
                let open = (0..len)
                    .filter(|&i| bin.nodes[kids[i] as usize].children.is_some())
                    .max_by(|&i, &j| {
                        let a = bin.nodes[kids[i] as usize].bounds.area();
                        let b = bin.nodes[kids[j] as usize].bounds.area();
                        a.total_cmp(&b)
                    });
                let Some(i) = open else { break };
                let (l, r) = bin.nodes[kids[i] as usize].children.expect("filtered on children");
                kids[i] = l;
                kids[len] = r;
                len += 1;
            }
            // Inner children first: they get consecutive node indices, so child `k` of a node
            // is `child[0] + k` (see `traverse`).
            kids[..len].sort_by_key(|&kid| bin.nodes[kid as usize].children.is_none());
            let below = pending + len - 1;
            bvh.stack_need = bvh.stack_need.max(below);
            let mut lo = [[f32::INFINITY; 4]; 3];
            let mut hi = [[f32::NEG_INFINITY; 4]; 3];
            let mut child = [0u32; 4];
            let mut groups = [EMPTY; 4];
            for (k, &kid) in kids[..len].iter().enumerate() {
                let kn = &bin.nodes[kid as usize];
                for a in 0..3 {
                    lo[a][k] = kn.bounds.min[a];
                    hi[a][k] = kn.bounds.max[a];
                }
                if kn.children.is_some() {
                    child[k] = bvh.nodes.len() as u32;
                    groups[k] = 0;
                    work.push((kid as usize, bvh.nodes.len(), below));
                    bvh.nodes.push(empty_node());
                } else {
                    child[k] = bvh.tris.len() as u32;
                    let leaf = &bin.ids[kn.start as usize..kn.end as usize];
                    for chunk in leaf.chunks(4) {
                        bvh.push_group(mesh, chunk);
                    }
                    groups[k] = leaf.len().div_ceil(4) as u32;
                }
            }
            bvh.nodes[n4] = Node4 {
                planes: [0, 1, 2].map(|a| [F4::from_array(lo[a]), F4::from_array(hi[a])]),
                child,
                groups,
            };
        }
        bvh
    }

    /// Appends one group of up to four triangles (mesh indices `chunk`).
    fn push_group(&mut self, mesh: &TriangleMesh, chunk: &[u32]) {
        let mut v = [[[0f32; 4]; 3]; 3];
        let mut ids = [PAD; 4];
        for (lane, &id) in chunk.iter().enumerate() {
            let [a, b, c] = mesh.corners(id as usize);
            let (e1, e2) = (b - a, c - a);
            for axis in 0..3 {
                v[0][axis][lane] = a[axis];
                v[1][axis][lane] = e1[axis];
                v[2][axis][lane] = e2[axis];
            }
            ids[lane] = id;
        }
        let f = |k: usize| v[k].map(F4::from_array);
        self.tris.push(Tri4 {
            v0: f(0),
            e1: f(1),
            e2: f(2),
        });
        self.ids.push(ids);
    }

    /// Tree statistics for diagnostics: `(depth, mean triangles per leaf, leaves)`, where the
    /// depth counts 4-wide nodes and leaves on the longest path.
    pub fn stats(&self) -> (usize, f64, usize) {
        let mut maxd = 0;
        let mut leaves = 0;
        let mut tris = 0;
        let mut st = vec![(0usize, 1usize)];
        while let Some((n, d)) = st.pop() {
            maxd = maxd.max(d);
            let node = &self.nodes[n];
            for k in 0..4 {
                match node.groups[k] {
                    EMPTY => {}
                    0 => st.push((node.child[k] as usize, d + 1)),
                    g => {
                        maxd = maxd.max(d + 1);
                        leaves += 1;
                        let first = node.child[k] as usize;
                        tris += self.ids[first..first + g as usize]
                            .iter()
                            .flatten()
                            .filter(|&&id| id != PAD)
                            .count();
                    }
                }
            }
        }
        (maxd, tris as f64 / leaves.max(1) as f64, leaves)
    }

    /// Number of (4-wide) nodes, for diagnostics.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The bounds of everything.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The closest hit of `ray` with `t` in `(0, t_max)`.
    pub fn cast(&self, ray: &Ray, t_max: f32) -> Option<MeshHit> {
        self.with_stack(|stack| self.traverse::<false>(ray, t_max, stack))
    }

    /// Whether `ray` hits anything with `t` in `(0, t_max)` (stops at the first hit found).
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        self.with_stack(|stack| self.traverse::<true>(ray, t_max, stack))
            .is_some()
    }

    /// Runs `f` with a traversal stack of at least `stack_need` entries: on the machine
    /// stack for every tree of sensible depth, on the heap for degenerate ones.
    #[inline(always)]
    fn with_stack<R>(&self, f: impl FnOnce(&mut [MaybeUninit<Entry>]) -> R) -> R {
        if self.stack_need <= 32 {
            f(&mut [MaybeUninit::uninit(); 32])
        } else if self.stack_need <= 96 {
            f(&mut [MaybeUninit::uninit(); 96])
        } else {
            f(&mut vec![MaybeUninit::uninit(); self.stack_need])
        }
    }

    #[inline(always)]
    fn traverse<const ANY: bool>(&self, ray: &Ray, t_max: f32, stack: &mut [MaybeUninit<Entry>]) -> Option<MeshHit> {
        // A non-finite ray, or a `t_max` that is not positive (or NaN), hits nothing.
        let positive = t_max > 0.0;
        if !positive || !ray.origin.iter().chain(ray.dir.iter()).all(|c| c.is_finite()) {
            return None;
        }
        let r = RayData::new(ray);
        if r.in_plane {
            self.walk::<ANY, true>(&r, t_max, stack)
        } else {
            self.walk::<ANY, false>(&r, t_max, stack)
        }
    }

    /// The traversal proper; `IN_PLANE` is `r.in_plane` (see [`slab4`]).
    #[inline(always)]
    fn walk<const ANY: bool, const IN_PLANE: bool>(
        &self,
        r: &RayData,
        t_max: f32,
        stack: &mut [MaybeUninit<Entry>],
    ) -> Option<MeshHit> {
        let mut best = t_max;
        // (group, lane, u, v) of the best hit so far.
        let mut found: Option<(usize, usize, f32, f32)> = None;
        let mut sp = 0usize;
        // Tests the triangle groups `first..first + n` of a leaf.
        macro_rules! leaf {
            ($first:expr, $n:expr, $done:lifetime) => {
                let first = $first as usize;
                for g in first..first + $n as usize {
                    if let Some((lane, t, u, v)) = intersect4(&self.tris[g], r, best) {
                        best = t;
                        found = Some((g, lane, u, v));
                        if ANY {
                            break $done;
                        }
                    }
                }
            };
        }
        // The inner node being visited. The loop is written so that the next inner node's
        // index is known as soon as the slab mask is: inner children are stored first and
        // contiguously, so child `k` is `child[0] + k`, and whether it is a leaf is a branch
        // (predicted) rather than a data dependency.
        let mut node_index = 0usize;
        'visit: loop {
            let node = &self.nodes[node_index];
            let (mask, tn) = slab4::<IN_PLANE>(node, r, best);
            if mask != 0 {
                if mask & (mask - 1) == 0 {
                    let k = mask.trailing_zeros() as usize;
                    let groups = node.groups[k];
                    if groups == 0 {
                        node_index = node.child[0] as usize + k;
                        continue 'visit;
                    }
                    leaf!(node.child[k], groups, 'visit);
                } else {
                    let hits = sorted_hits(node, mask, tn.to_array());
                    for e in hits.e[1..hits.n].iter().rev() {
                        stack[sp] = MaybeUninit::new(*e);
                        sp += 1;
                    }
                    let e = hits.e[0];
                    if e.groups == 0 {
                        node_index = e.child as usize;
                        continue 'visit;
                    }
                    leaf!(e.child, e.groups, 'visit);
                }
            }
            // Pop the next child that can still hold a closer hit.
            loop {
                if sp == 0 {
                    break 'visit;
                }
                sp -= 1;
                // SAFETY: `stack[..sp]` is initialised: `sp` only grows by one right after a write
                // to `stack[sp]`, and shrinks before a read, so every index below it was written.
                let e = unsafe { stack[sp].assume_init() };
                if e.t <= best {
                    if e.groups == 0 {
                        node_index = e.child as usize;
                        continue 'visit;
                    }
                    leaf!(e.child, e.groups, 'visit);
                }
            }
        }
        found.map(|(g, lane, u, v)| MeshHit {
            t: best,
            triangle: self.ids[g][lane],
            u,
            v,
        })
    }

    /// The nearest point of the mesh to `p` within `max_dist`: `(distance, point, triangle)`.
    pub fn nearest(&self, p: &Vec3, max_dist: f32) -> Option<(f32, Vec3, u32)> {
        let mut best_sq = max_dist * max_dist;
        let mut best: Option<(Vec3, u32)> = None;
        let pp = [0, 1, 2].map(|a| F4::splat(p[a]));
        let zero = F4::splat(0.0);
        let mut stack = Vec::with_capacity(self.stack_need + 1);
        stack.push(Entry::default());
        while let Some(e) = stack.pop() {
            if e.t > best_sq {
                continue;
            }
            if e.groups == 0 {
                let node = &self.nodes[e.child as usize];
                let mut d2 = zero;
                for (&[lo, hi], &p) in node.planes.iter().zip(&pp) {
                    let d = (lo - p).max(p - hi).max(zero);
                    d2 = d2 + d * d;
                }
                let d2 = d2.to_array();
                let mut kids = [(0usize, 0f32); 4];
                let mut n = 0;
                for (k, (&g, &d)) in node.groups.iter().zip(&d2).enumerate() {
                    if g != EMPTY && d <= best_sq {
                        kids[n] = (k, d);
                        n += 1;
                    }
                }
                // Push the farthest first so the nearest is searched first.
                kids[..n].sort_unstable_by(|a, b| b.1.total_cmp(&a.1));
                for &(k, d) in &kids[..n] {
                    stack.push(Entry {
                        child: node.child[k],
                        groups: node.groups[k],
                        t: d,
                    });
                }
            } else {
                let first = e.child as usize;
                for g in first..first + e.groups as usize {
                    let t = &self.tris[g];
                    let lanes = |v: &[F4; 3]| v.map(|c| c.to_array());
                    let (v0, e1, e2) = (lanes(&t.v0), lanes(&t.e1), lanes(&t.e2));
                    for lane in 0..4 {
                        let id = self.ids[g][lane];
                        if id == PAD {
                            continue;
                        }
                        let a = Vec3::new(v0[0][lane], v0[1][lane], v0[2][lane]);
                        let b = a + Vec3::new(e1[0][lane], e1[1][lane], e1[2][lane]);
                        let c = a + Vec3::new(e2[0][lane], e2[1][lane], e2[2][lane]);
                        let q = closest_on_triangle(p, &a, &b, &c);
                        let dsq = (q - p).norm_squared();
                        if dsq <= best_sq {
                            best_sq = dsq;
                            best = Some((q, id));
                        }
                    }
                }
            }
        }
        best.map(|(q, id)| (best_sq.sqrt(), q, id))
    }
}

/// A node with four unused slots.
fn empty_node() -> Node4 {
    Node4 {
        planes: [[F4::splat(f32::INFINITY), F4::splat(f32::NEG_INFINITY)]; 3],
        child: [0; 4],
        groups: [EMPTY; 4],
    }
}

/// Slab test of the ray against the four child boxes of `node` within `[0, t_max]`: the mask of
/// children entered (bit `k` for child `k`) and their entry distances.
///
/// Boxes are closed: a ray with a zero direction component that lies exactly in a box's plane
/// (distance `0 * inf = NaN` on that axis) enters the box if it is within the other slabs, so
/// that every triangle the ray can hit is tested, also when it touches a box only on a face.
/// `min`/`max` return their second operand when either is NaN, so with `IN_PLANE` every
/// distance is a first operand against a NaN-free second one, which ignores NaN distances
/// (depth-3 reductions); without it, no distance can be NaN and the reductions are trees of
/// depth two. Successive node tests depend on each other (the next node is read from this one's
/// result), so that depth is what costs; for the same reason the exit widening is folded into
/// the ray's reciprocal.
#[inline(always)]
fn slab4<const IN_PLANE: bool>(node: &Node4, r: &RayData, t_max: f32) -> (u32, F4) {
    let t0 = [0, 1, 2].map(|a| (node.planes[a][r.near[a] & 1] - r.o[a]) * r.inv[a]);
    let t1 = [0, 1, 2].map(|a| (node.planes[a][(r.near[a] & 1) ^ 1] - r.o[a]) * r.inv_exit[a]);
    let zero = F4::splat(0.0);
    let best = F4::splat(t_max);
    let (tn, tf) = if IN_PLANE {
        let tn = t0[2].max(t0[0].max(zero)).max(t0[1].max(zero));
        let tf = t1[2].min(t1[0].min(best)).min(t1[1].min(best));
        (tn, tf)
    } else {
        let tn = t0[0].max(t0[1]).max(t0[2].max(zero));
        let tf = t1[0].min(t1[1]).min(t1[2].min(best));
        (tn, tf)
    };
    (tn.le(tf).bits(), tn)
}

/// The entered children of `node` (`mask`, at least two), sorted by entry distance `tn`.
#[inline(always)]
fn sorted_hits(node: &Node4, mask: u32, tn: [f32; 4]) -> Hits {
    let mut h = Hits {
        e: [Entry::default(); 4],
        n: 0,
    };
    let mut m = mask;
    while m != 0 {
        let k = m.trailing_zeros() as usize;
        m &= m - 1;
        let e = Entry {
            child: node.child[k],
            groups: node.groups[k],
            t: tn[k],
        };
        // Insertion sort: at most four entries.
        let mut j = h.n;
        while j > 0 && h.e[j - 1].t > e.t {
            h.e[j] = h.e[j - 1];
            j -= 1;
        }
        h.e[j] = e;
        h.n += 1;
    }
    h
}

/// Four-wide Möller–Trumbore, two-sided: the lane, `t`, `u` and `v` of the closest of the four
/// triangles hit with `t` in `(1e-6, t_max)` (the lowest lane among equal `t`). Every lane is
/// computed exactly as [`intersect`] computes one triangle.
#[inline(always)]
fn intersect4(tri: &Tri4, r: &RayData, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    let [dx, dy, dz] = r.d;
    let [e1x, e1y, e1z] = tri.e1;
    let [e2x, e2y, e2z] = tri.e2;
    let px = dy * e2z - dz * e2y;
    let py = dz * e2x - dx * e2z;
    let pz = dx * e2y - dy * e2x;
    let det = e1x * px + e1y * py + e1z * pz;
    let one = F4::splat(1.0);
    let zero = F4::splat(0.0);
    let ok = F4::splat(1e-12).le(det.abs());
    let inv = one / det;
    let tx = r.o[0] - tri.v0[0];
    let ty = r.o[1] - tri.v0[1];
    let tz = r.o[2] - tri.v0[2];
    let u = (tx * px + ty * py + tz * pz) * inv;
    let ok = ok.and(zero.le(u)).and(u.le(one));
    let qx = ty * e1z - tz * e1y;
    let qy = tz * e1x - tx * e1z;
    let qz = tx * e1y - ty * e1x;
    let v = (dx * qx + dy * qy + dz * qz) * inv;
    let ok = ok.and(zero.le(v)).and((u + v).le(one));
    let t = (e2x * qx + e2y * qy + e2z * qz) * inv;
    let ok = ok.and(F4::splat(1e-6).lt(t)).and(t.lt(F4::splat(t_max)));
    let mask = ok.bits();
    if mask == 0 {
        return None;
    }
    let lane = if mask & (mask - 1) == 0 {
        mask.trailing_zeros() as usize
    } else {
        let tt = F4::select(ok, t, F4::splat(f32::INFINITY));
        (tt.eq(F4::splat(tt.hmin())).bits() & mask).trailing_zeros() as usize
    };
    Some((lane, t.to_array()[lane], u.to_array()[lane], v.to_array()[lane]))
}

/// Möller–Trumbore for one triangle `(v0, e1, e2)`, two-sided: `(t, u, v)` with `t` in
/// `(1e-6, t_max)`. The reference that [`intersect4`] matches lane by lane.
#[cfg_attr(not(test), allow(dead_code))]
fn intersect(
    v0: &[f32; 3],
    e1: &[f32; 3],
    e2: &[f32; 3],
    o: &[f32; 3],
    d: &[f32; 3],
    t_max: f32,
) -> Option<(f32, f32, f32)> {
    let [e1x, e1y, e1z] = *e1;
    let [e2x, e2y, e2z] = *e2;
    let px = d[1] * e2z - d[2] * e2y;
    let py = d[2] * e2x - d[0] * e2z;
    let pz = d[0] * e2y - d[1] * e2x;
    let det = e1x * px + e1y * py + e1z * pz;
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let tx = o[0] - v0[0];
    let ty = o[1] - v0[1];
    let tz = o[2] - v0[2];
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

    /// Brute force closest hit with the scalar test, the reference for the BVH.
    fn brute(mesh: &TriangleMesh, ray: &Ray, t_max: f32) -> Option<(f32, u32)> {
        let o = ray.origin.into();
        let d = ray.dir.into();
        let mut best: Option<(f32, u32)> = None;
        for k in 0..mesh.triangles().len() {
            let [a, b, c] = mesh.corners(k);
            let limit = best.map_or(t_max, |b| b.0);
            if let Some((t, _, _)) = intersect(&a.into(), &(b - a).into(), &(c - a).into(), &o, &d, limit) {
                best = Some((t, k as u32));
            }
        }
        best
    }

    fn random_ray(rng: &mut rand::rngs::StdRng, span: f32) -> Ray {
        let o = Vec3::from_fn(|_, _| rng.random_range(-span..span));
        let target = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        Ray::new(o, target - o)
    }

    #[test]
    fn bvh_agrees_with_brute_force() {
        let mesh = TriangleMesh::blob(1.0, 3, 0.3, 3);
        let bvh = Bvh::build(&mesh);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut hits = 0;
        for _ in 0..2000 {
            let ray = random_ray(&mut rng, 3.0);
            let a = bvh.cast(&ray, f32::INFINITY).map(|h| (h.t, h.triangle));
            let b = brute(&mesh, &ray, f32::INFINITY);
            match (a, b) {
                (Some(a), Some(b)) => {
                    // The same arithmetic: t is bit-identical, and so is the triangle unless two
                    // triangles tie.
                    assert_eq!(a.0, b.0, "{a:?} vs {b:?}");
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
            let p = Vec3::from_fn(|_, _| rng.random_range(-2.0..2.0));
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

    #[test]
    fn four_wide_test_matches_scalar_lane_by_lane() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let mut hits = 0;
        for _ in 0..20_000 {
            // Triangles near the origin, some of them slivers; rays through the region, some
            // with zero direction components.
            let tris: Vec<[Vec3; 3]> = (0..4)
                .map(|_| {
                    let a = Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0));
                    let b = a + Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0));
                    let c = if rng.random_bool(0.1) {
                        a + (b - a) * rng.random_range(0.0..2.0) + Vec3::repeat(1e-7)
                    } else {
                        a + Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0))
                    };
                    [a, b, c]
                })
                .collect();
            // Aim at a point near one of the triangles (barycentrics a bit beyond [0, 1], so
            // that edges are crossed both ways), or anywhere.
            let origin = Vec3::from_fn(|_, _| rng.random_range(-2.0..2.0));
            let [a, b, c] = tris[rng.random_range(0..4)];
            let (s, t) = (rng.random_range(-0.2..1.2), rng.random_range(-0.2..1.2));
            let aim = a + (b - a) * s + (c - a) * t;
            let mut dir = if rng.random_bool(0.8) {
                aim - origin
            } else {
                Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0))
            };
            for a in 0..3 {
                if rng.random_bool(0.2) {
                    dir[a] = 0.0;
                }
            }
            let ray = Ray::new(origin, dir);
            let t_max = if rng.random_bool(0.5) {
                f32::INFINITY
            } else {
                rng.random_range(0.1..3.0)
            };
            let lanes = rng.random_range(1..=4);
            let mesh = TriangleMesh::new(
                tris[..lanes].iter().flatten().copied().collect(),
                (0..lanes as u32).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect(),
            );
            let Ok(mesh) = mesh else { continue };
            let mut bvh = Bvh::build(&mesh);
            bvh.tris.clear();
            bvh.ids.clear();
            let all: Vec<u32> = (0..mesh.triangles().len() as u32).collect();
            bvh.push_group(&mesh, &all);
            let r = RayData::new(&ray);
            let wide = intersect4(&bvh.tris[0], &r, t_max).map(|(l, t, u, v)| (bvh.ids[0][l], t, u, v));
            let mut scalar: Option<(u32, f32, f32, f32)> = None;
            for k in 0..mesh.triangles().len() {
                let [a, b, c] = mesh.corners(k);
                let limit = scalar.map_or(t_max, |s| s.1);
                let h = intersect(
                    &a.into(),
                    &(b - a).into(),
                    &(c - a).into(),
                    &ray.origin.into(),
                    &ray.dir.into(),
                    limit,
                );
                if let Some((t, u, v)) = h {
                    scalar = Some((k as u32, t, u, v));
                }
            }
            assert_eq!(wide, scalar, "{ray:?} {tris:?}");
            hits += wide.is_some() as usize;
        }
        assert!(hits > 1000, "{hits}");
    }

    #[test]
    fn stack_bound_holds_and_deep_trees_stay_correct() {
        // Triangles of geometrically growing size along x: binned SAH peels them off one at a
        // time, the deepest kind of tree it builds; plus 300 copies of one triangle (equal
        // centroids, split at the median).
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for k in 0..120u32 {
            let s = 1.15f32.powi(k as i32) * 1e-3;
            let x = s;
            vertices.extend([Vec3::new(x, -s, -s), Vec3::new(x, s, -s), Vec3::new(x, 0.0, s)]);
            triangles.push([3 * k, 3 * k + 1, 3 * k + 2]);
        }
        let base = vertices.len() as u32;
        vertices.extend([
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.5, 0.0, 1.0),
            Vec3::new(0.0, 0.5, 1.0),
        ]);
        for _ in 0..300 {
            triangles.push([base, base + 1, base + 2]);
        }
        let mesh = TriangleMesh::new(vertices, triangles).unwrap();
        let bvh = Bvh::build(&mesh);
        assert!(bvh.stack_need > 3, "{}", bvh.stack_need);
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut hits = 0;
        for _ in 0..3000 {
            let o = Vec3::new(
                rng.random_range(-1.0..1e3),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            let target = Vec3::new(
                rng.random_range(0.0..1e3),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let ray = Ray::new(o, target - o);
            // A stack of exactly the computed bound: indexing past it would panic.
            let mut stack = vec![MaybeUninit::uninit(); bvh.stack_need];
            let a = bvh.traverse::<false>(&ray, f32::INFINITY, &mut stack).map(|h| h.t);
            let b = brute(&mesh, &ray, f32::INFINITY).map(|h| h.0);
            assert_eq!(a, b, "{ray:?}");
            assert_eq!(bvh.cast(&ray, f32::INFINITY).map(|h| h.t), b);
            hits += b.is_some() as usize;
        }
        assert!(hits > 300, "{hits}");
    }

    #[test]
    fn non_finite_rays_and_limits_hit_nothing() {
        let mesh = TriangleMesh::icosphere(1.0, 2);
        let bvh = Bvh::build(&mesh);
        let down = Ray::new(Vec3::new(0.1, 0.2, 5.0), -Vec3::z());
        assert!(bvh.cast(&down, f32::INFINITY).is_some());
        assert!(bvh.cast(&down, 3.9).is_none(), "t_max before the sphere");
        assert!(bvh.cast(&down, f32::NAN).is_none());
        assert!(bvh.cast(&down, -1.0).is_none());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let r = Ray {
                origin: Vec3::new(bad, 0.0, 5.0),
                dir: -Vec3::z(),
            };
            assert!(bvh.cast(&r, f32::INFINITY).is_none());
            assert!(!bvh.occluded(&r, f32::INFINITY));
            let r = Ray {
                origin: Vec3::new(0.0, 0.0, 5.0),
                dir: Vec3::new(0.0, bad, -1.0),
            };
            assert!(bvh.cast(&r, f32::INFINITY).is_none());
        }
        // A zero direction (what `Ray::new` makes of a zero vector) hits nothing.
        assert!(bvh
            .cast(&Ray::new(Vec3::zeros(), Vec3::zeros()), f32::INFINITY)
            .is_none());
    }

    #[test]
    fn stats_count_every_triangle_once() {
        let mesh = TriangleMesh::terrain(40, 2.0, 0.3, 1);
        let bvh = Bvh::build(&mesh);
        let (depth, mean, leaves) = bvh.stats();
        assert!((mean * leaves as f64 - mesh.triangles().len() as f64).abs() < 1e-6);
        assert!(mean <= MAX_LEAF as f64 && depth >= 3, "{depth} {mean} {leaves}");
        let mut seen: Vec<u32> = bvh.ids.iter().flatten().copied().filter(|&i| i != PAD).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..mesh.triangles().len() as u32).collect::<Vec<_>>());
        // A mesh of one triangle: a root with one leaf.
        let one = TriangleMesh::new(vec![Vec3::zeros(), Vec3::x(), Vec3::y()], vec![[0, 1, 2]]).unwrap();
        let bvh = Bvh::build(&one);
        assert_eq!(bvh.stats(), (2, 1.0, 1));
        assert_eq!(bvh.node_count(), 1);
        let h = bvh.cast(&Ray::new(Vec3::new(0.2, 0.2, 1.0), -Vec3::z()), 2.0).unwrap();
        assert_eq!((h.t, h.triangle), (1.0, 0));
        assert!((h.u - 0.2).abs() < 1e-6 && (h.v - 0.2).abs() < 1e-6, "{h:?}");
    }
}
