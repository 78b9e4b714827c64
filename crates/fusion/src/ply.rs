//! Point clouds as PLY, on [`syncscan_core::ply`]: [`write_points`] writes binary
//! little-endian `x y z` floats (what every viewer reads: MeshLab, CloudCompare, Open3D);
//! [`read_points`] reads the vertex positions of any PLY file that reader handles (ASCII or
//! binary of either endianness, any scalar types, other properties skipped, a mesh's faces not
//! read).
//! Malformed input is a [`PlyError`] naming the header line or the element record.

use std::io::{self, Read, Write};

use syncscan_core::ply::{self, Encoding, PlyMesh};

/// Why bytes are not a PLY point cloud.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlyError {
    /// Reading failed.
    #[error("reading PLY: {0}")]
    Io(#[from] io::Error),
    /// The bytes are not a PLY file the reader handles.
    #[error(transparent)]
    Format(#[from] ply::PlyError),
}

/// Writes `points` as a binary little-endian PLY with one `vertex` element of float `x y z`.
pub fn write_points<W: Write>(mut out: W, points: &[[f32; 3]]) -> io::Result<()> {
    let cloud = PlyMesh {
        positions: points,
        colors: None,
        triangles: None,
        comments: &["written by syncscan-fusion".to_string()],
    };
    out.write_all(&ply::encode(&cloud, Encoding::BinaryLittleEndian))?;
    out.flush()
}

/// Reads the `x y z` of every vertex of a PLY file (see [`ply::parse_points`]).
pub fn read_points<R: Read>(mut input: R) -> Result<Vec<[f32; 3]>, PlyError> {
    let mut bytes = Vec::new();
    input.read_to_end(&mut bytes)?;
    Ok(ply::parse_points(&bytes)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let pts = vec![[1.0, -2.0, 3.5], [0.0, 0.25, -1e6], [f32::MIN_POSITIVE, 7.0, 8.0]];
        let mut buf = Vec::new();
        write_points(&mut buf, &pts).unwrap();
        assert_eq!(read_points(&buf[..]).unwrap(), pts);
        let mut empty = Vec::new();
        write_points(&mut empty, &[]).unwrap();
        assert!(read_points(&empty[..]).unwrap().is_empty());
    }

    #[test]
    fn foreign_layouts_and_errors() {
        // Another tool's layout: double time before x, uchar colour after z, a face element.
        let mut buf = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double t\n\
property float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 0\n\
property list uchar int vertex_indices\nend_header\n"
            .to_vec();
        buf.extend_from_slice(&9.0f64.to_le_bytes());
        for v in [1.0f32, 2.0, 3.0] {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        buf.push(255);
        assert_eq!(read_points(&buf[..]).unwrap(), vec![[1.0, 2.0, 3.0]]);

        let cases: [(&[u8], &str); 5] = [
            (b"plx\n", "line 1"),
            (b"ply\nformat ascii 9.0\nend_header\n", "line 2"),
            (
                b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nend_header\n",
                "lacks x, y or z",
            ),
            (b"ply\nformat binary_little_endian 1.0\n", "no end_header"),
            (
                b"ply\nformat binary_little_endian 1.0\nelement vertex lots\nend_header\n",
                "bad element count",
            ),
        ];
        for (bytes, want) in cases {
            let e = read_points(bytes).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should mention {want:?}");
        }
        let mut short = Vec::new();
        write_points(&mut short, &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]).unwrap();
        short.truncate(short.len() - 4);
        let e = read_points(&short[..]).unwrap_err();
        assert!(
            matches!(&e, PlyError::Format(ply::PlyError::Body { element, .. }) if element == "vertex"),
            "{e}"
        );
        // An ASCII cloud reads too.
        let ascii = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0.5 -1 2\n";
        assert_eq!(read_points(&ascii[..]).unwrap(), vec![[0.5, -1.0, 2.0]]);
    }
}
