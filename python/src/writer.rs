//! `Writer`: the Python face of `syncscan_shm::Writer`, and `Loan`, a slot filled in place.

use crate::error::{closed, LoanError, PublishError, ToPyErr};
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::PyBufferError;
use pyo3::prelude::*;
use std::ffi::{c_int, c_void};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use syncscan_core::Stamp;

/// What a `Writer` and the `Loan` handle it gave out share (both only touch it holding the GIL).
#[derive(Default)]
struct LoanShared {
    /// The slot is still claimed (not yet published or abandoned): exporting views is allowed.
    open: AtomicBool,
    /// The handle object was garbage collected (no view can exist any more).
    handle_dropped: AtomicBool,
    /// Buffers of the slot currently exported (memoryviews and numpy arrays alive).
    exports: AtomicUsize,
}

/// The slot currently loaned to Python; the shm loan owns the writer until it ends.
struct OpenLoan {
    loan: syncscan_shm::OwnedLoan,
    shared: Arc<LoanShared>,
}

/// Where the shm writer is: ready, inside the open loan, or gone.
enum State {
    /// No loan is open.
    Idle(syncscan_shm::Writer),
    /// A loan is open; it holds the writer.
    Loaned(OpenLoan),
    /// `close()` was called.
    Closed,
}

/// The single writer of a Multi-Buffer `/dev/shm/syncscan.<topic>`.
///
/// `Writer(topic, slots=8, capacity=1<<20)` creates (or takes over) the segment. `publish(data,
/// stamp_ns)` copies a bytes-like object (any C-contiguous buffer; numpy arrays included) into a
/// free slot and makes it visible to readers; `loan(nbytes, stamp_ns)` gives a slot to fill in
/// place (no copy) and publishes it at the end of its `with` block. The writer never waits for a
/// reader. Use as a context manager or call `close()`; readers then see `RecvError`.
///
/// Args:
///     topic: the topic name (the segment is `/dev/shm/syncscan.<topic>`).
///     slots: number of slots (2 to `syncscan_shm::MAX_SLOTS`).
///     capacity: bytes per slot, the largest entry.
///     group_access: create the segment with mode 0660 instead of 0600 (readers of the
///         owner's group may open it).
///
/// Raises:
///     WriterOpenError: bad configuration, another live writer, an incompatible takeover.
#[pyclass(module = "syncscan._syncscan")]
pub struct Writer {
    state: State,
    topic: String,
    segment: String,
    capacity: usize,
    slots: u32,
}

impl Writer {
    /// Gives back a loan whose handle died (the slot is abandoned, nothing published).
    fn reap_loan(&mut self) {
        if matches!(&self.state, State::Loaned(l) if l.shared.handle_dropped.load(Ordering::Relaxed)) {
            if let State::Loaned(l) = std::mem::replace(&mut self.state, State::Closed) {
                l.shared.open.store(false, Ordering::Relaxed);
                self.state = State::Idle(l.loan.abandon());
            }
        }
    }

    fn get(&mut self) -> PyResult<&mut syncscan_shm::Writer> {
        self.reap_loan();
        match &mut self.state {
            State::Idle(w) => Ok(w),
            State::Loaned(l) => Err(LoanError::new_err(format!(
                "{}: a loan of entry {} is open; publish or abandon it first",
                self.segment,
                l.loan.seq()
            ))),
            State::Closed => Err(closed("writer")),
        }
    }

    /// Abandons an open loan (if its views are gone) and closes the shm writer.
    fn free(&mut self) -> PyResult<()> {
        if let State::Loaned(l) = &self.state {
            let views = l.shared.exports.load(Ordering::Relaxed);
            if views > 0 && !l.shared.handle_dropped.load(Ordering::Relaxed) {
                return Err(LoanError::new_err(format!(
                    "{}: cannot close while {views} view(s) of the loaned slot (entry {}) are alive",
                    self.segment,
                    l.loan.seq()
                )));
            }
            l.shared.open.store(false, Ordering::Relaxed);
        }
        // Dropping an open shm loan abandons its slot, then closes the writer it owns.
        self.state = State::Closed;
        Ok(())
    }

