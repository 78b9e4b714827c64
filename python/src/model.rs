//! `RangeModel` (every variant), `CameraModel`, `SensorInfo` (built, encoded, decoded, or read
//! from a topic's companion buffer `<topic>.info`) and the mapping of range images to 3D points.

use crate::error::{DecodeError, EncodeError, SegmentTimeoutError, ToPyErr};
use crate::np;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::time::Instant;
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{range, MappingError, Pose, RangeImageView, SensorKind, SensorModel, Stamp};

/// A string as Python's `repr` writes it (single quotes).
pub(crate) fn py_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('\'');
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\'' => out.push_str("\\'"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => out.push_str(&format!("\\x{:02x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('\'');
    out
}

/// `True`/`False`.
pub(crate) fn py_bool(b: bool) -> &'static str {
    if b {
        "True"
    } else {
        "False"
    }
}

fn mapping_err(e: MappingError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// How the cells of a range image map to rays in the sensor frame.
///
/// Made by `RangeModel.pinhole(...)`, `.polar(...)`, `.light_plane(...)` or `.ray_table(...)`;
/// `map_to_sensor(ranges)` and `map_to_world(ranges, world_T_sensor)` turn an `(nu, nv)` float32
/// range image (a numpy array, also a zero-copy entry view) into an `(n, 3)` float32 array of
/// the valid cells' points, row-major. Cell `(i, j)` is row `i` of `nu`, column `j` of `nv`.
#[pyclass(module = "syncscan._syncscan", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct RangeModel {
    pub(crate) inner: range::RangeModel,
}

impl RangeModel {
    fn checked(inner: range::RangeModel) -> PyResult<RangeModel> {
        if !matches!(inner, range::RangeModel::RayTable(_)) {
            inner.validate(1, 1).map_err(mapping_err)?;
        }
        Ok(RangeModel { inner })
    }
}

/// The `(nu, nv)` view of a float32 range image argument.
fn with_ranges<R>(
    py: Python<'_>,
    ranges: &Bound<'_, PyAny>,
    f: impl FnOnce(RangeImageView<'_>) -> PyResult<R>,
) -> PyResult<R> {
    let (buffer, shape) = np::input::<f32>(ranges, "ranges (float32)")?;
    let [nu, nv] = shape[..] else {
        return Err(PyValueError::new_err(format!(
            "ranges must be 2-D (nu, nv), got shape {shape:?}"
        )));
    };
    let (nu, nv) = match (u32::try_from(nu), u32::try_from(nv)) {
        (Ok(a), Ok(b)) => (a, b),
        _ => {
            return Err(PyValueError::new_err(format!(
                "range image of {nu} x {nv} cells is too large"
            )))
        }
    };
    let _ = py;
    // SAFETY: `PyBuffer::<f32>::get` checked the format, item size and alignment, and the buffer
    // is C-contiguous (checked in `np::input`), so `buf_ptr` points to `item_count` readable f32.
    // `buffer` holds an export for the whole call, so the exporter cannot free or resize it; the
    // GIL is held throughout (no release below), so no Python thread writes it meanwhile.
    let data = unsafe { std::slice::from_raw_parts(buffer.buf_ptr() as *const f32, buffer.item_count()) };
    let view = RangeImageView::new(nu, nv, data).map_err(mapping_err)?;
    f(view)
}

/// Maps `ranges` with `world_t_sensor` (identity: sensor frame) into a new `(n, 3)` array.
pub(crate) fn map_points<'py>(
    py: Python<'py>,
    model: &range::RangeModel,
    ranges: &Bound<'py, PyAny>,
    world_t_sensor: Option<&Pose>,
) -> PyResult<Bound<'py, PyAny>> {
    with_ranges(py, ranges, |view| {
        model.validate(view.nu(), view.nv()).map_err(mapping_err)?;
        let cells = view.data().len();
        let out = np::empty(py, "float32", &[cells, 3])?;
        let n = {
            let buffer = pyo3::buffer::PyBuffer::<f32>::get(&out)?;
            if buffer.readonly() || !buffer.is_c_contiguous() || buffer.item_count() != cells * 3 {
                return Err(PyValueError::new_err("numpy.empty gave an unusable array"));
            }
            // SAFETY: `out` is a fresh, writable, C-contiguous float32 array of `cells * 3` items
            // (checked above; PyBuffer checked alignment) that no other code references yet, and
            // `buffer` keeps it exported (not resizable) while the slice lives; `[f32; 3]` has
            // the alignment of f32 and no padding, so the cast covers exactly those items.
            let slice = unsafe { std::slice::from_raw_parts_mut(buffer.buf_ptr() as *mut [f32; 3], cells) };
            match world_t_sensor {
                Some(pose) => range::map_to_world(model, view, pose, slice),
                None => range::map_to_sensor(model, view, slice),
            }
            .map_err(mapping_err)?
        };
        if n == cells {
            return Ok(out);
        }
        // Shrink in place to the valid points (no other reference to `out` exists).
        let kwargs = PyDict::new(py);
        kwargs.set_item("refcheck", false)?;
        out.call_method("resize", ((n, 3),), Some(&kwargs))?;
        Ok(out)
    })
}

