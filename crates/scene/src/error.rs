//! Typed errors of the scene crate: loading meshes and building scenes.

use std::path::PathBuf;

/// Why a mesh file could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshLoadError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file extension names no supported format.
    #[error("{path}: unsupported mesh format (expected .ply or .obj)")]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
    },
    /// The PLY data is malformed.
    #[error("PLY: {detail} (at {location})")]
    Ply {
        /// Where: a header line, an element index or a byte offset.
        location: String,
        /// What is wrong.
        detail: String,
    },
    /// The OBJ data is malformed.
    #[error("OBJ line {line}: {detail}")]
    Obj {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        detail: String,
    },
    /// The mesh is structurally unusable.
    #[error("invalid mesh: {0}")]
    Mesh(#[from] MeshError),
}

/// Why vertices and triangles do not form a usable mesh.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    /// No triangles.
    #[error("mesh has no triangles")]
    Empty,
    /// A triangle names a vertex that does not exist.
    #[error("triangle {triangle} refers to vertex {index}, the mesh has {vertices} vertices")]
    IndexOutOfRange {
        /// Triangle number.
        triangle: usize,
        /// The bad index.
        index: u64,
        /// Number of vertices.
        vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// Vertex number.
        vertex: usize,
    },
    /// More vertices or triangles than a `u32` index can address.
    #[error("mesh too large: {0} elements")]
    TooLarge(usize),
}

/// Why a scene (or one of its objects) cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// A shape parameter is out of range (non-positive radius, non-finite size, ...).
    #[error("object {object:?}: {detail}")]
    BadShape {
        /// The object's name.
        object: String,
        /// What is wrong.
        detail: &'static str,
    },
    /// A material parameter is out of range.
    #[error("object {object:?}: albedo {albedo} is outside [0, 1]")]
    BadMaterial {
        /// The object's name.
        object: String,
        /// The albedo given.
        albedo: f32,
    },
    /// Two objects share a name.
    #[error("two objects are named {0:?}")]
    DuplicateName(String),
    /// No built-in scene has this name.
    #[error("no built-in scene named {name:?} (known: {known})")]
    UnknownBuiltin {
        /// The name asked for.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// The scene has no surface to sample.
    #[error("scene has no surface area to sample")]
    NoSurface,
}
