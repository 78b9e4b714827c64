//! Encode and decode of syncscan wire messages (`syncscan_core::wire`), the format every
//! syncscan tool puts in a Multi-Buffer entry.
//!
//! Decoding returns a dict of the header fields and the payload's scalars; arrays are returned
//! as read-only numpy views of the decoded buffer (an `Entry` or any bytes-like object) at the
//! payload's offset, so a range image decoded from an entry is still zero-copy.

use crate::error::{DecodeError, EncodeError};
use pyo3::buffer::{Element, PyBuffer};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use syncscan_core::wire::{self, Message, Meta, PoseMsg, SyncPulse};
use syncscan_core::{ImageView, PixelFormat, PointBatchView, Pose, RangeImageView, Stamp, SyncKind};

pub(crate) fn sync_kind(name: &str) -> PyResult<SyncKind> {
    SyncKind::from_name(name)
        .ok_or_else(|| PyValueError::new_err(format!("sync must be h_synced, s_synced or unsynced, got {name:?}")))
}

pub(crate) fn sync_name(kind: SyncKind) -> &'static str {
    kind.name()
}

/// The wire name of a pixel format (the spelling `encode_image(format=...)` takes).
pub(crate) fn format_name(f: PixelFormat) -> &'static str {
    match f {
        PixelFormat::Mono8 => "mono8",
        PixelFormat::Mono16 => "mono16",
        PixelFormat::Rgb8 => "rgb8",
        _ => "bgr8",
    }
}

fn contiguous<T: Element>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(PyBuffer<T>, Vec<usize>)> {
    let buffer = PyBuffer::<T>::get(obj)
        .map_err(|e| PyTypeError::new_err(format!("{what}: wrong dtype or not a buffer ({e})")))?;
    if !buffer.is_c_contiguous() {
        return Err(PyValueError::new_err(format!("{what} must be C-contiguous")));
    }
    let shape = buffer.shape().to_vec();
    Ok((buffer, shape))
}

fn finish<'py>(py: Python<'py>, msg: &Message<'_>, meta: &Meta) -> PyResult<Bound<'py, PyBytes>> {
    let buf = wire::encode_to_buf(msg, meta).map_err(|e| EncodeError::new_err(e.to_string()))?;
    Ok(PyBytes::new(py, buf.as_slice()))
}

/// Encodes `ranges`, an `(nu, nv)` float32 range image (metres, NaN = no return), as a wire
/// message. Every encoder takes the header fields `sensor_id`, `sequence`, `stamp_ns` (ns of the
/// global clock) and `sync` (`"h_synced"`, `"s_synced"`, `"unsynced"`), and returns `bytes`;
/// `TypeError` for a wrong dtype, `ValueError` for a wrong shape or sync kind.
#[pyfunction]
#[pyo3(signature = (ranges, sensor_id = 0, sequence = 0, stamp_ns = 0, sync = "h_synced"))]
pub fn encode_range_image<'py>(
    py: Python<'py>,
    ranges: &Bound<'py, PyAny>,
    sensor_id: u32,
    sequence: u64,
    stamp_ns: i64,
    sync: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let (buffer, shape) = contiguous::<f32>(ranges, "ranges (float32)")?;
    let [nu, nv] = shape[..] else {
        return Err(PyValueError::new_err(format!(
            "ranges must be 2-D (nu, nv), got shape {shape:?}"
        )));
    };
    let data = buffer.to_vec(py)?;
    let view = RangeImageView::new(nu as u32, nv as u32, &data).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let meta = Meta {
        sensor_id,
        sequence,
        stamp: Stamp::from_nanos(stamp_ns),
        sync: sync_kind(sync)?,
    };
    finish(py, &Message::RangeImage(view), &meta)
}

