//! Mesh files: [`load_mesh`] reads PLY (ASCII and binary, either endianness) or Wavefront OBJ,
//! chosen by the file extension; [`ply::parse`] and [`obj::parse`] read from bytes.
//!
//! Both readers are small and strict: they read vertex positions and polygon faces
//! (triangulated as fans) and skip everything else (normals, colours, texture coordinates,
//! materials). Malformed input gives a [`MeshLoadError`] naming the line or element, never a
//! panic; element counts in a PLY header are checked against the data actually present before
//! anything is allocated.

pub mod obj;
pub mod ply;

use std::path::Path;

use crate::error::MeshLoadError;
use crate::mesh::TriangleMesh;

/// Loads a `.ply` or `.obj` mesh.
pub fn load_mesh(path: impl AsRef<Path>) -> Result<TriangleMesh, MeshLoadError> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let bytes = std::fs::read(path).map_err(|source| MeshLoadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    match ext.as_deref() {
        Some("ply") => ply::parse(&bytes),
        Some("obj") => obj::parse(&bytes),
        _ => Err(MeshLoadError::UnsupportedFormat {
            path: path.to_path_buf(),
        }),
    }
}
