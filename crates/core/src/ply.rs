//! PLY 1.0, the one reader and writer of meshes and point clouds for every syncscan crate.
//!
//! [`encode`] writes vertex positions (float `x y z`), optional `uchar` colours
//! (`red green blue`) and an optional `face` element (`list uchar int vertex_indices`), in ASCII
//! or `binary_little_endian`, with header comments: what Open3D, MeshLab, CloudCompare and
//! Blender read. [`parse`] reads ASCII, `binary_little_endian` and `binary_big_endian` files
//! with any scalar types: the `x y z` (and `red green blue`, if all three are there) of the
//! `vertex` element and the `vertex_indices` (or `vertex_index`) lists of the `face` element,
//! polygons fanned into triangles; every other element and property is read and skipped.
//! [`parse_points`] reads only as far as the vertices.
//!
//! Pure bytes in, bytes out (no I/O, like the rest of this crate). Malformed input is a
//! [`PlyError`] naming the header line or the element record, never a panic: element counts of
//! the header are checked against the bytes present before anything is allocated, list lengths
//! and vertex indices are checked, and coordinates must be finite.

use std::fmt::Write as _;

/// Why bytes are not a PLY file this reader handles.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PlyError {
    /// The header is malformed or uses something this reader does not support.
    #[error("PLY header line {line}: {detail}")]
    Header {
        /// 1-based header line.
        line: usize,
        /// What is wrong.
        detail: String,
    },
    /// The body is shorter than the header says, or holds a bad value.
    #[error("PLY body ({element} {index}): {detail}")]
    Body {
        /// The element being read.
        element: String,
        /// The 0-based record of that element.
        index: usize,
        /// What is wrong.
        detail: String,
    },
}

/// How [`encode`] lays out the body.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// `format ascii 1.0`: one line per record, numbers in their shortest exact decimal form.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
}

/// What [`encode`] writes.
#[derive(Copy, Clone, Debug, Default)]
pub struct PlyMesh<'a> {
    /// Vertex positions.
    pub positions: &'a [[f32; 3]],
    /// Vertex colours; written (as `uchar red green blue`) only when there is one per vertex.
    pub colors: Option<&'a [[u8; 3]]>,
    /// Triangles as vertex indices; `None` writes no `face` element (a plain point cloud),
    /// `Some(&[])` an empty one.
    pub triangles: Option<&'a [[u32; 3]]>,
    /// Header comments, one `comment` line each (line breaks inside become spaces).
    pub comments: &'a [String],
}

/// Encodes `mesh` as a PLY file.
pub fn encode(mesh: &PlyMesh<'_>, encoding: Encoding) -> Vec<u8> {
    let colors = mesh.colors.filter(|c| c.len() == mesh.positions.len());
    let triangles = mesh.triangles.unwrap_or(&[]);
    let mut header = String::from("ply\n");
    header.push_str(match encoding {
        Encoding::Ascii => "format ascii 1.0\n",
        Encoding::BinaryLittleEndian => "format binary_little_endian 1.0\n",
    });
    for c in mesh.comments {
        // A comment is one header line.
        let _ = writeln!(header, "comment {}", c.replace(['\n', '\r'], " "));
    }
    let _ = write!(
        header,
        "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        mesh.positions.len()
    );
    if colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if mesh.triangles.is_some() {
        let _ = write!(
            header,
            "element face {}\nproperty list uchar int vertex_indices\n",
            triangles.len()
        );
    }
    header.push_str("end_header\n");
    match encoding {
        Encoding::BinaryLittleEndian => {
            let vertex_bytes = if colors.is_some() { 15 } else { 12 };
            let mut out = Vec::with_capacity(header.len() + mesh.positions.len() * vertex_bytes + triangles.len() * 13);
            out.extend_from_slice(header.as_bytes());
            for (k, p) in mesh.positions.iter().enumerate() {
                for v in p {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(c) = colors {
                    out.extend_from_slice(&c[k]);
                }
            }
            for t in triangles {
                out.push(3);
                for i in t {
                    out.extend_from_slice(&(*i as i32).to_le_bytes());
                }
            }
            out
        }
        Encoding::Ascii => {
            let mut text = header;
            for (k, [x, y, z]) in mesh.positions.iter().enumerate() {
                let _ = write!(text, "{x} {y} {z}");
                if let Some(c) = colors {
                    let [r, g, b] = c[k];
                    let _ = write!(text, " {r} {g} {b}");
                }
                text.push('\n');
            }
            for [a, b, c] in triangles {
                // The same `int` the binary layout writes.
                let _ = writeln!(text, "3 {} {} {}", *a as i32, *b as i32, *c as i32);
            }
            text.into_bytes()
        }
    }
}

/// What to do with a face that is not a valid polygon of the file's vertices (an index past
/// the vertex list, or fewer than three vertices).
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub enum BadFaces {
    /// It is an error ([`PlyError::Body`] naming the face).
    #[default]
    Reject,
    /// It is skipped and counted ([`PlyData::dropped_faces`]), for lenient viewers.
    Drop,
}

/// What a PLY file held.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlyData {
    /// Vertex positions, in file order.
    pub positions: Vec<[f32; 3]>,
    /// Vertex colours, when the vertices had `red`, `green` and `blue` properties (values
    /// clamped to `0..=255`).
    pub colors: Option<Vec<[u8; 3]>>,
    /// The faces, fans triangulated (empty for a point cloud).
    pub triangles: Vec<[u32; 3]>,
    /// The header's `comment` lines, without the keyword.
    pub comments: Vec<String>,
    /// Faces skipped under [`BadFaces::Drop`].
    pub dropped_faces: usize,
}