/// Encodes `matrix`, a 4x4 float64 homogeneous `world_T_local` pose, with its `quality` in
/// [0, 1]; header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for
/// `encode_range_image`. `ValueError` for a matrix that is not 4x4 or not rigid.
#[pyfunction]
#[pyo3(signature = (matrix, quality = 1.0, sensor_id = 0, sequence = 0, stamp_ns = 0, sync = "h_synced"))]
pub fn encode_pose<'py>(
    py: Python<'py>,
    matrix: &Bound<'py, PyAny>,
    quality: f32,
    sensor_id: u32,
    sequence: u64,
    stamp_ns: i64,
    sync: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let (buffer, shape) = contiguous::<f64>(matrix, "pose (float64)")?;
    if shape != [4, 4] {
        return Err(PyValueError::new_err(format!("pose must be 4x4, got shape {shape:?}")));
    }
    let m: [f64; 16] = buffer.to_vec(py)?.try_into().expect("16 elements");
    let pose = Pose::from_row_major(&m).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let meta = Meta {
        sensor_id,
        sequence,
        stamp: Stamp::from_nanos(stamp_ns),
        sync: sync_kind(sync)?,
    };
    finish(
        py,
        &Message::Pose(PoseMsg {
            quality,
            world_t_local: pose,
        }),
        &meta,
    )
}

/// Encodes `data` (any bytes-like object) as an opaque-bytes wire message; header fields
/// `sensor_id`, `sequence`, `stamp_ns`, `sync` as for `encode_range_image`.
#[pyfunction]
#[pyo3(signature = (data, sensor_id = 0, sequence = 0, stamp_ns = 0, sync = "h_synced"))]
pub fn encode_bytes<'py>(
    py: Python<'py>,
    data: &Bound<'py, PyAny>,
    sensor_id: u32,
    sequence: u64,
    stamp_ns: i64,
    sync: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let (buffer, _) = contiguous::<u8>(data, "data (bytes)")?;
    let bytes = buffer.to_vec(py)?;
    let meta = Meta {
        sensor_id,
        sequence,
        stamp: Stamp::from_nanos(stamp_ns),
        sync: sync_kind(sync)?,
    };
    finish(py, &Message::Bytes(&bytes), &meta)
}

fn meta(sensor_id: u32, sequence: u64, stamp_ns: i64, sync: &str) -> PyResult<Meta> {
    Ok(Meta {
        sensor_id,
        sequence,
        stamp: Stamp::from_nanos(stamp_ns),
        sync: sync_kind(sync)?,
    })
}

/// Encodes a camera image: `pixels` is `(h, w, 3)` uint8 for `rgb8`/`bgr8`, `(h, w)` (or
/// `(h, w, 1)`) uint8 for `mono8`, `(h, w)` uint16 for `mono16`; rows are packed (stride = width
/// times bytes per pixel). Header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for
/// `encode_range_image`. `TypeError` for another dtype, `ValueError` for another shape or format.
#[pyfunction]
#[pyo3(signature = (pixels, format = "rgb8", sensor_id = 0, sequence = 0, stamp_ns = 0, sync = "h_synced"))]
pub fn encode_image<'py>(
    py: Python<'py>,
    pixels: &Bound<'py, PyAny>,
    format: &str,
    sensor_id: u32,
    sequence: u64,
    stamp_ns: i64,
    sync: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let fmt = match format {
        "mono8" => PixelFormat::Mono8,
        "mono16" => PixelFormat::Mono16,
        "rgb8" => PixelFormat::Rgb8,
        "bgr8" => PixelFormat::Bgr8,
        other => {
            return Err(PyValueError::new_err(format!(
                "format must be mono8, mono16, rgb8 or bgr8, got {other:?}"
            )))
        }
    };
    let (data, shape): (Vec<u8>, Vec<usize>) = if fmt == PixelFormat::Mono16 {
        let (b, shape) = contiguous::<u16>(pixels, "pixels (uint16 for mono16)")?;
        let v = b.to_vec(py)?;
        (v.iter().flat_map(|p| p.to_le_bytes()).collect(), shape)
    } else {
        let (b, shape) = contiguous::<u8>(pixels, "pixels (uint8)")?;
        (b.to_vec(py)?, shape)
    };
    let channels = fmt.channels();
    let (h, w) = match (&shape[..], channels) {
        ([h, w], 1) | ([h, w, 1], 1) | ([h, w, 3], 3) => (*h, *w),
        _ => {
            return Err(PyValueError::new_err(format!(
                "{format} pixels must be {}, got shape {shape:?}",
                if channels == 3 { "(h, w, 3)" } else { "(h, w)" }
            )))
        }
    };
    let too_large = || PyValueError::new_err(format!("image of {w} x {h} pixels is too large"));
    let (wu, hu) = (
        u32::try_from(w).map_err(|_| too_large())?,
        u32::try_from(h).map_err(|_| too_large())?,
    );
    let stride = u32::try_from(w * fmt.bytes_per_pixel()).map_err(|_| too_large())?;
    let view = ImageView::new(wu, hu, stride, fmt, &data).map_err(|e| PyValueError::new_err(e.to_string()))?;
    finish(py, &Message::Image(view), &meta(sensor_id, sequence, stamp_ns, sync)?)
}

