//! Built-in ROS 2 message definitions (`.msg` text) of the supported types, a parser of that
//! text, the concatenated definition MCAP's `ros2msg` schemas carry, and the RIHS01 type hash.
//!
//! The RIHS01 hash (REP 2011) is the SHA-256 of a JSON type description: the type's fields
//! (name, type id, capacity, string capacity, nested type name) and, sorted by name, those of
//! every type it refers to, serialized as Python's `json.dumps` does with its default
//! separators (`", "`, `": "`). Constants and default values are not part of it; a message
//! without fields gets the placeholder `uint8 structure_needs_at_least_one_member`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

use crate::DefError;

/// The built-in definitions: `(ROS 2 type name, .msg text)`.
pub const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n"),
    ("builtin_interfaces/msg/Duration", "int32 sec\nuint32 nanosec\n"),
    ("std_msgs/msg/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
    ("geometry_msgs/msg/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/msg/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ("geometry_msgs/msg/Pose", "Point position\nQuaternion orientation\n"),
    ("geometry_msgs/msg/PoseStamped", "std_msgs/Header header\nPose pose\n"),
    ("geometry_msgs/msg/Transform", "Vector3 translation\nQuaternion rotation\n"),
    (
        "geometry_msgs/msg/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    ),
    ("geometry_msgs/msg/PoseWithCovariance", "Pose pose\nfloat64[36] covariance\n"),
    ("geometry_msgs/msg/Twist", "Vector3 linear\nVector3 angular\n"),
    ("geometry_msgs/msg/TwistWithCovariance", "Twist twist\nfloat64[36] covariance\n"),
    (
        "nav_msgs/msg/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    ),
    ("tf2_msgs/msg/TFMessage", "geometry_msgs/TransformStamped[] transforms\n"),
    (
        "sensor_msgs/msg/LaserScan",
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities\n",
    ),
    (
        "sensor_msgs/msg/PointField",
        "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n",
    ),
    (
        "sensor_msgs/msg/PointCloud2",
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
    ),
    (
        "sensor_msgs/msg/Image",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
    ),
    (
        "sensor_msgs/msg/RegionOfInterest",
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    ),
    (
        "sensor_msgs/msg/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
    ),
    (
        "sensor_msgs/msg/Imu",
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
    ),
    (
        "sensor_msgs/msg/NavSatStatus",
        "int8 STATUS_NO_FIX=-1\nint8 STATUS_FIX=0\nint8 STATUS_SBAS_FIX=1\nint8 STATUS_GBAS_FIX=2\nint8 status\nuint16 SERVICE_GPS=1\nuint16 SERVICE_GLONASS=2\nuint16 SERVICE_COMPASS=4\nuint16 SERVICE_GALILEO=8\nuint16 service\n",
    ),
    (
        "sensor_msgs/msg/NavSatFix",
        "std_msgs/Header header\nNavSatStatus status\nfloat64 latitude\nfloat64 longitude\nfloat64 altitude\nfloat64[9] position_covariance\nuint8 COVARIANCE_TYPE_UNKNOWN=0\nuint8 COVARIANCE_TYPE_APPROXIMATED=1\nuint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2\nuint8 COVARIANCE_TYPE_KNOWN=3\nuint8 position_covariance_type\n",
    ),
    ("velodyne_msgs/msg/VelodynePacket", "builtin_interfaces/Time stamp\nuint8[1206] data\n"),
    ("velodyne_msgs/msg/VelodyneScan", "std_msgs/Header header\nVelodynePacket[] packets\n"),
];

/// The built-in `.msg` text of `type_name` (ROS 1 or ROS 2 spelling): [`DEFINITIONS`], then the
/// visualization types of [`crate::viz::DEFINITIONS`].
pub fn definition(type_name: &str) -> Option<&'static str> {
    let t = crate::normalize_type(type_name);
    DEFINITIONS
        .iter()
        .chain(crate::viz::DEFINITIONS)
        .find(|(n, _)| *n == t)
        .map(|(_, d)| *d)
}

/// The element type of a field.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BaseType {
    /// A primitive (`int8` ... `float64`, `bool`, `byte`, `char`).
    Primitive(String),
    /// A string, with its bound (0: unbounded).
    String(u64),
    /// A message type, by its ROS 2 name.
    Nested(String),
}

/// Whether and how a field is an array.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum ArrayKind {
    /// A single value.
    None,
    /// `T[N]`.
    Fixed(u64),
    /// `T[<=N]`.
    Bounded(u64),
    /// `T[]`.
    Unbounded,
}

/// One field of a parsed definition.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    /// The field name.
    pub name: String,
    /// The element type.
    pub base: BaseType,
    /// The array kind.
    pub array: ArrayKind,
}

