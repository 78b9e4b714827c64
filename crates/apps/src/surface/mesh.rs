//! Incremental meshing of a [`VoxelBlockGrid`]: [`MeshCache`] keeps one small mesh per block and
//! rebuilds only the blocks whose voxels (or their neighbours' voxels) changed; [`TriMesh`] is
//! the welded union, the "current mesh".
//!
//! # Method: surface nets
//! Each cube of 8 voxel centres with an observed sign change on one of its edges (both ends
//! with weight at least [`MeshCache::min_weight`]) gets one vertex, the mean of the observed
//! zero crossings on its edges (linear interpolation, as in marching cubes). Each voxel
//! edge with a sign change gets one quad joining the vertices of the four cubes around it, split
//! along its shorter diagonal and wound so that the normal points into free space. This is
//! "naive surface nets" (S. Gibson, "Constrained elastic surface nets", MERL TR-99-24, 1999,
//! without the relaxation step; see also M. Lysenko's 2012 comparison with marching cubes).
//! It needs no case tables, makes about half the triangles of marching cubes for the same
//! surface, and welds across blocks by construction: a vertex is named by the global
//! coordinates of its cube, so the per-block meshes join into one closed surface.
//!
//! An edge whose two ends both sit at the truncation limit (`|tsdf| = 1`, one in front and one
//! behind) has no observed zero crossing (it is the seam between free space and the unseen
//! side of an occluding edge) and makes no quad.
//!
//! # Ownership of blocks
//! Block `K` owns the voxel edges that start inside it. Their quads use cubes one voxel into
//! the neighbours at `-1`, and cube vertices use voxels one into the neighbours at `+1`, so a
//! block's mesh reads a 10^3 window of voxels and must be rebuilt when any of its 26 neighbours
//! changes.
//!
//! # Chunks: what a delta carries
//! For publication, blocks are grouped into chunks of [`CHUNK_BLOCKS`]^3 blocks (keyed by
//! [`chunk_of`]). The cache remembers which chunks' meshes changed since the last
//! [`MeshCache::take_dirty_chunks`] (a re-meshed block whose mesh came out identical does not
//! count), and [`MeshCache::chunk_mesh`] gives one chunk's complete triangles, welded inside the
//! chunk, with each vertex's weld key (its packed global cube coordinates): a receiver that
//! keeps the newest mesh of every chunk ([`ChunkModel`]) and welds by those keys has exactly
//! the current mesh. The cost of both is bounded by the chunk, not by the model.

use std::collections::BTreeMap;

use syncscan_core::wire::MeshChunkView;

use super::grid::{BlockKey, KeyMap, VoxelBlockGrid, BLOCK};

/// Updates that re-mesh fewer blocks than this run on the calling thread only.
pub const PARALLEL_MIN_BLOCKS: usize = 32;

/// Blocks per chunk edge: a chunk spans `CHUNK_BLOCKS * 8` voxels per axis.
pub const CHUNK_BLOCKS: i32 = 2;

/// Coordinates of a chunk (block coordinates divided by [`CHUNK_BLOCKS`], rounded down).
pub type ChunkKey = [i32; 3];

/// The chunk that holds block `block`.
pub fn chunk_of(block: BlockKey) -> ChunkKey {
    block.map(|v| v.div_euclid(CHUNK_BLOCKS))
}

/// Most vertices a chunk's mesh can have: one per cube of the `(8 CHUNK_BLOCKS + 2)^3` cubes
/// its blocks' meshes reach.
pub const MAX_CHUNK_VERTICES: usize = (8 * CHUNK_BLOCKS as usize + 2).pow(3);
/// Most triangles a chunk's mesh can have: two per voxel edge it owns (three per voxel).
pub const MAX_CHUNK_TRIANGLES: usize = 6 * (8 * CHUNK_BLOCKS as usize).pow(3);

/// One chunk's mesh, welded inside the chunk, with the weld key of every vertex.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChunkMesh {
    /// Weld key of each vertex (packed global cube coordinates): equal keys in two chunks are
    /// the same vertex.
    pub weld_keys: Vec<u64>,
    /// Vertex positions, world frame, metres.
    pub positions: Vec<[f32; 3]>,
    /// Vertex colours.
    pub colors: Vec<[u8; 3]>,
    /// Triangles as indices into this chunk's vertices.
    pub triangles: Vec<[u32; 3]>,
}

impl ChunkMesh {
    /// The wire view of this chunk at `key` (a removal if it has no triangles).
    pub fn view(&self, key: ChunkKey, refresh: bool) -> MeshChunkView<'_> {
        MeshChunkView {
            key,
            refresh,
            weld_keys: &self.weld_keys,
            positions: &self.positions,
            colors: &self.colors,
            triangles: &self.triangles,
        }
    }

    /// An owned copy of a wire view.
    pub fn from_view(v: &MeshChunkView<'_>) -> ChunkMesh {
        ChunkMesh {
            weld_keys: v.weld_keys.to_vec(),
            positions: v.positions.to_vec(),
            colors: v.colors.to_vec(),
            triangles: v.triangles.to_vec(),
        }
    }
}

/// A receiver's model: the newest mesh of every chunk, from a stream of chunk deltas (removals
/// included). [`ChunkModel::assemble`] welds them into the current mesh by weld keys.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChunkModel {
    chunks: BTreeMap<ChunkKey, ChunkMesh>,
    /// The axis-aligned bounds (min, max corner, world) of each chunk's vertices, kept with
    /// the chunk so a renderer can skip the chunks out of view without reading their vertices.
    bounds: BTreeMap<ChunkKey, ([f32; 3], [f32; 3])>,
    triangles: usize,
}

