//! [`Model`]: the vertices and triangles of a PLY file, for the 3D preview.
//!
//! Reads PLY through [`syncscan_core::ply`] (ASCII or binary of either endianness) with a
//! `vertex` element (`x`, `y`, `z` of any scalar type, other properties skipped) and an
//! optional `face` element (a list of vertex indices; polygons are fanned into triangles).
//! Faces pointing past the vertex list (or with fewer than three vertices) are dropped, not
//! fatal.

use std::path::Path;

use syncscan_core::ply::{self, BadFaces};

use crate::ReportError;

/// Points and triangles of a model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Model {
    /// Vertex positions (metres).
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as indices into `vertices` (empty for a point cloud).
    pub triangles: Vec<[u32; 3]>,
}

impl Model {
    /// Reads a PLY file.
    pub fn from_ply_file(path: impl AsRef<Path>) -> Result<Model, ReportError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| ReportError::Io {
            path: path.to_owned(),
            source,
        })?;
        Model::from_ply(&bytes)
    }

    /// Parses PLY bytes.
    pub fn from_ply(bytes: &[u8]) -> Result<Model, ReportError> {
        let d = ply::parse_with(bytes, BadFaces::Drop).map_err(|e| ReportError::BadPly(e.to_string()))?;
        Ok(Model {
            vertices: d.positions,
            triangles: d.triangles,
        })
    }

    /// Keeps at most `max_vertices` vertices and `max_triangles` triangles, evenly spread.
    pub fn decimate(&self, max_vertices: usize, max_triangles: usize) -> Model {
        if !self.triangles.is_empty() {
            let step = self.triangles.len().div_ceil(max_triangles.max(1));
            let tris: Vec<[u32; 3]> = self.triangles.iter().step_by(step.max(1)).copied().collect();
            let mut remap = vec![u32::MAX; self.vertices.len()];
            let mut vertices = Vec::new();
            let triangles = tris
                .iter()
                .map(|t| {
                    t.map(|i| {
                        if remap[i as usize] == u32::MAX {
                            remap[i as usize] = vertices.len() as u32;
                            vertices.push(self.vertices[i as usize]);
                        }
                        remap[i as usize]
                    })
                })
                .collect();
            return Model { vertices, triangles };
        }
        let step = self.vertices.len().div_ceil(max_vertices.max(1)).max(1);
        Model {
            vertices: self.vertices.iter().step_by(step).copied().collect(),
            triangles: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_square_is_two_triangles() {
        let ply = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let m = Model::from_ply(ply).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.vertices[2], [1.0, 1.0, 0.0]);
    }

    #[test]
    fn binary_points_with_extra_properties() {
        let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nend_header\n".to_vec();
        for (p, c) in [([1.0f32, 2.0, 3.0], 7u8), ([4.0, 5.0, 6.0], 9)] {
            for v in p {
                ply.extend_from_slice(&v.to_le_bytes());
            }
            ply.push(c);
        }
        let m = Model::from_ply(&ply).unwrap();
        assert_eq!(m.vertices, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert!(m.triangles.is_empty());
    }

    #[test]
    fn faces_past_the_vertices_are_dropped() {
        let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n3 0 1 7\n3 0 1 2\n";
        let m = Model::from_ply(ply).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
    }

    #[test]
    fn truncated_binary_is_an_error() {
        let ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0";
        assert!(matches!(Model::from_ply(ply), Err(ReportError::BadPly(_))));
        assert!(matches!(Model::from_ply(b"not a ply"), Err(ReportError::BadPly(_))));
    }

    #[test]
    fn decimate_keeps_valid_indices() {
        let vertices: Vec<[f32; 3]> = (0..100).map(|i| [i as f32, 0.0, 0.0]).collect();
        let triangles: Vec<[u32; 3]> = (0..98).map(|i| [i, i + 1, i + 2]).collect();
        let m = Model { vertices, triangles }.decimate(1000, 10);
        assert!(m.triangles.len() <= 10 && !m.triangles.is_empty());
        assert!(m.triangles.iter().flatten().all(|&i| (i as usize) < m.vertices.len()));
    }
}