const PRIMITIVES: &[(&str, u8)] = &[
    ("int8", 2),
    ("uint8", 3),
    ("int16", 4),
    ("uint16", 5),
    ("int32", 6),
    ("uint32", 7),
    ("int64", 8),
    ("uint64", 9),
    ("float32", 10),
    ("float64", 11),
    ("char", 13),
    ("bool", 15),
    ("byte", 16),
];

/// Parses `.msg` text of the type `type_name` (its package resolves unqualified nested types;
/// `Header` is `std_msgs/msg/Header`, ROS 1 `time` / `duration` the builtin_interfaces types).
/// Constants are skipped.
pub fn parse_msg(type_name: &str, text: &str) -> Result<Vec<Field>, DefError> {
    let t = crate::normalize_type(type_name);
    let pkg = t.split('/').next().unwrap_or_default();
    let mut fields = Vec::new();
    for (lineno, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or_default().trim();
        if line.is_empty() {
            continue;
        }
        let bad = |detail: &str| DefError {
            type_name: t.clone(),
            line: lineno + 1,
            detail: detail.to_string(),
        };
        let mut parts = line.split_whitespace();
        let ty = parts.next().ok_or_else(|| bad("empty"))?;
        let rest = parts.collect::<Vec<_>>().join(" ");
        if rest.is_empty() {
            return Err(bad("a field needs a type and a name"));
        }
        // `TYPE NAME=VALUE` is a constant (a default value is `TYPE NAME VALUE`).
        let name_part = rest.split_whitespace().next().unwrap_or_default();
        if name_part.contains('=') || rest.starts_with('=') {
            continue;
        }
        let (elem, array) = match ty.find('[') {
            None => (ty, ArrayKind::None),
            Some(i) => {
                let inner = ty[i + 1..].strip_suffix(']').ok_or_else(|| bad("unclosed '['"))?;
                let kind = if inner.is_empty() {
                    ArrayKind::Unbounded
                } else if let Some(n) = inner.strip_prefix("<=") {
                    ArrayKind::Bounded(n.parse().map_err(|_| bad("bad array bound"))?)
                } else {
                    ArrayKind::Fixed(inner.parse().map_err(|_| bad("bad array size"))?)
                };
                (&ty[..i], kind)
            }
        };
        let base = if let Some(b) = elem.strip_prefix("string") {
            if b.is_empty() {
                BaseType::String(0)
            } else {
                let n = b.strip_prefix("<=").ok_or_else(|| bad("bad string type"))?;
                BaseType::String(n.parse().map_err(|_| bad("bad string bound"))?)
            }
        } else if PRIMITIVES.iter().any(|(p, _)| *p == elem) {
            BaseType::Primitive(elem.to_string())
        } else if elem == "time" {
            BaseType::Nested("builtin_interfaces/msg/Time".into())
        } else if elem == "duration" {
            BaseType::Nested("builtin_interfaces/msg/Duration".into())
        } else if elem == "Header" {
            BaseType::Nested("std_msgs/msg/Header".into())
        } else if elem.contains('/') {
            BaseType::Nested(crate::normalize_type(elem))
        } else if elem.chars().next().is_some_and(|c| c.is_ascii_uppercase()) {
            BaseType::Nested(format!("{pkg}/msg/{elem}"))
        } else {
            return Err(bad(&format!("unknown type {elem:?}")));
        };
        fields.push(Field {
            name: name_part.to_string(),
            base,
            array,
        });
    }
    Ok(fields)
}

