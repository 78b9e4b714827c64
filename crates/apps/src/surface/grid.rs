//! [`VoxelBlockGrid`]: a sparse truncated signed distance field (TSDF) in blocks of 8^3 voxels,
//! allocated on demand in a hash map, with two ways in.
//!
//! - **Projective** ([`VoxelBlockGrid::integrate_depth`] with a pinhole [`RangeModel`]): the
//!   blocks that the frame's truncation band passes through are collected from the image in
//!   8x8-pixel tiles: a tile whose depths spread less than a block contributes the blocks of
//!   the bounding box of its frustum piece `[z_min - trunc, z_max + trunc]` (pixel edges
//!   included, so it holds every voxel centre that projects onto the tile within its band); a
//!   tile across a depth edge does the same per smooth quarter, else per pixel. A direct-mapped
//!   cache of keys spares most hash-set inserts. The candidates are then culled: a block (and,
//!   inside the voxel loop, a 4^3 sub-block) is visited only if the depth range of the tiles
//!   under its projection can reach it. Then every voxel of those blocks is projected into the
//!   image and updated from the depth at its pixel, lane by lane without branches (Curless and
//!   Levoy, "A volumetric method for building complex models from range images", SIGGRAPH 1996;
//!   the voxel-block hashing of Nießner et al., "Real-time 3D reconstruction at scale using
//!   voxel hashing", SIGGRAPH Asia 2013, which is also what Open3D's `VoxelBlockGrid` does).
//!   The signed distance is the depth difference along the camera's z axis, as in Open3D.
//! - **Along the line of sight** ([`VoxelBlockGrid::integrate_points`], and `integrate_depth`
//!   for every other range model: stripe profilers, scanning lines, ray tables): each point
//!   updates only the voxels of a thin tube (one voxel in radius) around its ray, within the
//!   truncation band. A 1 x N stripe has no image to project into, so this is the path that
//!   makes stripe profiles work. Before that, *density limitation* (the first stage of the
//!   seed's streaming method) drops a point that lies closer than
//!   [`TsdfConfig::min_point_spacing`] to the last point kept, so dense stripes cost what their
//!   footprint in voxels costs, not what their pixel count costs.
//!
//! The grid records which blocks changed; [`MeshCache`](super::MeshCache) takes that set and
//! re-meshes only there.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use syncscan_core::range::is_valid;
use syncscan_core::{PointBatchView, Pose, RangeImageView, RangeModel};

use super::error::{ConfigError, SurfaceError};

/// Voxels along one edge of a block.
pub const BLOCK: usize = 8;
/// Voxels in a block.
pub const BLOCK_VOXELS: usize = BLOCK * BLOCK * BLOCK;

/// Pixels along one edge of the tiles in which the projective path collects blocks.
const TILE: usize = 8;

/// Slots (2^SEEN_BITS) of the direct-mapped cache of block keys in the projective block search.
const SEEN_BITS: u32 = 12;
const SEEN_SLOTS: usize = 1 << SEEN_BITS;

/// Slots of the per-point set of updated voxels in the line-of-sight path (at least twice the
/// 8 (steps + 1) voxels a point can name; more for wide truncation bands).
const TUBE_SLOTS: usize = 256;

/// Integer coordinates of a block: voxel `g` lies in block `g.div_euclid(8)`.
pub type BlockKey = [i32; 3];

/// A multiply-shift hasher for block keys (std's SipHash costs more than the voxel work).
#[derive(Default, Clone, Copy)]
pub(crate) struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_i32(&mut self, v: i32) {
        self.0 = (self.0.rotate_left(21) ^ (v as u32 as u64)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0 ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 ^= self.0 >> 29;
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// A `HashMap` keyed by block keys (or packed voxel keys) with [`KeyHasher`].
pub(crate) type KeyMap<K, V> = HashMap<K, V, BuildHasherDefault<KeyHasher>>;

/// Parameters of a [`VoxelBlockGrid`], checked once by [`TsdfConfig::validate`] (and so by
/// [`VoxelBlockGrid::new`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TsdfConfig {
    /// Edge length of a voxel, metres.
    pub voxel_size: f32,
    /// Half-width of the truncation band, in voxels (the signed distance is clamped to
    /// `±trunc_voxels * voxel_size`; voxels further behind the surface are not touched).
    pub trunc_voxels: f32,
    /// Cap of the per-voxel weight, so that the field keeps adapting (a moving scene, a
    /// drifting pose). Each observation adds 1.
    pub max_weight: f32,
    /// Measurements nearer than this to the sensor are ignored, metres.
    pub depth_min: f32,
    /// Measurements farther than this from the sensor are ignored, metres (depth for the
    /// projective path, distance along the ray for the line-of-sight path).
    pub depth_max: f32,
    /// Density limitation of the line-of-sight path: a point closer than this to the last point
    /// kept (in batch order) is dropped, metres. 0 keeps every point.
    pub min_point_spacing: f32,
    /// Worker threads of integration, colouring and meshing (1 = the calling thread only).
    pub threads: usize,
    /// The line-of-sight path marks a block for re-meshing once its voxels' changes since it was
    /// last marked add up to this (the largest change of each batch, in voxels of signed
    /// distance, of the voxels within half the truncation band of the surface; a voxel there
    /// observed for the first time always marks it). 0 marks it on every change that can move
    /// the mesh. A converged surface changes by little per frame, so most frames of a long session
    /// then re-mesh nothing; [`VoxelBlockGrid::settle`] marks what was held back.
    pub remesh_drift_voxels: f32,
    /// Most blocks the grid allocates (each holds 4 KiB of voxels, 8 KiB more once coloured):
    /// a bound on the model's memory whatever the input (a run fed mis-posed frames would
    /// otherwise grow without end). Measurements that would need more are counted
    /// ([`IntegrationStats::blocks_refused`]), not integrated.
    pub max_blocks: usize,
}

impl TsdfConfig {
    /// Defaults for a voxel size: a band of 4 voxels, weights capped at 64, depths 0.1 to 3 m,
    /// point spacing a third of a voxel, every available core.
    pub fn new(voxel_size: f32) -> TsdfConfig {
        TsdfConfig {
            voxel_size,
            trunc_voxels: 4.0,
            max_weight: 64.0,
            depth_min: 0.1,
            depth_max: 3.0,
            min_point_spacing: voxel_size / 3.0,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            remesh_drift_voxels: DEFAULT_REMESH_DRIFT_VOXELS,
            max_blocks: DEFAULT_MAX_BLOCKS,
        }
    }

    /// The truncation distance, metres.
    pub fn trunc(&self) -> f32 {
        self.trunc_voxels * self.voxel_size
    }

    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |name: &'static str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::NotPositive { name, value: v as f64 })
            }
        };
        positive("voxel_size", self.voxel_size)?;
        positive("trunc_voxels", self.trunc_voxels)?;
        positive("max_weight", self.max_weight)?;
        positive("depth_max", self.depth_max)?;
        if !(self.depth_min.is_finite() && self.depth_min >= 0.0 && self.depth_min < self.depth_max) {
            return Err(ConfigError::DepthRange {
                min: self.depth_min as f64,
                max: self.depth_max as f64,
            });
        }
        if !(self.min_point_spacing.is_finite() && self.min_point_spacing >= 0.0) {
            return Err(ConfigError::NotPositive {
                name: "min_point_spacing",
                value: self.min_point_spacing as f64,
            });
        }
        if !(self.remesh_drift_voxels.is_finite() && self.remesh_drift_voxels >= 0.0) {
            return Err(ConfigError::NotPositive {
                name: "remesh_drift_voxels",
                value: self.remesh_drift_voxels as f64,
            });
        }
        if self.max_blocks == 0 || self.max_blocks > u32::MAX as usize - 1 {
            return Err(ConfigError::NotPositive {
                name: "max_blocks",
                value: self.max_blocks as f64,
            });
        }
        if self.threads == 0 {
            return Err(ConfigError::NotPositive {
                name: "threads",
                value: 0.0,
            });
        }
        Ok(())
    }
}

/// One voxel: the truncated signed distance in units of the truncation distance (`[-1, 1]`,
/// positive in front of the surface) and the accumulated weight (0 = never observed).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct Voxel {
    /// Signed distance / truncation distance.
    pub tsdf: f32,
    /// Accumulated weight.
    pub weight: f32,
}

/// Colour of a voxel: running mean of RGB (0..255) and its weight.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub(crate) struct VoxelColor {
    pub rgb: [f32; 3],
    pub weight: f32,
}

/// A block of 8^3 voxels, x fastest: index `x + 8 y + 64 z`.
#[derive(Clone, Debug)]
pub(crate) struct Block {
    pub voxels: Box<[Voxel; BLOCK_VOXELS]>,
    pub color: Option<Box<[VoxelColor; BLOCK_VOXELS]>>,
}

