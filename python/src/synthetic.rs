//! The self-checking synthetic payload of `syncscan_shm::synthetic` (used by `syncscan pub` and
//! `syncscan echo`), so Python processes can talk to the Rust tools and check for torn entries.

use pyo3::buffer::PyBuffer;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

/// A synthetic payload of `length` bytes (at least 16) numbered `seq`.
#[pyfunction]
pub fn synthetic_fill(py: Python<'_>, length: usize, seq: u64) -> PyResult<Bound<'_, PyBytes>> {
    if length < syncscan_shm::synthetic::MIN_LEN {
        return Err(PyValueError::new_err(format!(
            "synthetic payloads are at least {} bytes, got {length}",
            syncscan_shm::synthetic::MIN_LEN
        )));
    }
    PyBytes::new_with(py, length, |buf| {
        syncscan_shm::synthetic::fill(buf, seq);
        Ok(())
    })
}

/// Checks a synthetic payload `data` (any bytes-like object) and returns its sequence number; raises
/// `ValueError` for a short, torn or corrupt payload.
#[pyfunction]
pub fn synthetic_verify(data: &Bound<'_, PyAny>) -> PyResult<u64> {
    let buffer = PyBuffer::<u8>::get(data)?;
    let bytes = buffer.to_vec(data.py())?;
    syncscan_shm::synthetic::verify(&bytes).map_err(|e| PyValueError::new_err(e.to_string()))
}