impl ChunkModel {
    /// An empty model.
    pub fn new() -> ChunkModel {
        ChunkModel::default()
    }

    /// Applies one delta: replaces the chunk's mesh, or removes the chunk.
    pub fn apply(&mut self, delta: &MeshChunkView<'_>) {
        let old = if delta.is_removal() {
            self.bounds.remove(&delta.key);
            self.chunks.remove(&delta.key)
        } else {
            self.triangles += delta.triangles.len();
            let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for p in delta.positions {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            self.bounds.insert(delta.key, (lo, hi));
            self.chunks.insert(delta.key, ChunkMesh::from_view(delta))
        };
        if let Some(old) = old {
            self.triangles -= old.triangles.len();
        }
    }

    /// Chunks with a surface.
    pub fn chunk_count(&self) -> usize {
        self.chunks.len()
    }

    /// Triangles of all chunks.
    pub fn triangle_count(&self) -> usize {
        self.triangles
    }

    /// The bounds of a chunk's vertices (min and max corner, world frame; NaN coordinates are
    /// ignored, and a chunk without finite vertices has an empty box, min above max). `None`
    /// if the model has no such chunk.
    pub fn chunk_bounds(&self, key: &ChunkKey) -> Option<([f32; 3], [f32; 3])> {
        self.bounds.get(key).copied()
    }

    /// The chunks, in key order.
    pub fn chunks(&self) -> impl Iterator<Item = (&ChunkKey, &ChunkMesh)> {
        self.chunks.iter()
    }

    /// The current mesh: the chunks welded by their weld keys (in chunk key order).
    pub fn assemble(&self) -> TriMesh {
        let mut out = TriMesh::default();
        out.triangles.reserve(self.triangles);
        let mut ids: KeyMap<u64, u32> = KeyMap::default();
        let mut local = Vec::new();
        for m in self.chunks.values() {
            local.clear();
            for (k, &vk) in m.weld_keys.iter().enumerate() {
                let id = *ids.entry(vk).or_insert_with(|| {
                    out.positions.push(m.positions[k]);
                    out.colors.push(m.colors[k]);
                    (out.positions.len() - 1) as u32
                });
                local.push(id);
            }
            out.triangles
                .extend(m.triangles.iter().map(|t| t.map(|i| local[i as usize])));
        }
        out
    }
}

/// A triangle mesh with per-vertex colours.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, world frame, metres.
    pub positions: Vec<[f32; 3]>,
    /// Vertex colours (RGB); grey where no camera image has seen the surface.
    pub colors: Vec<[u8; 3]>,
    /// Triangles as vertex indices, counter-clockwise seen from free space.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// The number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// The total area, m².
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize]);
                let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let x = [
                    u[1] * v[2] - u[2] * v[1],
                    u[2] * v[0] - u[0] * v[2],
                    u[0] * v[1] - u[1] * v[0],
                ];
                0.5 * ((x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) as f64).sqrt()
            })
            .sum()
    }

    /// Edges used by exactly one triangle (the mesh's boundary); 0 for a closed surface.
    pub fn boundary_edges(&self) -> usize {
        self.edge_uses().values().filter(|&&c| c == 1).count()
    }

    /// The boundary edges (see [`TriMesh::boundary_edges`]) whose midpoint satisfies `keep`,
    /// e.g. lies on one object of a scene; an edge with a vertex index past `positions` does
    /// not count.
    pub fn boundary_edges_where(&self, keep: impl Fn([f32; 3]) -> bool) -> usize {
        self.edge_uses()
            .iter()
            .filter(|(_, &c)| c == 1)
            .filter(|(&key, _)| {
                let (a, b) = ((key >> 32) as usize, (key & u64::from(u32::MAX)) as usize);
                let (Some(p), Some(q)) = (self.positions.get(a), self.positions.get(b)) else {
                    return false;
                };
                keep([(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0, (p[2] + q[2]) / 2.0])
            })
            .count()
    }

    /// How many triangles use each edge, keyed by its vertex pair (smaller index high).
    fn edge_uses(&self) -> KeyMap<u64, u32> {
        let mut count: KeyMap<u64, u32> = KeyMap::default();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
                *count.entry(key).or_insert(0) += 1;
            }
        }
        count
    }
}

/// The mesh of one block: vertices named by their global cube coordinates (packed).
#[derive(Clone, Debug, Default, PartialEq)]
struct BlockMesh {
    keys: Vec<u64>,
    positions: Vec<[f32; 3]>,
    colors: Vec<[u8; 3]>,
    triangles: Vec<[u32; 3]>,
}

/// What one [`MeshCache::update`] did.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct MeshUpdate {
    /// Blocks re-meshed.
    pub blocks_remeshed: usize,
    /// Blocks with a non-empty mesh after the update.
    pub blocks_with_surface: usize,
    /// Triangles in the current mesh.
    pub triangles: usize,
}

