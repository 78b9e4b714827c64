//! PLY meshes for the scene, on [`syncscan_core::ply`] (ASCII and binary of either endianness,
//! version 1.0): the `x y z` properties of the `vertex` element and the `vertex_indices` (or
//! `vertex_index`) lists of the `face` element; every other element and property is parsed and
//! skipped.

use syncscan_core::ply::{self as core_ply, Encoding, PlyError, PlyMesh};

use crate::error::MeshLoadError;
use crate::math::Vec3;
use crate::mesh::TriangleMesh;

impl From<PlyError> for MeshLoadError {
    fn from(e: PlyError) -> MeshLoadError {
        let (location, detail) = match e {
            PlyError::Header { line, detail } => (format!("header line {line}"), detail),
            PlyError::Body { element, index, detail } => (format!("element {element:?} record {index}"), detail),
            other => ("file".to_string(), other.to_string()),
        };
        MeshLoadError::Ply { location, detail }
    }
}

/// Parses PLY bytes into a mesh.
pub fn parse(bytes: &[u8]) -> Result<TriangleMesh, MeshLoadError> {
    let data = core_ply::parse(bytes)?;
    let vertices = data.positions.iter().map(|&p| Vec3::from(p)).collect();
    Ok(TriangleMesh::new(vertices, data.triangles)?)
}

/// Writes a mesh as binary little-endian PLY (for tests, examples and exporting built-in
/// meshes).
pub fn write_binary(mesh: &TriangleMesh) -> Vec<u8> {
    let positions: Vec<[f32; 3]> = mesh.vertices().iter().map(|v| [v.x, v.y, v.z]).collect();
    let mesh = PlyMesh {
        positions: &positions,
        colors: None,
        triangles: Some(mesh.triangles()),
        comments: &["syncscan-scene".to_string()],
    };
    core_ply::encode(&mesh, Encoding::BinaryLittleEndian)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASCII: &str = "ply\nformat ascii 1.0\ncomment square\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nelement edge 1\nproperty int a\nproperty int b\nend_header\n0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0 0\n4 0 1 2 3\n0 1\n";

    fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
        hay.windows(needle.len()).position(|w| w == needle)
    }

    #[test]
    fn reads_ascii_with_extra_elements_and_properties() {
        let m = parse(ASCII.as_bytes()).unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn binary_round_trips_in_both_endiannesses() {
        let mesh = TriangleMesh::icosphere(1.0, 2);
        let le = write_binary(&mesh);
        assert!(le.starts_with(b"ply\nformat binary_little_endian 1.0\ncomment syncscan-scene\nelement vertex "));
        assert_eq!(parse(&le).unwrap(), mesh);
        // Rewrite as big-endian by swapping every scalar of the body.
        let body_at = find(&le, b"end_header\n").unwrap() + 11;
        let mut be = String::from_utf8(le[..body_at].to_vec())
            .unwrap()
            .replace("binary_little_endian", "binary_big_endian")
            .into_bytes();
        let body = &le[body_at..];
        let nv = mesh.vertices().len() * 12;
        for c in body[..nv].chunks(4) {
            be.extend(c.iter().rev());
        }
        for rec in body[nv..].chunks(13) {
            be.push(rec[0]);
            for c in rec[1..].chunks(4) {
                be.extend(c.iter().rev());
            }
        }
        assert_eq!(parse(&be).unwrap(), mesh);
    }

    #[test]
    fn corrupt_files_give_errors_not_panics() {
        let mesh = TriangleMesh::icosphere(1.0, 1);
        let good = write_binary(&mesh);
        // Truncated at every length: an error each time, never a panic.
        for cut in (0..good.len()).step_by(7) {
            assert!(parse(&good[..cut]).is_err(), "cut at {cut}");
        }
        // A huge declared count is refused before allocating.
        let huge = ASCII.replace("element vertex 4", "element vertex 999999999999");
        let e = parse(huge.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("room for"), "{e}");
        // A face past the vertices is named.
        let bad_index = ASCII.replace("4 0 1 2 3", "4 0 1 2 9");
        let e = parse(bad_index.as_bytes()).unwrap_err();
        assert!(
            matches!(&e, MeshLoadError::Ply { location, .. } if location == "element \"face\" record 0"),
            "{e}"
        );
        let neg = ASCII.replace("4 0 1 2 3", "4 0 1 2 -3");
        assert!(parse(neg.as_bytes()).is_err());
        assert!(parse(b"solid stl\n").is_err());
        let fmt = ASCII.replace("ascii 1.0", "ascii 2.0");
        let e = parse(fmt.as_bytes()).unwrap_err();
        assert!(
            matches!(&e, MeshLoadError::Ply { location, .. } if location == "header line 2"),
            "{e}"
        );
    }
}
