//! [`Reconstructor`]: the grid, the mesh cache and the camera colouring behind one object, fed
//! from any source (a Multi-Buffer node, a replayed dataset, a benchmark loop).

use syncscan_core::{CameraModel, ImageView, PointBatchView, Pose, RangeImageView, RangeModel};

use super::color::ColorStats;
use super::error::{ConfigError, SurfaceError};
use super::grid::{IntegrationStats, TsdfConfig, VoxelBlockGrid};
use super::mesh::{MeshCache, MeshUpdate, TriMesh};

/// Parameters of a [`Reconstructor`].
#[derive(Clone, Debug, PartialEq)]
pub struct ReconstructorConfig {
    /// The TSDF.
    pub tsdf: TsdfConfig,
    /// Weight a voxel needs to be meshed (1 = observed once).
    pub min_weight: f32,
}

impl ReconstructorConfig {
    /// Defaults for a voxel size (see [`TsdfConfig::new`]); voxels are meshed once observed.
    pub fn new(voxel_size: f32) -> ReconstructorConfig {
        ReconstructorConfig {
            tsdf: TsdfConfig::new(voxel_size),
            min_weight: 1.0,
        }
    }
}

/// Online surface reconstruction from range frames, point batches and camera images.
#[derive(Clone, Debug)]
pub struct Reconstructor {
    grid: VoxelBlockGrid,
    cache: MeshCache,
    frames: u64,
    images: u64,
}

impl Reconstructor {
    /// A reconstructor with an empty model.
    pub fn new(cfg: ReconstructorConfig) -> Result<Reconstructor, ConfigError> {
        if !(cfg.min_weight.is_finite() && cfg.min_weight > 0.0) {
            return Err(ConfigError::NotPositive {
                name: "min_weight",
                value: cfg.min_weight as f64,
            });
        }
        Ok(Reconstructor {
            grid: VoxelBlockGrid::new(cfg.tsdf)?,
            cache: MeshCache::new(cfg.min_weight),
            frames: 0,
            images: 0,
        })
    }

    /// Integrates a range image taken at `world_t_sensor` (depth images projectively, stripes
    /// and scans along the line of sight).
    pub fn integrate_range(
        &mut self,
        image: RangeImageView<'_>,
        model: &RangeModel,
        world_t_sensor: &Pose,
    ) -> Result<IntegrationStats, SurfaceError> {
        let s = self.grid.integrate_depth(image, model, world_t_sensor)?;
        self.frames += 1;
        Ok(s)
    }

    /// Integrates fused world points with their sensor origin.
    pub fn integrate_points(&mut self, batch: PointBatchView<'_>) -> IntegrationStats {
        self.frames += 1;
        self.grid.integrate_points(batch)
    }

    /// Colours the model from a camera image taken at `world_t_camera`.
    pub fn integrate_camera(
        &mut self,
        image: ImageView<'_>,
        camera: &CameraModel,
        world_t_camera: &Pose,
    ) -> Result<ColorStats, SurfaceError> {
        let s = self.grid.integrate_color(image, camera, world_t_camera)?;
        self.images += 1;
        Ok(s)
    }

    /// Re-meshes where the model changed since the last call.
    pub fn update_mesh(&mut self) -> MeshUpdate {
        self.cache.update(&mut self.grid)
    }

    /// Re-meshes where the model's geometry changed since the last call (their vertex colours
    /// included); where only colours changed waits for
    /// [`update_mesh_colors`](Self::update_mesh_colors) (see [`MeshCache::update_geometry`]).
    pub fn update_mesh_geometry(&mut self) -> MeshUpdate {
        self.cache.update_geometry(&mut self.grid)
    }

    /// Re-meshes where only colours changed since the last call: call it less often than
    /// [`update_mesh_geometry`](Self::update_mesh_geometry), e.g. once a second, and once
    /// before taking the final mesh.
    pub fn update_mesh_colors(&mut self) -> MeshUpdate {
        self.cache.update_colors(&mut self.grid)
    }

    /// Marks for re-meshing the changes that integration held back below
    /// [`TsdfConfig::remesh_drift_voxels`](super::TsdfConfig::remesh_drift_voxels) (see
    /// [`VoxelBlockGrid::settle`]); [`update_mesh`](Self::update_mesh) does this itself.
    /// Returns how many blocks.
    pub fn settle(&mut self) -> usize {
        self.grid.settle()
    }

    /// Whether colours changed since the last [`update_mesh_colors`](Self::update_mesh_colors).
    pub fn colors_pending(&self) -> bool {
        self.grid.has_recolored()
    }

    /// The chunks whose mesh changed since the last call (see
    /// [`MeshCache::take_dirty_chunks`]).
    pub fn take_dirty_chunks(&mut self) -> Vec<super::mesh::ChunkKey> {
        self.cache.take_dirty_chunks()
    }

    /// The chunks whose colours only changed since the last call (see
    /// [`MeshCache::take_recolored_chunks`]).
    pub fn take_recolored_chunks(&mut self) -> Vec<super::mesh::ChunkKey> {
        self.cache.take_recolored_chunks()
    }

    /// The current mesh (as of the last [`update_mesh`](Self::update_mesh)).
    pub fn mesh(&self) -> TriMesh {
        self.cache.assemble()
    }

    /// The mesh cache (version, triangle count).
    pub fn mesh_cache(&self) -> &MeshCache {
        &self.cache
    }

    /// The TSDF.
    pub fn grid(&self) -> &VoxelBlockGrid {
        &self.grid
    }

    /// Range frames and point batches integrated so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Camera images integrated so far.
    pub fn images(&self) -> u64 {
        self.images
    }

    /// Sets a block of the model from a checkpoint ([`super::checkpoint::load`]).
    pub(crate) fn restore_block(
        &mut self,
        key: super::grid::BlockKey,
        voxels: Box<[super::grid::Voxel; super::grid::BLOCK_VOXELS]>,
        color: Option<Box<[super::grid::VoxelColor; super::grid::BLOCK_VOXELS]>>,
    ) {
        self.grid.restore_block(key, voxels, color);
    }

    /// Sets the counters from a checkpoint.
    pub(crate) fn restore_counts(&mut self, frames: u64, images: u64) {
        self.frames = frames;
        self.images = images;
    }

    /// The `comment` lines syncscan writes into its PLY files.
    pub fn ply_comments(&self) -> Vec<String> {
        vec![
            format!("syncscan voxel_size {}", self.grid.voxel_size()),
            format!("syncscan frames {}", self.frames),
        ]
    }
}
