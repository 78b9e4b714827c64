//! PLY files of [`TriMesh`]es, on [`syncscan_core::ply`]: [`write_binary`] writes
//! `binary_little_endian` PLY 1.0 with float positions, uchar colours and `uchar`-counted `int`
//! faces (what Open3D, MeshLab and Blender read); [`read`] / [`parse`] read ASCII or binary PLY
//! (either endianness, any scalar types) with or without faces, so that an evaluator can take
//! meshes from any tool and a point cloud can serve as a coverage set.
//!
//! Header `comment` lines are kept ([`PlyData::comments`]); syncscan writes
//! `comment syncscan voxel_size <metres>` so that the evaluator knows the voxel size.
//! Malformed input is a [`PlyError`] naming the header line or the element, never a panic; the
//! element counts of the header are checked against the bytes present before allocating.

use std::io::Write;
use std::path::Path;

use syncscan_core::ply::{self as core_ply, Encoding, PlyMesh};

use super::error::PlyError;
use super::mesh::TriMesh;

/// What a PLY file held: vertex positions, colours if present, faces (fans triangulated) and the
/// header comments.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlyData {
    /// The mesh (empty `triangles` for a point cloud; grey `colors` if the file had none).
    pub mesh: TriMesh,
    /// Whether the vertices had `red green blue` properties.
    pub has_colors: bool,
    /// The header's `comment` lines, without the keyword.
    pub comments: Vec<String>,
}

impl PlyData {
    /// The voxel size from a `comment syncscan voxel_size X` line, if any.
    pub fn voxel_size(&self) -> Option<f32> {
        self.comments.iter().find_map(|c| {
            let rest = c.strip_prefix("syncscan voxel_size ")?;
            rest.trim().parse::<f32>().ok().filter(|v| v.is_finite() && *v > 0.0)
        })
    }
}

/// Encodes `mesh` as binary little-endian PLY, with the given header comments.
pub fn to_binary(mesh: &TriMesh, comments: &[String]) -> Vec<u8> {
    let ply = PlyMesh {
        positions: &mesh.positions,
        colors: Some(&mesh.colors),
        triangles: Some(&mesh.triangles),
        comments,
    };
    core_ply::encode(&ply, Encoding::BinaryLittleEndian)
}

/// Writes `mesh` to `path` as binary PLY (see [`to_binary`]).
pub fn write_binary(path: impl AsRef<Path>, mesh: &TriMesh, comments: &[String]) -> Result<(), PlyError> {
    let path = path.as_ref();
    let io = |source| PlyError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    f.write_all(&to_binary(mesh, comments)).map_err(io)?;
    f.flush().map_err(io)
}

/// Reads a PLY file (see [`parse`]).
pub fn read(path: impl AsRef<Path>) -> Result<PlyData, PlyError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| PlyError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes)
}

/// Parses PLY bytes.
pub fn parse(bytes: &[u8]) -> Result<PlyData, PlyError> {
    let d = core_ply::parse(bytes)?;
    let has_colors = d.colors.is_some();
    let colors = d.colors.unwrap_or_else(|| vec![[160, 160, 160]; d.positions.len()]);
    Ok(PlyData {
        mesh: TriMesh {
            positions: d.positions,
            colors,
            triangles: d.triangles,
        },
        has_colors,
        comments: d.comments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_core::ply::PlyError::{Body, Header};

    fn square() -> TriMesh {
        TriMesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.5]],
            colors: vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [1, 2, 3]],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    #[test]
    fn binary_round_trip_keeps_colours_and_comment() {
        let m = square();
        let bytes = to_binary(&m, &["syncscan voxel_size 0.005".to_string()]);
        let back = parse(&bytes).unwrap();
        assert_eq!(back.mesh, m);
        assert!(back.has_colors);
        assert_eq!(back.voxel_size(), Some(0.005));
    }

    #[test]
    fn ascii_quads_and_big_endian() {
        let ascii = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let d = parse(ascii).unwrap();
        assert_eq!(d.mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert!(!d.has_colors);
        let mut big = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        for v in [1.5f32, -2.0, 3.25] {
            big.extend_from_slice(&v.to_be_bytes());
        }
        assert_eq!(parse(&big).unwrap().mesh.positions, vec![[1.5, -2.0, 3.25]]);
    }

    #[test]
    fn corrupt_files_are_errors_not_panics() {
        let good = to_binary(&square(), &[]);
        assert!(matches!(parse(b"not a ply"), Err(PlyError::Format(Header { .. }))));
        assert!(matches!(
            parse(&good[..good.len() - 5]),
            Err(PlyError::Format(Body { .. }))
        ));
        // Every truncation and a few corruptions: errors or meshes, never panics.
        for cut in 0..good.len() {
            let _ = parse(&good[..cut]);
        }
        let mut bad = good.clone();
        let n = bad.len();
        bad[n - 4..].copy_from_slice(&100i32.to_le_bytes());
        assert!(matches!(parse(&bad), Err(PlyError::Format(Body { .. }))));
        let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        assert!(matches!(parse(huge), Err(PlyError::Format(Body { .. }))));
        let nan = {
            let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
            for v in [f32::NAN, 0.0, 0.0] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b
        };
        assert!(parse(&nan).is_err());
        assert!(matches!(read("/nonexistent/x.ply"), Err(PlyError::Io { .. })));
    }
}
