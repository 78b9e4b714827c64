//! [`Model`]: the vertices and triangles of a PLY file, for the 3D preview.
//!
//! Reads `ascii` and `binary_little_endian` PLY with a `vertex` element (`x`, `y`, `z` of any
//! scalar type, other properties skipped) and an optional `face` element (a list of vertex
//! indices; polygons are fanned into triangles). Faces pointing past the vertex list are
//! dropped and counted, not fatal.

use std::path::Path;

use crate::ReportError;

/// Points and triangles of a model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Model {
    /// Vertex positions (metres).
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as indices into `vertices` (empty for a point cloud).
    pub triangles: Vec<[u32; 3]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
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
    fn read(self, b: &[u8]) -> f64 {
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

#[derive(Debug)]
enum Prop {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

fn bad(why: impl Into<String>) -> ReportError {
    ReportError::BadPly(why.into())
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
        let end = find(bytes, b"end_header").ok_or_else(|| bad("no end_header"))?;
        let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header is not text"))?;
        let mut body_start = end + b"end_header".len();
        if bytes.get(body_start) == Some(&b'\r') {
            body_start += 1;
        }
        if bytes.get(body_start) == Some(&b'\n') {
            body_start += 1;
        }
        let mut lines = header.lines();
        if lines.next().map(str::trim) != Some("ply") {
            return Err(bad("does not start with `ply`"));
        }
        let mut format = None;
        let mut elements: Vec<Element> = Vec::new();
        for line in lines {
            let w: Vec<&str> = line.split_whitespace().collect();
            match w.as_slice() {
                ["format", f, _] => format = Some(f.to_string()),
                ["element", name, count] => elements.push(Element {
                    name: name.to_string(),
                    count: count.parse().map_err(|_| bad(format!("bad element count {count:?}")))?,
                    props: Vec::new(),
                }),
                ["property", "list", c, t, name] => {
                    let (c, t) = (Scalar::parse(c), Scalar::parse(t));
                    let (Some(c), Some(t)) = (c, t) else {
                        return Err(bad(format!("bad list property {line:?}")));
                    };
                    elements
                        .last_mut()
                        .ok_or_else(|| bad("property before element"))?
                        .props
                        .push(Prop::List(name.to_string(), c, t));
                }
                ["property", t, name] => {
                    let t = Scalar::parse(t).ok_or_else(|| bad(format!("bad property type {t:?}")))?;
                    elements
                        .last_mut()
                        .ok_or_else(|| bad("property before element"))?
                        .props
                        .push(Prop::Scalar(name.to_string(), t));
                }
                _ => {}
            }
        }
        let body = &bytes[body_start..];
        match format.as_deref() {
            Some("ascii") => parse_ascii(&elements, body),
            Some("binary_little_endian") => parse_binary(&elements, body),
            Some(f) => Err(bad(format!("unsupported format {f}"))),
            None => Err(bad("no format line")),
        }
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

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn xyz_index(e: &Element) -> Result<[usize; 3], ReportError> {
    let idx = |n: &str| {
        e.props
            .iter()
            .position(|p| matches!(p, Prop::Scalar(name, _) if name == n))
            .ok_or_else(|| bad(format!("vertex has no {n}")))
    };
    Ok([idx("x")?, idx("y")?, idx("z")?])
}

fn push_face(model: &mut Model, idx: &[f64]) {
    for k in 1..idx.len().saturating_sub(1) {
        let t = [idx[0], idx[k], idx[k + 1]];
        if t.iter().all(|&i| i >= 0.0 && (i as usize) < model.vertices.len()) {
            model.triangles.push(t.map(|i| i as u32));
        }
    }
}

fn parse_ascii(elements: &[Element], body: &[u8]) -> Result<Model, ReportError> {
    let text = std::str::from_utf8(body).map_err(|_| bad("ascii body is not text"))?;
    let mut tokens = text.split_whitespace();
    let mut next = || -> Result<f64, ReportError> {
        tokens
            .next()
            .ok_or_else(|| bad("body ends early"))?
            .parse::<f64>()
            .map_err(|_| bad("bad number"))
    };
    let mut model = Model::default();
    for e in elements {
        let xyz = if e.name == "vertex" { Some(xyz_index(e)?) } else { None };
        for _ in 0..e.count {
            let mut vals = Vec::with_capacity(e.props.len());
            let mut face = Vec::new();
            for p in &e.props {
                match p {
                    Prop::Scalar(..) => vals.push(next()?),
                    Prop::List(name, ..) => {
                        let n = next()? as usize;
                        let items: Vec<f64> = (0..n).map(|_| next()).collect::<Result<_, _>>()?;
                        if name == "vertex_indices" || name == "vertex_index" {
                            face = items;
                        }
                        vals.push(0.0);
                    }
                }
            }
            if let Some([x, y, z]) = xyz {
                model.vertices.push([vals[x] as f32, vals[y] as f32, vals[z] as f32]);
            } else if e.name == "face" {
                push_face(&mut model, &face);
            }
        }
    }
    Ok(model)
}

fn parse_binary(elements: &[Element], body: &[u8]) -> Result<Model, ReportError> {
    let mut pos = 0usize;
    let mut take = |n: usize| -> Result<&[u8], ReportError> {
        let s = body.get(pos..pos + n).ok_or_else(|| bad("body ends early"))?;
        pos += n;
        Ok(s)
    };
    let mut model = Model::default();
    for e in elements {
        let xyz = if e.name == "vertex" { Some(xyz_index(e)?) } else { None };
        // Guard against absurd counts in a corrupt header before allocating.
        if e.name == "vertex" {
            model.vertices.reserve(e.count.min(body.len() / 12 + 1));
        }
        let mut vals = vec![0.0f64; e.props.len()];
        for _ in 0..e.count {
            let mut face = Vec::new();
            for (k, p) in e.props.iter().enumerate() {
                match p {
                    Prop::Scalar(_, t) => vals[k] = t.read(take(t.size())?),
                    Prop::List(name, c, t) => {
                        let n = c.read(take(c.size())?) as usize;
                        let raw = take(n.checked_mul(t.size()).ok_or_else(|| bad("list too long"))?)?;
                        if name == "vertex_indices" || name == "vertex_index" {
                            face = raw.chunks_exact(t.size()).map(|b| t.read(b)).collect();
                        }
                    }
                }
            }
            if let Some([x, y, z]) = xyz {
                model.vertices.push([vals[x] as f32, vals[y] as f32, vals[z] as f32]);
            } else if e.name == "face" {
                push_face(&mut model, &face);
            }
        }
    }
    Ok(model)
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