/// The per-block meshes of a grid, rebuilt incrementally; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct MeshCache {
    min_weight: f32,
    blocks: KeyMap<BlockKey, BlockMesh>,
    triangles: usize,
    version: u64,
    /// Blocks with a surface per chunk.
    chunks: BTreeMap<ChunkKey, u32>,
    /// Chunks whose geometry changed since the last `take_dirty_chunks`.
    dirty: KeyMap<ChunkKey, ()>,
    /// Chunks whose vertex colours (only) changed since the last `take_recolored_chunks`.
    recolored: KeyMap<ChunkKey, ()>,
    /// Sign summaries by block id, one per meshing thread, valid for one update (kept to reuse
    /// the allocation).
    signs: Vec<Vec<u8>>,
}

const GREY: [u8; 3] = [160, 160, 160];
const W: usize = BLOCK + 2;

impl MeshCache {
    /// An empty cache that meshes voxels observed with at least `min_weight` (1 = once).
    pub fn new(min_weight: f32) -> MeshCache {
        MeshCache {
            min_weight,
            blocks: KeyMap::default(),
            triangles: 0,
            version: 0,
            chunks: BTreeMap::new(),
            dirty: KeyMap::default(),
            recolored: KeyMap::default(),
            signs: Vec::new(),
        }
    }

    /// Records that block `key` changed, from having a surface (`had`) or not to `has`, in its
    /// geometry (`geometry`) or only in its colours.
    fn account(&mut self, key: BlockKey, had: bool, has: bool, geometry: bool) {
        let c = chunk_of(key);
        if geometry {
            self.dirty.insert(c, ());
        } else {
            self.recolored.insert(c, ());
        }
        match (had, has) {
            (false, true) => *self.chunks.entry(c).or_insert(0) += 1,
            (true, false) => {
                if let Some(n) = self.chunks.get_mut(&c) {
                    *n -= 1;
                    if *n == 0 {
                        self.chunks.remove(&c);
                    }
                }
            }
            _ => {}
        }
    }

    /// The chunks whose geometry (vertices, triangles) changed since the last call (sorted),
    /// forgetting them. A chunk that lost its surface is among them ([`MeshCache::chunk_mesh`]
    /// is then empty).
    pub fn take_dirty_chunks(&mut self) -> Vec<ChunkKey> {
        let mut v: Vec<ChunkKey> = self.dirty.drain().map(|(k, ())| k).collect();
        v.sort_unstable();
        v
    }

    /// The chunks whose vertex colours, and nothing else, changed since the last call
    /// (sorted), forgetting them; a publisher may send these less often than geometry.
    pub fn take_recolored_chunks(&mut self) -> Vec<ChunkKey> {
        let mut v: Vec<ChunkKey> = self.recolored.drain().map(|(k, ())| k).collect();
        v.sort_unstable();
        v
    }

    /// Chunks with a surface now.
    pub fn chunk_count(&self) -> usize {
        self.chunks.len()
    }

    /// Up to `n` chunks with a surface, in key order, starting after `after` (from the first
    /// chunk if `None`) and wrapping around: a rolling re-send of the whole model.
    pub fn chunks_after(&self, after: Option<ChunkKey>, n: usize) -> Vec<ChunkKey> {
        use std::ops::Bound::{Excluded, Unbounded};
        let n = n.min(self.chunks.len());
        let start = after.map_or(Unbounded, Excluded);
        let mut out: Vec<ChunkKey> = self.chunks.range((start, Unbounded)).map(|(k, _)| *k).take(n).collect();
        // The wrapped part holds keys up to `after`, the first part keys past it: with
        // `n <= len` they do not overlap.
        let more = n - out.len();
        out.extend(self.chunks.keys().take(more).copied());
        out
    }

    /// The mesh of chunk `c`: its blocks' meshes (in block key order, as
    /// [`assemble`](Self::assemble)) welded by their cube coordinates. Empty if the chunk has no
    /// surface.
    pub fn chunk_mesh(&self, c: ChunkKey) -> ChunkMesh {
        let mut out = ChunkMesh::default();
        if !self.chunks.contains_key(&c) {
            return out;
        }
        let mut ids: KeyMap<u64, u32> = KeyMap::default();
        let mut local = Vec::new();
        let b0 = c.map(|v| v * CHUNK_BLOCKS);
        for x in 0..CHUNK_BLOCKS {
            for y in 0..CHUNK_BLOCKS {
                for z in 0..CHUNK_BLOCKS {
                    let Some(m) = self.blocks.get(&[b0[0] + x, b0[1] + y, b0[2] + z]) else {
                        continue;
                    };
                    local.clear();
                    for (k, &vk) in m.keys.iter().enumerate() {
                        let id = *ids.entry(vk).or_insert_with(|| {
                            out.weld_keys.push(vk);
                            out.positions.push(m.positions[k]);
                            out.colors.push(m.colors[k]);
                            (out.positions.len() - 1) as u32
                        });
                        local.push(id);
                    }
                    out.triangles
                        .extend(m.triangles.iter().map(|t| t.map(|i| local[i as usize])));
                }
            }
        }
        out
    }

    /// The weight a voxel needs to take part in the mesh.
    pub fn min_weight(&self) -> f32 {
        self.min_weight
    }

    /// Incremented by every [`update`](Self::update) that changed something.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Triangles in the current mesh.
    pub fn triangle_count(&self) -> usize {
        self.triangles
    }

