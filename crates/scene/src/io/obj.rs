//! A Wavefront OBJ reader: `v` and `f` records (with `v/vt/vn` forms and negative, relative
//! indices); other records are skipped.

use crate::error::MeshLoadError;
use crate::math::Vec3;
use crate::mesh::TriangleMesh;

/// Parses OBJ text into a mesh.
pub fn parse(bytes: &[u8]) -> Result<TriangleMesh, MeshLoadError> {
    let text = std::str::from_utf8(bytes).map_err(|e| MeshLoadError::Obj {
        line: 1 + bytes[..e.valid_up_to()].iter().filter(|b| **b == b'\n').count(),
        detail: "not UTF-8 text".into(),
    })?;
    let mut vertices: Vec<Vec3> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line_no = k + 1;
        let err = |detail: String| MeshLoadError::Obj { line: line_no, detail };
        let line = line.split('#').next().unwrap_or("").trim();
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut c = [0f32; 3];
                for slot in &mut c {
                    let tok = it.next().ok_or_else(|| err("vertex needs three coordinates".into()))?;
                    *slot = tok.parse::<f32>().map_err(|_| err(format!("bad coordinate {tok:?}")))?;
                }
                vertices.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let mut idx = Vec::with_capacity(4);
                for tok in it {
                    let first = tok.split('/').next().unwrap_or("");
                    let i: i64 = first.parse().map_err(|_| err(format!("bad face index {tok:?}")))?;
                    let n = vertices.len() as i64;
                    let abs = if i > 0 { i - 1 } else { n + i };
                    if i == 0 || abs < 0 || abs >= n {
                        return Err(err(format!("face index {i} out of range ({n} vertices so far)")));
                    }
                    idx.push(abs as u32);
                }
                if idx.len() < 3 {
                    return Err(err(format!("face has {} vertices, needs 3", idx.len())));
                }
                for w in 1..idx.len() - 1 {
                    triangles.push([idx[0], idx[w], idx[w + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(TriangleMesh::new(vertices, triangles)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_quads_slashes_and_negative_indices() {
        let src = b"# a unit square as a quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 -1//1\n";
        let m = parse(src).unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3]]);
        assert!((m.area() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse(b"v 0 0 0\nv 1 0 0\nf 1 2 3\n").unwrap_err();
        assert!(matches!(e, MeshLoadError::Obj { line: 3, .. }), "{e}");
        let e = parse(b"v 0 0 zero\n").unwrap_err();
        assert!(matches!(e, MeshLoadError::Obj { line: 1, .. }), "{e}");
        let e = parse(b"v 0 0 0\n").unwrap_err();
        assert!(matches!(e, MeshLoadError::Mesh(_)), "{e}");
        assert!(parse(&[0xff, 0xfe]).is_err());
    }
}