fn vec3(v: &[f64]) -> PyResult<[f64; 3]> {
    v.try_into()
        .map_err(|_| PyValueError::new_err(format!("expected 3 values, got {}", v.len())))
}

fn rays(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f32; 3]>> {
    let (buffer, shape) = np::input::<f32>(obj, &format!("{what} (float32)"))?;
    if shape.len() != 2 || shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{what} must be (n, 3), got shape {shape:?}"
        )));
    }
    Ok(buffer.to_vec(py)?.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

#[pymethods]
impl RangeModel {
    /// A pinhole camera (ToF, stereo, structured light): cell `(i, j)` looks along
    /// `((j - cx) / fx, (i - cy) / fy, 1)`; `z_depth` means ranges are z-depths, not distances
    /// along the ray. `ValueError` for zero or non-finite focal lengths.
    #[staticmethod]
    #[pyo3(signature = (fx, fy, cx, cy, z_depth = false))]
    fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64, z_depth: bool) -> PyResult<RangeModel> {
        RangeModel::checked(range::RangeModel::Pinhole {
            fx,
            fy,
            cx,
            cy,
            z_depth,
        })
    }

    /// A scanning line in the sensor's x-y plane: cell `k = i * nv + j` looks along
    /// `(cos a, sin a, 0)` with `a = angle0 + k * step` (radians).
    #[staticmethod]
    fn polar(angle0: f64, step: f64) -> PyResult<RangeModel> {
        RangeModel::checked(range::RangeModel::Polar { angle0, step })
    }

    /// A laser stripe profiler: a camera (`fx`, `cx`, looking along z) sees the laser plane
    /// `normal . p = offset`; column `j`'s ray is the line where the column's plane of rays cuts
    /// the laser plane.
    #[staticmethod]
    fn light_plane(fx: f64, cx: f64, normal: Vec<f64>, offset: f64) -> PyResult<RangeModel> {
        RangeModel::checked(range::RangeModel::LightPlane {
            fx,
            cx,
            normal: vec3(&normal)?,
            offset,
        })
    }

    /// Fully generic per-cell rays: `origins` and unit `dirs` are `(nu * nv, 3)` float32 arrays,
    /// row-major; `z_depth` means ranges are depths along z (`p = o + d / r.z * r`).
    #[staticmethod]
    #[pyo3(signature = (origins, dirs, z_depth = false))]
    fn ray_table(
        py: Python<'_>,
        origins: &Bound<'_, PyAny>,
        dirs: &Bound<'_, PyAny>,
        z_depth: bool,
    ) -> PyResult<RangeModel> {
        let origins = rays(py, origins, "origins")?;
        let dirs = rays(py, dirs, "dirs")?;
        if origins.len() != dirs.len() {
            return Err(PyValueError::new_err(format!(
                "ray table has {} origins but {} directions",
                origins.len(),
                dirs.len()
            )));
        }
        Ok(RangeModel {
            inner: range::RangeModel::RayTable(range::RayTable { origins, dirs, z_depth }),
        })
    }

    /// `pinhole`, `polar`, `light_plane` or `ray_table`.
    #[getter]
    fn kind(&self) -> &'static str {
        match &self.inner {
            range::RangeModel::Pinhole { .. } => "pinhole",
            range::RangeModel::Polar { .. } => "polar",
            range::RangeModel::LightPlane { .. } => "light_plane",
            _ => "ray_table",
        }
    }

    /// The parameters as a dict (a ray table's `origins`/`dirs` as `(n, 3)` float32 arrays).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        match &self.inner {
            range::RangeModel::Pinhole {
                fx,
                fy,
                cx,
                cy,
                z_depth,
            } => {
                d.set_item("fx", fx)?;
                d.set_item("fy", fy)?;
                d.set_item("cx", cx)?;
                d.set_item("cy", cy)?;
                d.set_item("z_depth", z_depth)?;
            }
            range::RangeModel::Polar { angle0, step } => {
                d.set_item("angle0", angle0)?;
                d.set_item("step", step)?;
            }
            range::RangeModel::LightPlane { fx, cx, normal, offset } => {
                d.set_item("fx", fx)?;
                d.set_item("cx", cx)?;
                d.set_item("normal", normal.to_vec())?;
                d.set_item("offset", offset)?;
            }
            range::RangeModel::RayTable(t) => {
                d.set_item("origins", np::points(py, &t.origins)?)?;
                d.set_item("dirs", np::points(py, &t.dirs)?)?;
                d.set_item("z_depth", t.z_depth)?;
            }
            _ => {}
        }
        Ok(d)
    }

    /// Whether ranges are z-depths rather than distances along the ray.
    #[getter]
    fn z_depth(&self) -> bool {
        self.inner.is_z_depth()
    }

    /// Checks the model for an `nu x nv` grid (a ray table must have `nu * nv` cells);
    /// `ValueError` otherwise.
    fn validate(&self, nu: u32, nv: u32) -> PyResult<()> {
        self.inner.validate(nu, nv).map_err(mapping_err)
    }

    /// The ray `(origin, unit direction)` of cell `(i, j)` in a grid of `nv` columns, or `None`
    /// where the model has no ray (a light-plane column parallel to the plane, outside a table).
    fn ray(&self, i: u32, j: u32, nv: u32) -> Option<([f64; 3], [f64; 3])> {
        self.inner.ray(i, j, nv)
    }

    /// The equal ray table for an `nu x nv` grid.
    fn to_ray_table(&self, nu: u32, nv: u32) -> PyResult<RangeModel> {
        Ok(RangeModel {
            inner: range::RangeModel::RayTable(self.inner.to_ray_table(nu, nv).map_err(mapping_err)?),
        })
    }

    /// The valid cells of a range image as points in the sensor frame, row-major.
    ///
    /// Args:
    ///     ranges: `(nu, nv)` float32 (a numpy array or an entry's view).
    ///
    /// Returns:
    ///     numpy.ndarray: `(n, 3)` float32, a new array.
    ///
    /// Raises:
    ///     TypeError: another dtype.
    ///     ValueError: not 2-D, or a ray table of another size.
    fn map_to_sensor<'py>(&self, py: Python<'py>, ranges: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        map_points(py, &self.inner, ranges, None)
    }

    /// The valid cells as world points, `p_w = world_T_sensor * p_s`, row-major.
    ///
    /// Args:
    ///     ranges: `(nu, nv)` float32 (a numpy array or an entry's view).
    ///     world_t_sensor: 4x4 float64 rigid transform.
    ///
    /// Returns:
    ///     numpy.ndarray: `(n, 3)` float32, a new array.
    ///
    /// Raises:
    ///     TypeError: another dtype.
    ///     ValueError: a wrong shape or a transform that is not rigid.
    fn map_to_world<'py>(
        &self,
        py: Python<'py>,
        ranges: &Bound<'py, PyAny>,
        world_t_sensor: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let pose = np::to_pose(py, world_t_sensor, "world_t_sensor")?;
        map_points(py, &self.inner, ranges, Some(&pose))
    }

    /// World points from the pose sensor's pose and the calibration:
    /// `world_T_sensor = world_T_local * local_T_sensor`.
    ///
    /// Args:
    ///     ranges: `(nu, nv)` float32.
    ///     world_t_local: the pose sensor's 4x4 float64 `world_T_local`.
    ///     local_t_sensor: the calibrated 4x4 float64 `local_T_sensor`.
    ///
    /// Returns:
    ///     numpy.ndarray: `(n, 3)` float32 world points.
    ///
    /// Raises:
    ///     TypeError: another dtype.
    ///     ValueError: a wrong shape or a transform that is not rigid.
    fn map_to_world_via<'py>(
        &self,
        py: Python<'py>,
        ranges: &Bound<'py, PyAny>,
        world_t_local: &Bound<'py, PyAny>,
        local_t_sensor: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let wl = np::to_pose(py, world_t_local, "world_t_local")?;
        let ls = np::to_pose(py, local_t_sensor, "local_t_sensor")?;
        map_points(py, &self.inner, ranges, Some(&wl.compose(&ls)))
    }

    pub(crate) fn __repr__(&self) -> String {
        match &self.inner {
            range::RangeModel::RayTable(t) => {
                format!(
                    "RangeModel.ray_table(<{} rays>, z_depth={})",
                    t.origins.len(),
                    py_bool(t.z_depth)
                )
            }
            range::RangeModel::Pinhole {
                fx,
                fy,
                cx,
                cy,
                z_depth,
            } => {
                format!(
                    "RangeModel.pinhole(fx={fx}, fy={fy}, cx={cx}, cy={cy}, z_depth={})",
                    py_bool(*z_depth)
                )
            }
            range::RangeModel::Polar { angle0, step } => format!("RangeModel.polar(angle0={angle0}, step={step})"),
            range::RangeModel::LightPlane { fx, cx, normal, offset } => format!(
                "RangeModel.light_plane(fx={fx}, cx={cx}, normal=[{}, {}, {}], offset={offset})",
                normal[0], normal[1], normal[2]
            ),
            _ => "RangeModel(<unknown kind>)".to_owned(),
        }
    }
}