fn json_str(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 || (c as u32) > 0x7e => {
                let mut buf = [0u16; 2];
                for u in c.encode_utf16(&mut buf) {
                    let _ = write!(out, "\\u{u:04x}");
                }
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

fn struct_json(out: &mut String, name: &str, fields: &[Field]) {
    out.push_str("{\"type_name\": ");
    json_str(out, name);
    out.push_str(", \"fields\": [");
    let placeholder = [Field {
        name: "structure_needs_at_least_one_member".into(),
        base: BaseType::Primitive("uint8".into()),
        array: ArrayKind::None,
    }];
    let fields = if fields.is_empty() { &placeholder[..] } else { fields };
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let (inc, capacity) = match f.array {
            ArrayKind::None => (0, 0),
            ArrayKind::Fixed(n) => (48, n),
            ArrayKind::Bounded(n) => (96, n),
            ArrayKind::Unbounded => (144, 0),
        };
        let (tid, string_capacity, nested) = match &f.base {
            BaseType::Primitive(p) => (PRIMITIVES.iter().find(|(n, _)| n == p).map_or(0, |(_, id)| *id), 0, ""),
            BaseType::String(0) => (17, 0, ""),
            BaseType::String(n) => (21, *n, ""),
            BaseType::Nested(n) => (1, 0, n.as_str()),
        };
        out.push_str("{\"name\": ");
        json_str(out, &f.name);
        let _ = write!(
            out,
            ", \"type\": {{\"type_id\": {}, \"capacity\": {capacity}, \"string_capacity\": {string_capacity}, \"nested_type_name\": ",
            inc + tid as u64
        );
        json_str(out, nested);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// Collects the parsed definitions of `type_name` and everything it refers to, with
/// `lookup` giving the `.msg` text of a type.
fn collect<'l>(
    type_name: &str,
    lookup: &dyn Fn(&str) -> Option<&'l str>,
    out: &mut BTreeMap<String, Vec<Field>>,
) -> Result<(), DefError> {
    let t = crate::normalize_type(type_name);
    if out.contains_key(&t) {
        return Ok(());
    }
    let text = lookup(&t).ok_or_else(|| DefError {
        type_name: t.clone(),
        line: 0,
        detail: "no definition".into(),
    })?;
    let fields = parse_msg(&t, text)?;
    out.insert(t.clone(), fields.clone());
    for f in &fields {
        if let BaseType::Nested(n) = &f.base {
            collect(n, lookup, out)?;
        }
    }
    Ok(())
}

/// The REP 2011 type description JSON of `type_name`, resolving definitions with `lookup`.
pub fn type_description_json_with<'l>(
    type_name: &str,
    lookup: &dyn Fn(&str) -> Option<&'l str>,
) -> Result<String, DefError> {
    let t = crate::normalize_type(type_name);
    let mut all = BTreeMap::new();
    collect(&t, lookup, &mut all)?;
    let mut out = String::with_capacity(1024);
    out.push_str("{\"type_description\": ");
    struct_json(&mut out, &t, &all[&t]);
    out.push_str(", \"referenced_type_descriptions\": [");
    let mut first = true;
    for (name, fields) in &all {
        if *name == t {
            continue;
        }
        if !first {
            out.push_str(", ");
        }
        first = false;
        struct_json(&mut out, name, fields);
    }
    out.push_str("]}");
    Ok(out)
}

/// The RIHS01 hash (`RIHS01_<64 hex digits>`) of `type_name`, resolving definitions with
/// `lookup` (for types beyond the built-in ones).
pub fn rihs01_with<'l>(type_name: &str, lookup: &dyn Fn(&str) -> Option<&'l str>) -> Result<String, DefError> {
    let json = type_description_json_with(type_name, lookup)?;
    let digest = Sha256::digest(json.as_bytes());
    let mut s = String::with_capacity(71);
    s.push_str("RIHS01_");
    for b in digest {
        let _ = write!(s, "{b:02x}");
    }
    Ok(s)
}

/// The RIHS01 hash of a built-in type (see [`DEFINITIONS`]).
pub fn rihs01(type_name: &str) -> Result<String, DefError> {
    rihs01_with(type_name, &definition)
}

/// The ROS 2 spelling of a nested type in a concatenated definition (`geometry_msgs/Point`).
fn short_name(t: &str) -> String {
    t.replacen("/msg/", "/", 1)
}

/// The full concatenated definition of a built-in type, as rosbag2 stores it in MCAP `ros2msg`
/// schemas and as ROS 1 connection records carry it: the type's text, then for every type it
/// refers to (depth first, each once) a line of 80 `=`, `MSG: pkg/Type` and its text.
pub fn full_definition(type_name: &str) -> Result<String, DefError> {
    let t = crate::normalize_type(type_name);
    let mut seen = Vec::new();
    let mut order = Vec::new();
    fn walk(t: &str, seen: &mut Vec<String>, order: &mut Vec<String>) -> Result<(), DefError> {
        let text = definition(t).ok_or_else(|| DefError {
            type_name: t.to_string(),
            line: 0,
            detail: "no definition".into(),
        })?;
        for f in parse_msg(t, text)? {
            if let BaseType::Nested(n) = f.base {
                if !seen.contains(&n) {
                    seen.push(n.clone());
                    order.push(n.clone());
                    walk(&n, seen, order)?;
                }
            }
        }
        Ok(())
    }
    seen.push(t.clone());
    walk(&t, &mut seen, &mut order)?;
    let mut out = definition(&t).unwrap_or_default().to_string();
    for n in order {
        out.push_str(&"=".repeat(80));
        out.push('\n');
        let _ = writeln!(out, "MSG: {}", short_name(&n));
        out.push_str(definition(&n).unwrap_or_default());
    }
    Ok(out)
}
