//! Typed errors of the surface reconstruction: configuration (checked once, when a grid or
//! reconstructor is built), integration, PLY files and evaluation.

use std::path::PathBuf;

/// A configuration value that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A parameter that must be positive and finite is not.
    #[error("{name} must be positive and finite, got {value}")]
    NotPositive {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The depth range is empty or negative.
    #[error("depth range [{min}, {max}] is empty or negative")]
    DepthRange {
        /// Near limit.
        min: f64,
        /// Far limit.
        max: f64,
    },
}

/// Why a frame or image could not be integrated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SurfaceError {
    /// The range model does not fit the image.
    #[error("range model: {0}")]
    Mapping(#[from] syncscan_core::MappingError),
    /// The camera image does not match its model, or has an unusable layout.
    #[error("camera image: {0}")]
    Image(String),
}

/// Why a PLY file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlyError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not a PLY file the reader handles (the header line or element record is
    /// named).
    #[error(transparent)]
    Format(#[from] syncscan_core::ply::PlyError),
}

/// Why an evaluation could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The mesh has no triangle with area.
    #[error("the mesh has no triangles to evaluate")]
    EmptyMesh,
    /// The ground truth has no surface in the evaluated region.
    #[error("the ground truth has no surface samples in the evaluated region")]
    NoTruth,
    /// A parameter is unusable.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// The scene cannot be sampled.
    #[error("scene: {0}")]
    Scene(#[from] syncscan_scene::SceneError),
    /// The mesh cannot be used for distance queries.
    #[error("mesh: {0}")]
    Mesh(#[from] syncscan_scene::MeshError),
}

/// Why a frame-set file (`frames.txt`) could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FramesError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A line is malformed.
    #[error("{path} line {line}: {detail}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        detail: String,
    },
}