/// Pinhole intrinsics of a camera (pixels); lens distortion is assumed removed by the driver.
///
/// Args:
///     width: image width, pixels.
///     height: image height, pixels.
///     fx: focal length along x, pixels.
///     fy: focal length along y, pixels.
///     cx: principal point x, pixels.
///     cy: principal point y, pixels.
///
/// Raises:
///     ValueError: a non-finite intrinsic or a zero focal length.
#[pyclass(module = "syncscan._syncscan", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct CameraModel {
    inner: syncscan_core::CameraModel,
}

#[pymethods]
impl CameraModel {
    /// A camera of `width` x `height` pixels with focal lengths `fx`, `fy` and principal point
    /// `cx`, `cy`.
    #[new]
    fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> PyResult<CameraModel> {
        if ![fx, fy, cx, cy].iter().all(|v| v.is_finite()) || fx == 0.0 || fy == 0.0 {
            return Err(PyValueError::new_err(
                "camera needs finite intrinsics and non-zero focal lengths",
            ));
        }
        Ok(CameraModel {
            inner: syncscan_core::CameraModel {
                width,
                height,
                fx,
                fy,
                cx,
                cy,
            },
        })
    }

    /// Image width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }
    /// Image height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }
    /// Focal length along x, pixels.
    #[getter]
    fn fx(&self) -> f64 {
        self.inner.fx
    }
    /// Focal length along y, pixels.
    #[getter]
    fn fy(&self) -> f64 {
        self.inner.fy
    }
    /// Principal point x, pixels.
    #[getter]
    fn cx(&self) -> f64 {
        self.inner.cx
    }
    /// Principal point y, pixels.
    #[getter]
    fn cy(&self) -> f64 {
        self.inner.cy
    }