impl Block {
    fn new() -> Block {
        Block {
            voxels: Box::new([Voxel::default(); BLOCK_VOXELS]),
            color: None,
        }
    }
}

/// What one integration call did.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct IntegrationStats {
    /// Measurements used (valid, in range, kept by density limitation).
    pub points_used: usize,
    /// Valid measurements farther than [`TsdfConfig::depth_max`] (not integrated).
    pub beyond_range: usize,
    /// Blocks allocated by this call.
    pub blocks_allocated: usize,
    /// Blocks this call would have allocated beyond [`TsdfConfig::max_blocks`] (their
    /// measurements are not integrated).
    pub blocks_refused: usize,
    /// Blocks whose voxels this call visited.
    pub blocks_touched: usize,
    /// Voxel updates.
    pub voxel_updates: usize,
}

/// A sparse TSDF of 8^3-voxel blocks; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct VoxelBlockGrid {
    cfg: TsdfConfig,
    index: KeyMap<BlockKey, u32>,
    pub(crate) blocks: Vec<Block>,
    pub(crate) keys: Vec<BlockKey>,
    modified: Vec<bool>,
    modified_list: Vec<u32>,
    recolored: Vec<bool>,
    recolored_list: Vec<u32>,
    /// Whether each block holds surface voxels for colouring ([`BAND_UNKNOWN`] after its voxels
    /// changed; see `integrate_color`).
    pub(crate) band: Vec<u8>,
    zbuf: Vec<f32>,
    scratch_points: Vec<[f32; 3]>,
    /// The round of the line-of-sight path that last touched each block (see `integrate_points`).
    touch: Vec<u32>,
    /// The largest change of a voxel of each block in the current round (0 outside a round).
    round_change: Vec<f32>,
    /// The changes of each block (sum of its rounds' largest) since it was last marked modified.
    drift: Vec<f32>,
    /// Blocks with changes not marked yet (`in_drifting` flags them), for `settle`.
    drifting: Vec<u32>,
    in_drifting: Vec<bool>,
    round: u32,
    scratch_rays: Vec<Ray>,
    scratch_updates: Vec<Vec<Update>>,
    scratch_ids: Vec<u32>,
}