/// Parses PLY bytes; a bad face is an error.
pub fn parse(bytes: &[u8]) -> Result<PlyData, PlyError> {
    parse_with(bytes, BadFaces::Reject)
}

/// Parses PLY bytes, treating bad faces as `bad_faces` says.
pub fn parse_with(bytes: &[u8], bad_faces: BadFaces) -> Result<PlyData, PlyError> {
    parse_elements(bytes, bad_faces, false)
}

/// The vertex positions of PLY bytes (a point cloud, or the vertices of a mesh): the elements
/// after `vertex` (a mesh's faces) are neither read nor checked.
pub fn parse_points(bytes: &[u8]) -> Result<Vec<[f32; 3]>, PlyError> {
    Ok(parse_elements(bytes, BadFaces::Reject, true)?.positions)
}

fn parse_elements(bytes: &[u8], bad_faces: BadFaces, points_only: bool) -> Result<PlyData, PlyError> {
    let header = Header::parse(bytes)?;
    let mut src = Source {
        format: header.format,
        body: &bytes[header.body_start..],
        pos: 0,
    };
    let mut data = PlyData {
        comments: header.comments,
        ..PlyData::default()
    };
    let vertex_count = header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .map_or(0, |e| e.count);
    for el in &header.elements {
        read_element(el, &mut src, vertex_count, bad_faces, !points_only, &mut data)?;
        if points_only && el.name == "vertex" {
            break;
        }
    }
    Ok(data)
}

/// The layout of the body.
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
    /// Name, length type, item type.
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
    /// The header line that declared it.
    line: usize,
}

impl Element {
    fn scalar(&self, name: &str) -> Option<usize> {
        self.props
            .iter()
            .position(|p| matches!(p, Property::Scalar(n, _) if n == name))
    }
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    comments: Vec<String>,
    body_start: usize,
}

fn header_err(line: usize, detail: impl Into<String>) -> PlyError {
    PlyError::Header {
        line,
        detail: detail.into(),
    }
}

fn body_err(element: &str, index: usize, detail: impl Into<String>) -> PlyError {
    PlyError::Body {
        element: element.to_string(),
        index,
        detail: detail.into(),
    }
}