    /// Publishes or abandons the loan `shared` names, if it is still the open one.
    fn finish_loan(&mut self, shared: &Arc<LoanShared>, publish: Option<(usize, Stamp)>) -> PyResult<Option<u64>> {
        if !matches!(&self.state, State::Loaned(l) if Arc::ptr_eq(&l.shared, shared)) {
            return Err(closed("loan (already published, abandoned or its writer closed)"));
        }
        let State::Loaned(l) = std::mem::replace(&mut self.state, State::Closed) else {
            return Err(closed("loan (already published, abandoned or its writer closed)"));
        };
        l.shared.open.store(false, Ordering::Relaxed);
        match publish {
            Some((len, stamp)) => {
                let (writer, result) = l.loan.publish(len, stamp);
                self.state = State::Idle(writer);
                result.map(Some).map_err(ToPyErr::to_py)
            }
            None => {
                self.state = State::Idle(l.loan.abandon());
                Ok(None)
            }
        }
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        // A view of a loaned slot keeps its handle, and the handle keeps this writer, alive: so
        // no view exists here and `free` cannot refuse.
        let _ = self.free();
    }
}

#[pymethods]
impl Writer {
    /// Creates the segment for `topic` with `slots` slots of `capacity` bytes each.
    #[new]
    #[pyo3(signature = (topic, slots = 8, capacity = 1 << 20, group_access = false), text_signature = "(topic, slots=8, capacity=1048576, group_access=False)")]
    fn new(py: Python<'_>, topic: &str, slots: u32, capacity: usize, group_access: bool) -> PyResult<Writer> {
        let options = syncscan_shm::WriterOptions::new(topic)
            .slots(slots)
            .capacity(capacity)
            .group_access(group_access);
        // Creation may wait briefly for a takeover; release the GIL meanwhile.
        let inner = py.allow_threads(|| options.create()).map_err(ToPyErr::to_py)?;
        Ok(Writer {
            topic: inner.topic().to_owned(),
            segment: inner.segment().to_owned(),
            capacity: inner.capacity(),
            slots: inner.slots(),
            state: State::Idle(inner),
        })
    }

    /// Publishes one entry: copies `data` (a C-contiguous bytes-like object, e.g. `bytes` or a
    /// numpy array) into a slot, stamped `stamp_ns` (ns of the global clock). Returns the
    /// entry's sequence number. Raises `PublishError` if `data` is larger than `capacity`,
    /// `TypeError`/`ValueError` for a non-contiguous buffer, `LoanError` while a loan is open.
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

    /// Loans a free slot to fill in place: `with writer.loan(nbytes) as buf:` gives `buf`, a
    /// writable `memoryview` of `nbytes` bytes (default: the capacity) viewing the slot itself
    /// (no copy); the entry is published at the end of the block (`loan.nbytes` bytes, stamped
    /// `loan.stamp_ns`) and abandoned if the block raises. See `Loan` for views and errors.
    /// Raises `PublishError` if `nbytes` exceeds the capacity, `LoanError` if every slot is
    /// leased or a loan is already open. Never waits.
    #[pyo3(signature = (nbytes = None, stamp_ns = 0))]
    fn loan(slf: &Bound<'_, Self>, nbytes: Option<usize>, stamp_ns: i64) -> PyResult<Loan> {
        let mut this = slf.try_borrow_mut()?;
        let capacity = this.capacity;
        let nbytes = nbytes.unwrap_or(capacity);
        if nbytes > capacity {
            return Err(PublishError::new_err(format!(
                "{}: a loan of {nbytes} bytes exceeds the slot capacity of {capacity} bytes",
                this.segment
            )));
        }
        this.get()?;
        let State::Idle(writer) = std::mem::replace(&mut this.state, State::Closed) else {
            return Err(closed("writer"));
        };
        let mut loan = match writer.into_loan() {
            Ok(loan) => loan,
            Err((writer, e)) => {
                this.state = State::Idle(writer);
                return Err(e.to_py());
            }
        };
        let seq = loan.seq();
        let ptr = loan.buf_mut().as_mut_ptr() as usize;
        let shared = Arc::new(LoanShared::default());
        shared.open.store(true, Ordering::Relaxed);
        let segment = this.segment.clone();
        this.state = State::Loaned(OpenLoan {
            loan,
            shared: Arc::clone(&shared),
        });
        drop(this);
        Ok(Loan {
            writer: slf.clone().unbind(),
            shared,
            ptr,
            capacity,
            seq,
            segment,
            state: Mutex::new(LoanState {
                nbytes,
                view_len: nbytes,
                stamp_ns,
                view: None,
            }),
        })
    }