    /// Pixel coordinates `(u, v)` of a point `p` (3 floats, camera frame, z forward), `None`
    /// behind the camera. `ValueError` for a `p` of another length.
    fn project(&self, p: Vec<f64>) -> PyResult<Option<(f64, f64)>> {
        Ok(self.inner.project(vec3(&p)?))
    }

    pub(crate) fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "CameraModel(width={}, height={}, fx={}, fy={}, cx={}, cy={})",
            c.width, c.height, c.fx, c.fy, c.cx, c.cy
        )
    }
}

/// Everything a consumer must know about the sensor behind a stream: id, name, kind, sync
/// kind, latency, the calibrated `local_T_sensor` and the measurement model (a `RangeModel`
/// with its `nu x nv` grid, a `CameraModel`, or none).
///
/// A stream's `SensorInfo` is published in its companion buffer `<topic>.info`;
/// `SensorInfo.read(topic)` reads it, `encode()`/`SensorInfo.decode()` give the wire message.
///
/// Args:
///     id: the sensor id (the wire header's `sensor_id` of its stream).
///     name: the sensor's name (at most 255 bytes).
///     kind: `"range"`, `"pose"` or `"image"`.
///     sync: `"h_synced"`, `"s_synced"` or `"unsynced"`.
///     latency_ns: calibrated constant latency, nanoseconds.
///     local_t_sensor: 4x4 float64 rigid transform (default identity).
///     model: a `RangeModel` (then `nu`, `nv` give the grid and `kind` should be `"range"`),
///         a `CameraModel`, or `None`.
///     nu: rows of a range sensor's grid.
///     nv: columns of a range sensor's grid.
///
/// Raises:
///     ValueError: bad values (a long name, an unknown kind or sync, a model that does not fit
///         the grid, a non-rigid transform).
///     TypeError: a wrong model type.
#[pyclass(module = "syncscan._syncscan", frozen)]
#[derive(Clone)]
pub struct SensorInfo {
    pub(crate) inner: syncscan_core::SensorInfo,
}

