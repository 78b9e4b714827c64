//! A small binary PLY writer and reader for point clouds (`x y z` as f32, little endian).
//!
//! The writer produces what every viewer reads (MeshLab, CloudCompare, Open3D). The reader
//! accepts binary little-endian files whose `vertex` element comes first and has scalar
//! properties including float `x`, `y`, `z`, which covers this writer and most point-cloud
//! tools; anything else is a [`PlyError`] naming the header line.

use std::io::{self, BufRead, Write};

/// Why bytes are not a PLY point cloud this reader handles.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlyError {
    /// Reading failed.
    #[error("reading PLY: {0}")]
    Io(#[from] io::Error),
    /// The header is malformed or uses something this reader does not handle.
    #[error("PLY header line {line}: {detail}")]
    Header {
        /// 1-based header line.
        line: usize,
        /// What is wrong.
        detail: String,
    },
    /// The body ends before the declared vertex count.
    #[error("PLY body ends after {read} of {declared} vertices")]
    Truncated {
        /// Vertices read.
        read: usize,
        /// Vertices declared.
        declared: usize,
    },
}

/// Writes `points` as a binary little-endian PLY with one `vertex` element of float `x y z`.
pub fn write_points<W: Write>(mut out: W, points: &[[f32; 3]]) -> io::Result<()> {
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment written by syncscan-fusion\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )?;
    let mut buf = Vec::with_capacity(points.len().min(1 << 16) * 12);
    for chunk in points.chunks(1 << 16) {
        buf.clear();
        for p in chunk {
            for v in p {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.write_all(&buf)?;
    }
    out.flush()
}

fn scalar_size(ty: &str) -> Option<usize> {
    Some(match ty {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

/// Reads the `x y z` of every vertex of a binary little-endian PLY.
pub fn read_points<R: BufRead>(mut input: R) -> Result<Vec<[f32; 3]>, PlyError> {
    let mut line_no = 0;
    let mut line = String::new();
    let mut next_line = |input: &mut R, line: &mut String| -> Result<usize, PlyError> {
        line.clear();
        line_no += 1;
        let n = input.read_line(line)?;
        if n == 0 {
            return Err(PlyError::Header {
                line: line_no,
                detail: "file ends inside the header".into(),
            });
        }
        Ok(line_no)
    };
    let bad = |line: usize, detail: &str| PlyError::Header {
        line,
        detail: detail.to_string(),
    };
    let n = next_line(&mut input, &mut line)?;
    if line.trim_end() != "ply" {
        return Err(bad(n, "not a PLY file (first line is not `ply`)"));
    }
    let mut vertices: Option<usize> = None;
    let mut in_vertex = false;
    let mut stride = 0usize;
    let mut offsets: [Option<usize>; 3] = [None; 3];
    let mut format_ok = false;
    loop {
        let n = next_line(&mut input, &mut line)?;
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["end_header"] => break,
            ["format", "binary_little_endian", "1.0"] => format_ok = true,
            ["format", other, ..] => {
                return Err(bad(
                    n,
                    &format!("format `{other}` is not supported (binary_little_endian only)"),
                ))
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["element", name, count] => {
                if vertices.is_some() {
                    // Elements after the vertices are not read.
                    in_vertex = false;
                    continue;
                }
                if *name != "vertex" {
                    return Err(bad(n, "the first element must be `vertex`"));
                }
                vertices = Some(count.parse().map_err(|_| bad(n, "vertex count is not a number"))?);
                in_vertex = true;
            }
            ["property", "list", ..] if in_vertex => {
                return Err(bad(n, "list properties in `vertex` are not supported"))
            }
            ["property", ty, name] if in_vertex => {
                let size = scalar_size(ty).ok_or_else(|| bad(n, &format!("unknown property type `{ty}`")))?;
                let axis = match *name {
                    "x" => Some(0),
                    "y" => Some(1),
                    "z" => Some(2),
                    _ => None,
                };
                if let Some(a) = axis {
                    if !matches!(*ty, "float" | "float32") {
                        return Err(bad(n, "x, y and z must be float"));
                    }
                    offsets[a] = Some(stride);
                }
                stride += size;
            }
            ["property", ..] => {}
            _ => return Err(bad(n, &format!("unexpected header line `{}`", line.trim_end()))),
        }
    }
    if !format_ok {
        return Err(bad(line_no, "no `format binary_little_endian 1.0` line"));
    }
    let declared = vertices.ok_or_else(|| bad(line_no, "no vertex element"))?;
    let [Some(ox), Some(oy), Some(oz)] = offsets else {
        return Err(bad(line_no, "vertex has no float x, y and z"));
    };
    let mut points = Vec::with_capacity(declared.min(1 << 24));
    let mut rec = vec![0u8; stride];
    let f = |rec: &[u8], o: usize| f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]);
    for read in 0..declared {
        if let Err(e) = input.read_exact(&mut rec) {
            return Err(if e.kind() == io::ErrorKind::UnexpectedEof {
                PlyError::Truncated { read, declared }
            } else {
                PlyError::Io(e)
            });
        }
        points.push([f(&rec, ox), f(&rec, oy), f(&rec, oz)]);
    }
    Ok(points)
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
            (b"ply\nformat ascii 1.0\n", "line 2"),
            (
                b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nend_header\n",
                "no float x",
            ),
            (b"ply\nformat binary_little_endian 1.0\n", "ends inside"),
            (
                b"ply\nformat binary_little_endian 1.0\nelement vertex lots\n",
                "not a number",
            ),
        ];
        for (bytes, want) in cases {
            let e = read_points(bytes).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should mention {want:?}");
        }
        let mut short = Vec::new();
        write_points(&mut short, &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]).unwrap();
        short.truncate(short.len() - 4);
        assert!(matches!(
            read_points(&short[..]),
            Err(PlyError::Truncated { read: 1, declared: 2 })
        ));
    }
}