impl Header {
    fn parse(bytes: &[u8]) -> Result<Header, PlyError> {
        let mut format = None;
        let mut elements: Vec<Element> = Vec::new();
        let mut comments = Vec::new();
        let mut pos = 0;
        let mut ln = 0;
        loop {
            ln += 1;
            if pos >= bytes.len() {
                return Err(header_err(ln, "no end_header line (not a PLY file?)"));
            }
            let end = bytes[pos..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(bytes.len(), |k| pos + k);
            let raw = &bytes[pos..end];
            pos = (end + 1).min(bytes.len());
            let line = std::str::from_utf8(raw).map_err(|_| {
                if ln == 1 {
                    header_err(1, "file does not start with \"ply\"")
                } else {
                    header_err(ln, "header line is not text")
                }
            })?;
            let line = line.trim_end_matches('\r');
            if ln == 1 {
                if line.trim() != "ply" {
                    return Err(header_err(1, "file does not start with \"ply\""));
                }
                continue;
            }
            let toks: Vec<&str> = line.split_whitespace().collect();
            match toks.as_slice() {
                [] | ["obj_info", ..] => {}
                ["end_header"] => break,
                ["comment", ..] => {
                    let rest = line.trim_start().split_once(char::is_whitespace).map_or("", |x| x.1);
                    comments.push(rest.trim().to_string());
                }
                ["format", kind, version] => {
                    format = Some(match (*kind, *version) {
                        ("ascii", "1.0") => Format::Ascii,
                        ("binary_little_endian", "1.0") => Format::Little,
                        ("binary_big_endian", "1.0") => Format::Big,
                        _ => return Err(header_err(ln, format!("unsupported format line {line:?}"))),
                    })
                }
                ["element", name, count] => {
                    let count = count
                        .parse::<usize>()
                        .map_err(|_| header_err(ln, format!("bad element count {count:?}")))?;
                    if *name == "vertex" && elements.iter().any(|e| e.name == "vertex") {
                        return Err(header_err(ln, "a second vertex element"));
                    }
                    elements.push(Element {
                        name: name.to_string(),
                        count,
                        props: Vec::new(),
                        line: ln,
                    });
                }
                ["property", rest @ ..] => {
                    let el = elements
                        .last_mut()
                        .ok_or_else(|| header_err(ln, "property before any element"))?;
                    let ty = |s: &str| {
                        Scalar::parse(s).ok_or_else(|| header_err(ln, format!("unknown property type {s:?}")))
                    };
                    match rest {
                        ["list", count, item, name] => {
                            let count = ty(count)?;
                            if matches!(count, Scalar::F32 | Scalar::F64) {
                                return Err(header_err(ln, "list length type must be an integer"));
                            }
                            el.props.push(Property::List(name.to_string(), count, ty(item)?));
                        }
                        ["list", ..] => return Err(header_err(ln, format!("malformed list property {line:?}"))),
                        [t, name] => el.props.push(Property::Scalar(name.to_string(), ty(t)?)),
                        _ => return Err(header_err(ln, format!("malformed property {line:?}"))),
                    }
                }
                [keyword, ..] => return Err(header_err(ln, format!("unknown header line {keyword:?}"))),
            }
        }
        let format = format.ok_or_else(|| header_err(2, "no format line"))?;
        for el in &elements {
            if el.name == "vertex" && ["x", "y", "z"].iter().any(|n| el.scalar(n).is_none()) {
                return Err(header_err(el.line, "vertex element lacks x, y or z"));
            }
        }
        Ok(Header {
            format,
            elements,
            comments,
            body_start: pos,
        })
    }
}

fn read_element(
    el: &Element,
    src: &mut Source<'_>,
    vertex_count: usize,
    bad_faces: BadFaces,
    want_colors: bool,
    data: &mut PlyData,
) -> Result<(), PlyError> {
    // Every record takes at least its scalars and list lengths (binary) or one character and a
    // separator per value (ASCII): a count beyond that cannot be satisfied by the data left.
    let min_record = match src.format {
        Format::Ascii => 2 * el.props.len(),
        Format::Little | Format::Big => el
            .props
            .iter()
            .map(|p| match p {
                Property::Scalar(_, t) | Property::List(_, t, _) => t.size(),
            })
            .sum(),
    }
    .max(1);
    let room = (src.remaining() + 1) / min_record;
    if el.count > room {
        return Err(body_err(
            &el.name,
            0,
            format!(
                "header declares {} records, the file has room for at most {room}",
                el.count
            ),
        ));
    }
    let is_vertex = el.name == "vertex";
    let is_face = el.name == "face";
    let xyz = ["x", "y", "z"].map(|n| el.scalar(n).unwrap_or(0));
    let rgb = ["red", "green", "blue"].map(|n| el.scalar(n));
    let colored = want_colors && is_vertex && rgb.iter().all(Option::is_some);
    let rgb = rgb.map(|i| i.unwrap_or(0));
    if is_vertex {
        data.positions.reserve(el.count);
        if colored {
            data.colors = Some(Vec::with_capacity(el.count));
        }
    }
    if src.format != Format::Ascii && el.props.iter().all(|p| matches!(p, Property::Scalar(..))) {
        return read_fixed_records(el, src, is_vertex.then_some(xyz), colored.then_some(rgb), data);
    }
    let mut values = vec![0f64; el.props.len()];
    let mut face: Vec<f64> = Vec::new();
    for index in 0..el.count {
        let err = |detail: String| body_err(&el.name, index, detail);
        for (k, p) in el.props.iter().enumerate() {
            match p {
                Property::Scalar(_, t) => values[k] = src.scalar(*t).map_err(err)?,
                Property::List(name, count, item) => {
                    let n = src.scalar(*count).map_err(err)?;
                    if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                        return Err(err(format!("bad list length {n}")));
                    }
                    let wanted = is_face && (name == "vertex_indices" || name == "vertex_index");
                    face.clear();
                    for _ in 0..n as usize {
                        let v = src.scalar(*item).map_err(err)?;
                        if wanted {
                            face.push(v);
                        }
                    }
                    if wanted {
                        push_face(&face, vertex_count, bad_faces, data).map_err(err)?;
                    }
                }
            }
        }
        if is_vertex {
            let p = xyz.map(|i| values[i] as f32);
            if !p.iter().all(|v| v.is_finite()) {
                return Err(err(format!("non-finite coordinate {p:?}")));
            }
            data.positions.push(p);
            if let Some(colors) = &mut data.colors {
                colors.push(rgb.map(|i| values[i].clamp(0.0, 255.0) as u8));
            }
        }
    }
    Ok(())
}