    /// Re-meshes the blocks whose voxels or colours the grid changed since the last update
    /// (including changes held back below [`TsdfConfig::remesh_drift_voxels`](super::TsdfConfig::remesh_drift_voxels)),
    /// and their neighbours.
    pub fn update(&mut self, grid: &mut VoxelBlockGrid) -> MeshUpdate {
        grid.settle();
        let mut changed = grid.take_modified();
        changed.extend(grid.take_recolored());
        self.remesh(grid, &changed)
    }

    /// Re-meshes the blocks the grid marked modified since the last update (changes below
    /// [`TsdfConfig::remesh_drift_voxels`](super::TsdfConfig::remesh_drift_voxels) wait), and
    /// their neighbours (their vertex colours as well); blocks whose colours only changed wait for
    /// [`update_colors`](Self::update_colors). A camera image recolours everything it sees:
    /// re-meshing that at the camera's rate would cost more than the geometry.
    pub fn update_geometry(&mut self, grid: &mut VoxelBlockGrid) -> MeshUpdate {
        let modified = grid.take_modified();
        self.remesh(grid, &modified)
    }

    /// Re-meshes the blocks whose colours changed since the last call, and their neighbours
    /// (a vertex's colour reads the voxels of its cube). [`update_geometry`](Self::update_geometry)
    /// and then this one give the mesh of [`update`](Self::update).
    pub fn update_colors(&mut self, grid: &mut VoxelBlockGrid) -> MeshUpdate {
        let recolored = grid.take_recolored();
        self.remesh(grid, &recolored)
    }

    fn remesh(&mut self, grid: &VoxelBlockGrid, modified: &[BlockKey]) -> MeshUpdate {
        let mut todo: KeyMap<BlockKey, ()> = KeyMap::default();
        for k in modified {
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let n = [k[0] + dx, k[1] + dy, k[2] + dz];
                        if grid.block_id(&n).is_some() {
                            todo.insert(n, ());
                        }
                    }
                }
            }
        }
        // In key order (z, then y, then x): consecutive blocks share most of their neighbours, so
        // the voxels that `mesh_block` reads are mostly still in cache.
        let mut todo: Vec<BlockKey> = todo.into_keys().collect();
        todo.sort_unstable_by_key(|k| [k[2], k[1], k[0]]);
        // Each thread meshes a contiguous part of the list (the grid and the old meshes
        // read-only) with its own window and sign summaries; the results are applied in list
        // order, so the outcome does not depend on the thread count.
        let threads = if todo.len() >= PARALLEL_MIN_BLOCKS {
            grid.config().threads.clamp(1, 64)
        } else {
            1
        };
        let mut scratch = std::mem::take(&mut self.signs);
        scratch.resize_with(threads, Vec::new);
        let (blocks, min_weight) = (&self.blocks, self.min_weight);
        let run = |keys: &[BlockKey], signs: &mut Vec<u8>| -> Vec<(BlockKey, BlockMesh, bool, bool)> {
            let mut window = Window::new();
            // The summaries of the blocks this update reads, reset afterwards: the cost follows
            // the update, not the grid.
            signs.resize(grid.block_count(), SIGNS_UNKNOWN);
            let mut touched_ids = Vec::new();
            let mut out = Vec::new();
            for key in keys {
                let mesh = mesh_block_if_signs_tracked(grid, *key, min_weight, &mut window, signs, &mut touched_ids);
                let has = !mesh.triangles.is_empty();
                let (had, changed, geometry) = match blocks.get(key) {
                    Some(old) => (
                        true,
                        *old != mesh,
                        old.keys != mesh.keys || old.positions != mesh.positions || old.triangles != mesh.triangles,
                    ),
                    None => (false, has, has),
                };
                if changed {
                    out.push((*key, mesh, had, geometry));
                }
            }
            for id in touched_ids {
                signs[id] = SIGNS_UNKNOWN;
            }
            out
        };
        let results: Vec<Vec<(BlockKey, BlockMesh, bool, bool)>> = if threads == 1 {
            vec![run(&todo, &mut scratch[0])]
        } else {
            let per = todo.len().div_ceil(threads);
            std::thread::scope(|s| {
                let handles: Vec<_> = todo
                    .chunks(per)
                    .zip(scratch.iter_mut())
                    .map(|(keys, signs)| {
                        let run = &run;
                        s.spawn(move || run(keys, signs))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("meshing thread panicked"))
                    .collect()
            })
        };
        self.signs = scratch;
        for (key, mesh, had, geometry) in results.into_iter().flatten() {
            let has = !mesh.triangles.is_empty();
            let old = if has {
                self.triangles += mesh.triangles.len();
                self.blocks.insert(key, mesh)
            } else {
                self.blocks.remove(&key)
            };
            if let Some(old) = old {
                self.triangles -= old.triangles.len();
            }
            self.account(key, had, has, geometry);
        }
        if !todo.is_empty() {
            self.version += 1;
        }
        MeshUpdate {
            blocks_remeshed: todo.len(),
            blocks_with_surface: self.blocks.len(),
            triangles: self.triangles,
        }
    }

    /// Re-meshes every block (after changing the grid wholesale).
    pub fn rebuild(&mut self, grid: &mut VoxelBlockGrid) -> MeshUpdate {
        grid.take_modified();
        grid.take_recolored();
        for c in self.chunks.keys() {
            self.dirty.insert(*c, ());
        }
        self.chunks.clear();
        self.blocks.clear();
        self.triangles = 0;
        let mut window = Window::new();
        let mut signs = vec![SIGNS_UNKNOWN; grid.block_count()];
        for key in grid.block_keys().to_vec() {
            let mesh = mesh_block_if_signs(grid, key, self.min_weight, &mut window, &mut signs);
            if !mesh.triangles.is_empty() {
                self.triangles += mesh.triangles.len();
                self.blocks.insert(key, mesh);
                self.account(key, false, true, true);
            }
        }
        self.version += 1;
        MeshUpdate {
            blocks_remeshed: grid.block_count(),
            blocks_with_surface: self.blocks.len(),
            triangles: self.triangles,
        }
    }

    /// The current mesh: the per-block meshes welded into one (shared vertices on block seams
    /// are merged by their cube coordinates). Blocks are visited in chunk order, then in key
    /// order inside a chunk, so equal grids give equal meshes, and a [`ChunkModel`] holding every
    /// [`chunk_mesh`](Self::chunk_mesh) assembles to exactly this mesh.
    pub fn assemble(&self) -> TriMesh {
        let mut keys: Vec<&BlockKey> = self.blocks.keys().collect();
        keys.sort_unstable_by_key(|k| (chunk_of(**k), **k));
        let mut out = TriMesh::default();
        out.triangles.reserve(self.triangles);
        let mut ids: KeyMap<u64, u32> = KeyMap::default();
        let mut local = Vec::new();
        for key in keys {
            let m = &self.blocks[key];
            local.clear();
            for (k, &vk) in m.keys.iter().enumerate() {
                let id = *ids.entry(vk).or_insert_with(|| {
                    out.positions.push(m.positions[k]);
                    out.colors.push(m.colors[k]);
                    (out.positions.len() - 1) as u32
                });
                local.push(id);
            }
            out.triangles
                .extend(m.triangles.iter().map(|t| t.map(|i| local[i as usize])));
        }
        out
    }
}

