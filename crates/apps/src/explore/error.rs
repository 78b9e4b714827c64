//! Errors of the exploration module: configuration is checked once, at construction.

use syncscan_core::MappingError;

/// Why an occupancy map, a planner or an exploration run cannot be set up or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExploreError {
    /// The grid geometry is unusable (zero size, non-finite origin, resolution not positive).
    #[error("invalid grid: {0}")]
    InvalidGrid(&'static str),
    /// The grid would have more voxels than [`MAX_VOXELS`](crate::explore::MAX_VOXELS).
    #[error("grid of {dims:?} voxels is too large (at most {max} voxels)")]
    GridTooLarge {
        /// The requested dimensions.
        dims: [u32; 3],
        /// The largest voxel count accepted.
        max: usize,
    },
    /// A log-odds parameter is unusable (hit not positive, miss not negative, clamps out of
    /// order, or outside what the fixed-point storage can hold).
    #[error("invalid occupancy parameters: {0}")]
    InvalidParams(&'static str),
    /// The sensor origin of a frame is NaN or infinite.
    #[error("sensor origin {origin:?} is not finite")]
    NonFiniteOrigin {
        /// The origin given.
        origin: [f64; 3],
    },
    /// A range image could not be mapped with its model.
    #[error("range image cannot be mapped: {0}")]
    Mapping(#[from] MappingError),
    /// A planner or sensor option is unusable.
    #[error("invalid option: {0}")]
    InvalidOption(&'static str),
    /// The scanner (simulated or reading a Multi-Buffer) failed to deliver a frame.
    #[error("scanner failed: {0}")]
    Scanner(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// Two maps that should share one grid do not.
    #[error("grids differ: {0}")]
    GridMismatch(&'static str),
}
