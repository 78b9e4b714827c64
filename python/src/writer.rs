//! `Writer`: the Python face of `syncscan_shm::Writer`.

use crate::error::{closed, ToPyErr};
use pyo3::buffer::PyBuffer;
use pyo3::prelude::*;
use syncscan_core::Stamp;

/// The single writer of a Multi-Buffer `/dev/shm/syncscan.<topic>`.
///
/// `Writer(topic, slots=8, capacity=1<<20)` creates (or takes over) the segment. `publish(data,
/// stamp_ns)` copies a bytes-like object (any C-contiguous buffer; numpy arrays included) into a
/// free slot and makes it visible to readers. The writer never waits for a reader. Use as a
/// context manager or call `close()`; readers then see `RecvError` (writer closed).
#[pyclass(module = "syncscan._syncscan")]
pub struct Writer {
    inner: Option<syncscan_shm::Writer>,
}

impl Writer {
    fn get(&mut self) -> PyResult<&mut syncscan_shm::Writer> {
        self.inner.as_mut().ok_or_else(|| closed("writer"))
    }
}

#[pymethods]
impl Writer {
    /// Creates the segment for `topic` with `slots` slots of `capacity` bytes each.
    #[new]
    #[pyo3(signature = (topic, slots = 8, capacity = 1 << 20, group_access = false))]
    fn new(py: Python<'_>, topic: &str, slots: u32, capacity: usize, group_access: bool) -> PyResult<Writer> {
        let options = syncscan_shm::WriterOptions::new(topic)
            .slots(slots)
            .capacity(capacity)
            .group_access(group_access);
        // Creation may wait briefly for a takeover; release the GIL meanwhile.
        let inner = py.allow_threads(|| options.create()).map_err(ToPyErr::to_py)?;
        Ok(Writer { inner: Some(inner) })
    }

    /// Publishes one entry: copies `data` (a C-contiguous bytes-like object, e.g. `bytes` or a
    /// numpy array) into a slot. Returns the entry's sequence number. Raises `PublishError` if
    /// `data` is larger than `capacity`, `TypeError`/`ValueError` for a non-contiguous buffer.
    #[pyo3(signature = (data, stamp_ns = 0))]
    fn publish(&mut self, py: Python<'_>, data: &Bound<'_, PyAny>, stamp_ns: i64) -> PyResult<u64> {
        let writer = self.get()?;
        let buffer = PyBuffer::<u8>::get(&as_bytes_view(py, data)?)?;
        if !buffer.is_c_contiguous() {
            return Err(pyo3::exceptions::PyValueError::new_err("data must be C-contiguous"));
        }
        // SAFETY: the buffer is C-contiguous with item size 1 (PyBuffer<u8> checked the format),
        // so `buf_ptr` points to `len_bytes` readable bytes; `buffer` keeps the exporter alive and
        // the GIL is held for the whole copy, so no Python code can resize or free it meanwhile.
        let bytes = unsafe { std::slice::from_raw_parts(buffer.buf_ptr() as *const u8, buffer.len_bytes()) };
        writer
            .publish_bytes(bytes, Stamp::from_nanos(stamp_ns))
            .map_err(ToPyErr::to_py)
    }

    /// The topic name.
    #[getter]
    fn topic(&mut self) -> PyResult<String> {
        Ok(self.get()?.topic().to_owned())
    }

    /// The segment path (`/dev/shm/syncscan.<topic>`).
    #[getter]
    fn segment(&mut self) -> PyResult<String> {
        Ok(self.get()?.segment().to_owned())
    }

    /// Bytes per slot: the largest entry.
    #[getter]
    fn capacity(&mut self) -> PyResult<usize> {
        Ok(self.get()?.capacity())
    }

    /// Number of slots.
    #[getter]
    fn slots(&mut self) -> PyResult<u32> {
        Ok(self.get()?.slots())
    }

    /// Entries published so far.
    #[getter]
    fn written(&mut self) -> PyResult<u64> {
        Ok(self.get()?.written())
    }

    /// Slots currently leased by readers.
    #[getter]
    fn busy_slots(&mut self) -> PyResult<u32> {
        Ok(self.get()?.busy_slots())
    }

    /// Whether `close()` was called.
    #[getter]
    fn closed(&self) -> bool {
        self.inner.is_none()
    }

    /// Closes the writer: readers see the writer closed. Idempotent.
    fn close(&mut self) {
        self.inner = None;
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, _args: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.close();
        false
    }

    fn __repr__(&self) -> String {
        match &self.inner {
            Some(w) => format!(
                "Writer(topic={:?}, slots={}, capacity={})",
                w.topic(),
                w.slots(),
                w.capacity()
            ),
            None => "Writer(closed)".to_owned(),
        }
    }
}

/// Returns a byte-format view of `data`: numpy arrays of any dtype are viewed as `uint8`
/// (without a copy) so that `PyBuffer<u8>` accepts them; other objects pass through.
fn as_bytes_view<'py>(py: Python<'py>, data: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let memoryview = py.import("builtins")?.getattr("memoryview")?;
    let view = memoryview.call1((data,))?;
    if !view.getattr("c_contiguous")?.extract::<bool>()? {
        return Err(pyo3::exceptions::PyValueError::new_err("data must be C-contiguous"));
    }
    view.call_method1("cast", ("B",))
}