/// Packs global cube coordinates (each within ±2^20) into one key.
fn pack(g: [i32; 3]) -> u64 {
    let f = |v: i32| ((v + (1 << 20)) as u64) & 0x1f_ffff;
    f(g[0]) | (f(g[1]) << 21) | (f(g[2]) << 42)
}

/// The 10^3 voxels a block's mesh reads: local `l` is global `8 K - 1 + l`.
struct Window {
    tsdf: Vec<f32>,
    rgb: Vec<[f32; 3]>,
    has_rgb: Vec<bool>,
}

impl Window {
    fn new() -> Window {
        Window {
            tsdf: vec![f32::NAN; W * W * W],
            rgb: vec![[0.0; 3]; W * W * W],
            has_rgb: vec![false; W * W * W],
        }
    }

    #[inline(always)]
    fn at(x: usize, y: usize, z: usize) -> usize {
        x + W * (y + W * z)
    }

    /// Copies the voxels of the block and its 26 neighbours; unobserved voxels become NaN.
    fn fill(&mut self, grid: &VoxelBlockGrid, key: BlockKey, min_weight: f32) {
        self.tsdf.fill(f32::NAN);
        self.has_rgb.fill(false);
        // Per axis offset -1, 0, +1: (first window cell, first cell in that block, count).
        let span = |d: i32| match d {
            -1 => (0usize, BLOCK - 1, 1usize),
            0 => (1, 0, BLOCK),
            _ => (BLOCK + 1, 0, 1),
        };
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let n = [key[0] + dx, key[1] + dy, key[2] + dz];
                    let Some(id) = grid.block_id(&n) else { continue };
                    let block = &grid.blocks[id];
                    let (wx, sx, nx) = span(dx);
                    let (wy, sy, ny) = span(dy);
                    let (wz, sz, nz) = span(dz);
                    for z in 0..nz {
                        for y in 0..ny {
                            let src0 = sx + BLOCK * ((sy + y) + BLOCK * (sz + z));
                            let dst0 = Self::at(wx, wy + y, wz + z);
                            let src = &block.voxels[src0..src0 + nx];
                            // Rows without a branch per voxel (the window starts as NaN).
                            for (d, v) in self.tsdf[dst0..dst0 + nx].iter_mut().zip(src) {
                                *d = if v.weight >= min_weight { v.tsdf } else { f32::NAN };
                            }
                            let Some(c) = &block.color else { continue };
                            for x in 0..nx {
                                let (s, d) = (src0 + x, dst0 + x);
                                if block.voxels[s].weight >= min_weight && c[s].weight > 0.0 {
                                    self.rgb[d] = c[s].rgb;
                                    self.has_rgb[d] = true;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The 12 edges of a cube as pairs of corner numbers (corner bits: x = 1, y = 2, z = 4).
const CUBE_EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

fn crossing(a: f32, b: f32) -> bool {
    (a < 0.0) != (b < 0.0) && (a.abs() < 1.0 || b.abs() < 1.0)
}

/// Bit 0 of a block's sign summary: some voxel observed with enough weight is negative; bit 1:
/// some is not negative. [`SIGNS_UNKNOWN`]: not computed yet.
const SIGN_NEG: u8 = 1;
const SIGN_POS: u8 = 2;
const SIGNS_UNKNOWN: u8 = 0xff;

/// The sign summary of block `id` (see [`SIGN_NEG`]).
fn block_signs(grid: &VoxelBlockGrid, id: usize, min_weight: f32) -> u8 {
    let (mut neg, mut pos) = (false, false);
    for v in grid.blocks[id].voxels.iter() {
        let seen = v.weight >= min_weight;
        neg |= seen & (v.tsdf < 0.0);
        pos |= seen & (v.tsdf >= 0.0);
    }
    ((neg as u8) * SIGN_NEG) | ((pos as u8) * SIGN_POS)
}

/// [`mesh_block_if_signs`] that also records the ids whose summary it computed in `touched`.
fn mesh_block_if_signs_tracked(
    grid: &VoxelBlockGrid,
    key: BlockKey,
    min_weight: f32,
    win: &mut Window,
    signs: &mut [u8],
    touched: &mut Vec<usize>,
) -> BlockMesh {
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                if let Some(id) = grid.block_id(&[key[0] + dx, key[1] + dy, key[2] + dz]) {
                    if signs[id] == SIGNS_UNKNOWN {
                        touched.push(id);
                    }
                }
            }
        }
    }
    mesh_block_if_signs(grid, key, min_weight, win, signs)
}

/// [`mesh_block`], or an empty mesh without reading the window when the block and its 26
/// neighbours (a superset of the window) lack either sign: every quad needs an edge whose ends
/// are observed with opposite signs. `signs` caches the summaries by block id for one update.
fn mesh_block_if_signs(
    grid: &VoxelBlockGrid,
    key: BlockKey,
    min_weight: f32,
    win: &mut Window,
    signs: &mut [u8],
) -> BlockMesh {
    let mut all = 0u8;
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                let n = [key[0] + dx, key[1] + dy, key[2] + dz];
                if let Some(id) = grid.block_id(&n) {
                    if signs[id] == SIGNS_UNKNOWN {
                        signs[id] = block_signs(grid, id, min_weight);
                    }
                    all |= signs[id];
                }
            }
        }
    }
    if all != SIGN_NEG | SIGN_POS {
        return BlockMesh::default();
    }
    mesh_block(grid, key, min_weight, win)
}

