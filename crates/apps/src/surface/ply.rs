//! PLY files: [`write_binary`] writes a [`TriMesh`] as `binary_little_endian` PLY 1.0 with
//! float positions, uchar colours and `uchar`-counted `int` faces (what Open3D, MeshLab and
//! Blender read); [`read`] / [`parse`] read ASCII or binary PLY (either endianness, any scalar
//! types) with or without faces, so that an evaluator can take meshes from any tool and a point
//! cloud can serve as a coverage set.
//!
//! Header `comment` lines are kept ([`PlyData::comments`]); syncscan writes
//! `comment syncscan voxel_size <metres>` so that the evaluator knows the voxel size.
//! Malformed input is a [`PlyError`] naming the header line or the element, never a panic; the
//! element counts of the header are checked against the bytes present before allocating.

use std::io::Write;
use std::path::Path;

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
    let mut out = Vec::with_capacity(200 + mesh.positions.len() * 15 + mesh.triangles.len() * 13);
    out.extend_from_slice(b"ply\nformat binary_little_endian 1.0\n");
    for c in comments {
        // A comment is one header line.
        let c = c.replace(['\n', '\r'], " ");
        out.extend_from_slice(format!("comment {c}\n").as_bytes());
    }
    let colored = mesh.colors.len() == mesh.positions.len();
    out.extend_from_slice(
        format!(
            "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
            mesh.positions.len()
        )
        .as_bytes(),
    );
    if colored {
        out.extend_from_slice(b"property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    out.extend_from_slice(
        format!(
            "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            mesh.triangles.len()
        )
        .as_bytes(),
    );
    for (k, p) in mesh.positions.iter().enumerate() {
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
        if colored {
            out.extend_from_slice(&mesh.colors[k]);
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for i in t {
            out.extend_from_slice(&(*i as i32).to_le_bytes());
        }
    }
    out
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

#[derive(Copy, Clone, Debug, PartialEq)]
enum Format {
    Ascii,
    Little,
    Big,
}

#[derive(Copy, Clone, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum Prop {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

/// Parses PLY bytes.
pub fn parse(bytes: &[u8]) -> Result<PlyData, PlyError> {
    let hdr = |line: usize, detail: &str| PlyError::Header {
        line,
        detail: detail.to_string(),
    };
    let end = find(bytes, b"end_header").ok_or_else(|| hdr(1, "no end_header line"))?;
    let mut body_start = end + b"end_header".len();
    if bytes.get(body_start) == Some(&b'\r') {
        body_start += 1;
    }
    if bytes.get(body_start) == Some(&b'\n') {
        body_start += 1;
    }
    let head = std::str::from_utf8(&bytes[..end]).map_err(|_| hdr(1, "header is not UTF-8"))?;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut comments = Vec::new();
    for (n, line) in head.lines().enumerate() {
        let ln = n + 1;
        let mut w = line.split_whitespace();
        match w.next() {
            None => {}
            Some("ply") if ln == 1 => {}
            Some(_) if ln == 1 => return Err(hdr(1, "file does not start with 'ply'")),
            Some("format") => {
                format = Some(match (w.next(), w.next()) {
                    (Some("ascii"), Some("1.0")) => Format::Ascii,
                    (Some("binary_little_endian"), Some("1.0")) => Format::Little,
                    (Some("binary_big_endian"), Some("1.0")) => Format::Big,
                    _ => return Err(hdr(ln, "unsupported format line")),
                })
            }
            Some("comment") | Some("obj_info") => {
                let rest = line.trim_start().split_once(char::is_whitespace).map_or("", |x| x.1);
                comments.push(rest.trim().to_string());
            }
            Some("element") => {
                let name = w.next().ok_or_else(|| hdr(ln, "element without a name"))?;
                let count = w
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| hdr(ln, "element count is not a number"))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| hdr(ln, "property before any element"))?;
                let t = w.next().ok_or_else(|| hdr(ln, "property without a type"))?;
                if t == "list" {
                    let c = w.next().and_then(Scalar::parse);
                    let v = w.next().and_then(Scalar::parse);
                    let name = w.next();
                    match (c, v, name) {
                        (Some(c), Some(v), Some(name)) => el.props.push(Prop::List(name.to_string(), c, v)),
                        _ => return Err(hdr(ln, "malformed list property")),
                    }
                } else {
                    let s = Scalar::parse(t).ok_or_else(|| hdr(ln, &format!("unknown type {t:?}")))?;
                    let name = w.next().ok_or_else(|| hdr(ln, "property without a name"))?;
                    el.props.push(Prop::Scalar(name.to_string(), s));
                }
            }
            Some(other) => return Err(hdr(ln, &format!("unknown keyword {other:?}"))),
        }
    }
    let format = format.ok_or_else(|| hdr(2, "no format line"))?;
    let mut src = Source {
        format,
        body: &bytes[body_start..],
        pos: 0,
        tokens: None,
    };
    if format == Format::Ascii {
        let text = std::str::from_utf8(src.body).map_err(|_| body_err("body", 0, "ASCII body is not UTF-8"))?;
        src.tokens = Some(
            text.split_ascii_whitespace()
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect(),
        );
    }
    let mut data = PlyData {
        comments,
        ..Default::default()
    };
    for el in &elements {
        let min_size: usize = el
            .props
            .iter()
            .map(|p| match p {
                Prop::Scalar(_, s) => s.size(),
                Prop::List(_, c, _) => c.size(),
            })
            .sum();
        let available = match &src.tokens {
            Some(t) => t.len(),
            None => src.body.len() - src.pos,
        };
        let per = if src.tokens.is_some() { el.props.len() } else { min_size };
        if el.count.checked_mul(per).is_none_or(|need| need > available) {
            return Err(body_err(
                &el.name,
                0,
                &format!("header says {} elements, the file is too short for them", el.count),
            ));
        }
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let find_prop = |name: &str| {
            el.props
                .iter()
                .position(|p| matches!(p, Prop::Scalar(n, _) if n == name))
        };
        let xyz = [find_prop("x"), find_prop("y"), find_prop("z")];
        let rgb = [find_prop("red"), find_prop("green"), find_prop("blue")];
        if is_vertex {
            if xyz.iter().any(|p| p.is_none()) {
                return Err(body_err("vertex", 0, "vertex element lacks x, y or z"));
            }
            data.has_colors = rgb.iter().all(|p| p.is_some());
            data.mesh.positions.reserve(el.count);
        }
        let mut values = vec![0f64; el.props.len()];
        let mut list = Vec::new();
        for index in 0..el.count {
            for (k, p) in el.props.iter().enumerate() {
                match p {
                    Prop::Scalar(_, s) => {
                        values[k] = src.scalar(*s).ok_or_else(|| body_err(&el.name, index, "truncated"))?
                    }
                    Prop::List(name, c, v) => {
                        let n = src.scalar(*c).ok_or_else(|| body_err(&el.name, index, "truncated"))?;
                        if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                            return Err(body_err(&el.name, index, &format!("bad list length {n}")));
                        }
                        let wanted = is_face && (name == "vertex_indices" || name == "vertex_index");
                        list.clear();
                        for _ in 0..n as usize {
                            let x = src.scalar(*v).ok_or_else(|| body_err(&el.name, index, "truncated"))?;
                            if wanted {
                                list.push(x);
                            }
                        }
                        if wanted {
                            if list.len() < 3 {
                                return Err(body_err("face", index, "face with fewer than 3 vertices"));
                            }
                            let nv = data.mesh.positions.len() as f64;
                            if list.iter().any(|&i| i < 0.0 || i >= nv || i.fract() != 0.0) {
                                return Err(body_err("face", index, "vertex index out of range"));
                            }
                            for k in 1..list.len() - 1 {
                                data.mesh
                                    .triangles
                                    .push([list[0] as u32, list[k] as u32, list[k + 1] as u32]);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                let p = xyz.map(|i| values[i.unwrap_or(0)] as f32);
                if !p.iter().all(|v| v.is_finite()) {
                    return Err(body_err("vertex", index, "non-finite coordinate"));
                }
                data.mesh.positions.push(p);
                data.mesh.colors.push(if data.has_colors {
                    rgb.map(|i| values[i.unwrap_or(0)].clamp(0.0, 255.0) as u8)
                } else {
                    [160, 160, 160]
                });
            }
        }
    }
    Ok(data)
}

fn body_err(element: &str, index: usize, detail: &str) -> PlyError {
    PlyError::Body {
        element: element.to_string(),
        index,
        detail: detail.to_string(),
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

struct Source<'a> {
    format: Format,
    body: &'a [u8],
    pos: usize,
    tokens: Option<Vec<&'a str>>,
}

impl Source<'_> {
    fn scalar(&mut self, s: Scalar) -> Option<f64> {
        if let Some(t) = &mut self.tokens {
            return t.pop()?.parse::<f64>().ok();
        }
        let n = s.size();
        let b = self.body.get(self.pos..self.pos + n)?;
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.format == Format::Big {
            a[..n].reverse();
        }
        Some(match s {
            Scalar::I8 => a[0] as i8 as f64,
            Scalar::U8 => a[0] as f64,
            Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(matches!(parse(b"not a ply"), Err(PlyError::Header { .. })));
        assert!(matches!(parse(&good[..good.len() - 5]), Err(PlyError::Body { .. })));
        // Every truncation and a few corruptions: errors or meshes, never panics.
        for cut in 0..good.len() {
            let _ = parse(&good[..cut]);
        }
        let mut bad = good.clone();
        let n = bad.len();
        bad[n - 4..].copy_from_slice(&100i32.to_le_bytes());
        assert!(matches!(parse(&bad), Err(PlyError::Body { .. })));
        let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        assert!(matches!(parse(huge), Err(PlyError::Body { .. })));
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
