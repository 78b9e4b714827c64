//! A PLY reader (ASCII, `binary_little_endian`, `binary_big_endian`, version 1.0): the `x y z`
//! properties of the `vertex` element and the `vertex_indices` (or `vertex_index`) list of the
//! `face` element; every other element and property is parsed and skipped.

use crate::error::MeshLoadError;
use crate::math::Vec3;
use crate::mesh::TriangleMesh;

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
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

fn err(location: impl Into<String>, detail: impl Into<String>) -> MeshLoadError {
    MeshLoadError::Ply {
        location: location.into(),
        detail: detail.into(),
    }
}

/// Parses PLY bytes into a mesh.
pub fn parse(bytes: &[u8]) -> Result<TriangleMesh, MeshLoadError> {
    let (format, elements, body) = header(bytes)?;
    let mut src = Source { format, body, pos: 0 };
    let mut vertices: Vec<Vec3> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for el in &elements {
        // Every record has at least one byte per scalar (binary) or two per token (ASCII):
        // a count beyond that cannot be satisfied by the remaining data.
        let min_record: usize = el
            .props
            .iter()
            .map(|p| match (p, format) {
                (Property::Scalar(_, t), Format::Little | Format::Big) => t.size(),
                (Property::List(_, c, _), Format::Little | Format::Big) => c.size(),
                _ => 2,
            })
            .sum::<usize>()
            .max(1);
        let remaining = body.len().saturating_sub(src.pos);
        if el.count > remaining / min_record + 1 {
            return Err(err(
                format!("element {:?}", el.name),
                format!(
                    "header declares {} records, the file has room for at most {}",
                    el.count,
                    remaining / min_record
                ),
            ));
        }
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let xyz: Vec<Option<usize>> = ["x", "y", "z"]
            .iter()
            .map(|n| {
                el.props
                    .iter()
                    .position(|p| matches!(p, Property::Scalar(name, _) if name == n))
            })
            .collect();
        if is_vertex && xyz.iter().any(|c| c.is_none()) {
            return Err(err("header", "vertex element lacks x, y or z"));
        }
        if is_vertex {
            vertices.reserve(el.count);
        }
        let mut values = vec![0f64; el.props.len()];
        let mut list: Vec<u64> = Vec::new();
        for rec in 0..el.count {
            let loc = || format!("element {:?} record {rec}", el.name);
            let mut face: Option<Vec<u64>> = None;
            for (pi, p) in el.props.iter().enumerate() {
                match p {
                    Property::Scalar(_, t) => values[pi] = src.scalar(*t).map_err(|d| err(loc(), d))?,
                    Property::List(name, ct, it) => {
                        let n = src.scalar(*ct).map_err(|d| err(loc(), d))?;
                        if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                            return Err(err(loc(), format!("bad list length {n}")));
                        }
                        list.clear();
                        for _ in 0..n as usize {
                            let v = src.scalar(*it).map_err(|d| err(loc(), d))?;
                            if v < 0.0 || v.fract() != 0.0 {
                                return Err(err(loc(), format!("bad vertex index {v}")));
                            }
                            list.push(v as u64);
                        }
                        if is_face && (name == "vertex_indices" || name == "vertex_index") {
                            face = Some(list.clone());
                        }
                    }
                }
            }
            if is_vertex {
                let c = |k: usize| values[xyz[k].unwrap_or(0)] as f32;
                vertices.push(Vec3::new(c(0), c(1), c(2)));
            }
            if let Some(f) = face {
                if f.len() < 3 {
                    return Err(err(loc(), format!("face has {} vertices, needs 3", f.len())));
                }
                for &i in &f {
                    if i > u32::MAX as u64 {
                        return Err(err(loc(), format!("vertex index {i} too large")));
                    }
                }
                for w in 1..f.len() - 1 {
                    triangles.push([f[0] as u32, f[w] as u32, f[w + 1] as u32]);
                }
            }
        }
    }
    Ok(TriangleMesh::new(vertices, triangles)?)
}