/// Binary records of scalars only have one size, so only the values wanted are decoded: the
/// vertex positions `xyz` (and colours `rgb`) by property index; other elements are skipped.
fn read_fixed_records(
    el: &Element,
    src: &mut Source<'_>,
    xyz: Option<[usize; 3]>,
    rgb: Option<[usize; 3]>,
    data: &mut PlyData,
) -> Result<(), PlyError> {
    let mut layout = Vec::with_capacity(el.props.len());
    let mut stride = 0;
    for p in &el.props {
        if let Property::Scalar(_, t) = p {
            layout.push((stride, *t));
            stride += t.size();
        }
    }
    let records = el
        .count
        .checked_mul(stride)
        .and_then(|n| src.body.get(src.pos..src.pos.checked_add(n)?))
        .ok_or_else(|| {
            let index = src.remaining() / stride.max(1);
            body_err(
                &el.name,
                index,
                format!("unexpected end of data at body byte {}", src.body.len()),
            )
        })?;
    src.pos += records.len();
    let Some(xyz) = xyz else {
        return Ok(());
    };
    let big = src.format == Format::Big;
    let value = |rec: &[u8], k: usize| {
        let (offset, t) = layout[k];
        decode_binary(t, rec.get(offset..).unwrap_or_default(), big)
    };
    for (index, rec) in records.chunks_exact(stride.max(1)).enumerate() {
        let p = xyz.map(|k| value(rec, k) as f32);
        if !p.iter().all(|v| v.is_finite()) {
            return Err(body_err(&el.name, index, format!("non-finite coordinate {p:?}")));
        }
        data.positions.push(p);
        if let (Some(colors), Some(rgb)) = (&mut data.colors, rgb) {
            colors.push(rgb.map(|k| value(rec, k).clamp(0.0, 255.0) as u8));
        }
    }
    Ok(())
}

/// The value of the binary scalar at the start of `b` (in the file's byte order); NaN when `b`
/// is shorter than the scalar (callers pass at least `t.size()` bytes).
#[inline]
fn decode_binary(t: Scalar, b: &[u8], big: bool) -> f64 {
    macro_rules! num {
        ($ty:ty, $n:literal) => {
            b.first_chunk::<$n>().map_or(f64::NAN, |a| {
                if big {
                    <$ty>::from_be_bytes(*a) as f64
                } else {
                    <$ty>::from_le_bytes(*a) as f64
                }
            })
        };
    }
    match t {
        Scalar::I8 => num!(i8, 1),
        Scalar::U8 => num!(u8, 1),
        Scalar::I16 => num!(i16, 2),
        Scalar::U16 => num!(u16, 2),
        Scalar::I32 => num!(i32, 4),
        Scalar::U32 => num!(u32, 4),
        Scalar::F32 => num!(f32, 4),
        Scalar::F64 => num!(f64, 8),
    }
}