    /// The topic name.
    #[getter]
    fn topic(&self) -> String {
        self.topic.clone()
    }

    /// The segment path (`/dev/shm/syncscan.<topic>`).
    #[getter]
    fn segment(&self) -> String {
        self.segment.clone()
    }

    /// Bytes per slot: the largest entry.
    #[getter]
    fn capacity(&self) -> usize {
        self.capacity
    }

    /// Number of slots.
    #[getter]
    fn slots(&self) -> u32 {
        self.slots
    }

    /// Entries published so far (`LoanError` while a loan is open).
    #[getter]
    fn written(&mut self) -> PyResult<u64> {
        Ok(self.get()?.written())
    }

    /// Slots currently leased by readers (`LoanError` while a loan is open).
    #[getter]
    fn busy_slots(&mut self) -> PyResult<u32> {
        Ok(self.get()?.busy_slots())
    }

    /// Whether `close()` was called.
    #[getter]
    fn closed(&self) -> bool {
        matches!(self.state, State::Closed)
    }

    /// Closes the writer: readers see the writer closed. An open loan is abandoned; raises
    /// `LoanError` (and stays open) while views of a loaned slot are alive. Idempotent.
    fn close(&mut self) -> PyResult<()> {
        self.free()
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, _args: &Bound<'_, pyo3::types::PyTuple>) -> PyResult<bool> {
        self.close()?;
        Ok(false)
    }

    fn __repr__(&self) -> String {
        match &self.state {
            State::Closed => format!("Writer(topic={}, closed)", crate::model::py_str(&self.topic)),
            _ => format!(
                "Writer(topic={}, slots={}, capacity={})",
                crate::model::py_str(&self.topic),
                self.slots,
                self.capacity
            ),
        }
    }
}

struct LoanState {
    /// Bytes published at the end of the block.
    nbytes: usize,
    /// Length of the `memoryview` given by `__enter__`.
    view_len: usize,
    stamp_ns: i64,
    /// The `memoryview` given by `__enter__`, released (invalidated) when the loan ends.
    view: Option<Py<PyAny>>,
}

/// A slot loaned by `Writer.loan()`, filled in place and published at the end of its block.
///
/// ```python
/// with writer.loan(nbytes, stamp_ns=t) as buf:     # buf: writable memoryview of the slot
///     np.frombuffer(buf, np.float32)[:] = ranges.ravel()
/// # published here (abandoned if the block raised)
/// ```
///
/// **Views never outlive the loan.** The `memoryview` given by the block is *released* when the
/// loan ends, so using it afterwards raises `ValueError` (invalidated). Every other view of the
/// slot (a numpy array made from `buf` or by `loan.array()`, a slice, a memoryview of those)
/// holds a buffer export of the loan, which is counted: if any is still alive when the block ends
/// (or at `publish()`/`abandon()`), the loan is **refused**: nothing is published, the slot stays
/// claimed, and `LoanError` names the number of live views. Delete them and call `publish()` or
/// `abandon()`; if the handle itself is dropped, the slot is abandoned. While a loan is open the
/// writer refuses `publish`, `loan` and `written` with `LoanError`.
#[pyclass(module = "syncscan._syncscan", frozen)]
pub struct Loan {
    writer: Py<Writer>,
    shared: Arc<LoanShared>,
    /// Address of the slot's data area (valid while `shared.open`).
    ptr: usize,
    capacity: usize,
    seq: u64,
    segment: String,
    state: Mutex<LoanState>,
}