fn mesh_block(grid: &VoxelBlockGrid, key: BlockKey, min_weight: f32, win: &mut Window) -> BlockMesh {
    win.fill(grid, key, min_weight);
    let vs = grid.voxel_size();
    let g0 = [
        key[0] * BLOCK as i32 - 1,
        key[1] * BLOCK as i32 - 1,
        key[2] * BLOCK as i32 - 1,
    ];
    let mut mesh = BlockMesh::default();
    // Vertex of cube with local min corner c (0..9 per axis), or u32::MAX (none) / MAX-1 (unset).
    const UNSET: u32 = u32::MAX - 1;
    let nc = W - 1;
    let mut vid = vec![UNSET; nc * nc * nc];
    let mut cube_vertex = |c: [usize; 3], mesh: &mut BlockMesh| -> u32 {
        let ci = c[0] + nc * (c[1] + nc * c[2]);
        if vid[ci] != UNSET {
            return vid[ci];
        }
        let mut val = [0.0f32; 8];
        let mut idx = [0usize; 8];
        for (k, (v, i)) in val.iter_mut().zip(idx.iter_mut()).enumerate() {
            *i = Window::at(c[0] + (k & 1), c[1] + ((k >> 1) & 1), c[2] + ((k >> 2) & 1));
            *v = win.tsdf[*i];
        }
        let mut sum = [0.0f32; 3];
        let mut rgb = [0.0f32; 3];
        let mut rgb_n = 0.0f32;
        let mut n = 0.0f32;
        for &(a, b) in &CUBE_EDGES {
            let (va, vb) = (val[a], val[b]);
            // Unobserved corners (NaN) make no crossing: the cube's vertex is the mean of the
            // crossings it did observe, so the mesh reaches the edge of the observed region.
            if va.is_nan() || vb.is_nan() || !crossing(va, vb) {
                continue;
            }
            let t = va / (va - vb);
            let pa = [(a & 1) as f32, ((a >> 1) & 1) as f32, ((a >> 2) & 1) as f32];
            let pb = [(b & 1) as f32, ((b >> 1) & 1) as f32, ((b >> 2) & 1) as f32];
            for k in 0..3 {
                sum[k] += pa[k] + t * (pb[k] - pa[k]);
            }
            n += 1.0;
            let (ia, ib) = (idx[a], idx[b]);
            match (win.has_rgb[ia], win.has_rgb[ib]) {
                (true, true) => {
                    let (ca, cb) = (win.rgb[ia], win.rgb[ib]);
                    for (k, c) in rgb.iter_mut().enumerate() {
                        *c += ca[k] + t * (cb[k] - ca[k]);
                    }
                    rgb_n += 1.0;
                }
                (true, false) | (false, true) => {
                    let src = if win.has_rgb[ia] { ia } else { ib };
                    for (c, v) in rgb.iter_mut().zip(win.rgb[src]) {
                        *c += v;
                    }
                    rgb_n += 1.0;
                }
                _ => {}
            }
        }
        if n == 0.0 {
            vid[ci] = u32::MAX;
            return u32::MAX;
        }
        let g = [g0[0] + c[0] as i32, g0[1] + c[1] as i32, g0[2] + c[2] as i32];
        // Voxel centres are at (g + 0.5) vs.
        let p = [
            (g[0] as f32 + 0.5 + sum[0] / n) * vs,
            (g[1] as f32 + 0.5 + sum[1] / n) * vs,
            (g[2] as f32 + 0.5 + sum[2] / n) * vs,
        ];
        let color = if rgb_n > 0.0 {
            rgb.map(|v| (v / rgb_n).round().clamp(0.0, 255.0) as u8)
        } else {
            GREY
        };
        let id = mesh.positions.len() as u32;
        mesh.positions.push(p);
        mesh.colors.push(color);
        mesh.keys.push(pack(g));
        vid[ci] = id;
        id
    };
    for z in 1..=BLOCK {
        for y in 1..=BLOCK {
            for x in 1..=BLOCK {
                let l = [x, y, z];
                let v0 = win.tsdf[Window::at(x, y, z)];
                if v0.is_nan() {
                    continue;
                }
                for a in 0..3 {
                    let mut m = l;
                    m[a] += 1;
                    let v1 = win.tsdf[Window::at(m[0], m[1], m[2])];
                    if v1.is_nan() || !crossing(v0, v1) {
                        continue;
                    }
                    let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                    let mut q = [0u32; 4];
                    let mut ok = true;
                    for (k, (db, dc)) in [(0, 0), (1, 0), (1, 1), (0, 1)].into_iter().enumerate() {
                        let mut cc = l;
                        cc[b] -= db;
                        cc[c] -= dc;
                        let id = cube_vertex(cc, &mut mesh);
                        if id == u32::MAX {
                            ok = false;
                            break;
                        }
                        q[k] = id;
                    }
                    if !ok {
                        continue;
                    }
                    // Order q0..q3 has normal +e_a; free space (positive) must be in front.
                    if v0 >= 0.0 {
                        q.reverse();
                    }
                    let p = |i: u32| mesh.positions[i as usize];
                    let d = |a: [f32; 3], b: [f32; 3]| {
                        (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
                    };
                    if d(p(q[0]), p(q[2])) <= d(p(q[1]), p(q[3])) {
                        mesh.triangles.push([q[0], q[1], q[2]]);
                        mesh.triangles.push([q[0], q[2], q[3]]);
                    } else {
                        mesh.triangles.push([q[0], q[1], q[3]]);
                        mesh.triangles.push([q[1], q[2], q[3]]);
                    }
                }
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::super::grid::{TsdfConfig, DEFAULT_REMESH_DRIFT_VOXELS as DEFAULT_DRIFT};
    use super::*;
    use syncscan_core::PointBatchView;

    /// Fills a grid with the exact signed distance of a sphere, through the public ray path:
    /// rays from many directions towards the centre.
    fn sphere_grid(r: f32, vs: f32) -> VoxelBlockGrid {
        let mut cfg = TsdfConfig::new(vs);
        cfg.min_point_spacing = 0.0;
        let mut grid = VoxelBlockGrid::new(cfg).unwrap();
        let n = 4000;
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        for k in 0..n {
            let z = 1.0 - 2.0 * (k as f32 + 0.5) / n as f32;
            let rr = (1.0 - z * z).sqrt();
            let th = golden * k as f32;
            let dir = [rr * th.cos(), rr * th.sin(), z];
            let origin = dir.map(|v| (v * 1.0) as f64);
            let p = dir.map(|v| v * r);
            grid.integrate_points(PointBatchView {
                origin,
                points: &[p],
                intensity: &[],
            });
        }
        grid
    }

    #[test]
    fn boundary_edges_where_counts_open_edges_by_their_midpoint() {
        // Two triangles of a unit square: four open edges (midpoints at x = 0, x = 1, y = 0,
        // y = 1) and the shared diagonal, which is not open.
        let square = TriMesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            colors: vec![[0; 3]; 4],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        assert_eq!(square.boundary_edges(), 4);
        assert_eq!(square.boundary_edges_where(|_| true), 4);
        assert_eq!(square.boundary_edges_where(|m| m[0] > 0.75), 1);
        assert_eq!(square.boundary_edges_where(|m| m[1] < 0.25 || m[0] < 0.25), 2);
        // An index past the vertices is an open edge for the count, but has no midpoint.
        let broken = TriMesh {
            triangles: vec![[0, 1, 9]],
            ..square
        };
        assert_eq!((broken.boundary_edges(), broken.boundary_edges_where(|_| true)), (3, 1));
    }

    #[test]
    fn sphere_mesh_is_closed_and_on_the_surface() {
        let (r, vs) = (0.1f32, 0.01f32);
        let mut grid = sphere_grid(r, vs);
        let mut cache = MeshCache::new(1.0);
        let up = cache.update(&mut grid);
        assert!(up.triangles > 500, "{up:?}");
        let mesh = cache.assemble();
        assert_eq!(mesh.triangles.len(), up.triangles);
        assert_eq!(mesh.boundary_edges(), 0, "a fully observed sphere gives a closed mesh");
        for p in &mesh.positions {
            let d = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((d - r).abs() < 0.3 * vs, "vertex at radius {d}");
        }
        let area = mesh.area();
        let truth = 4.0 * std::f64::consts::PI * (r as f64).powi(2);
        assert!((area / truth - 1.0).abs() < 0.1, "area {area} vs {truth}");
        // Normals point outwards (into free space).
        let mut outward = 0;
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let nrm = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            if nrm[0] * a[0] + nrm[1] * a[1] + nrm[2] * a[2] > 0.0 {
                outward += 1;
            }
        }
        assert_eq!(outward, mesh.triangles.len());
    }

    #[test]
    fn incremental_update_equals_full_rebuild() {
        let mut grid = sphere_grid(0.1, 0.01);
        let mut inc = MeshCache::new(1.0);
        inc.update(&mut grid);
        // A second observation that changes one side only.
        grid.integrate_points(PointBatchView {
            origin: [1.0, 0.0, 0.0],
            points: &[[0.105, 0.0, 0.0], [0.104, 0.01, 0.0]],
            intensity: &[],
        });
        let up = inc.update(&mut grid);
        assert!(up.blocks_remeshed > 0 && up.blocks_remeshed < grid.block_count());
        let mut full = MeshCache::new(1.0);
        full.rebuild(&mut grid);
        assert_eq!(inc.assemble(), full.assemble());
        // Nothing changed: nothing re-meshed.
        assert_eq!(inc.update(&mut grid).blocks_remeshed, 0);
    }

    /// Skipping blocks by their sign summaries changes no block's mesh, and does skip some.
    #[test]
    fn sign_summaries_skip_only_empty_blocks() {
        // A wall seen by a camera with a wide truncation band: blocks far in front of it hold
        // free space only, blocks at the wall a surface.
        let mut cfg = TsdfConfig::new(0.01);
        cfg.trunc_voxels = 24.0;
        let mut grid = VoxelBlockGrid::new(cfg).unwrap();
        let model = syncscan_core::RangeModel::Pinhole {
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 23.5,
            z_depth: true,
        };
        let depth = syncscan_core::RangeImage::from_vec(48, 64, vec![0.6; 64 * 48]).unwrap();
        let pose = syncscan_core::Pose::new(
            nalgebra::Vector3::new(0.0, 0.0, -0.5),
            nalgebra::UnitQuaternion::identity(),
        );
        grid.integrate_depth(depth.view(), &model, &pose).unwrap();
        let mut win = Window::new();
        let mut signs = vec![SIGNS_UNKNOWN; grid.block_count()];
        let (mut skipped, mut surface) = (0, 0);
        for key in grid.block_keys().to_vec() {
            let full = mesh_block(&grid, key, 1.0, &mut win);
            let fast = mesh_block_if_signs(&grid, key, 1.0, &mut win, &mut signs);
            assert_eq!(full.triangles, fast.triangles, "block {key:?}");
            assert_eq!(full.keys, fast.keys, "block {key:?}");
            let mut all = 0;
            for d in 0..27i32 {
                let n = [key[0] + d % 3 - 1, key[1] + (d / 3) % 3 - 1, key[2] + d / 9 - 1];
                if let Some(id) = grid.block_id(&n) {
                    all |= signs[id];
                }
            }
            skipped += (all != SIGN_NEG | SIGN_POS) as usize;
            surface += !full.triangles.is_empty() as usize;
        }
        assert!(surface > 0 && skipped > 0, "{surface} with surface, {skipped} without");
    }

    /// Re-observing a converged surface re-meshes nothing until the changes add up to the
    /// drift bound, and `update` (which settles) then gives exactly the mesh of a grid that
    /// re-meshes on every change.
    #[test]
    fn converged_surfaces_wait_for_the_drift_bound() {
        // A slightly wavy wall 0.6 m in front of the origin, seen 80 times with a little noise.
        let wall = |k: u32| -> Vec<[f32; 3]> {
            (0..4000)
                .map(|i| {
                    let (y, z) = (-0.2 + (i % 80) as f32 * 0.005, -0.125 + (i / 80) as f32 * 0.005);
                    let noise = 0.0004 * (((i * 7919 + k * 104_729) % 1000) as f32 / 1000.0 - 0.5);
                    [0.6 + 0.01 * (20.0 * y).sin() + noise, y, z]
                })
                .collect()
        };
        let grids = [0.0, DEFAULT_DRIFT].map(|drift| {
            let mut cfg = TsdfConfig::new(0.01);
            cfg.remesh_drift_voxels = drift;
            VoxelBlockGrid::new(cfg).unwrap()
        });
        let [mut exact, mut held] = grids;
        let (mut exact_cache, mut held_cache) = (MeshCache::new(1.0), MeshCache::new(1.0));
        let (mut late_exact, mut late_held) = (0usize, 0usize);
        for k in 0..80 {
            for (grid, cache, late) in [
                (&mut exact, &mut exact_cache, &mut late_exact),
                (&mut held, &mut held_cache, &mut late_held),
            ] {
                grid.integrate_points(PointBatchView {
                    origin: [0.0; 3],
                    points: &wall(k),
                    intensity: &[],
                });
                let up = cache.update_geometry(grid);
                if k >= 40 {
                    *late += up.blocks_remeshed;
                }
            }
        }
        // Late in the session the exact grid re-meshes the wall on every frame, the held one
        // far less often.
        assert!(
            late_exact > 0 && late_held * 4 < late_exact,
            "{late_exact} vs {late_held}"
        );
        assert!(held_cache.assemble() != exact_cache.assemble());
        held_cache.update(&mut held);
        exact_cache.update(&mut exact);
        assert_eq!(held_cache.assemble(), exact_cache.assemble());
        assert!(!held_cache.assemble().triangles.is_empty());
    }

    #[test]
    fn empty_grid_gives_empty_mesh() {
        let mut grid = VoxelBlockGrid::new(TsdfConfig::new(0.01)).unwrap();
        let mut cache = MeshCache::new(1.0);
        assert_eq!(cache.update(&mut grid).triangles, 0);
        assert!(cache.assemble().triangles.is_empty());
    }
}