/// Encodes a batch of world `points` (`(n, 3)` float32) with the sensor `origin` (3 floats);
/// header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for `encode_range_image`.
#[pyfunction]
#[pyo3(signature = (points, origin = (0.0, 0.0, 0.0), sensor_id = 0, sequence = 0, stamp_ns = 0, sync = "h_synced"), text_signature = "(points, origin=(0.0, 0.0, 0.0), sensor_id=0, sequence=0, stamp_ns=0, sync='h_synced')")]
pub fn encode_points<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    origin: (f64, f64, f64),
    sensor_id: u32,
    sequence: u64,
    stamp_ns: i64,
    sync: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let (buffer, shape) = contiguous::<f32>(points, "points (float32)")?;
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "points must be (n, 3), got shape {shape:?}"
        )));
    }
    let flat = buffer.to_vec(py)?;
    let pts: Vec<[f32; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let batch = PointBatchView {
        origin: [origin.0, origin.1, origin.2],
        points: &pts,
    };
    finish(
        py,
        &Message::PointBatch(batch),
        &meta(sensor_id, sequence, stamp_ns, sync)?,
    )
}

/// Encodes a sync bridge pulse: its `index` and `global_time_ns`, its instant on the global
/// clock; header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for `encode_range_image`.
#[pyfunction]
#[pyo3(signature = (index, global_time_ns, sensor_id = 0, sequence = 0, stamp_ns = 0, sync = "h_synced"))]
pub fn encode_sync_pulse<'py>(
    py: Python<'py>,
    index: u64,
    global_time_ns: i64,
    sensor_id: u32,
    sequence: u64,
    stamp_ns: i64,
    sync: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let pulse = SyncPulse {
        index,
        global_time: Stamp::from_nanos(global_time_ns),
    };
    finish(
        py,
        &Message::SyncPulse(pulse),
        &meta(sensor_id, sequence, stamp_ns, sync)?,
    )
}