impl VoxelBlockGrid {
    /// An empty grid.
    pub fn new(cfg: TsdfConfig) -> Result<VoxelBlockGrid, ConfigError> {
        cfg.validate()?;
        Ok(VoxelBlockGrid {
            cfg,
            index: KeyMap::default(),
            blocks: Vec::new(),
            keys: Vec::new(),
            modified: Vec::new(),
            modified_list: Vec::new(),
            recolored: Vec::new(),
            recolored_list: Vec::new(),
            band: Vec::new(),
            zbuf: Vec::new(),
            scratch_points: Vec::new(),
            touch: Vec::new(),
            round_change: Vec::new(),
            drift: Vec::new(),
            drifting: Vec::new(),
            in_drifting: Vec::new(),
            round: 0,
            scratch_rays: Vec::new(),
            scratch_updates: Vec::new(),
            scratch_ids: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TsdfConfig {
        &self.cfg
    }

    /// The voxel size, metres.
    pub fn voxel_size(&self) -> f32 {
        self.cfg.voxel_size
    }

    /// Allocated blocks.
    pub fn block_count(&self) -> usize {
        self.blocks.len()
    }

    /// The keys of the allocated blocks.
    pub fn block_keys(&self) -> &[BlockKey] {
        &self.keys
    }

    /// The voxel with global integer coordinates `g` (its centre is at `(g + 0.5) * voxel_size`),
    /// if its block is allocated.
    pub fn voxel(&self, g: [i32; 3]) -> Option<Voxel> {
        let (key, local) = split(g);
        self.index.get(&key).map(|&b| self.blocks[b as usize].voxels[local])
    }

    /// The id of a block, if allocated.
    pub(crate) fn block_id(&self, key: &BlockKey) -> Option<usize> {
        self.index.get(key).map(|&b| b as usize)
    }

    /// The blocks whose voxels changed since the last call, and forgets them.
    pub fn take_modified(&mut self) -> Vec<BlockKey> {
        let out = self.modified_list.iter().map(|&b| self.keys[b as usize]).collect();
        for &b in &self.modified_list {
            self.modified[b as usize] = false;
        }
        self.modified_list.clear();
        out
    }

    /// The blocks whose colours (only) changed since the last call, and forgets them. A block
    /// whose voxels changed too is in [`take_modified`](Self::take_modified) as well.
    pub fn take_recolored(&mut self) -> Vec<BlockKey> {
        let out = self.recolored_list.iter().map(|&b| self.keys[b as usize]).collect();
        for &b in &self.recolored_list {
            self.recolored[b as usize] = false;
        }
        self.recolored_list.clear();
        out
    }

    /// Marks modified every block whose changes the line-of-sight path held back (below
    /// [`TsdfConfig::remesh_drift_voxels`]), so that the next re-mesh is exact; returns how
    /// many. Costs what is held back, not the grid.
    pub fn settle(&mut self) -> usize {
        let mut n = 0;
        for id in std::mem::take(&mut self.drifting) {
            let id = id as usize;
            if std::mem::take(&mut self.in_drifting[id]) {
                self.drift[id] = 0.0;
                self.mark_modified(id);
                n += 1;
            }
        }
        n
    }

    /// Whether some blocks' colours changed since the last [`take_recolored`](Self::take_recolored).
    pub fn has_recolored(&self) -> bool {
        !self.recolored_list.is_empty()
    }

    pub(crate) fn mark_recolored(&mut self, id: usize) {
        if !self.recolored[id] {
            self.recolored[id] = true;
            self.recolored_list.push(id as u32);
        }
    }

    /// Sets a block from a checkpoint ([`super::checkpoint`]), allocating it if needed, and
    /// marks it changed.
    pub(crate) fn restore_block(
        &mut self,
        key: BlockKey,
        voxels: Box<[Voxel; BLOCK_VOXELS]>,
        color: Option<Box<[VoxelColor; BLOCK_VOXELS]>>,
    ) {
        let id = self.get_or_alloc(key, &mut 0);
        self.blocks[id] = Block { voxels, color };
        self.mark_modified(id);
    }

    pub(crate) fn mark_modified(&mut self, id: usize) {
        // Its surface voxels are to be found again by the next colour image.
        self.band[id] = BAND_UNKNOWN;
        if !self.modified[id] {
            self.modified[id] = true;
            self.modified_list.push(id as u32);
        }
    }

    /// The block `key`, allocated if missing and the grid holds fewer than
    /// [`TsdfConfig::max_blocks`]; `None` (counted in `blocks_refused`) beyond.
    fn try_alloc(&mut self, key: BlockKey, stats: &mut IntegrationStats) -> Option<usize> {
        if let Some(&b) = self.index.get(&key) {
            return Some(b as usize);
        }
        if self.blocks.len() >= self.cfg.max_blocks {
            stats.blocks_refused += 1;
            return None;
        }
        Some(self.get_or_alloc(key, &mut stats.blocks_allocated))
    }

    fn get_or_alloc(&mut self, key: BlockKey, allocated: &mut usize) -> usize {
        if let Some(&b) = self.index.get(&key) {
            return b as usize;
        }
        let id = self.blocks.len();
        self.blocks.push(Block::new());
        self.keys.push(key);
        self.modified.push(false);
        self.recolored.push(false);
        self.band.push(BAND_UNKNOWN);
        self.touch.push(0);
        self.round_change.push(0.0);
        self.drift.push(0.0);
        self.in_drifting.push(false);
        self.index.insert(key, id as u32);
        *allocated += 1;
        id
    }

    /// Integrates one range image taken from `world_t_sensor`.
    ///
    /// A pinhole model with more than one row takes the projective path; every other model
    /// (stripe profilers, scanning lines, ray tables, single-row pinholes) is mapped to world
    /// points and integrated along the line of sight from the sensor origin.
    pub fn integrate_depth(
        &mut self,
        depth: RangeImageView<'_>,
        model: &RangeModel,
        world_t_sensor: &Pose,
    ) -> Result<IntegrationStats, SurfaceError> {
        model.validate(depth.nu(), depth.nv())?;
        match model {
            RangeModel::Pinhole {
                fx,
                fy,
                cx,
                cy,
                z_depth,
            } if depth.nu() > 1 && (depth.nu() as u64) * (depth.nv() as u64) < i32::MAX as u64 => {
                Ok(self.integrate_pinhole(depth, [*fx, *fy, *cx, *cy], *z_depth, world_t_sensor))
            }
            _ => {
                let mut pts = std::mem::take(&mut self.scratch_points);
                pts.resize(depth.data().len(), [0.0; 3]);
                let n = syncscan_core::range::map_to_world(model, depth, world_t_sensor, &mut pts)?;
                let t = world_t_sensor.translation();
                let stats = self.integrate_points(PointBatchView {
                    origin: [t.x, t.y, t.z],
                    points: &pts[..n],
                    intensity: &[],
                });
                self.scratch_points = pts;
                Ok(stats)
            }
        }
    }

    fn integrate_pinhole(
        &mut self,
        depth: RangeImageView<'_>,
        k: [f64; 4],
        z_depth: bool,
        pose: &Pose,
    ) -> IntegrationStats {
        let (h, w) = (depth.nu() as usize, depth.nv() as usize);
        let [fx, fy, cx, cy] = k;
        let cfg = self.cfg.clone();
        let trunc = cfg.trunc();
        let vs = cfg.voxel_size;

        // 1. The z-depth image, invalid and out-of-range cells as NaN.
        let mut zbuf = std::mem::take(&mut self.zbuf);
        zbuf.clear();
        zbuf.reserve(w * h + 1);
        let xs: Vec<f32> = (0..w).map(|j| ((j as f64 - cx) / fx) as f32).collect();
        let ys: Vec<f32> = (0..h).map(|i| ((i as f64 - cy) / fy) as f32).collect();
        let (dmin, dmax) = (cfg.depth_min, cfg.depth_max);
        // Valid (finite, > 0) and in range; NaN and infinities fail the comparisons (depth_max
        // is finite).
        let keep = |z: f32| if z > 0.0 && z >= dmin && z <= dmax { z } else { f32::NAN };
        let mut beyond_range = 0usize;
        for (row, &y) in depth.data().chunks_exact(w).zip(&ys) {
            let start = zbuf.len();
            if z_depth {
                zbuf.extend(row.iter().map(|&d| keep(d)));
            } else {
                let y2 = y * y + 1.0;
                zbuf.extend(row.iter().zip(&xs).map(|(&d, &x)| keep(d / (x * x + y2).sqrt())));
            }
            // Only rows with a dropped cell are looked at again.
            if zbuf[start..].iter().any(|z| z.is_nan()) {
                beyond_range += row
                    .iter()
                    .zip(&xs)
                    .filter(|(&d, &x)| {
                        let z = if z_depth { d } else { d / (x * x + y * y + 1.0).sqrt() };
                        z.is_finite() && z > dmax
                    })
                    .count();
            }
        }
        debug_assert!(zbuf.iter().all(|&z| z.is_nan() || is_valid(z)));
        let used = zbuf.iter().filter(|z| !z.is_nan()).count();
        // One NaN past the end: the voxel loop reads it for voxels that project outside the
        // image, so that its gather needs no branch.
        zbuf.push(f32::NAN);

        // The depth range of every 8x8 tile (min > max: no measurement in the tile).
        let (tiles_h, tiles_w) = (h.div_ceil(TILE), w.div_ceil(TILE));
        let mut tile_min = vec![f32::INFINITY; tiles_h * tiles_w];
        let mut tile_max = vec![f32::NEG_INFINITY; tiles_h * tiles_w];
        for i in 0..h {
            let trow = (i / TILE) * tiles_w;
            for (tj, px) in zbuf[i * w..(i + 1) * w].chunks(TILE).enumerate() {
                let (mut lo, mut hi) = (tile_min[trow + tj], tile_max[trow + tj]);
                for &z in px {
                    // NaN fails both comparisons.
                    if z < lo {
                        lo = z;
                    }
                    if z > hi {
                        hi = z;
                    }
                }
                tile_min[trow + tj] = lo;
                tile_max[trow + tj] = hi;
            }
        }

        // 2. The blocks that the truncation band passes through, found from the pixels. The world
        //    point at depth z on pixel (i, j)'s ray is t + z (x_j c0 + y_i c1 + c2).
        let tf = Frame::new(pose);
        let block_len = vs * BLOCK as f32;
        let inv_block = 1.0 / block_len;
        let threads = cfg.threads.min(h.max(1));
        // Work is split by rows of tiles.
        let tile_rows = h.div_ceil(TILE);
        let rows_per = tile_rows.div_ceil(threads) * TILE;
        // A tile whose depths spread less than this is treated as one frustum slab: the slab
        // is then at most a few blocks deep, so over-allocation stays bounded, and sensor noise
        // (a few mm) does not push ordinary tiles onto the per-pixel path.
        let smooth = trunc.max(block_len);
        // The world direction of the camera ray through image point (row v, column u), scaled
        // to unit camera z: the world point at depth z is t + z r.
        let (ifx, ify) = ((1.0 / fx) as f32, (1.0 / fy) as f32);
        let (cxf, cyf) = (cx as f32, cy as f32);
        let ray_at = |v: f32, u: f32| -> [f32; 3] {
            let (x, y) = ((u - cxf) * ifx, (v - cyf) * ify);
            [
                x * tf.c0[0] + y * tf.c1[0] + tf.c2[0],
                x * tf.c0[1] + y * tf.c1[1] + tf.c2[1],
                x * tf.c0[2] + y * tf.c1[2] + tf.c2[2],
            ]
        };
        let key_of = |r: &[f32; 3], z: f32| -> BlockKey {
            [
                floor_i32((tf.t[0] + z * r[0]) * inv_block),
                floor_i32((tf.t[1] + z * r[1]) * inv_block),
                floor_i32((tf.t[2] + z * r[2]) * inv_block),
            ]
        };
        // The candidates above are a superset (a slab's bounding box holds blocks the band misses
        // when the surface is slanted). A candidate is kept only if the band can reach it: its
        // corners project onto a pixel rectangle (the projections of its voxel centres lie
        // inside, perspective keeps convexity in front of the camera), and the block's depth
        // range must meet [zmin - trunc, zmax + trunc] of the tiles under that rectangle.
        let inv = tf.inverse();
        let (wf, hf) = (w as f32, h as f32);
        let (fxf, fyf) = (fx as f32, fy as f32);
        let band_meets = |key: &BlockKey| -> bool {
            let o = [
                key[0] as f32 * block_len,
                key[1] as f32 * block_len,
                key[2] as f32 * block_len,
            ];
            let (mut u0, mut u1, mut v0, mut v1) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
            let (mut z0, mut z1) = (f32::INFINITY, f32::NEG_INFINITY);
            for c in 0..8 {
                let p = [
                    o[0] + (c & 1) as f32 * block_len,
                    o[1] + ((c >> 1) & 1) as f32 * block_len,
                    o[2] + ((c >> 2) & 1) as f32 * block_len,
                ];
                let q = inv.apply(p);
                if q[2] <= 1e-3 {
                    // Partly behind the camera: no bound from the projection; keep it.
                    return true;
                }
                let (u, v) = (fxf * q[0] / q[2] + cxf, fyf * q[1] / q[2] + cyf);
                u0 = u0.min(u);
                u1 = u1.max(u);
                v0 = v0.min(v);
                v1 = v1.max(v);
                z0 = z0.min(q[2]);
                z1 = z1.max(q[2]);
            }
            // Voxel centres go to the pixel floor(u + 0.5); one pixel of margin for rounding.
            let (j0, j1) = ((u0 - 0.5).max(0.0), (u1 + 1.5).min(wf - 1.0));
            let (i0, i1) = ((v0 - 0.5).max(0.0), (v1 + 1.5).min(hf - 1.0));
            if !(j0 <= j1 && i0 <= i1) {
                return false;
            }
            let (tj0, tj1) = (j0 as usize / TILE, j1 as usize / TILE);
            let (ti0, ti1) = (i0 as usize / TILE, i1 as usize / TILE);
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for ti in ti0..=ti1 {
                for tj in tj0..=tj1 {
                    lo = lo.min(tile_min[ti * tiles_w + tj]);
                    hi = hi.max(tile_max[ti * tiles_w + tj]);
                }
            }
            lo <= hi && z1 >= lo - trunc && z0 <= hi + trunc
        };
        let find = |rows: std::ops::Range<usize>| -> Vec<BlockKey> {
            let mut set: KeyMap<BlockKey, ()> = KeyMap::default();
            // Neighbouring tiles and pixels name the same blocks over and over: a direct-mapped
            // cache of the keys already inserted skips most of the hash-set inserts.
            let mut seen = vec![[i32::MIN; 3]; SEEN_SLOTS];
            let mut insert = |set: &mut KeyMap<BlockKey, ()>, key: BlockKey| {
                let h = (key[0] as u32)
                    .wrapping_mul(0x9E37_79B1)
                    .wrapping_add((key[1] as u32).wrapping_mul(0x85EB_CA77))
                    .wrapping_add((key[2] as u32).wrapping_mul(0xC2B2_AE3D));
                let slot = (h >> (32 - SEEN_BITS)) as usize;
                if seen[slot] != key {
                    seen[slot] = key;
                    set.insert(key, ());
                }
            };
            // The blocks of a patch of pixels (rows i0..i1, columns j0..j1, depths within
            // [zmin, zmax]): a voxel centre that projects onto one of its pixels and lies in
            // that pixel's band is inside the patch's frustum (pixel edges included, as a
            // centre goes to its nearest pixel) between zmin - trunc and zmax + trunc. That
            // frustum piece is the convex hull of its 8 corners: take every block of their
            // bounding box.
            let slab = |set: &mut KeyMap<BlockKey, ()>,
                        insert: &mut dyn FnMut(&mut KeyMap<BlockKey, ()>, BlockKey),
                        (i0, i1, j0, j1): (usize, usize, usize, usize),
                        zmin: f32,
                        zmax: f32| {
                let (za, zb) = ((zmin - trunc).max(1e-3), zmax + trunc);
                let mut lo = [i32::MAX; 3];
                let mut hi = [i32::MIN; 3];
                let (va, vb) = (i0 as f32 - 0.5, i1 as f32 - 0.5);
                let (ua, ub) = (j0 as f32 - 0.5, j1 as f32 - 0.5);
                for (v, u) in [(va, ua), (va, ub), (vb, ua), (vb, ub)] {
                    let r = ray_at(v, u);
                    for z in [za, zb] {
                        let k = key_of(&r, z);
                        for a in 0..3 {
                            lo[a] = lo[a].min(k[a]);
                            hi[a] = hi[a].max(k[a]);
                        }
                    }
                }
                for kz in lo[2]..=hi[2] {
                    for ky in lo[1]..=hi[1] {
                        for kx in lo[0]..=hi[0] {
                            insert(set, [kx, ky, kz]);
                        }
                    }
                }
            };
            let mut i0 = rows.start;
            while i0 < rows.end {
                let i1 = (i0 + TILE).min(rows.end);
                let mut j0 = 0;
                while j0 < w {
                    let j1 = (j0 + TILE).min(w);
                    let ti = (i0 / TILE) * tiles_w + j0 / TILE;
                    let (zmin, zmax) = (tile_min[ti], tile_max[ti]);
                    if zmin > zmax {
                        j0 = j1;
                        continue;
                    }
                    if zmax - zmin <= smooth {
                        slab(&mut set, &mut insert, (i0, i1, j0, j1), zmin, zmax);
                    } else {
                        // A depth edge: each quarter of the tile that is smooth is one patch; in
                        // the others, each pixel is.
                        let im = (i0 + TILE / 2).min(i1);
                        let jm = (j0 + TILE / 2).min(j1);
                        for (qi0, qi1) in [(i0, im), (im, i1)] {
                            for (qj0, qj1) in [(j0, jm), (jm, j1)] {
                                if qi0 == qi1 || qj0 == qj1 {
                                    continue;
                                }
                                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                                for i in qi0..qi1 {
                                    for &z in &zbuf[i * w + qj0..i * w + qj1] {
                                        if z < lo {
                                            lo = z;
                                        }
                                        if z > hi {
                                            hi = z;
                                        }
                                    }
                                }
                                if lo > hi {
                                    continue;
                                }
                                if hi - lo <= smooth {
                                    slab(&mut set, &mut insert, (qi0, qi1, qj0, qj1), lo, hi);
                                    continue;
                                }
                                // Each pixel alone: its own frustum piece.
                                for i in qi0..qi1 {
                                    for j in qj0..qj1 {
                                        let z = zbuf[i * w + j];
                                        if !z.is_nan() {
                                            slab(&mut set, &mut insert, (i, i + 1, j, j + 1), z, z);
                                        }
                                    }
                                }
                            }
                        }
                    }
                    j0 = j1;
                }
                i0 = i1;
            }
            set.into_keys().filter(|k| band_meets(k)).collect()
        };
        let found: Vec<Vec<BlockKey>> = if threads <= 1 {
            vec![find(0..h)]
        } else {
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..threads)
                    .map(|t| {
                        let rows = (t * rows_per).min(h)..((t + 1) * rows_per).min(h);
                        let find = &find;
                        s.spawn(move || find(rows))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("block search thread panicked"))
                    .collect()
            })
        };
        let mut stats = IntegrationStats {
            points_used: used,
            beyond_range,
            ..Default::default()
        };
        let mut touched: Vec<u32> = Vec::new();
        let mut seen: KeyMap<BlockKey, ()> = KeyMap::default();
        for keys in found {
            for key in keys {
                if seen.insert(key, ()).is_none() {
                    if let Some(id) = self.try_alloc(key, &mut stats) {
                        touched.push(id as u32);
                    }
                }
            }
        }
        touched.sort_unstable();
        stats.blocks_touched = touched.len();

        // 3. Every voxel of those blocks, projected into the image.
        let proj = Projection {
            tile_min: &tile_min,
            tile_max: &tile_max,
            tiles_w,
            fx: fx as f32,
            fy: fy as f32,
            cx: cx as f32,
            cy: cy as f32,
            w,
            h,
            trunc,
            max_weight: cfg.max_weight,
            vs,
        };
        let mut work: Vec<(u32, &mut Block)> = Vec::with_capacity(touched.len());
        {
            let mut t = touched.iter().peekable();
            for (id, b) in self.blocks.iter_mut().enumerate() {
                if t.peek().is_some_and(|&&n| n as usize == id) {
                    t.next();
                    work.push((id as u32, b));
                }
            }
        }
        let keys = &self.keys;
        let zb = &zbuf;
        let run = |chunk: &mut [(u32, &mut Block)]| -> (Vec<u32>, usize) {
            let mut changed = Vec::new();
            let mut updates = 0;
            for (id, block) in chunk.iter_mut() {
                let n = proj.integrate_block(keys[*id as usize], block, &inv, zb);
                if n > 0 {
                    changed.push(*id);
                    updates += n;
                }
            }
            (changed, updates)
        };
        let results: Vec<(Vec<u32>, usize)> = if threads <= 1 || work.len() < 16 {
            vec![run(&mut work)]
        } else {
            let per = work.len().div_ceil(threads);
            std::thread::scope(|s| {
                let handles: Vec<_> = work
                    .chunks_mut(per)
                    .map(|chunk| {
                        let run = &run;
                        s.spawn(move || run(chunk))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("integration thread panicked"))
                    .collect()
            })
        };
        drop(work);
        for (changed, n) in results {
            stats.voxel_updates += n;
            for id in changed {
                self.mark_modified(id as usize);
            }
        }
        self.zbuf = zbuf;
        stats
    }

    /// Integrates world points measured from `batch.origin`, each along its own line of sight;
    /// see the [module docs](self). Non-finite points are skipped.
    ///
    /// With [`TsdfConfig::threads`] above 1, a batch of more than [`PARALLEL_MIN_POINTS`] kept
    /// points is integrated in rounds of at most [`POINTS_PER_ROUND`] points on that many
    /// threads: each thread finds the voxel updates of a contiguous part of the points (the
    /// grid read-only), the blocks that are missing are then allocated in point order, and each
    /// thread applies the updates that fall into its own range of blocks, in point order. Every
    /// voxel so sees the same updates in the same order as on one thread: the result is bit for
    /// bit the same for any thread count.
    pub fn integrate_points(&mut self, batch: PointBatchView<'_>) -> IntegrationStats {
        let cfg = self.cfg.clone();
        let vs = cfg.voxel_size;
        let trunc = cfg.trunc();
        let o = batch.origin.map(|v| v as f32);
        let spacing_sq = cfg.min_point_spacing * cfg.min_point_spacing;
        let mut stats = IntegrationStats::default();
        // 1. Density limitation and the range limit, in batch order: the rays kept.
        let mut rays = std::mem::take(&mut self.scratch_rays);
        rays.clear();
        let mut last_kept = [f32::INFINITY; 3];
        for p in batch.points {
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            let dp = sub(*p, last_kept);
            if dot(dp, dp) < spacing_sq {
                continue;
            }
            let ray = sub(*p, o);
            let dist = dot(ray, ray).sqrt();
            if dist < cfg.depth_min || dist > cfg.depth_max {
                stats.beyond_range += usize::from(dist > cfg.depth_max);
                continue;
            }
            last_kept = *p;
            rays.push(Ray {
                dir: ray.map(|v| v / dist),
                dist,
            });
        }
        stats.points_used = rays.len();
        let tube = Tube {
            o,
            vs,
            trunc,
            steps: (2.0 * trunc / vs).ceil() as usize,
        };
        let threads = if rays.len() >= PARALLEL_MIN_POINTS {
            cfg.threads.max(1)
        } else {
            1
        };
        let mut parts = std::mem::take(&mut self.scratch_updates);
        parts.resize_with(threads, Vec::new);
        // Blocks first touched by an earlier call than this one carry an older round number.
        let call_start = self.round.wrapping_add(1);
        for round in rays.chunks(POINTS_PER_ROUND) {
            self.next_round();
            let round_no = self.round;
            let first = if round_no < call_start { 0 } else { call_start };
            // 2. The voxel updates of each point, a contiguous part of the round per thread.
            let per = round.len().div_ceil(threads);
            let index = &self.index;
            for p in parts.iter_mut() {
                p.clear();
            }
            if threads == 1 {
                tube.updates(index, round, &mut parts[0]);
            } else {
                std::thread::scope(|s| {
                    let mut work = round.chunks(per).zip(parts.iter_mut()).peekable();
                    while let Some((rs, out)) = work.next() {
                        let tube = &tube;
                        if work.peek().is_none() {
                            // The last part on this thread.
                            tube.updates(index, rs, out);
                        } else {
                            s.spawn(move || tube.updates(index, rs, out));
                        }
                    }
                });
            }
            // 3. Missing blocks allocated, and touched blocks marked, in point order.
            let mut touched = std::mem::take(&mut self.scratch_ids);
            touched.clear();
            let mut cached: (BlockKey, u32) = ([i32::MIN; 3], 0);
            for part in parts.iter_mut() {
                let mut refused = 0;
                for u in part.iter_mut() {
                    if u.id == MISSING {
                        let key = u.g.map(|v| v.div_euclid(BLOCK as i32));
                        if cached.0 != key {
                            cached = (key, self.try_alloc(key, &mut stats).map_or(MISSING, |id| id as u32));
                        }
                        u.id = cached.1;
                        if u.id == MISSING {
                            // Beyond `max_blocks`: not applied (no block has that id).
                            refused += 1;
                            continue;
                        }
                    }
                    let id = u.id as usize;
                    if self.touch[id] != round_no {
                        stats.blocks_touched += usize::from(self.touch[id] < first);
                        self.touch[id] = round_no;
                        // Its surface voxels are to be found again by the next colour image.
                        self.band[id] = BAND_UNKNOWN;
                        touched.push(u.id);
                    }
                }
                stats.voxel_updates += part.len() - refused;
            }
            // 4. The updates applied, each thread those of its own range of blocks (split at
            //    the quantiles of the round's touched block ids), in point order; each block's
            //    largest change is kept in `round_change`.
            let max_weight = cfg.max_weight;
            let apply = |blocks: &mut [Block], change: &mut [f32], lo: u32, parts: &[Vec<Update>]| {
                let hi = lo + blocks.len() as u32;
                for u in parts.iter().flatten() {
                    if (lo..hi).contains(&u.id) {
                        let l = u.g.map(|v| v.rem_euclid(BLOCK as i32) as usize);
                        let b = (u.id - lo) as usize;
                        let v = &mut blocks[b].voxels[l[0] + BLOCK * l[1] + BLOCK * BLOCK * l[2]];
                        let (old, seen) = (v.tsdf, v.weight > 0.0);
                        update(v, u.val, max_weight);
                        // A voxel observed for the first time near the surface always counts;
                        // one farther than half the band from the surface before and after (on
                        // the same side) is not read by a smooth field's zero crossing and does
                        // not.
                        let d = if !seen {
                            if v.tsdf.abs() < NEAR_SURFACE {
                                f32::INFINITY
                            } else {
                                0.0
                            }
                        } else if old.abs().min(v.tsdf.abs()) < NEAR_SURFACE || (old < 0.0) != (v.tsdf < 0.0) {
                            (v.tsdf - old).abs()
                        } else {
                            0.0
                        };
                        change[b] = change[b].max(d);
                    }
                }
            };
            touched.sort_unstable();
            if threads == 1 || touched.len() < 2 {
                apply(&mut self.blocks, &mut self.round_change, 0, &parts);
            } else {
                let mut cuts: Vec<u32> = (1..threads).map(|t| touched[touched.len() * t / threads]).collect();
                cuts.dedup();
                let parts = &parts;
                let apply = &apply;
                std::thread::scope(|s| {
                    let mut rest: &mut [Block] = &mut self.blocks;
                    let mut rest_change: &mut [f32] = &mut self.round_change;
                    let mut lo = 0u32;
                    for &cut in &cuts {
                        let (head, tail) = std::mem::take(&mut rest).split_at_mut((cut - lo) as usize);
                        let (chead, ctail) = std::mem::take(&mut rest_change).split_at_mut((cut - lo) as usize);
                        s.spawn(move || apply(head, chead, lo, parts));
                        rest = tail;
                        rest_change = ctail;
                        lo = cut;
                    }
                    apply(rest, rest_change, lo, parts);
                });
            }
            // 5. A block is re-meshed once its changes since it was last marked add up to the
            //    drift bound; until then it waits in `drifting` (see `settle`).
            let bound = cfg.remesh_drift_voxels / cfg.trunc_voxels;
            for &id in &touched {
                let id = id as usize;
                let d = std::mem::take(&mut self.round_change[id]);
                self.drift[id] += d;
                if self.drift[id] > bound || d == f32::INFINITY {
                    self.drift[id] = 0.0;
                    self.in_drifting[id] = false;
                    self.mark_modified(id);
                } else if !self.in_drifting[id] {
                    self.in_drifting[id] = true;
                    self.drifting.push(id as u32);
                }
            }
            self.scratch_ids = touched;
        }
        self.scratch_updates = parts;
        self.scratch_rays = rays;
        stats
    }

    /// Starts a round of [`integrate_points`](Self::integrate_points) (its touch marks).
    fn next_round(&mut self) {
        if self.round == u32::MAX {
            self.touch.fill(0);
            self.round = 0;
        }
        self.round += 1;
    }
}

/// The default [`TsdfConfig::max_blocks`]: 2^17 blocks, at most 1.5 GiB of voxels and colours.
pub const DEFAULT_MAX_BLOCKS: usize = 1 << 17;

/// The default [`TsdfConfig::remesh_drift_voxels`]: a quarter of a voxel.
pub const DEFAULT_REMESH_DRIFT_VOXELS: f32 = 0.25;

/// Voxels nearer than this to the surface (signed distance over truncation) count for
/// [`TsdfConfig::remesh_drift_voxels`].
const NEAR_SURFACE: f32 = 0.5;

/// Batches with fewer kept points than this are integrated on the calling thread only.
pub const PARALLEL_MIN_POINTS: usize = 1024;
/// Points per round of the parallel line-of-sight path (bounds its scratch memory: at most
/// `8 (steps + 1)` updates of 20 bytes per point).
pub const POINTS_PER_ROUND: usize = 8192;

/// [`VoxelBlockGrid::band`]: not known since the block's voxels last changed.
pub(crate) const BAND_UNKNOWN: u8 = 0;
/// [`VoxelBlockGrid::band`]: the block has surface voxels.
pub(crate) const BAND_YES: u8 = 1;
/// [`VoxelBlockGrid::band`]: the block has none.
pub(crate) const BAND_NO: u8 = 2;

/// A block id not allocated yet (in an [`Update`] of the line-of-sight path).
const MISSING: u32 = u32::MAX;

/// One kept measurement of the line-of-sight path: its unit direction from the origin and its
/// distance.
#[derive(Copy, Clone, Debug)]
pub(crate) struct Ray {
    dir: [f32; 3],
    dist: f32,
}

/// One voxel update of the line-of-sight path: the voxel, its new observation (signed distance
/// over truncation) and its block id ([`MISSING`] until allocated).
#[derive(Copy, Clone, Debug)]
pub(crate) struct Update {
    g: [i32; 3],
    val: f32,
    id: u32,
}

/// The per-batch constants of the line-of-sight path.
struct Tube {
    o: [f32; 3],
    vs: f32,
    trunc: f32,
    steps: usize,
}

impl Tube {
    /// The voxel updates of `rays` in order (appended to a cleared `out`): for each ray, the
    /// voxels of a thin tube (the 8 voxel centres around each of `steps + 1` samples along the
    /// ray within the truncation band), each once, whose signed distance is inside the band.
    fn updates(&self, index: &KeyMap<BlockKey, u32>, rays: &[Ray], out: &mut Vec<Update>) {
        out.clear();
        let (o, vs, trunc, steps) = (self.o, self.vs, self.trunc, self.steps);
        let inv_vs = 1.0 / vs;
        // The voxels this point already updated (its tube's samples overlap): an open-addressing
        // set stamped with the point's number, so it needs no clearing between points.
        let tube_slots = TUBE_SLOTS.max((16 * (steps + 1)).next_power_of_two());
        let mut done = vec![([0i32; 3], 0u32); tube_slots];
        let mut point_no = 0u32;
        // A direct-mapped cache of block ids: most voxels of a tube are in a few blocks, and
        // the hash map lookup costs more than the voxel work.
        let mut ids = [([i32::MIN; 3], 0u32); BLOCK_CACHE_SLOTS];
        for r in rays {
            let (dir, dist) = (r.dir, r.dist);
            if point_no == u32::MAX {
                done.fill(([0; 3], 0));
                point_no = 0;
            }
            point_no += 1;
            for s in 0..=steps {
                let t = dist - trunc + s as f32 * vs;
                if t <= 0.0 {
                    continue;
                }
                let q = [o[0] + t * dir[0], o[1] + t * dir[1], o[2] + t * dir[2]];
                let base = q.map(|v| floor_i32(v * inv_vs - 0.5));
                for corner in 0..8 {
                    let g = [
                        base[0] + (corner & 1),
                        base[1] + ((corner >> 1) & 1),
                        base[2] + ((corner >> 2) & 1),
                    ];
                    let mut slot = ((g[0] as u32).wrapping_mul(0x9E37_79B1)
                        ^ (g[1] as u32).wrapping_mul(0x85EB_CA77)
                        ^ (g[2] as u32).wrapping_mul(0xC2B2_AE3D)) as usize
                        % tube_slots;
                    // At most 8 (steps + 1) voxels per point, fewer than the slots: the probe
                    // ends at a free slot.
                    while done[slot].1 == point_no && done[slot].0 != g {
                        slot = (slot + 1) % tube_slots;
                    }
                    if done[slot].1 == point_no {
                        continue;
                    }
                    done[slot] = (g, point_no);
                    let c = [
                        (g[0] as f32 + 0.5) * vs,
                        (g[1] as f32 + 0.5) * vs,
                        (g[2] as f32 + 0.5) * vs,
                    ];
                    let sdf = dist - dot(sub(c, o), dir);
                    if !(-trunc..=trunc).contains(&sdf) {
                        continue;
                    }
                    let key = g.map(|v| v.div_euclid(BLOCK as i32));
                    let h = ((key[0] as u32).wrapping_mul(0x9E37_79B1)
                        ^ (key[1] as u32).wrapping_mul(0x85EB_CA77)
                        ^ (key[2] as u32).wrapping_mul(0xC2B2_AE3D))
                        >> (32 - BLOCK_CACHE_BITS);
                    let e = &mut ids[h as usize];
                    let id = if e.0 == key {
                        e.1
                    } else if let Some(&b) = index.get(&key) {
                        *e = (key, b);
                        b
                    } else {
                        MISSING
                    };
                    out.push(Update {
                        g,
                        val: sdf / trunc,
                        id,
                    });
                }
            }
        }
    }
}

/// Slots (2^BLOCK_CACHE_BITS) of the block id cache of the line-of-sight path.
const BLOCK_CACHE_BITS: u32 = 6;
const BLOCK_CACHE_SLOTS: usize = 1 << BLOCK_CACHE_BITS;

/// `floor(v)` as an integer without a libm call (the baseline x86-64 target has no `roundss`);
/// exact for `|v| < 2^31`, saturating beyond.
#[inline(always)]
pub(crate) fn floor_i32(v: f32) -> i32 {
    let i = v as i32;
    i - ((v < i as f32) as i32)
}

/// Splits a global voxel coordinate into its block key and the index inside the block.
#[inline(always)]
pub(crate) fn split(g: [i32; 3]) -> (BlockKey, usize) {
    let key = g.map(|v| v.div_euclid(BLOCK as i32));
    let l = g.map(|v| v.rem_euclid(BLOCK as i32) as usize);
    (key, l[0] + BLOCK * l[1] + BLOCK * BLOCK * l[2])
}

#[inline(always)]
fn update(v: &mut Voxel, tsdf: f32, max_weight: f32) {
    let w = v.weight;
    let nw = w + 1.0;
    v.tsdf = (v.tsdf * w + tsdf) / nw;
    v.weight = nw.min(max_weight);
}

#[inline(always)]
pub(crate) fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub(crate) fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

// The rigid transform of the f32 inner loops (rotation columns `c0 c1 c2`, translation `t`).
pub(crate) use syncscan_core::geometry::Affine32 as Frame;

/// The per-frame constants of the projective inner loop.
struct Projection<'a> {
    /// Depth range of each 8x8 tile of the image (min > max: no measurement).
    tile_min: &'a [f32],
    tile_max: &'a [f32],
    tiles_w: usize,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    w: usize,
    h: usize,
    trunc: f32,
    max_weight: f32,
    vs: f32,
}

impl Projection<'_> {
    /// Updates the voxels of one block from the z-depth image; returns the number of updates.
    /// `inv` is `sensor_T_world`. The camera-frame centre of voxel `(x, y, z)` is
    /// `base + x dx + y dy + z dz`, so the loop adds instead of transforming.
    #[inline(never)]
    fn integrate_block(&self, key: BlockKey, block: &mut Block, inv: &Frame, zbuf: &[f32]) -> usize {
        let vs = self.vs;
        let origin = [
            (key[0] * BLOCK as i32) as f32 * vs + 0.5 * vs,
            (key[1] * BLOCK as i32) as f32 * vs + 0.5 * vs,
            (key[2] * BLOCK as i32) as f32 * vs + 0.5 * vs,
        ];
        let base = inv.apply(origin);
        let dx = inv.rotate([vs, 0.0, 0.0]);
        let dy = inv.rotate([0.0, vs, 0.0]);
        let dz = inv.rotate([0.0, 0.0, vs]);
        let (wf, hf) = (self.w as f32 - 0.5, self.h as f32 - 0.5);
        let inv_trunc = 1.0 / self.trunc;
        let outside = self.w * self.h;
        debug_assert!(zbuf.len() > outside && zbuf[outside].is_nan());
        // `integrate_depth` sends only images of fewer than i32::MAX cells here.
        let (w_i32, outside_i32) = (self.w as i32, outside as i32);
        // The block in eight sub-blocks of 4^3 voxels: a sub-block whose voxels all lie behind
        // the band (or project only onto pixels without a measurement) would update nothing
        // and is skipped. Its voxel centres span `base + [0, 3] d` around its first one; their
        // projections lie inside the rectangle of the 8 corner projections.
        const SUB: usize = BLOCK / 2;
        let corner = |x: f32, y: f32, z: f32| -> [f32; 3] {
            [
                base[0] + x * dx[0] + y * dy[0] + z * dz[0],
                base[1] + x * dx[1] + y * dy[1] + z * dz[1],
                base[2] + x * dx[2] + y * dy[2] + z * dz[2],
            ]
        };
        let mut n = 0;
        for sub in 0..8 {
            let (sx, sy, sz) = ((sub & 1) * SUB, ((sub >> 1) & 1) * SUB, ((sub >> 2) & 1) * SUB);
            if !self.sub_block_may_update([sx, sy, sz], &corner) {
                continue;
            }
            for z in sz..sz + SUB {
                for y in sy..sy + SUB {
                    let row = corner(sx as f32, y as f32, z as f32);
                    let idx0 = sx + BLOCK * y + BLOCK * BLOCK * z;
                    // Three passes over the row of 4 voxels, each without branches and lane by
                    // lane (so that the compiler vectorizes the first and the last): project,
                    // gather the depths (a voxel off the image reads the NaN past the end),
                    // update.
                    let mut cz = [0f32; SUB];
                    let mut pix = [0i32; SUB];
                    for x in 0..SUB {
                        let xf = x as f32;
                        let c0 = row[0] + xf * dx[0];
                        let c1 = row[1] + xf * dx[1];
                        let c2 = row[2] + xf * dx[2];
                        let iz = 1.0 / c2;
                        let u = self.fx * c0 * iz + self.cx;
                        let v = self.fy * c1 * iz + self.cy;
                        let inside = (c2 > 1e-4) & (u >= -0.5) & (u < wf) & (v >= -0.5) & (v < hf);
                        // Saturating casts; the value is only used when `inside`, and then
                        // 0 <= at < w h.
                        let at = ((v + 0.5) as i32).wrapping_mul(w_i32).wrapping_add((u + 0.5) as i32);
                        pix[x] = if inside { at } else { outside_i32 };
                        cz[x] = c2;
                    }
                    let mut zm = [0f32; SUB];
                    for x in 0..SUB {
                        zm[x] = zbuf[pix[x] as usize];
                    }
                    let vox = &mut block.voxels[idx0..idx0 + SUB];
                    for x in 0..SUB {
                        let sdf = zm[x] - cz[x];
                        // NaN (no measurement) is rejected too: it is not >= -trunc.
                        let ok = sdf >= -self.trunc;
                        // `min` returns 1 for NaN, so `t` is finite and `inc * (t - tsdf)` is 0
                        // when the voxel is not updated: the update is arithmetic, without a
                        // branch. With inc = 1 it is `update`: tsdf + (t - tsdf) / (w + 1) =
                        // (tsdf w + t) / (w + 1).
                        let t = (sdf * inv_trunc).min(1.0);
                        let inc = ok as u32 as f32;
                        let v = &mut vox[x];
                        let w = v.weight;
                        v.tsdf += inc * (t - v.tsdf) / (w + 1.0);
                        v.weight = (w + inc).min(self.max_weight);
                        n += ok as usize;
                    }
                }
            }
        }
        n
    }

