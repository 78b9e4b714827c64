//! syncscan-python: the `syncscan` Python module (PyO3).
//!
//! # Brief overview
//! - `writer::Writer` wraps `syncscan_shm::Writer`: `publish(data, stamp_ns)` copies one
//!   entry into a loaned slot and publishes it.
//! - `reader::SyncReader`, `reader::FifoReader`, `reader::LatestReader` wrap the three
//!   reader patterns. Every blocking wait releases the GIL.
//! - `reader::Entry` is what a reader returns: a context manager over a pinned entry. Its
//!   bytes are exported through the buffer protocol by a private `reader::Pin` object that owns
//!   the lease; every numpy array built on the entry keeps that `Pin` alive as its base, so the
//!   slot stays pinned while any view exists (see the module docs of `reader`).
//! - `error` maps each Rust error enum to one Python exception class (defined in
//!   `syncscan/errors.py`).
//!
//! The numpy-facing helpers (`Entry.range_image`, `.image`, `.pose`, `.array`) live in
//! `python/syncscan/__init__.py`; they only call `numpy.frombuffer` on the entry's buffer, which
//! does not copy.
#![deny(missing_docs)]

mod buffer;
mod error;
mod fuse;
mod model;
mod np;
mod reader;
mod synthetic;
mod track;
mod wire;
mod writer;

use pyo3::prelude::*;

/// The native part of the `syncscan` package (import `syncscan`, not this module).
#[pymodule]
fn _syncscan(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<writer::Writer>()?;
    m.add_class::<writer::Loan>()?;
    m.add_class::<reader::Entry>()?;
    m.add_class::<reader::Pin>()?;
    m.add_class::<reader::SyncReader>()?;
    m.add_class::<reader::FifoReader>()?;
    m.add_class::<reader::LatestReader>()?;
    m.add_class::<reader::PyWriterStatus>()?;
    m.add_class::<track::PoseTrack>()?;
    m.add_class::<model::RangeModel>()?;
    m.add_class::<model::CameraModel>()?;
    m.add_class::<model::SensorInfo>()?;
    m.add_class::<fuse::Fuser>()?;
    m.add_class::<fuse::PyFuserConfig>()?;
    m.add_class::<fuse::FusedFrame>()?;
    m.add_function(wrap_pyfunction!(fuse::replay_tum, m)?)?;
    m.add_function(wrap_pyfunction!(reader::wait_for_segment, m)?)?;
    m.add_function(wrap_pyfunction!(reader::segment_path, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic::synthetic_fill, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic::synthetic_verify, m)?)?;
    m.add_function(wrap_pyfunction!(wire::encode_range_image, m)?)?;
    m.add_function(wrap_pyfunction!(wire::encode_pose, m)?)?;
    m.add_function(wrap_pyfunction!(wire::encode_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(wire::encode_image, m)?)?;
    m.add_function(wrap_pyfunction!(wire::encode_points, m)?)?;
    m.add_function(wrap_pyfunction!(wire::encode_sync_pulse, m)?)?;
    m.add_function(wrap_pyfunction!(wire::decode_message, m)?)?;
    m.add("MAX_READERS", syncscan_shm::MAX_READERS)?;
    Ok(())
}