/// Fans the polygon `face` into triangles of `data`, or refuses it.
fn push_face(face: &[f64], vertex_count: usize, bad_faces: BadFaces, data: &mut PlyData) -> Result<(), String> {
    let problem = if face.len() < 3 {
        Some(format!("face has {} vertices, needs 3", face.len()))
    } else {
        face.iter()
            .find(|&&i| i < 0.0 || i.fract() != 0.0 || i >= vertex_count as f64 || i > u32::MAX as f64)
            .map(|i| format!("vertex index {i} out of range (the file has {vertex_count} vertices)"))
    };
    match (problem, bad_faces) {
        (Some(p), BadFaces::Reject) => Err(p),
        (Some(_), BadFaces::Drop) => {
            data.dropped_faces += 1;
            Ok(())
        }
        (None, _) => {
            let i = |k: usize| face[k] as u32;
            for k in 1..face.len() - 1 {
                data.triangles.push([i(0), i(k), i(k + 1)]);
            }
            Ok(())
        }
    }
}

/// Reads scalars from the body.
struct Source<'a> {
    format: Format,
    body: &'a [u8],
    pos: usize,
}

impl Source<'_> {
    fn remaining(&self) -> usize {
        self.body.len() - self.pos
    }

    fn scalar(&mut self, t: Scalar) -> Result<f64, String> {
        match self.format {
            Format::Ascii => {
                let rest = &self.body[self.pos..];
                let start = rest
                    .iter()
                    .position(|b| !b.is_ascii_whitespace())
                    .ok_or("unexpected end of data")?;
                let len = rest[start..]
                    .iter()
                    .position(|b| b.is_ascii_whitespace())
                    .unwrap_or(rest.len() - start);
                let tok = &rest[start..start + len];
                self.pos += start + len;
                let tok = std::str::from_utf8(tok).map_err(|_| "a number that is not text".to_string())?;
                // A float is parsed as one, so a written f32 reads back exactly.
                match t {
                    Scalar::F32 => tok.parse::<f32>().map(f64::from),
                    _ => tok.parse::<f64>(),
                }
                .map_err(|_| format!("bad number {tok:?}"))
            }
            Format::Little | Format::Big => {
                let n = t.size();
                let b = self
                    .body
                    .get(self.pos..self.pos + n)
                    .ok_or_else(|| format!("unexpected end of data at body byte {}", self.pos))?;
                self.pos += n;
                Ok(decode_binary(t, b, self.format == Format::Big))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Positions, colours and triangles.
    type Mesh = (Vec<[f32; 3]>, Vec<[u8; 3]>, Vec<[u32; 3]>);

    fn square() -> Mesh {
        (
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.5]],
            vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [1, 2, 3]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    fn square_bytes(encoding: Encoding, colored: bool, faces: bool) -> Vec<u8> {
        let (p, c, t) = square();
        let comments = ["syncscan voxel_size 0.005".to_string(), "two\nlines".to_string()];
        encode(
            &PlyMesh {
                positions: &p,
                colors: colored.then_some(&c[..]),
                triangles: faces.then_some(&t[..]),
                comments: &comments,
            },
            encoding,
        )
    }

    #[test]
    fn round_trips_in_both_encodings_with_and_without_colours_and_faces() {
        let (p, c, t) = square();
        for encoding in [Encoding::Ascii, Encoding::BinaryLittleEndian] {
            for colored in [false, true] {
                for faces in [false, true] {
                    let d = parse(&square_bytes(encoding, colored, faces)).unwrap();
                    assert_eq!(d.positions, p, "{encoding:?}");
                    assert_eq!(d.colors, colored.then(|| c.clone()));
                    assert_eq!(d.triangles, if faces { t.clone() } else { vec![] });
                    assert_eq!(d.comments, ["syncscan voxel_size 0.005", "two lines"]);
                    assert_eq!(d.dropped_faces, 0);
                }
            }
        }
        // Numbers that need every digit survive the ASCII layout.
        let odd = [[0.1f32, -1e-7, 3.4e38], [f32::MIN_POSITIVE, 1.0 / 3.0, -0.0]];
        let ascii = encode(
            &PlyMesh {
                positions: &odd,
                ..PlyMesh::default()
            },
            Encoding::Ascii,
        );
        assert_eq!(parse(&ascii).unwrap().positions, odd);
    }

    #[test]
    fn binary_layout_is_the_usual_one() {
        let bytes = square_bytes(Encoding::BinaryLittleEndian, true, true);
        let head = "ply\nformat binary_little_endian 1.0\ncomment syncscan voxel_size 0.005\ncomment two lines\n\
                    element vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n\
                    property uchar green\nproperty uchar blue\nelement face 2\n\
                    property list uchar int vertex_indices\nend_header\n";
        assert_eq!(&bytes[..head.len()], head.as_bytes());
        assert_eq!(bytes.len(), head.len() + 4 * 15 + 2 * 13);
        // Colours given for some vertices only are not written.
        let (p, c, _) = square();
        let partial = encode(
            &PlyMesh {
                positions: &p,
                colors: Some(&c[..2]),
                ..PlyMesh::default()
            },
            Encoding::BinaryLittleEndian,
        );
        assert_eq!(parse(&partial).unwrap().colors, None);
    }

    #[test]
    fn reads_foreign_layouts() {
        // Quads, double coordinates, extra properties and elements, CRLF header.
        let ascii = b"ply\r\nformat ascii 1.0\r\ncomment quad\r\nelement vertex 4\r\nproperty double x\r\n\
property double y\r\nproperty double z\r\nproperty float nx\r\nelement face 1\r\n\
property list uchar uint vertex_indices\r\nproperty list uchar float texcoord\r\nelement edge 1\r\n\
property int a\r\nproperty int b\r\nend_header\r\n0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n4 0 1 2 3 2 0.5 0.5\n0 1\n";
        let d = parse(ascii).unwrap();
        assert_eq!(d.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(d.positions[2], [1.0, 1.0, 0.0]);
        assert_eq!(d.colors, None);
        // Big endian, a double before x, vertex_index spelling, a short count type.
        let mut big = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double t\nproperty float x\n\
property float y\nproperty float z\nelement face 1\nproperty list ushort int vertex_index\nend_header\n"
            .to_vec();
        for k in 0..3 {
            big.extend_from_slice(&9.0f64.to_be_bytes());
            for v in [k as f32, -2.0, 3.25] {
                big.extend_from_slice(&v.to_be_bytes());
            }
        }
        big.extend_from_slice(&3u16.to_be_bytes());
        for i in [2i32, 1, 0] {
            big.extend_from_slice(&i.to_be_bytes());
        }
        let d = parse(&big).unwrap();
        assert_eq!(
            d.positions,
            vec![[0.0, -2.0, 3.25], [1.0, -2.0, 3.25], [2.0, -2.0, 3.25]]
        );
        assert_eq!(d.triangles, vec![[2, 1, 0]]);
    }

    #[test]
    fn points_are_read_without_the_faces_after_them() {
        let mut bytes = square_bytes(Encoding::BinaryLittleEndian, true, true);
        let (p, _, _) = square();
        assert_eq!(parse_points(&bytes).unwrap(), p);
        // A damaged face section is no concern of a point reader, but of a mesh reader.
        bytes.truncate(bytes.len() - 3);
        assert_eq!(parse_points(&bytes).unwrap(), p);
        assert!(parse(&bytes).is_err());
        // Elements before the vertices are still read.
        let ascii = b"ply\nformat ascii 1.0\nelement camera 1\nproperty float f\nelement vertex 1\n\
property float x\nproperty float y\nproperty float z\nend_header\n500\n1 2 3\n";
        assert_eq!(parse_points(ascii).unwrap(), vec![[1.0, 2.0, 3.0]]);
        assert!(parse_points(b"ply\nformat ascii 1.0\nelement camera 1\nproperty float f\nend_header\nx\n").is_err());
    }

    #[test]
    fn bad_faces_are_rejected_or_dropped_as_asked() {
        let ply = |faces: &str| {
            format!(
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                 element face 3\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n{faces}"
            )
        };
        for bad in ["3 0 1 3\n", "2 0 1\n", "3 0 1 -1\n"] {
            let text = ply(&format!("3 0 1 2\n{bad}3 2 1 0\n"));
            let e = parse(text.as_bytes()).unwrap_err();
            assert!(
                matches!(&e, PlyError::Body { element, index: 1, .. } if element == "face"),
                "{bad:?}: {e}"
            );
            let d = parse_with(text.as_bytes(), BadFaces::Drop).unwrap();
            assert_eq!(
                (d.triangles, d.dropped_faces),
                (vec![[0, 1, 2], [2, 1, 0]], 1),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn malformed_files_are_errors_naming_the_place() {
        let header = |line: usize, bytes: &[u8], want: &str| match parse(bytes) {
            Err(PlyError::Header { line: l, detail }) => {
                assert_eq!(l, line, "{detail}");
                assert!(detail.contains(want), "{detail:?} should mention {want:?}");
            }
            other => panic!("{:?}: {other:?}", String::from_utf8_lossy(bytes)),
        };
        header(1, b"solid stl\n", "start with");
        header(1, b"\xff\xfe\n", "start with");
        header(1, b"", "end_header");
        header(3, b"ply\nformat ascii 1.0\n", "end_header");
        header(2, b"ply\nformat ascii 2.0\nend_header\n", "unsupported format");
        header(2, b"ply\nend_header\n", "no format");
        header(3, b"ply\nformat ascii 1.0\nelement vertex lots\nend_header\n", "count");
        header(
            3,
            b"ply\nformat ascii 1.0\nproperty float x\nend_header\n",
            "before any element",
        );
        header(
            4,
            b"ply\nformat ascii 1.0\nelement v 1\nproperty quad x\nend_header\n",
            "type",
        );
        header(
            4,
            b"ply\nformat ascii 1.0\nelement f 1\nproperty list float int i\nend_header\n",
            "integer",
        );
        header(
            4,
            b"ply\nformat ascii 1.0\nelement f 1\nproperty list uchar int\nend_header\n",
            "list",
        );
        header(3, b"ply\nformat ascii 1.0\nbogus 1\nend_header\n", "bogus");
        header(
            3,
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n",
            "x, y or z",
        );
        header(
            5,
            b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nelement vertex 0\nend_header\n",
            "second",
        );

        let body = |bytes: &[u8], want: &str| match parse(bytes) {
            Err(e @ PlyError::Body { .. }) => assert!(e.to_string().contains(want), "{e} should mention {want:?}"),
            other => panic!("{:?}: {other:?}", String::from_utf8_lossy(bytes)),
        };
        let xyz = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n";
        body(format!("{xyz}end_header\n0 0 0\n1    1").as_bytes(), "end of data");
        body(format!("{xyz}end_header\n0 0 0\n1 1 zz").as_bytes(), "bad number");
        body(format!("{xyz}end_header\n0 0 0\n1 1 nan").as_bytes(), "non-finite");
        body(format!("{xyz}end_header\n0 0 0\n1 1 inf").as_bytes(), "non-finite");
        let huge = xyz.replace("vertex 2", "vertex 999999999999");
        body(format!("{huge}end_header\n0 0 0\n").as_bytes(), "room for");
        let list = "ply\nformat ascii 1.0\nelement f 1\nproperty list uchar int i\nend_header\n";
        body(format!("{list}-1\n").as_bytes(), "list length");
        body(format!("{list}2.5 1 1\n").as_bytes(), "list length");
        let bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\n\
property float y\nproperty float z\nend_header\n\0\0\0\0";
        body(bin, "room for");
        let mut nan = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
property float z\nend_header\n"
            .to_vec();
        for v in [0.0f32, 0.0, 0.0, 1.0, f32::NAN, 0.0] {
            nan.extend_from_slice(&v.to_le_bytes());
        }
        match parse(&nan) {
            Err(PlyError::Body { index: 1, detail, .. }) => assert!(detail.contains("non-finite"), "{detail}"),
            other => panic!("{other:?}"),
        }
        nan.truncate(nan.len() - 1);
        match parse(&nan) {
            Err(PlyError::Body { index: 1, detail, .. }) => assert!(detail.contains("end of data"), "{detail}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn every_truncation_and_corruption_is_an_error_or_a_mesh_never_a_panic() {
        for encoding in [Encoding::Ascii, Encoding::BinaryLittleEndian] {
            let good = square_bytes(encoding, true, true);
            let body_at = good.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
            for cut in 0..good.len() {
                let r = parse(&good[..cut]);
                // A binary file cut anywhere is short; an ASCII one cut inside its last number
                // may still parse.
                if encoding == Encoding::BinaryLittleEndian || cut < body_at {
                    assert!(r.is_err(), "{encoding:?} cut at {cut}");
                }
            }
            let mut state = 0x2545_F491_4F6C_DD1Du64;
            for _ in 0..3000 {
                let mut bad = good.clone();
                for _ in 0..3 {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    let at = (state % bad.len() as u64) as usize;
                    bad[at] = (state >> 32) as u8;
                }
                if let Ok(d) = parse(&bad) {
                    assert!(d.triangles.iter().flatten().all(|&i| (i as usize) < d.positions.len()));
                }
            }
        }
    }
}