fn kind_of(name: &str) -> PyResult<SensorKind> {
    match name {
        "range" => Ok(SensorKind::Range),
        "pose" => Ok(SensorKind::Pose),
        "image" => Ok(SensorKind::Image),
        _ => Err(PyValueError::new_err(format!(
            "kind must be range, pose or image, got {name:?}"
        ))),
    }
}

impl SensorInfo {
    fn from_bytes(bytes: &[u8]) -> PyResult<SensorInfo> {
        let (_, msg) = wire::decode(bytes).map_err(|e| DecodeError::new_err(e.to_string()))?;
        match msg {
            Message::SensorInfo(info) => Ok(SensorInfo {
                inner: info.into_owned(),
            }),
            other => Err(DecodeError::new_err(format!(
                "expected a sensor_info message, got {}",
                other.msg_type().name()
            ))),
        }
    }
}

#[pymethods]
impl SensorInfo {
    /// Describes a sensor. `model` is a `RangeModel` (then `nu`, `nv` give the grid and `kind`
    /// should be `"range"`), a `CameraModel`, or `None`; `local_t_sensor` a 4x4 float64 rigid
    /// transform (default identity). `ValueError` for bad values (a name over 255 bytes, a model
    /// that does not fit the grid, a non-rigid transform), `TypeError` for a wrong model type.
    #[new]
    #[pyo3(signature = (id, name, kind, sync = "h_synced", latency_ns = 0, local_t_sensor = None, model = None, nu = None, nv = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        id: u32,
        name: String,
        kind: &str,
        sync: &str,
        latency_ns: i64,
        local_t_sensor: Option<&Bound<'_, PyAny>>,
        model: Option<&Bound<'_, PyAny>>,
        nu: Option<u32>,
        nv: Option<u32>,
    ) -> PyResult<SensorInfo> {
        if name.len() > wire::sensor_info::MAX_NAME {
            return Err(PyValueError::new_err(format!(
                "sensor name is {} bytes, at most {} allowed",
                name.len(),
                wire::sensor_info::MAX_NAME
            )));
        }
        let model = match model {
            None => SensorModel::None,
            Some(m) if m.is_none() => SensorModel::None,
            Some(m) => {
                if let Ok(r) = m.downcast::<RangeModel>() {
                    let (Some(nu), Some(nv)) = (nu, nv) else {
                        return Err(PyValueError::new_err("a range model needs the grid: nu and nv"));
                    };
                    let model = r.get().inner.clone();
                    model.validate(nu, nv).map_err(mapping_err)?;
                    SensorModel::Range { nu, nv, model }
                } else if let Ok(c) = m.downcast::<CameraModel>() {
                    SensorModel::Camera(c.get().inner)
                } else {
                    return Err(PyTypeError::new_err(format!(
                        "model must be a RangeModel, a CameraModel or None, got {}",
                        m.get_type()
                    )));
                }
            }
        };
        Ok(SensorInfo {
            inner: syncscan_core::SensorInfo {
                id,
                name,
                kind: kind_of(kind)?,
                sync: crate::wire::sync_kind(sync)?,
                latency_ns,
                local_t_sensor: np::to_pose_or_identity(py, local_t_sensor, "local_t_sensor")?,
                model,
            },
        })
    }

    /// The wire message of this info (`sensor_id` = `id`, sync kind of the info), with the
    /// header's `sequence` and `stamp_ns`.
    #[pyo3(signature = (sequence = 0, stamp_ns = 0))]
    fn encode<'py>(&self, py: Python<'py>, sequence: u64, stamp_ns: i64) -> PyResult<Bound<'py, PyBytes>> {
        let meta = Meta {
            sensor_id: self.inner.id,
            sequence,
            stamp: Stamp::from_nanos(stamp_ns),
            sync: self.inner.sync,
        };
        let msg = Message::SensorInfo(std::borrow::Cow::Borrowed(&self.inner));
        let buf = wire::encode_to_buf(&msg, &meta).map_err(|e| EncodeError::new_err(e.to_string()))?;
        Ok(PyBytes::new(py, buf.as_slice()))
    }

    /// Decodes `data`, a `sensor_info` wire message (bytes-like or an `Entry`); `DecodeError`
    /// for anything else or a corrupt message.
    #[staticmethod]
    fn decode(py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<SensorInfo> {
        if let Ok(entry) = data.downcast::<crate::reader::Entry>() {
            return entry.try_borrow()?.with_bytes(py, SensorInfo::from_bytes);
        }
        let (buffer, _) = np::input::<u8>(data, "message (bytes)")?;
        let aligned = wire::AlignedBuf::from_bytes(&buffer.to_vec(py)?);
        SensorInfo::from_bytes(aligned.as_slice())
    }

    /// Reads the `SensorInfo` of stream `topic` from its companion buffer `<topic>.info`
    /// (`topic` may also name the `.info` buffer itself), waiting (GIL released, signals seen)
    /// for it to exist and hold an entry.
    ///
    /// Args:
    ///     topic: the stream's topic (or its `.info` topic).
    ///     timeout: seconds to wait; `None` or `inf` wait forever.
    ///
    /// Returns:
    ///     SensorInfo: the description published there.
    ///
    /// Raises:
    ///     SegmentTimeoutError: nothing appeared in time (also `TimeoutError`, `SegmentOpenError`).
    ///     SegmentOpenError: the buffer cannot be opened.
    ///     DecodeError: it holds something else.
    #[staticmethod]
    #[pyo3(signature = (topic, timeout = 5.0))]
    fn read(py: Python<'_>, topic: &str, timeout: Option<f64>) -> PyResult<SensorInfo> {
        let info_topic = if syncscan_core::info_parent(topic).is_some() {
            topic.to_owned()
        } else {
            syncscan_core::info_topic(topic)
        };
        let deadline = crate::reader::deadline(timeout)?;
        // Every wait runs without the GIL, in chunks, checking for Ctrl-C between them.
        let chunk = || match deadline {
            Some(d) => d
                .saturating_duration_since(Instant::now())
                .min(crate::reader::WAIT_CHUNK),
            None => crate::reader::WAIT_CHUNK,
        };
        let expired = || deadline.is_some_and(|d| Instant::now() >= d);
        let timed_out = |what: &str| {
            SegmentTimeoutError::new_err(format!(
                "{}: {what} within {} s",
                syncscan_shm::segment_path(&info_topic),
                timeout.unwrap_or(f64::INFINITY)
            ))
        };
        loop {
            let c = chunk();
            match py.allow_threads(|| syncscan_shm::wait_for_segment(&info_topic, c)) {
                Ok(()) => break,
                Err(
                    syncscan_shm::SegmentOpenError::DoesNotExist { .. }
                    | syncscan_shm::SegmentOpenError::NotInitialized { .. },
                ) if expired() => return Err(timed_out("the buffer did not appear")),
                Err(
                    syncscan_shm::SegmentOpenError::DoesNotExist { .. }
                    | syncscan_shm::SegmentOpenError::NotInitialized { .. },
                ) => py.check_signals()?,
                Err(e) => return Err(e.to_py()),
            }
        }
        let mut reader = syncscan_shm::LatestReader::open(&info_topic, Default::default()).map_err(ToPyErr::to_py)?;
        let found = loop {
            if let Some(lease) = reader.latest().map_err(ToPyErr::to_py)? {
                break Some(lease.bytes().to_vec());
            }
            if expired() {
                break None;
            }
            let c = chunk();
            let newer = py
                .allow_threads(|| reader.wait_newer(c).map(|l| l.map(|l| l.bytes().to_vec())))
                .map_err(ToPyErr::to_py)?;
            if newer.is_some() {
                break newer;
            }
            py.check_signals()?;
        };
        match found {
            Some(bytes) => SensorInfo::from_bytes(wire::AlignedBuf::from_bytes(&bytes).as_slice()),
            None => Err(timed_out("no sensor info was published")),
        }
    }

    /// The sensor id (the wire header's `sensor_id` of its stream).
    #[getter]
    fn id(&self) -> u32 {
        self.inner.id
    }
    /// The sensor's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }
    /// `range`, `pose` or `image`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind.name()
    }
    /// `h_synced`, `s_synced` or `unsynced`.
    #[getter]
    fn sync(&self) -> &'static str {
        crate::wire::sync_name(self.inner.sync)
    }
    /// Calibrated constant latency, nanoseconds.
    #[getter]
    fn latency_ns(&self) -> i64 {
        self.inner.latency_ns
    }
    /// `local_T_sensor` as a 4x4 float64 array.
    #[getter]
    fn local_t_sensor<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        np::pose(py, &self.inner.local_t_sensor)
    }
    /// The `RangeModel`, the `CameraModel`, or `None`.
    #[getter]
    fn model(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        Ok(match &self.inner.model {
            SensorModel::Range { model, .. } => Some(Py::new(py, RangeModel { inner: model.clone() })?.into_any()),
            SensorModel::Camera(c) => Some(Py::new(py, CameraModel { inner: *c })?.into_any()),
            _ => None,
        })
    }
    /// Rows of a range sensor's grid, else `None`.
    #[getter]
    fn nu(&self) -> Option<u32> {
        match &self.inner.model {
            SensorModel::Range { nu, .. } => Some(*nu),
            _ => None,
        }
    }
    /// Columns of a range sensor's grid, else `None`.
    #[getter]
    fn nv(&self) -> Option<u32> {
        match &self.inner.model {
            SensorModel::Range { nv, .. } => Some(*nv),
            _ => None,
        }
    }

    /// A range sensor's image `ranges` (`(nu, nv)` float32) as `(n, 3)` float32 points in the
    /// sensor frame. `ValueError` for a sensor without a range model or an image of another grid.
    fn map_to_sensor<'py>(&self, py: Python<'py>, ranges: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let model = self.range_model(ranges)?;
        map_points(py, model, ranges, None)
    }

    /// A range sensor's image `ranges` (`(nu, nv)` float32) as `(n, 3)` float32 world points
    /// given the pose sensor's `world_t_local` (4x4 float64): `world_T_sensor = world_T_local *
    /// local_T_sensor`. `ValueError` as for `map_to_sensor`, or for a non-rigid pose.
    fn map_to_world<'py>(
        &self,
        py: Python<'py>,
        ranges: &Bound<'py, PyAny>,
        world_t_local: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let model = self.range_model(ranges)?;
        let wl = np::to_pose(py, world_t_local, "world_t_local")?;
        map_points(py, model, ranges, Some(&wl.compose(&self.inner.local_t_sensor)))
    }

    /// Equal fields; `local_t_sensor` equal to 1e-9 (m, rad), since the wire carries it as a
    /// matrix and a round trip may change the last bits of its quaternion.
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        let Ok(other) = other.downcast::<SensorInfo>() else {
            return false;
        };
        let (a, b) = (&self.inner, &other.get().inner);
        let (dt, dr) = a.local_t_sensor.distance(&b.local_t_sensor);
        a.id == b.id
            && a.name == b.name
            && a.kind == b.kind
            && a.sync == b.sync
            && a.latency_ns == b.latency_ns
            && a.model == b.model
            && dt < 1e-9
            && dr < 1e-9
    }

    pub(crate) fn __repr__(&self) -> String {
        let i = &self.inner;
        format!(
            "SensorInfo(id={}, name={}, kind={}, sync={}, latency_ns={}, model={})",
            i.id,
            py_str(&i.name),
            py_str(i.kind.name()),
            py_str(crate::wire::sync_name(i.sync)),
            i.latency_ns,
            match &i.model {
                SensorModel::Range { model, nu, nv } => {
                    format!("{} on {nu} x {nv}", RangeModel { inner: model.clone() }.__repr__())
                }
                SensorModel::Camera(c) => CameraModel { inner: *c }.__repr__(),
                _ => "None".to_owned(),
            }
        )
    }
}

impl SensorInfo {
    fn range_model(&self, ranges: &Bound<'_, PyAny>) -> PyResult<&range::RangeModel> {
        match &self.inner.model {
            SensorModel::Range { nu, nv, model } => {
                let shape: Vec<usize> = ranges.getattr("shape").and_then(|s| s.extract()).unwrap_or_default();
                if shape.len() == 2 && (shape[0] != *nu as usize || shape[1] != *nv as usize) {
                    return Err(PyValueError::new_err(format!(
                        "sensor {:?} has a {nu} x {nv} grid, the image is {} x {}",
                        self.inner.name, shape[0], shape[1]
                    )));
                }
                Ok(model)
            }
            _ => Err(PyValueError::new_err(format!(
                "sensor {:?} has no range model",
                self.inner.name
            ))),
        }
    }
}
