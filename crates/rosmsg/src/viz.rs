//! `visualization_msgs/Marker` (ROS 2 Jazzy layout) and the types it refers to:
//! `std_msgs/ColorRGBA`, `sensor_msgs/CompressedImage`, `visualization_msgs/UVCoordinate` and
//! `visualization_msgs/MeshFile`, with their `.msg` definitions ([`DEFINITIONS`], looked up by
//! [`crate::defs::definition`] after the built-in sensor types).
//!
//! The Jazzy `Marker` has the texture, UV and embedded-mesh fields that Humble's lacks; this is
//! the layout a ROS 2 Jazzy (rosbag2 format version 9) player deserializes.

use std::borrow::Cow;

use crate::codec::{MsgReader, MsgWriter};
use crate::msgs::{Duration, Header, Point, Pose, RosMessage, Vector3};
use crate::DecodeError;

/// The `.msg` text of the types of this module: `(ROS 2 type name, text)`.
pub const DEFINITIONS: &[(&str, &str)] = &[
    ("std_msgs/msg/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"),
    (
        "sensor_msgs/msg/CompressedImage",
        "std_msgs/Header header\nstring format\nuint8[] data\n",
    ),
    ("visualization_msgs/msg/UVCoordinate", "float32 u\nfloat32 v\n"),
    ("visualization_msgs/msg/MeshFile", "string filename\nuint8[] data\n"),
    (
        "visualization_msgs/msg/Marker",
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n\
int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\n\
int32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\n\
int32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\n\
int32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
visualization_msgs/UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n\
visualization_msgs/MeshFile mesh_file\nbool mesh_use_embedded_materials\n",
    ),
];

fn read_str<'a>(r: &mut MsgReader<'a>) -> Result<Cow<'a, str>, DecodeError> {
    Ok(Cow::Borrowed(r.string()?))
}

/// `std_msgs/ColorRGBA`: components in `[0, 1]`.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct ColorRgba {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha (1 opaque).
    pub a: f32,
}

impl<'a> RosMessage<'a> for ColorRgba {
    const TYPE: &'static str = "std_msgs/msg/ColorRGBA";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(ColorRgba {
            r: r.f32()?,
            g: r.f32()?,
            b: r.f32()?,
            a: r.f32()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.f32(self.r);
        w.f32(self.g);
        w.f32(self.b);
        w.f32(self.a);
    }
}

/// `sensor_msgs/CompressedImage`; `data` is borrowed from the payload when decoded.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CompressedImage<'a> {
    /// Stamp and optical frame.
    pub header: Header<'a>,
    /// `jpeg`, `png`, ...
    pub format: Cow<'a, str>,
    /// The compressed bytes.
    pub data: Cow<'a, [u8]>,
}

impl<'a> RosMessage<'a> for CompressedImage<'a> {
    const TYPE: &'static str = "sensor_msgs/msg/CompressedImage";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(CompressedImage {
            header: Header::read(r)?,
            format: read_str(r)?,
            data: Cow::Borrowed(r.byte_seq()?),
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.string(&self.format);
        w.byte_seq(&self.data);
    }
}

/// `visualization_msgs/UVCoordinate`: a texture coordinate.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct UvCoordinate {
    /// Horizontal, `[0, 1]`.
    pub u: f32,
    /// Vertical, `[0, 1]`.
    pub v: f32,
}

impl<'a> RosMessage<'a> for UvCoordinate {
    const TYPE: &'static str = "visualization_msgs/msg/UVCoordinate";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(UvCoordinate {
            u: r.f32()?,
            v: r.f32()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.f32(self.u);
        w.f32(self.v);
    }
}

/// `visualization_msgs/MeshFile`: an embedded mesh file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshFile<'a> {
    /// The file's name (its extension tells the format).
    pub filename: Cow<'a, str>,
    /// The file's bytes.
    pub data: Cow<'a, [u8]>,
}

impl<'a> RosMessage<'a> for MeshFile<'a> {
    const TYPE: &'static str = "visualization_msgs/msg/MeshFile";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(MeshFile {
            filename: read_str(r)?,
            data: Cow::Borrowed(r.byte_seq()?),
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        w.string(&self.filename);
        w.byte_seq(&self.data);
    }
}

