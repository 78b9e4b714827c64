//! Small numpy helpers on the Python-level `numpy` module (no numpy C API): checked input
//! buffers, fresh arrays filled from Rust slices, and 4x4 poses.

use pyo3::buffer::{Element, PyBuffer};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use syncscan_core::Pose;

/// A C-contiguous buffer of `T` (numpy array, memoryview, ...) and its shape; `TypeError` for a
/// wrong dtype (naming `what`), `ValueError` for a non-contiguous one.
pub fn input<T: Element>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(PyBuffer<T>, Vec<usize>)> {
    let buffer = PyBuffer::<T>::get(obj).map_err(|e| {
        let found = obj
            .getattr("dtype")
            .map(|d| d.to_string())
            .unwrap_or_else(|_| obj.get_type().to_string());
        PyTypeError::new_err(format!("{what}: wrong dtype or not a buffer (got {found}: {e})"))
    })?;
    if !buffer.is_c_contiguous() {
        return Err(PyValueError::new_err(format!("{what} must be C-contiguous")));
    }
    let shape = buffer.shape().to_vec();
    Ok((buffer, shape))
}

/// `numpy.empty(shape, dtype)`.
pub fn empty<'py>(py: Python<'py>, dtype: &str, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    py.import("numpy")?
        .getattr("empty")?
        .call1((PyTuple::new(py, shape)?, dtype))
}

/// A new array of `shape` holding a copy of `data` (`dtype` must be `T`'s numpy name).
pub fn from_slice<'py, T: Element + Copy>(
    py: Python<'py>,
    dtype: &str,
    shape: &[usize],
    data: &[T],
) -> PyResult<Bound<'py, PyAny>> {
    let array = empty(py, dtype, shape)?;
    PyBuffer::<T>::get(&array)?.copy_from_slice(py, data)?;
    Ok(array)
}

/// An `(n, 3)` float32 array of points.
pub fn points<'py>(py: Python<'py>, points: &[[f32; 3]]) -> PyResult<Bound<'py, PyAny>> {
    from_slice(py, "float32", &[points.len(), 3], points.as_flattened())
}

/// A 4x4 float64 array of a pose (row-major homogeneous matrix).
pub fn pose<'py>(py: Python<'py>, pose: &Pose) -> PyResult<Bound<'py, PyAny>> {
    from_slice(py, "float64", &[4, 4], &pose.to_row_major())
}

/// A rigid transform from a C-contiguous 4x4 float64 array; `TypeError`/`ValueError` naming
/// `what` otherwise (also for a matrix that is not a rotation plus translation).
pub fn to_pose(py: Python<'_>, matrix: &Bound<'_, PyAny>, what: &str) -> PyResult<Pose> {
    let (buffer, shape) = input::<f64>(matrix, &format!("{what} (4x4 float64)"))?;
    if shape != [4, 4] {
        return Err(PyValueError::new_err(format!(
            "{what} must be 4x4, got shape {shape:?}"
        )));
    }
    let v = buffer.to_vec(py)?;
    let mut m = [0.0; 16];
    m.copy_from_slice(&v);
    Pose::from_row_major(&m).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// `to_pose`, or the identity for `None`.
pub fn to_pose_or_identity(py: Python<'_>, matrix: Option<&Bound<'_, PyAny>>, what: &str) -> PyResult<Pose> {
    match matrix {
        Some(m) if !m.is_none() => to_pose(py, m, what),
        _ => Ok(Pose::identity()),
    }
}

/// A numpy view (`numpy.frombuffer` + `reshape`, no copy) of `shape` items of `dtype` starting
/// at byte `offset` of the buffer-protocol object `owner`, which holds `available` bytes;
/// `what` names that memory in the error (`"the slot's"`, `"the entry's"`). The view keeps
/// `owner` alive as its base.
pub fn view_of<'py>(
    owner: &Bound<'py, PyAny>,
    dtype: &Bound<'py, PyAny>,
    shape: &[usize],
    offset: usize,
    available: usize,
    what: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let py = owner.py();
    let numpy = py.import("numpy")?;
    let dtype = numpy.getattr("dtype")?.call1((dtype,))?;
    let itemsize: usize = dtype.getattr("itemsize")?.extract()?;
    let count = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    let needed = count
        .and_then(|c| c.checked_mul(itemsize))
        .and_then(|b| b.checked_add(offset));
    match needed {
        Some(n) if n <= available => {}
        _ => {
            return Err(PyValueError::new_err(format!(
                "shape {shape:?} of {dtype} from offset {offset} does not fit {what} {available} bytes"
            )))
        }
    }
    if itemsize > 0 && offset % itemsize != 0 {
        return Err(PyValueError::new_err(format!(
            "offset {offset} is not a multiple of the item size {itemsize}"
        )));
    }
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("dtype", &dtype)?;
    kwargs.set_item("count", count.unwrap_or(0))?;
    kwargs.set_item("offset", offset)?;
    let flat = numpy.getattr("frombuffer")?.call((owner,), Some(&kwargs))?;
    flat.call_method1("reshape", (PyTuple::new(py, shape)?,))
}