fn header(bytes: &[u8]) -> Result<(Format, Vec<Element>, &[u8]), MeshLoadError> {
    let end = find(bytes, b"end_header").ok_or_else(|| err("header", "no end_header line (not a PLY file?)"))?;
    let mut body_start = end + b"end_header".len();
    if bytes.get(body_start) == Some(&b'\r') {
        body_start += 1;
    }
    if bytes.get(body_start) == Some(&b'\n') {
        body_start += 1;
    }
    let text = std::str::from_utf8(&bytes[..end]).map_err(|_| err("header", "header is not ASCII text"))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.trim() == "ply" => {}
        _ => return Err(err("header line 1", "file does not start with \"ply\"")),
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (k, line) in lines {
        let loc = format!("header line {}", k + 1);
        let toks: Vec<&str> = line.split_whitespace().collect();
        match toks.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                format = Some(match (toks.get(1).copied(), toks.get(2).copied()) {
                    (Some("ascii"), Some("1.0")) => Format::Ascii,
                    (Some("binary_little_endian"), Some("1.0")) => Format::Little,
                    (Some("binary_big_endian"), Some("1.0")) => Format::Big,
                    _ => return Err(err(loc, format!("unsupported format line {line:?}"))),
                })
            }
            Some("element") => {
                let (Some(name), Some(count)) = (toks.get(1), toks.get(2)) else {
                    return Err(err(loc, "element needs a name and a count"));
                };
                let count = count
                    .parse::<usize>()
                    .map_err(|_| err(loc.clone(), format!("bad element count {count:?}")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| err(loc.clone(), "property before any element"))?;
                let ty = |s: Option<&&str>| {
                    s.and_then(|s| Scalar::parse(s))
                        .ok_or_else(|| err(loc.clone(), format!("bad property type in {line:?}")))
                };
                if toks.get(1) == Some(&"list") {
                    let c = ty(toks.get(2))?;
                    let i = ty(toks.get(3))?;
                    let name = toks.get(4).ok_or_else(|| err(loc.clone(), "list without a name"))?;
                    if matches!(c, Scalar::F32 | Scalar::F64) {
                        return Err(err(loc, "list length type must be an integer"));
                    }
                    el.props.push(Property::List(name.to_string(), c, i));
                } else {
                    let t = ty(toks.get(1))?;
                    let name = toks.get(2).ok_or_else(|| err(loc.clone(), "property without a name"))?;
                    el.props.push(Property::Scalar(name.to_string(), t));
                }
            }
            Some(other) => return Err(err(loc, format!("unknown header keyword {other:?}"))),
        }
    }
    let format = format.ok_or_else(|| err("header", "no format line"))?;
    Ok((format, elements, &bytes[body_start.min(bytes.len())..]))
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

struct Source<'a> {
    format: Format,
    body: &'a [u8],
    pos: usize,
}

impl Source<'_> {
    fn scalar(&mut self, t: Scalar) -> Result<f64, String> {
        match self.format {
            Format::Ascii => {
                while self.pos < self.body.len() && self.body[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                let start = self.pos;
                while self.pos < self.body.len() && !self.body[self.pos].is_ascii_whitespace() {
                    self.pos += 1;
                }
                if start == self.pos {
                    return Err("unexpected end of data".into());
                }
                let tok =
                    std::str::from_utf8(&self.body[start..self.pos]).map_err(|_| "non-ASCII number".to_string())?;
                let v: f64 = tok.parse().map_err(|_| format!("bad number {tok:?}"))?;
                Ok(v)
            }
            Format::Little | Format::Big => {
                let n = t.size();
                let b = self
                    .body
                    .get(self.pos..self.pos + n)
                    .ok_or_else(|| format!("unexpected end of data at byte {}", self.pos))?;
                self.pos += n;
                let mut a = [0u8; 8];
                a[..n].copy_from_slice(b);
                if self.format == Format::Big {
                    a[..n].reverse();
                }
                Ok(match t {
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
    }
}

/// Writes a mesh as binary little-endian PLY (for tests, examples and exporting built-in
/// meshes).
pub fn write_binary(mesh: &TriangleMesh) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment syncscan-scene\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices().len(),
        mesh.triangles().len()
    )
    .into_bytes();
    for v in mesh.vertices() {
        for c in v.iter() {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    for t in mesh.triangles() {
        out.push(3);
        for i in t {
            out.extend_from_slice(&(*i as i32).to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASCII: &str = "ply\nformat ascii 1.0\ncomment square\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nelement edge 1\nproperty int a\nproperty int b\nend_header\n0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0 0\n4 0 1 2 3\n0 1\n";

    #[test]
    fn reads_ascii_with_extra_elements_and_properties() {
        let m = parse(ASCII.as_bytes()).unwrap();
        assert_eq!(m.triangles(), &[[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn binary_round_trips_in_both_endiannesses() {
        let mesh = TriangleMesh::icosphere(1.0, 2);
        let le = write_binary(&mesh);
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
        let bad_index = ASCII.replace("4 0 1 2 3", "4 0 1 2 9");
        assert!(matches!(parse(bad_index.as_bytes()), Err(MeshLoadError::Mesh(_))));
        let neg = ASCII.replace("4 0 1 2 3", "4 0 1 2 -3");
        assert!(parse(neg.as_bytes()).is_err());
        assert!(parse(b"solid stl\n").is_err());
        let fmt = ASCII.replace("ascii 1.0", "ascii 2.0");
        assert!(parse(fmt.as_bytes()).is_err());
    }
}