/// `visualization_msgs/Marker` (Jazzy).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Marker<'a> {
    /// Stamp and the frame of `pose` and `points`.
    pub header: Header<'a>,
    /// Namespace; `(ns, id)` identifies the marker.
    pub ns: Cow<'a, str>,
    /// Id within the namespace.
    pub id: i32,
    /// One of [`Marker::ARROW`] ... [`Marker::ARROW_STRIP`].
    pub marker_type: i32,
    /// [`Marker::ADD`] (= `MODIFY`), [`Marker::DELETE`] or [`Marker::DELETEALL`].
    pub action: i32,
    /// Pose of the marker in `header.frame_id`.
    pub pose: Pose,
    /// Scale (a triangle list scales its points by it).
    pub scale: Vector3,
    /// Colour used where `colors` is empty.
    pub color: ColorRgba,
    /// How long the marker lives (0: forever).
    pub lifetime: Duration,
    /// Whether the marker follows its frame over time.
    pub frame_locked: bool,
    /// Points (a triangle list: three per triangle).
    pub points: Vec<Point>,
    /// Per-point colours (empty, or one per point).
    pub colors: Vec<ColorRgba>,
    /// Texture URI (triangle lists).
    pub texture_resource: Cow<'a, str>,
    /// Embedded texture.
    pub texture: CompressedImage<'a>,
    /// Texture coordinates, one per point.
    pub uv_coordinates: Vec<UvCoordinate>,
    /// Text (`TEXT_VIEW_FACING`).
    pub text: Cow<'a, str>,
    /// Mesh URI (`MESH_RESOURCE`).
    pub mesh_resource: Cow<'a, str>,
    /// Embedded mesh file (`MESH_RESOURCE`).
    pub mesh_file: MeshFile<'a>,
    /// Whether a mesh resource uses its own materials.
    pub mesh_use_embedded_materials: bool,
}

impl Marker<'_> {
    /// `ARROW`.
    pub const ARROW: i32 = 0;
    /// `CUBE`.
    pub const CUBE: i32 = 1;
    /// `SPHERE`.
    pub const SPHERE: i32 = 2;
    /// `CYLINDER`.
    pub const CYLINDER: i32 = 3;
    /// `LINE_STRIP`.
    pub const LINE_STRIP: i32 = 4;
    /// `LINE_LIST`.
    pub const LINE_LIST: i32 = 5;
    /// `CUBE_LIST`.
    pub const CUBE_LIST: i32 = 6;
    /// `SPHERE_LIST`.
    pub const SPHERE_LIST: i32 = 7;
    /// `POINTS`.
    pub const POINTS: i32 = 8;
    /// `TEXT_VIEW_FACING`.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// `MESH_RESOURCE`.
    pub const MESH_RESOURCE: i32 = 10;
    /// `TRIANGLE_LIST`.
    pub const TRIANGLE_LIST: i32 = 11;
    /// `ARROW_STRIP`.
    pub const ARROW_STRIP: i32 = 12;
    /// `ADD` (also `MODIFY`).
    pub const ADD: i32 = 0;
    /// `DELETE`.
    pub const DELETE: i32 = 2;
    /// `DELETEALL`.
    pub const DELETEALL: i32 = 3;
}

fn read_seq<'a, T: RosMessage<'a>>(r: &mut MsgReader<'a>, min_elem: usize) -> Result<Vec<T>, DecodeError> {
    let n = r.seq_len(min_elem)?;
    (0..n).map(|_| T::read(r)).collect()
}

impl<'a> RosMessage<'a> for Marker<'a> {
    const TYPE: &'static str = "visualization_msgs/msg/Marker";
    fn read(r: &mut MsgReader<'a>) -> Result<Self, DecodeError> {
        Ok(Marker {
            header: Header::read(r)?,
            ns: read_str(r)?,
            id: r.i32()?,
            marker_type: r.i32()?,
            action: r.i32()?,
            pose: Pose::read(r)?,
            scale: Vector3::read(r)?,
            color: ColorRgba::read(r)?,
            lifetime: Duration::read(r)?,
            frame_locked: r.bool()?,
            points: read_seq(r, 24)?,
            colors: read_seq(r, 16)?,
            texture_resource: read_str(r)?,
            texture: CompressedImage::read(r)?,
            uv_coordinates: read_seq(r, 8)?,
            text: read_str(r)?,
            mesh_resource: read_str(r)?,
            mesh_file: MeshFile::read(r)?,
            mesh_use_embedded_materials: r.bool()?,
        })
    }
    fn write(&self, w: &mut MsgWriter) {
        self.header.write(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.marker_type);
        w.i32(self.action);
        self.pose.write(w);
        self.scale.write(w);
        self.color.write(w);
        self.lifetime.write(w);
        w.bool(self.frame_locked);
        w.seq_len(self.points.len());
        w.f64s(self.points.iter().flat_map(|p| [p.x, p.y, p.z]));
        w.seq_len(self.colors.len());
        w.f32s(self.colors.iter().flat_map(|c| [c.r, c.g, c.b, c.a]));
        w.string(&self.texture_resource);
        self.texture.write(w);
        w.seq_len(self.uv_coordinates.len());
        for uv in &self.uv_coordinates {
            uv.write(w);
        }
        w.string(&self.text);
        w.string(&self.mesh_resource);
        self.mesh_file.write(w);
        w.bool(self.mesh_use_embedded_materials);
    }
}