impl Drop for Loan {
    fn drop(&mut self) {
        // No view can be alive (views keep the handle alive); the writer abandons the slot the
        // next time it is used or closed.
        self.shared.handle_dropped.store(true, Ordering::Relaxed);
    }
}

impl Loan {
    fn state(&self) -> std::sync::MutexGuard<'_, LoanState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn check_open(&self) -> PyResult<()> {
        if self.shared.open.load(Ordering::Relaxed) {
            Ok(())
        } else {
            Err(closed(&format!(
                "loan of entry {} on {} (published, abandoned or its writer closed)",
                self.seq, self.segment
            )))
        }
    }

    /// Releases the block's memoryview and refuses if any view of the slot is still alive.
    fn end_views(&self, py: Python<'_>) -> PyResult<()> {
        let view = self.state().view.take();
        if let Some(v) = view {
            if let Err(e) = v.bind(py).call_method0("release") {
                // Something holds an export of the memoryview itself (e.g. ctypes.from_buffer).
                self.state().view = Some(v);
                return Err(LoanError::new_err(format!(
                    "{}: loan of entry {} refused: its memoryview is still exported ({e}); nothing \
                     was published and the slot stays claimed",
                    self.segment, self.seq
                )));
            }
        }
        let views = self.shared.exports.load(Ordering::Relaxed);
        if views > 0 {
            return Err(LoanError::new_err(format!(
                "{}: loan of entry {} refused: {views} view(s) of the slot are still alive; nothing \
                 was published and the slot stays claimed: delete them, then call publish() or abandon()",
                self.segment, self.seq
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl Loan {
    /// Exports the slot's first `capacity` bytes as a writable, 1-D, unsigned-byte buffer.
    ///
    /// # Safety
    /// Called by CPython with a valid `view` to fill, per the buffer protocol.
    unsafe fn __getbuffer__(slf: Bound<'_, Self>, view: *mut pyo3::ffi::Py_buffer, flags: c_int) -> PyResult<()> {
        if view.is_null() {
            return Err(PyBufferError::new_err("null view"));
        }
        let this = slf.get();
        if !this.shared.open.load(Ordering::Relaxed) {
            return Err(PyBufferError::new_err(format!(
                "loan of entry {} on {} has ended; its slot cannot be viewed",
                this.seq, this.segment
            )));
        }
        this.shared.exports.fetch_add(1, Ordering::Relaxed);
        // SAFETY: `view` is non-null and CPython lets us fill it. The owner is a new strong
        // reference to the Loan, which keeps the writer (and so the mapping) alive until CPython
        // releases the view. The area is the claimed slot's data (`capacity` bytes inside the
        // mapping); the slot stays claimed while the export count is non-zero (publish, abandon
        // and close refuse), so no reader sees it and the writer never reuses it meanwhile.
        unsafe {
            crate::buffer::fill_bytes_view(
                view,
                slf.clone().into_any().into_ptr(),
                this.ptr as *mut c_void,
                this.capacity,
                false,
                flags,
            );
        }
        Ok(())
    }

    /// Counts the export as gone; CPython drops the reference in `view.obj`.
    ///
    /// # Safety
    /// Called by CPython per the buffer protocol, once per successful `__getbuffer__`.
    unsafe fn __releasebuffer__(&self, _view: *mut pyo3::ffi::Py_buffer) {
        self.shared.exports.fetch_sub(1, Ordering::Relaxed);
    }

    /// The writable `memoryview` of the slot's first `nbytes` bytes; released when the loan ends.
    fn __enter__(slf: &Bound<'_, Self>) -> PyResult<Py<PyAny>> {
        let py = slf.py();
        let this = slf.get();
        this.check_open()?;
        if let Some(v) = &this.state().view {
            return Ok(v.clone_ref(py));
        }
        let len = this.state().view_len;
        let full = py.import("builtins")?.getattr("memoryview")?.call1((slf,))?;
        let view = full.get_item(pyo3::types::PySlice::new(py, 0, len as isize, 1))?;
        full.call_method0("release")?;
        this.state().view = Some(view.clone().unbind());
        Ok(view.unbind())
    }

    /// Publishes the entry, or abandons it if the block raised (see the class docs for views).
    #[pyo3(signature = (exc_type = None, _exc = None, _tb = None))]
    fn __exit__(
        slf: &Bound<'_, Self>,
        exc_type: Option<&Bound<'_, PyAny>>,
        _exc: Option<&Bound<'_, PyAny>>,
        _tb: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        let this = slf.get();
        if !this.shared.open.load(Ordering::Relaxed) {
            // Published or abandoned inside the block: nothing left to do.
            return Ok(false);
        }
        match exc_type {
            Some(t) if !t.is_none() => Loan::abandon(slf)?,
            _ => {
                Loan::publish(slf, None, None)?;
            }
        }
        Ok(false)
    }

    /// A writable numpy array of `dtype` and `shape` viewing the slot from `offset` (no copy).
    /// It counts as a view of the loan (see the class docs): delete it before the block ends.
    /// Raises `ValueError` if it does not fit the capacity or `offset` is misaligned.
    #[pyo3(signature = (dtype, shape, offset = 0))]
    fn array<'py>(
        slf: &Bound<'py, Self>,
        dtype: &Bound<'py, PyAny>,
        shape: Vec<usize>,
        offset: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let this = slf.get();
        this.check_open()?;
        crate::np::view_of(slf.as_any(), dtype, &shape, offset, this.capacity, "the slot's")
    }

    /// Encodes a range-image wire message in place: writes the header for an `nu x nv` image
    /// into the slot, sets `loan.nbytes` to the message's length and returns a writable `(nu, nv)`
    /// float32 numpy view of its cells (initialised to NaN, "no return") to compute the
    /// distances into: the zero-copy producer path. `sensor_id` goes into the wire header,
    /// `sequence` defaults to the entry's `seq`,
    /// `stamp_ns` to `loan.stamp_ns` (the wire header and the entry carry the same stamp). The
    /// view counts as a view of the loan: delete it before the block ends. `EncodeError` if the
    /// message does not fit the slot, `ValueError` for a bad `sync`.
    #[pyo3(signature = (nu, nv, sensor_id = 0, sequence = None, stamp_ns = None, sync = "h_synced"))]
    #[allow(clippy::too_many_arguments)]
    fn range_image<'py>(
        slf: &Bound<'py, Self>,
        nu: u32,
        nv: u32,
        sensor_id: u32,
        sequence: Option<u64>,
        stamp_ns: Option<i64>,
        sync: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let py = slf.py();
        let this = slf.get();
        this.check_open()?;
        let stamp = stamp_ns.unwrap_or_else(|| this.state().stamp_ns);
        let meta = syncscan_core::wire::Meta {
            sensor_id,
            sequence: sequence.unwrap_or(this.seq),
            stamp: Stamp::from_nanos(stamp),
            sync: crate::wire::sync_kind(sync)?,
        };
        // SAFETY: the slot is claimed by this open loan (checked above), so no reader sees it and
        // the writer does not reuse it; `ptr`/`capacity` are its data area inside the mapping,
        // which the loan keeps alive. Python views of the slot hold raw pointers only and cannot
        // run while this call holds the GIL, so this is the only access during the borrow.
        let out = unsafe { std::slice::from_raw_parts_mut(this.ptr as *mut u8, this.capacity) };
        let base = this.ptr;
        let mut cells_at = 0;
        let len = syncscan_core::wire::encode_range_image_with(&meta, nu, nv, out, |cells| {
            cells_at = cells.as_ptr() as usize - base;
        })
        .map_err(|e| {
            crate::error::EncodeError::new_err(format!(
                "{}: range image of {nu} x {nv} cells in a slot of {} bytes: {e}",
                this.segment, this.capacity
            ))
        })?;
        {
            let mut st = this.state();
            st.nbytes = len;
            st.stamp_ns = stamp;
        }
        let dtype = pyo3::types::PyString::new(py, "float32");
        Loan::array(slf, dtype.as_any(), vec![nu as usize, nv as usize], cells_at)
    }

    /// Publishes the first `nbytes` bytes (default `loan.nbytes`) with `stamp_ns` (default
    /// `loan.stamp_ns`); returns the sequence number. Raises `LoanError` if views are alive
    /// (nothing published, the loan stays open), `PublishError` if `nbytes` exceeds the capacity.
    #[pyo3(signature = (nbytes = None, stamp_ns = None))]
    fn publish(slf: &Bound<'_, Self>, nbytes: Option<usize>, stamp_ns: Option<i64>) -> PyResult<u64> {
        let py = slf.py();
        let this = slf.get();
        this.check_open()?;
        let (len, stamp) = {
            let s = this.state();
            (nbytes.unwrap_or(s.nbytes), stamp_ns.unwrap_or(s.stamp_ns))
        };
        if len > this.capacity {
            return Err(PublishError::new_err(format!(
                "{}: cannot publish {len} bytes, the slot capacity is {} bytes (the loan stays open)",
                this.segment, this.capacity
            )));
        }
        this.end_views(py)?;
        let seq = this
            .writer
            .bind(py)
            .try_borrow_mut()?
            .finish_loan(&this.shared, Some((len, Stamp::from_nanos(stamp))))?;
        Ok(seq.unwrap_or(this.seq))
    }

    /// Gives the slot back without publishing. Raises `LoanError` if views are alive.
    fn abandon(slf: &Bound<'_, Self>) -> PyResult<()> {
        let py = slf.py();
        let this = slf.get();
        this.check_open()?;
        this.end_views(py)?;
        this.writer.bind(py).try_borrow_mut()?.finish_loan(&this.shared, None)?;
        Ok(())
    }

    /// The sequence number the entry gets when published.
    #[getter]
    fn seq(&self) -> u64 {
        self.seq
    }

    /// Slot capacity in bytes (the most `nbytes` can be).
    #[getter]
    fn capacity(&self) -> usize {
        self.capacity
    }

    /// Bytes published at the end of the block (settable, at most `capacity`).
    #[getter]
    fn get_nbytes(&self) -> usize {
        self.state().nbytes
    }

    #[setter]
    fn set_nbytes(&self, nbytes: usize) -> PyResult<()> {
        if nbytes > self.capacity {
            return Err(PublishError::new_err(format!(
                "{}: nbytes {nbytes} exceeds the slot capacity of {} bytes",
                self.segment, self.capacity
            )));
        }
        self.state().nbytes = nbytes;
        Ok(())
    }

    /// The entry's stamp, nanoseconds of the global clock (settable).
    #[getter]
    fn get_stamp_ns(&self) -> i64 {
        self.state().stamp_ns
    }

    #[setter]
    fn set_stamp_ns(&self, stamp_ns: i64) {
        self.state().stamp_ns = stamp_ns;
    }

    /// Whether the slot is still claimed (not yet published or abandoned).
    #[getter]
    fn open(&self) -> bool {
        self.shared.open.load(Ordering::Relaxed)
    }

    /// Views of the slot currently alive (memoryviews and numpy arrays).
    #[getter]
    fn views(&self) -> usize {
        self.shared.exports.load(Ordering::Relaxed)
    }

    fn __repr__(&self) -> String {
        format!(
            "Loan(seq={}, capacity={}, nbytes={}, open={}, views={})",
            self.seq,
            self.capacity,
            self.state().nbytes,
            self.open(),
            self.views()
        )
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