/// Decodes `bytes` (a whole message) into a dict: header fields (`type`, `sensor_id`,
/// `sequence`, `stamp_ns`, `sync`, `payload_len`) plus per-type fields. Array payloads are
/// described by `(dtype, shape, offset)` in `array` for the caller to view (see
/// `Entry.message()` / `syncscan.decode`). Raises `DecodeError` for a bad message.
pub fn decode_dict<'py>(py: Python<'py>, bytes: &[u8]) -> PyResult<Bound<'py, PyDict>> {
    let (header, msg) = wire::decode(bytes).map_err(|e| DecodeError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    d.set_item("type", header.msg_type.name())?;
    d.set_item("sensor_id", header.meta.sensor_id)?;
    d.set_item("sequence", header.meta.sequence)?;
    d.set_item("stamp_ns", header.meta.stamp.nanos())?;
    d.set_item("sync", sync_name(header.meta.sync))?;
    d.set_item("payload_len", header.payload_len)?;
    let base = bytes.as_ptr() as usize;
    let offset_of = |p: *const u8| (p as usize) - base;
    match &msg {
        Message::RangeImage(r) => {
            d.set_item("nu", r.nu())?;
            d.set_item("nv", r.nv())?;
            let off = offset_of(r.data().as_ptr() as *const u8);
            d.set_item("array", ("float32", vec![r.nu() as usize, r.nv() as usize], off))?;
        }
        Message::Pose(p) => {
            d.set_item("quality", p.quality)?;
            d.set_item("matrix", crate::np::pose(py, &p.world_t_local)?)?;
        }
        Message::Image(im) => {
            d.set_item("width", im.width)?;
            d.set_item("height", im.height)?;
            d.set_item("stride", im.stride)?;
            d.set_item("format", format_name(im.format))?;
            d.set_item("array", ("uint8", vec![im.data.len()], offset_of(im.data.as_ptr())))?;
        }
        Message::PointBatch(pb) => {
            d.set_item("origin", crate::np::from_slice(py, "float64", &[3], &pb.origin)?)?;
            let off = offset_of(pb.points.as_ptr() as *const u8);
            d.set_item("array", ("float32", vec![pb.points.len(), 3], off))?;
        }
        Message::SyncPulse(s) => {
            d.set_item("index", s.index)?;
            d.set_item("global_time_ns", s.global_time.nanos())?;
        }
        Message::Bytes(b) => {
            d.set_item("array", ("uint8", vec![b.len()], offset_of(b.as_ptr())))?;
        }
        Message::SensorInfo(info) => {
            d.set_item("id", info.id)?;
            d.set_item("name", info.name.clone())?;
            d.set_item("kind", info.kind.name())?;
            d.set_item("latency_ns", info.latency_ns)?;
            d.set_item("local_t_sensor", crate::np::pose(py, &info.local_t_sensor)?)?;
            d.set_item(
                "info",
                crate::model::SensorInfo {
                    inner: info.clone().into_owned(),
                },
            )?;
        }
        #[allow(unreachable_patterns)]
        _ => {}
    }
    Ok(d)
}

/// Decodes `data`, a whole message in any bytes-like object (copying it once), into a dict:
/// the header fields (`type`, `sensor_id`, `sequence`, `stamp_ns`, `sync`, `payload_len`) and
/// the type's fields (`array` the payload as a numpy array). See `Entry.message()` for the
/// zero-copy path on an entry. Raises `DecodeError` for a bad message.
#[pyfunction]
pub fn decode_message<'py>(py: Python<'py>, data: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
    let (buffer, _) = contiguous::<u8>(data, "message (bytes)")?;
    // Copy into 8-aligned memory: the decoder views arrays in place and needs their alignment.
    let aligned = wire::AlignedBuf::from_bytes(&buffer.to_vec(py)?);
    let d = decode_dict(py, aligned.as_slice())?;
    if let Some(spec) = d.get_item("array")? {
        let (dtype, shape, offset): (String, Vec<usize>, usize) = spec.extract()?;
        let numpy = py.import("numpy")?;
        let bytes = PyBytes::new(py, aligned.as_slice());
        let kwargs = PyDict::new(py);
        kwargs.set_item("dtype", &dtype)?;
        kwargs.set_item("count", shape.iter().product::<usize>())?;
        kwargs.set_item("offset", offset)?;
        let flat = numpy.getattr("frombuffer")?.call((bytes,), Some(&kwargs))?;
        d.set_item(
            "array",
            flat.call_method1("reshape", (pyo3::types::PyTuple::new(py, &shape)?,))?,
        )?;
    }
    Ok(d)
}
