//! The binary binned-SAH tree that [`Bvh::build`](super::Bvh::build) collapses into the 4-wide
//! one.
//!
//! Top-down: each node bins its triangles' centroids into [`BINS`] bins on each of the three
//! axes, sweeps the bins for the split of least surface-area-heuristic cost, and becomes a leaf
//! when that is cheaper (and it holds at most [`MAX_LEAF`](super::MAX_LEAF) triangles). Leaves
//! are intersected four triangles at a time, so a leaf of `n` triangles costs `ceil(n / 4)`
//! tests: the heuristic counts those groups, not triangles, which favours leaves of 4 and 8.
//! Below [`SAH_DEPTH`] (reached only by degenerate inputs, such as thousands of triangles
//! sharing one centroid), nodes split at the object median instead, which bounds the depth at
//! `SAH_DEPTH + log2(n)` and with it the traversal stack.

use crate::math::{Aabb, Vec3};
use crate::mesh::TriangleMesh;

/// Bins per axis.
const BINS: usize = 32;
/// The deepest level split by the heuristic; deeper nodes split at the object median.
const SAH_DEPTH: usize = 48;
/// Cost of visiting an inner node, relative to one 4-triangle intersection test.
const COST_NODE: f32 = 1.0;

/// A node of the binary tree.
pub(super) struct BinNode {
    /// Bounds of its triangles.
    pub bounds: Aabb,
    /// Inner: `Some((left, right))` node indices; leaf: `None`.
    pub children: Option<(u32, u32)>,
    /// Leaf triangles `ids[start..end]` (also set, and unused, for inner nodes).
    pub start: u32,
    /// End of the leaf range.
    pub end: u32,
}

/// The binary tree: nodes (root at 0) and triangle indices in leaf order.
pub(super) struct BinTree {
    /// The nodes.
    pub nodes: Vec<BinNode>,
    /// Triangle indices; each leaf owns a contiguous range.
    pub ids: Vec<u32>,
}

struct BuildTri {
    bounds: Aabb,
    centroid: Vec3,
}

/// Number of 4-triangle groups a leaf of `n` triangles needs.
fn groups(n: usize) -> f32 {
    n.div_ceil(4) as f32
}

/// Builds the binary tree over all triangles of `mesh`, with leaves of at most `max_leaf`.
pub(super) fn build_binary(mesh: &TriangleMesh, max_leaf: usize) -> BinTree {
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
    let mut nodes = Vec::with_capacity(2 * n.div_ceil(2) + 1);
    nodes.push(BinNode {
        bounds: Aabb::empty(),
        children: None,
        start: 0,
        end: n as u32,
    });
    // Work list of (node, depth); a node's triangles are ids[start..end].
    let mut work = vec![(0usize, 0usize)];
    while let Some((node, depth)) = work.pop() {
        let (start, end) = (nodes[node].start as usize, nodes[node].end as usize);
        let mut bounds = Aabb::empty();
        let mut cb = Aabb::empty();
        for &id in &ids[start..end] {
            bounds = bounds.union(&info[id as usize].bounds);
            cb.grow(&info[id as usize].centroid);
        }
        nodes[node].bounds = bounds;
        let count = end - start;
        if count <= 1 {
            continue;
        }
        let part = &mut ids[start..end];
        let mid = if depth < SAH_DEPTH {
            match sah_split(&info, part, &cb, &bounds, max_leaf) {
                Split::Leaf => continue,
                Split::At(m) => start + m,
                Split::None => start + median_split(&info, part, &cb),
            }
        } else if count <= max_leaf {
            continue;
        } else {
            start + median_split(&info, part, &cb)
        };
        let left = nodes.len();
        nodes[node].children = Some((left as u32, left as u32 + 1));
        for (s, e) in [(start, mid), (mid, end)] {
            nodes.push(BinNode {
                bounds: Aabb::empty(),
                children: None,
                start: s as u32,
                end: e as u32,
            });
        }
        work.push((left, depth + 1));
        work.push((left + 1, depth + 1));
    }
    BinTree { nodes, ids }
}

enum Split {
    /// A leaf is cheaper (and allowed).
    Leaf,
    /// Split after this many triangles (ids reordered).
    At(usize),
    /// No bin boundary separates the centroids.
    None,
}

/// Finds the binned-SAH split of `ids` over the three axes, reordering `ids` when splitting.
fn sah_split(info: &[BuildTri], ids: &mut [u32], cb: &Aabb, bounds: &Aabb, max_leaf: usize) -> Split {
    let n = ids.len();
    let ext = cb.max - cb.min;
    // (cost, axis, first bin of the right part)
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
        // Left sweep: area and count of bins 0..i.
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
            let cost = left_area[i] * groups(l) + acc.area() * groups(cnt);
            if cost < best.0 {
                best = (cost, axis, i);
            }
        }
    }
    let area = bounds.area();
    let split_cost = COST_NODE * area + best.0;
    if n <= max_leaf && (best.0.is_infinite() || area * groups(n) <= split_cost) {
        return Split::Leaf;
    }
    if best.0.is_infinite() {
        return Split::None;
    }
    let (_, axis, split_bin) = best;
    let scale = BINS as f32 / ext[axis];
    let bin_of = |c: &Vec3| (((c[axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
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
    if i > 0 && i < n {
        Split::At(i)
    } else {
        Split::None
    }
}

/// Splits `ids` at the middle by centroid along the longest centroid axis (any order when all
/// centroids are equal) and returns the size of the left part (`len / 2`, at least 1).
fn median_split(info: &[BuildTri], ids: &mut [u32], cb: &Aabb) -> usize {
    let ext = cb.max - cb.min;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = ids.len() / 2;
    ids.select_nth_unstable_by(mid, |a, b| {
        info[*a as usize].centroid[axis].total_cmp(&info[*b as usize].centroid[axis])
    });
    mid.max(1)
}