    /// Whether a voxel of the 4^3 sub-block starting at voxel `s` of a block may be updated:
    /// some pixel under its projection has a measurement, and the sub-block is not entirely
    /// behind the band of the farthest one. `corner(x, y, z)` is the camera-frame centre of
    /// voxel `(x, y, z)` of the block (fractional and out-of-block arguments extrapolate).
    #[inline(always)]
    fn sub_block_may_update(&self, s: [usize; 3], corner: &impl Fn(f32, f32, f32) -> [f32; 3]) -> bool {
        let (mut u0, mut u1, mut v0, mut v1) = (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
        let mut z0 = f32::INFINITY;
        let span = (BLOCK / 2 - 1) as f32;
        for c in 0..8 {
            let q = corner(
                s[0] as f32 + (c & 1) as f32 * span,
                s[1] as f32 + ((c >> 1) & 1) as f32 * span,
                s[2] as f32 + ((c >> 2) & 1) as f32 * span,
            );
            if q[2] <= 1e-4 {
                // Partly behind the camera: no bound from the projection.
                return true;
            }
            let (u, v) = (self.fx * q[0] / q[2] + self.cx, self.fy * q[1] / q[2] + self.cy);
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
            z0 = z0.min(q[2]);
        }
        // Voxel centres go to pixel floor(u + 0.5); one pixel of margin for rounding.
        let (j0, j1) = ((u0 - 0.5).max(0.0), (u1 + 1.5).min(self.w as f32 - 1.0));
        let (i0, i1) = ((v0 - 0.5).max(0.0), (v1 + 1.5).min(self.h as f32 - 1.0));
        if !(j0 <= j1 && i0 <= i1) {
            return false;
        }
        let (tj0, tj1) = (j0 as usize / TILE, j1 as usize / TILE);
        let (ti0, ti1) = (i0 as usize / TILE, i1 as usize / TILE);
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for ti in ti0..=ti1 {
            for tj in tj0..=tj1 {
                lo = lo.min(self.tile_min[ti * self.tiles_w + tj]);
                hi = hi.max(self.tile_max[ti * self.tiles_w + tj]);
            }
        }
        lo <= hi && z0 <= hi + self.trunc
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn plane_depth(w: u32, h: u32, z: f32) -> syncscan_core::RangeImage {
        syncscan_core::RangeImage::from_vec(h, w, vec![z; (w * h) as usize]).unwrap()
    }

    #[test]
    fn config_validation() {
        assert!(TsdfConfig::new(0.01).validate().is_ok());
        let mut c = TsdfConfig::new(0.0);
        assert!(matches!(
            c.validate(),
            Err(ConfigError::NotPositive { name: "voxel_size", .. })
        ));
        c = TsdfConfig::new(0.01);
        c.depth_min = 5.0;
        assert!(matches!(c.validate(), Err(ConfigError::DepthRange { .. })));
        c = TsdfConfig::new(0.01);
        c.threads = 0;
        assert!(VoxelBlockGrid::new(c).is_err());
    }

    #[test]
    fn split_handles_negative_coordinates() {
        for v in [-2.5f32, -2.0, -0.1, 0.0, 0.3, 1.0, 7.99] {
            assert_eq!(floor_i32(v), v.floor() as i32, "{v}");
        }
        assert_eq!(split([-1, 0, 8]), ([-1, 0, 1], 7));
        assert_eq!(split([-8, -9, 15]).0, [-1, -2, 1]);
    }

    /// A fronto-parallel wall at z = 1 m seen by a pinhole camera: voxels in front of it are
    /// positive, behind it negative, and the zero crossing is at the wall.
    #[test]
    fn projective_plane_has_zero_crossing_at_the_wall() {
        for threads in [1, 2] {
            let mut cfg = TsdfConfig::new(0.01);
            cfg.threads = threads;
            let mut grid = VoxelBlockGrid::new(cfg).unwrap();
            let img = plane_depth(64, 48, 1.0);
            let model = RangeModel::Pinhole {
                fx: 60.0,
                fy: 60.0,
                cx: 31.5,
                cy: 23.5,
                z_depth: true,
            };
            let stats = grid.integrate_depth(img.view(), &model, &Pose::identity()).unwrap();
            assert!(stats.blocks_touched > 0 && stats.voxel_updates > 0);
            // Voxel centres at z = (g + 0.5) cm: g = 99 is 5 mm in front, g = 100 5 mm behind.
            let front = grid.voxel([0, 0, 99]).unwrap();
            let back = grid.voxel([0, 0, 100]).unwrap();
            let trunc = 0.04;
            assert!((front.tsdf - 0.005 / trunc).abs() < 1e-3, "{front:?}");
            assert!((back.tsdf + 0.005 / trunc).abs() < 1e-3, "{back:?}");
            assert_eq!(front.weight, 1.0);
            // Far behind the band: never touched.
            assert!(grid.voxel([0, 0, 110]).is_none_or(|v| v.weight == 0.0));
            assert!(!grid.take_modified().is_empty());
            assert!(grid.take_modified().is_empty());
        }
    }

    /// The block search and both culls are conservative: every voxel in the truncation band of
    /// a frame (its centre projects onto a measured pixel and lies within `trunc` of that depth)
    /// is updated, on a frame with a slanted wall, a sphere in front of it (depth edges), holes
    /// and a rotated camera; checked against every voxel of the box around the scene.
    #[test]
    fn projective_path_updates_every_voxel_of_the_band() {
        let (w, h) = (160usize, 120usize);
        let (fx, cx, cy) = (130.0f32, 79.5f32, 59.5f32);
        let mut d = vec![0f32; w * h];
        for i in 0..h {
            for j in 0..w {
                let (x, y) = ((j as f32 - cx) / fx, (i as f32 - cy) / fx);
                // Wall z = 1.2 + 0.6 x (slanted), sphere of radius 0.15 at (0.05, 0, 0.8).
                let mut z = 1.2 / (1.0 - 0.6 * x);
                let (a, b, c) = (
                    x * x + y * y + 1.0,
                    -2.0 * (0.05 * x + 0.8),
                    0.05f32 * 0.05 + 0.8 * 0.8 - 0.15 * 0.15,
                );
                let disc = b * b - 4.0 * a * c;
                if disc >= 0.0 {
                    z = z.min((-b - disc.sqrt()) / (2.0 * a));
                }
                // Holes: invalid cells in a checker of 9x9-pixel squares in one corner.
                if i < 40 && j < 40 && (i / 9 + j / 9) % 2 == 0 {
                    z = 0.0;
                }
                d[i * w + j] = z;
            }
        }
        let img = syncscan_core::RangeImage::from_vec(h as u32, w as u32, d.clone()).unwrap();
        let model = RangeModel::Pinhole {
            fx: fx as f64,
            fy: fx as f64,
            cx: cx as f64,
            cy: cy as f64,
            z_depth: true,
        };
        let pose = Pose::new(
            Vector3::new(0.1, -0.05, 0.02),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 0.7),
        );
        for vs in [0.01f32, 0.005] {
            let mut cfg = TsdfConfig::new(vs);
            cfg.threads = 1;
            let mut grid = VoxelBlockGrid::new(cfg).unwrap();
            let stats = grid.integrate_depth(img.view(), &model, &pose).unwrap();
            let trunc = grid.config().trunc();
            let inv = Frame::new(&pose).inverse();
            let fwd = Frame::new(&pose);
            // Every band voxel projects onto one pixel and lies in that pixel's frustum between
            // z - trunc and z + trunc: enumerate, pixel by pixel, the voxels of the bounding
            // box of that frustum piece (its 8 corners) and keep those that do.
            let (mut band, mut missed) = (0usize, 0usize);
            for i in 0..h {
                for j in 0..w {
                    let zm = d[i * w + j];
                    if !(zm > 0.1 && zm <= 3.0) {
                        continue;
                    }
                    let mut lo = [i32::MAX; 3];
                    let mut hi = [i32::MIN; 3];
                    for (di, dj, z) in [
                        (-0.5f32, -0.5f32, zm - trunc),
                        (-0.5, 0.5, zm - trunc),
                        (0.5, -0.5, zm - trunc),
                        (0.5, 0.5, zm - trunc),
                        (-0.5, -0.5, zm + trunc),
                        (-0.5, 0.5, zm + trunc),
                        (0.5, -0.5, zm + trunc),
                        (0.5, 0.5, zm + trunc),
                    ] {
                        let x = (j as f32 + dj - cx) / fx;
                        let y = (i as f32 + di - cy) / fx;
                        let p = fwd.apply([x * z, y * z, z]);
                        for a in 0..3 {
                            lo[a] = lo[a].min((p[a] / vs).floor() as i32 - 1);
                            hi[a] = hi[a].max((p[a] / vs).floor() as i32 + 1);
                        }
                    }
                    for gz in lo[2]..=hi[2] {
                        for gy in lo[1]..=hi[1] {
                            for gx in lo[0]..=hi[0] {
                                let p = [(gx as f32 + 0.5) * vs, (gy as f32 + 0.5) * vs, (gz as f32 + 0.5) * vs];
                                let q = inv.apply(p);
                                if q[2] <= 1e-3 {
                                    continue;
                                }
                                let (u, v) = (fx * q[0] / q[2] + cx, fx * q[1] / q[2] + cy);
                                let (ui, vi) = ((u + 0.5).floor(), (v + 0.5).floor());
                                // This pixel's voxels, clearly inside its band (float rounding
                                // at the very edge of the band is not the point).
                                if ui != j as f32 || vi != i as f32 || (zm - q[2]).abs() > 0.999 * trunc {
                                    continue;
                                }
                                band += 1;
                                if grid.voxel([gx, gy, gz]).is_none_or(|v| v.weight == 0.0) {
                                    missed += 1;
                                }
                            }
                        }
                    }
                }
            }
            assert!(band > 10_000, "{band} band voxels at {vs}");
            assert_eq!(
                missed, 0,
                "band voxels not updated at {vs} m ({band} in the band, {stats:?})"
            );
            // And the culls did cull: fewer voxels visited than blocks * 512 would be.
            assert!(stats.voxel_updates < stats.blocks_touched * BLOCK_VOXELS, "{stats:?}");
        }
    }

    /// The same wall seen by single rays (the stripe path) from a rotated, translated origin.
    #[test]
    fn line_of_sight_points_cross_zero_at_the_points() {
        let mut grid = VoxelBlockGrid::new(TsdfConfig::new(0.01)).unwrap();
        let origin = [0.3, -0.2, 0.0];
        // A stripe of points on the plane x = 1.0.
        let points: Vec<[f32; 3]> = (0..200).map(|k| [1.0, -0.5 + k as f32 * 0.005, 0.1]).collect();
        let stats = grid.integrate_points(PointBatchView {
            origin,
            points: &points,
            intensity: &[],
        });
        assert!(stats.points_used > 50 && stats.points_used <= 200);
        // Voxel column x: centres at (g + 0.5) cm; g = 99 in front, g = 100 behind.
        let mut found = 0;
        for gy in -40..40 {
            if let (Some(a), Some(b)) = (grid.voxel([99, gy, 10]), grid.voxel([100, gy, 10])) {
                if a.weight > 0.0 && b.weight > 0.0 {
                    assert!(a.tsdf > 0.0 && b.tsdf < 0.0, "{a:?} {b:?}");
                    found += 1;
                }
            }
        }
        assert!(found > 30, "{found}");
    }

    /// The parallel line-of-sight path gives bit for bit the grid of one thread: the same blocks
    /// in the same order (ids), the same voxels, the same modified list and statistics, over
    /// batches of several rounds that both allocate blocks and update existing ones.
    #[test]
    fn line_of_sight_path_is_the_same_on_any_thread_count() {
        // A wavy wall 1 m away, 30,000 points in a raster (more than three rounds), seen from
        // two origins in turn.
        let wall = |shift: f32| -> Vec<[f32; 3]> {
            (0..30_000)
                .map(|k| {
                    let (i, j) = ((k / 200) as f32, (k % 200) as f32);
                    let (y, z) = (-0.5 + j * 0.005 + shift, -0.375 + i * 0.005);
                    [1.0 + 0.03 * (9.0 * y).sin() * (7.0 * z).cos(), y, z]
                })
                .collect()
        };
        let run = |threads: usize| {
            let mut cfg = TsdfConfig::new(0.01);
            cfg.threads = threads;
            let mut grid = VoxelBlockGrid::new(cfg).unwrap();
            let mut stats = Vec::new();
            let mut modified = Vec::new();
            for (origin, shift) in [
                ([0.0, 0.0, 0.0], 0.0),
                ([0.1, 0.2, -0.05], 0.13),
                ([0.0, 0.0, 0.0], 0.002),
            ] {
                let pts = wall(shift);
                stats.push(grid.integrate_points(PointBatchView {
                    origin,
                    points: &pts,
                    intensity: &[],
                }));
                modified.push(grid.take_modified());
            }
            (grid, stats, modified)
        };
        let (one, one_stats, one_modified) = run(1);
        assert!(one_stats[0].points_used > POINTS_PER_ROUND * 2, "{one_stats:?}");
        assert!(one_stats[1].blocks_allocated > 0 && one_stats[1].blocks_allocated < one_stats[1].blocks_touched);
        for threads in [2, 3] {
            let (many, stats, modified) = run(threads);
            assert_eq!(stats, one_stats, "{threads} threads");
            assert_eq!(modified, one_modified, "{threads} threads");
            assert_eq!(many.block_keys(), one.block_keys(), "{threads} threads");
            for (a, b) in many.blocks.iter().zip(&one.blocks) {
                assert!(a.voxels[..] == b.voxels[..], "{threads} threads");
            }
        }
    }

    /// Beyond `max_blocks` no block is allocated: those measurements are counted, not
    /// integrated, and the blocks there keep being updated.
    #[test]
    fn the_grid_stops_allocating_at_max_blocks() {
        let mut cfg = TsdfConfig::new(0.01);
        cfg.max_blocks = 5;
        let mut grid = VoxelBlockGrid::new(cfg).unwrap();
        let points: Vec<[f32; 3]> = (0..200).map(|k| [1.0, -1.0 + k as f32 * 0.01, 0.0]).collect();
        let batch = PointBatchView {
            origin: [0.0; 3],
            points: &points,
            intensity: &[],
        };
        let first = grid.integrate_points(batch);
        assert_eq!(grid.block_count(), 5);
        assert!(first.blocks_refused > 0 && first.voxel_updates > 0, "{first:?}");
        let again = grid.integrate_points(batch);
        assert_eq!((grid.block_count(), again.blocks_allocated), (5, 0));
        assert_eq!(again.voxel_updates, first.voxel_updates, "{again:?}");
        let mut bad = TsdfConfig::new(0.01);
        bad.max_blocks = 0;
        assert!(VoxelBlockGrid::new(bad).is_err());
    }

    #[test]
    fn density_limitation_drops_dense_points() {
        let mut cfg = TsdfConfig::new(0.01);
        cfg.min_point_spacing = 0.005;
        let mut grid = VoxelBlockGrid::new(cfg).unwrap();
        let points: Vec<[f32; 3]> = (0..1000).map(|k| [k as f32 * 0.0001, 0.0, 1.0]).collect();
        let stats = grid.integrate_points(PointBatchView {
            origin: [0.0; 3],
            points: &points,
            intensity: &[],
        });
        // 0.1 m of points at 5 mm spacing.
        assert!((19..=21).contains(&stats.points_used), "{stats:?}");
        assert_eq!(stats.beyond_range, 0);
    }

    #[test]
    fn measurements_beyond_the_range_limit_are_counted_not_integrated() {
        let mut grid = VoxelBlockGrid::new(TsdfConfig::new(0.01)).unwrap();
        // 10 points at 1 m, 30 at 5 m (beyond the default 3 m).
        let points: Vec<[f32; 3]> = (0..40)
            .map(|k| [k as f32 * 0.02, 0.0, if k < 10 { 1.0 } else { 5.0 }])
            .collect();
        let stats = grid.integrate_points(PointBatchView {
            origin: [0.0; 3],
            points: &points,
            intensity: &[],
        });
        assert_eq!((stats.points_used, stats.beyond_range), (10, 30), "{stats:?}");
        // The projective path: a plane at 4 m, then the limit raised to 5 m.
        let model = RangeModel::Pinhole {
            fx: 100.0,
            fy: 100.0,
            cx: 10.0,
            cy: 10.0,
            z_depth: true,
        };
        let img = plane_depth(20, 20, 4.0);
        let pose = Pose::identity();
        let stats = grid.integrate_depth(img.view(), &model, &pose).unwrap();
        assert_eq!((stats.points_used, stats.beyond_range), (0, 400), "{stats:?}");
        let mut cfg = TsdfConfig::new(0.01);
        cfg.depth_max = 5.0;
        let mut grid = VoxelBlockGrid::new(cfg).unwrap();
        let stats = grid.integrate_depth(img.view(), &model, &pose).unwrap();
        assert_eq!((stats.points_used, stats.beyond_range), (400, 0), "{stats:?}");
    }

    #[test]
    fn stripe_model_goes_through_the_ray_path() {
        let mut grid = VoxelBlockGrid::new(TsdfConfig::new(0.01)).unwrap();
        let model = RangeModel::Pinhole {
            fx: 100.0,
            fy: 100.0,
            cx: 50.0,
            cy: 0.0,
            z_depth: true,
        };
        let img = plane_depth(100, 1, 0.5);
        let pose = Pose::new(Vector3::new(0.0, 0.0, 0.2), UnitQuaternion::identity());
        let stats = grid.integrate_depth(img.view(), &model, &pose).unwrap();
        assert!(stats.points_used > 10);
        let a = grid.voxel([0, 0, 69]).unwrap();
        let b = grid.voxel([0, 0, 70]).unwrap();
        assert!(a.tsdf > 0.0 && b.tsdf < 0.0, "{a:?} {b:?}");
    }
}
