//! The three reader patterns and `Entry`, the context manager over a pinned entry.
//!
//! # Lease lifetime and views
//! A reader returns an [`Entry`]. The lease itself (a `syncscan_shm::Entry`: a shared-memory
//! lease, or for a fifo reader that fell behind, a private spilled copy) is owned by a [`Pin`],
//! which exports the bytes through the Python buffer protocol, read-only. Every numpy array made
//! by `Entry.array`/`range_image`/`image`/`pose` is `numpy.frombuffer(pin)`, so numpy holds a
//! reference to the `Pin` as the array's base. Leaving the `with` block (or `Entry.release()`)
//! drops the entry's own reference: when no array escaped, the `Pin` dies there and the slot is
//! released at once; when an array escaped, the slot stays pinned until the last such array is
//! garbage collected. An array therefore never shows a slot the writer is overwriting. The cost
//! of keeping arrays is slots taken from the writer (`LoanError` once all are leased); copy
//! (`arr.copy()`) what you keep for long.

use crate::error::{closed, DecodeError, MessageTypeError, SegmentTimeoutError, ToPyErr};
use pyo3::exceptions::{PyBufferError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::ffi::{c_int, c_void};
use std::time::{Duration, Instant};
use syncscan_core::wire::{self, Message};
use syncscan_core::PixelFormat;

/// Longest single GIL-free wait; between chunks Python signals (Ctrl-C) are checked, so a
/// signal handler's exception (`KeyboardInterrupt`) is raised within about this long.
pub(crate) const WAIT_CHUNK: Duration = Duration::from_millis(20);

/// Owner of one entry's lease; exports the bytes via the buffer protocol (read-only).
///
/// Not made directly: `Entry` creates it, numpy arrays keep it alive as their base.
#[pyclass(module = "syncscan._syncscan", frozen)]
pub struct Pin {
    entry: syncscan_shm::Entry,
}

#[pymethods]
impl Pin {
    /// Exports the entry's bytes as a read-only, 1-D, unsigned-byte buffer.
    ///
    /// # Safety
    /// Called by CPython with a valid `view` to fill, per the buffer protocol.
    unsafe fn __getbuffer__(slf: Bound<'_, Self>, view: *mut pyo3::ffi::Py_buffer, flags: c_int) -> PyResult<()> {
        if view.is_null() {
            return Err(PyBufferError::new_err("null view"));
        }
        if flags & pyo3::ffi::PyBUF_WRITABLE == pyo3::ffi::PyBUF_WRITABLE {
            return Err(PyBufferError::new_err("syncscan entries are read-only"));
        }
        let bytes = slf.get().entry.bytes();
        // SAFETY: `view` is non-null and CPython lets us fill it. The owner is a new strong
        // reference to the Pin, so the lease (and the mapping behind the bytes) lives until
        // CPython releases the view, and nobody writes the entry's bytes while the lease is held.
        unsafe {
            crate::buffer::fill_bytes_view(
                view,
                slf.clone().into_any().into_ptr(),
                bytes.as_ptr() as *mut c_void,
                bytes.len(),
                true,
                flags,
            );
        }
        Ok(())
    }

    /// Nothing to do: the reference in `view.obj` is dropped by CPython.
    ///
    /// # Safety
    /// Called by CPython per the buffer protocol.
    unsafe fn __releasebuffer__(&self, _view: *mut pyo3::ffi::Py_buffer) {}

    /// Whether the bytes are in shared memory (false for a fifo entry spilled to private memory).
    #[getter]
    fn zero_copy(&self) -> bool {
        self.entry.is_zero_copy()
    }
}

/// One entry from a reader: use as `with reader.latest() as entry:`.
///
/// `seq`, `stamp_ns`, `len` and `zero_copy` describe it; `array`, `range_image`, `image` and
/// `pose` return read-only numpy arrays that view its bytes without a copy; `bytes()` copies.
/// The arrays keep the entry pinned while they live (see the package docs); after the block,
/// making new arrays raises `ClosedError`.
#[pyclass(module = "syncscan._syncscan")]
pub struct Entry {
    pin: Option<Py<Pin>>,
    seq: u64,
    stamp_ns: i64,
    len: usize,
    zero_copy: bool,
}

impl Entry {
    fn new(py: Python<'_>, entry: syncscan_shm::Entry) -> PyResult<Entry> {
        let (seq, stamp_ns, len, zero_copy) = (
            entry.seq(),
            entry.stamp().nanos(),
            entry.bytes().len(),
            entry.is_zero_copy(),
        );
        Ok(Entry {
            pin: Some(Py::new(py, Pin { entry })?),
            seq,
            stamp_ns,
            len,
            zero_copy,
        })
    }

    fn from_lease(py: Python<'_>, lease: syncscan_shm::Lease) -> PyResult<Entry> {
        Entry::new(py, syncscan_shm::Entry::Shared(lease))
    }

    /// Runs `f` on the entry's bytes (`ClosedError` after its block).
    pub(crate) fn with_bytes<R>(&self, py: Python<'_>, f: impl FnOnce(&[u8]) -> PyResult<R>) -> PyResult<R> {
        f(self.pin(py)?.get().entry.bytes())
    }

    /// Decodes the entry as a wire message and gives `pick` the message; `pick` returns
    /// `(what, payload address)` for the wanted type (`want`, its wire name) or `None`, which
    /// raises `MessageTypeError`. Returns `what` and the payload's byte offset in the entry.
    fn decoded<T>(
        &self,
        py: Python<'_>,
        want: &str,
        pick: impl FnOnce(&wire::Header, &Message<'_>) -> Option<(T, usize)>,
    ) -> PyResult<(T, usize)> {
        let seq = self.seq;
        self.with_bytes(py, |bytes| {
            let (header, msg) = wire::decode(bytes)
                .map_err(|e| DecodeError::new_err(format!("entry {seq} is not a wire message: {e}")))?;
            match pick(&header, &msg) {
                Some((what, addr)) => Ok((what, addr.saturating_sub(bytes.as_ptr() as usize))),
                None => Err(MessageTypeError::new_err(format!(
                    "entry {seq} holds a {} message, not a {want} (raw bytes: entry.array(), \
                     entry.memoryview(), entry.bytes())",
                    header.msg_type.name()
                ))),
            }
        })
    }

    /// A read-only view of `shape` items of `dtype` at byte `offset` of the entry.
    fn view<'py>(&self, py: Python<'py>, dtype: &str, shape: &[usize], offset: usize) -> PyResult<Bound<'py, PyAny>> {
        let pin = self.pin(py)?;
        let dtype = pyo3::types::PyString::new(py, dtype);
        crate::np::view_of(pin.as_any(), dtype.as_any(), shape, offset, self.len, "the entry's")
    }

    fn pin<'py>(&self, py: Python<'py>) -> PyResult<&Bound<'py, Pin>> {
        self.pin
            .as_ref()
            .map(|p| p.bind(py))
            .ok_or_else(|| closed("entry (its `with` block ended)"))
    }
}

#[pymethods]
impl Entry {
    /// Sequence number of the entry (1, 2, 3, ... per writer).
    #[getter]
    fn seq(&self) -> u64 {
        self.seq
    }

    /// Acquisition stamp, nanoseconds of the global clock.
    #[getter]
    fn stamp_ns(&self) -> i64 {
        self.stamp_ns
    }

    /// Length of the entry in bytes.
    #[getter]
    fn len(&self) -> usize {
        self.len
    }

    fn __len__(&self) -> usize {
        self.len
    }

    /// Whether the bytes are viewed in shared memory (false for a spilled fifo entry).
    #[getter]
    fn zero_copy(&self) -> bool {
        self.zero_copy
    }

    /// Whether the entry was released (its block ended).
    #[getter]
    fn released(&self) -> bool {
        self.pin.is_none()
    }

    /// A read-only `memoryview` of the bytes (no copy; keeps the entry pinned while it lives).
    fn memoryview<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pin = self.pin(py)?;
        py.import("builtins")?.getattr("memoryview")?.call1((pin,))
    }

    /// A copy of the bytes.
    fn bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        let pin = self.pin(py)?;
        Ok(pyo3::types::PyBytes::new(py, pin.get().entry.bytes()))
    }

    /// A read-only numpy array of `dtype` and `shape` viewing the bytes from `offset`, no copy.
    ///
    /// Raises `ValueError` if the entry is too short for the shape or the offset is not a
    /// multiple of the dtype's size, `TypeError` for an unknown dtype.
    #[pyo3(signature = (dtype, shape, offset = 0))]
    fn array<'py>(
        &self,
        py: Python<'py>,
        dtype: &Bound<'py, PyAny>,
        shape: Vec<usize>,
        offset: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let pin = self.pin(py)?;
        crate::np::view_of(pin.as_any(), dtype, &shape, offset, self.len, "the entry's")
    }

    /// The range image the entry holds (a `range_image` wire message): an `(nu, nv)` float32
    /// read-only view of the cells (metres, NaN = no return), no copy.
    ///
    /// Args:
    ///     nu: if given, the number of rows the image must have.
    ///     nv: if given, the number of columns the image must have.
    ///
    /// Returns:
    ///     numpy.ndarray: `(nu, nv)` float32, viewing the entry (keeps it pinned).
    ///
    /// Raises:
    ///     MessageTypeError: the entry holds another message type.
    ///     DecodeError: the entry is not a wire message.
    ///     ValueError: the image is not `nu x nv`.
    ///     ClosedError: the entry was released.
    #[pyo3(signature = (nu = None, nv = None))]
    fn range_image<'py>(&self, py: Python<'py>, nu: Option<u32>, nv: Option<u32>) -> PyResult<Bound<'py, PyAny>> {
        let (found, off) = self.decoded(py, "range_image", |_, m| match m {
            Message::RangeImage(r) => Some(((r.nu(), r.nv()), r.data().as_ptr() as usize)),
            _ => None,
        })?;
        let want = (nu.unwrap_or(found.0), nv.unwrap_or(found.1));
        if want != found {
            return Err(PyValueError::new_err(format!(
                "entry {} holds a {} x {} range image, not {} x {}",
                self.seq, found.0, found.1, want.0, want.1
            )));
        }
        self.view(py, "float32", &[found.0 as usize, found.1 as usize], off)
    }

    /// The camera image the entry holds (an `image` wire message), no copy: `(h, w, 3)` uint8
    /// for `rgb8`/`bgr8`, `(h, w)` uint8 for `mono8`, `(h, w)` uint16 for `mono16`; rows padded
    /// to a larger stride are viewed without the padding. The format is in `message()["format"]`.
    ///
    /// Returns:
    ///     numpy.ndarray: a read-only view of the pixels (keeps the entry pinned).
    ///
    /// Raises:
    ///     MessageTypeError: the entry holds another message type.
    ///     DecodeError: the entry is not a wire message.
    ///     ClosedError: the entry was released.
    fn image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let ((w, h, stride, format), off) = self.decoded(py, "image", |_, m| match m {
            Message::Image(im) => Some((
                (im.width as usize, im.height as usize, im.stride as usize, im.format),
                im.data.as_ptr() as usize,
            )),
            _ => None,
        })?;
        let (dtype, item) = if format == PixelFormat::Mono16 {
            ("<u2", 2)
        } else {
            ("uint8", 1)
        };
        if stride % item != 0 {
            return Err(DecodeError::new_err(format!(
                "entry {}: a mono16 image with an odd row stride of {stride} bytes cannot be viewed",
                self.seq
            )));
        }
        let rows = self.view(py, dtype, &[h, stride / item], off)?;
        let c = format.channels();
        let used = pyo3::types::PySlice::new(py, 0, (w * c) as isize, 1);
        let all = pyo3::types::PySlice::full(py);
        let rows = rows.get_item((all, used))?;
        if c == 1 {
            Ok(rows)
        } else {
            rows.call_method1("reshape", ((h, w, c),))
        }
    }

    /// The world points the entry holds (a `point_batch` wire message): an `(n, 3)` float32
    /// read-only view, no copy. The sensor origin is `message()["origin"]`.
    ///
    /// Returns:
    ///     numpy.ndarray: `(n, 3)` float32, viewing the entry (keeps it pinned).
    ///
    /// Raises:
    ///     MessageTypeError: the entry holds another message type.
    ///     DecodeError: the entry is not a wire message.
    ///     ClosedError: the entry was released.
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (n, off) = self.decoded(py, "point_batch", |_, m| match m {
            Message::PointBatch(pb) => Some((pb.points.len(), pb.points.as_ptr() as usize)),
            _ => None,
        })?;
        self.view(py, "float32", &[n, 3], off)
    }

    /// The pose the entry holds (a `pose` wire message): its `world_T_local` as a new 4x4
    /// float64 array (the wire stores it compactly, so this is a small copy). The quality is
    /// `message()["quality"]`.
    ///
    /// Returns:
    ///     numpy.ndarray: 4x4 float64 homogeneous matrix.
    ///
    /// Raises:
    ///     MessageTypeError: the entry holds another message type.
    ///     DecodeError: the entry is not a wire message.
    ///     ClosedError: the entry was released.
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (pose, _) = self.decoded(py, "pose", |_, m| match m {
            Message::Pose(p) => Some((p.world_t_local, 0)),
            _ => None,
        })?;
        crate::np::pose(py, &pose)
    }

    /// Decodes the entry as a wire message (see `syncscan.decode_message`); array payloads
    /// (range image cells, image bytes, points) are zero-copy views of the entry.
    fn message<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let pin = self.pin(py)?;
        let d = crate::wire::decode_dict(py, pin.get().entry.bytes())?;
        if let Some(spec) = d.get_item("array")? {
            let (dtype, shape, offset): (String, Vec<usize>, usize) = spec.extract()?;
            let dtype = pyo3::types::PyString::new(py, &dtype);
            d.set_item("array", self.array(py, dtype.as_any(), shape, offset)?)?;
        }
        Ok(d)
    }

    /// Drops this entry's hold on the lease; arrays made from it keep it until they die.
    fn release(&mut self) {
        self.pin = None;
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, _args: &Bound<'_, PyTuple>) -> bool {
        self.release();
        false
    }

    fn __repr__(&self) -> String {
        format!(
            "Entry(seq={}, stamp_ns={}, len={}, zero_copy={}, released={})",
            self.seq,
            self.stamp_ns,
            self.len,
            crate::model::py_bool(self.zero_copy),
            crate::model::py_bool(self.pin.is_none())
        )
    }
}

/// The `trust_uids=` keyword: owners of segments the reader accepts besides this process's
/// effective uid (at most `syncscan_shm::TrustUids::MAX`; `ValueError` beyond).
fn trust(uids: Option<Vec<u32>>) -> PyResult<syncscan_shm::TrustUids> {
    syncscan_shm::TrustUids::new(&uids.unwrap_or_default())
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))
}

fn wait_mode(spin: bool) -> syncscan_shm::WaitMode {
    if spin {
        syncscan_shm::WaitMode::Spin
    } else {
        syncscan_shm::WaitMode::Futex
    }
}

/// The deadline of a `timeout=` argument in seconds: `None` or `inf` wait forever; a negative
/// or NaN timeout is a `ValueError`.
pub(crate) fn deadline(timeout: Option<f64>) -> PyResult<Option<Instant>> {
    match timeout {
        None => Ok(None),
        Some(t) if t.is_nan() || t < 0.0 => Err(PyValueError::new_err(format!(
            "timeout must be a number of seconds >= 0, None or inf, got {t}"
        ))),
        Some(t) => Ok(Duration::try_from_secs_f64(t)
            .ok()
            .and_then(|d| Instant::now().checked_add(d))),
    }
}

/// Waits with the GIL released, in chunks so that signals are seen (their handler's exception,
/// e.g. `KeyboardInterrupt`, is raised): `step(chunk)` returns `Ok(Some(_))` when done,
/// `Ok(None)` on a chunk's timeout. `timeout=None` or `inf` waits forever.
pub(crate) fn blocking<R, T, E>(
    py: Python<'_>,
    reader: &mut R,
    timeout: Option<f64>,
    step: impl Fn(&mut R, Duration) -> Result<Option<T>, E> + Send + Sync,
) -> PyResult<Result<Option<T>, E>>
where
    R: Send,
    T: Send,
    E: Send,
{
    let deadline = deadline(timeout)?;
    loop {
        let chunk = match deadline {
            Some(d) => d.saturating_duration_since(Instant::now()).min(WAIT_CHUNK),
            None => WAIT_CHUNK,
        };
        match py.allow_threads(|| step(reader, chunk)) {
            Ok(None) => {}
            other => return Ok(other),
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            return Ok(Ok(None));
        }
        py.check_signals()?;
    }
}

/// The state of a segment's writer, as `reader.writer_status` reports it.
#[pyclass(module = "syncscan._syncscan", frozen, eq, name = "WriterStatus")]
#[derive(Clone, PartialEq, Eq)]
pub struct PyWriterStatus {
    state: &'static str,
    pid: Option<u64>,
    epoch: Option<u64>,
}

impl From<syncscan_shm::WriterStatus> for PyWriterStatus {
    fn from(s: syncscan_shm::WriterStatus) -> Self {
        match s {
            syncscan_shm::WriterStatus::Alive { pid, epoch } => PyWriterStatus {
                state: "alive",
                pid: Some(pid),
                epoch: Some(epoch),
            },
            syncscan_shm::WriterStatus::Dead { pid } => PyWriterStatus {
                state: "dead",
                pid: Some(pid),
                epoch: None,
            },
            _ => PyWriterStatus {
                state: "closed",
                pid: None,
                epoch: None,
            },
        }
    }
}

#[pymethods]
impl PyWriterStatus {
    /// `"alive"`, `"closed"` (closed normally) or `"dead"` (its process died without closing).
    #[getter]
    fn state(&self) -> &'static str {
        self.state
    }

    /// The writer's process id (alive or dead), else `None`.
    #[getter]
    fn pid(&self) -> Option<u64> {
        self.pid
    }

    /// The writer's epoch (1 for the first writer, +1 per takeover) while alive, else `None`.
    #[getter]
    fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    /// Whether the writer is alive.
    #[getter]
    fn alive(&self) -> bool {
        self.state == "alive"
    }

    fn __repr__(&self) -> String {
        let mut s = format!("WriterStatus(state={}", crate::model::py_str(self.state));
        if let Some(p) = self.pid {
            s += &format!(", pid={p}");
        }
        if let Some(e) = self.epoch {
            s += &format!(", epoch={e}");
        }
        s + ")"
    }
}

/// Declares a reader class over `syncscan_shm::$inner`: the struct, and with the methods given
/// the ones every reader has (`writer_status`, `close`, the context manager).
macro_rules! reader_class {
    ($(#[$doc:meta])* $name:ident, $inner:ident, { $($methods:tt)* }) => {
        $(#[$doc])*
        #[pyclass(module = "syncscan._syncscan")]
        pub struct $name {
            pub(crate) inner: Option<syncscan_shm::$inner>,
            topic: String,
        }

        impl $name {
            fn get(&mut self) -> PyResult<&mut syncscan_shm::$inner> {
                self.inner.as_mut().ok_or_else(|| closed("reader"))
            }
        }

        #[pymethods]
        impl $name {
            $($methods)*

            /// The writer's state: a `WriterStatus` (`state` is `"alive"`, `"closed"` or
            /// `"dead"`). Raises `ClosedError` after `close()`.
            #[getter]
            fn writer_status(&mut self) -> PyResult<PyWriterStatus> {
                Ok(self.get()?.writer_status().into())
            }

            /// Closes the reader (entries still held stay valid). Idempotent. The last one out
            /// (writer or reader) removes a closed segment.
            fn close(&mut self) {
                self.inner = None;
            }

            /// Whether `close()` was called.
            #[getter]
            fn closed(&self) -> bool {
                self.inner.is_none()
            }

            fn __iter__(slf: Py<Self>) -> Py<Self> {
                slf
            }

            /// The next entry, waiting as long as it takes (signals are seen); the iteration
            /// ends when the writer closed and everything was read. `RecvError` for a dead
            /// writer or a corrupt segment.
            fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Entry>> {
                match self.wait_entry(py, None) {
                    Err(e) if e.is_instance_of::<crate::error::RecvError>(py)
                        && matches!(self.inner.as_ref().map(|r| r.writer_status()), Some(syncscan_shm::WriterStatus::Closed)) =>
                    {
                        Ok(None)
                    }
                    other => other,
                }
            }

            fn __repr__(&self) -> String {
                match &self.inner {
                    None => format!("{}(topic={}, closed)", stringify!($name), crate::model::py_str(&self.topic)),
                    Some(r) => {
                        let status = PyWriterStatus::from(r.writer_status());
                        format!("{}(topic={}, writer={})", stringify!($name), crate::model::py_str(&self.topic), status.__repr__())
                    }
                }
            }

            fn __enter__(slf: Py<Self>) -> Py<Self> {
                slf
            }

            #[pyo3(signature = (*_args))]
            fn __exit__(&mut self, _args: &Bound<'_, PyTuple>) -> bool {
                self.close();
                false
            }
        }
    };
}

/// An `Entry` from what a reader returned (`None` stays `None`).
fn entry_of<T>(py: Python<'_>, got: Option<T>, make: fn(Python<'_>, T) -> PyResult<Entry>) -> PyResult<Option<Entry>> {
    got.map(|x| make(py, x)).transpose()
}

reader_class!(
    /// Reader of the sync pattern: woken for each new entry; entries it was too slow for are
    /// skipped and counted in `missed`. Iterable: `for entry in reader:` waits for each entry
    /// and ends once the writer closed.
    ///
    /// Args:
    ///     topic: the topic (the segment must exist; see `wait_for_segment`).
    ///     spin: busy-wait instead of sleeping on a futex (lower latency, a busy core).
    ///     trust_uids: owners of segments to accept besides this process's effective uid (and
    ///         root); any other owner raises `SegmentOpenError` naming the owner and mode.
    ///
    /// Raises:
    ///     SegmentOpenError: the segment is missing, not initialized, or not trusted.
    ///     ReaderOpenError: too many readers (`MAX_READERS`).
    ///     ValueError: too many `trust_uids`.
    SyncReader,
    SyncReader,
    {
        /// Opens a sync reader on `topic` (the segment must exist; see `wait_for_segment`).
        /// `spin=True` busy-waits instead of sleeping on a futex. Only segments owned by this
        /// process's effective uid are opened (root's too), plus those of the uids in
        /// `trust_uids`; any other raises `SegmentOpenError` naming the owner and mode.
        #[new]
        #[pyo3(signature = (topic, spin = false, trust_uids = None))]
        fn new(topic: &str, spin: bool, trust_uids: Option<Vec<u32>>) -> PyResult<SyncReader> {
            let options = syncscan_shm::ReaderOptions { wait: wait_mode(spin), trust: trust(trust_uids)? };
            let inner = syncscan_shm::SyncReader::open(topic, options).map_err(ToPyErr::to_py)?;
            Ok(SyncReader { inner: Some(inner), topic: topic.to_owned() })
        }

        /// The next new entry if one is ready, else `None`. Never blocks.
        fn try_next(&mut self, py: Python<'_>) -> PyResult<Option<Entry>> {
            let got = self.get()?.try_next().map_err(ToPyErr::to_py)?;
            entry_of(py, got, Entry::from_lease)
        }

        /// Waits (GIL released) up to `timeout` seconds (`None`: forever) for the next entry;
        /// `None` on timeout. Raises `RecvError` when the writer closed or died.
        #[pyo3(signature = (timeout = None))]
        fn next(&mut self, py: Python<'_>, timeout: Option<f64>) -> PyResult<Option<Entry>> {
            self.wait_entry(py, timeout)
        }

        /// Entries skipped because this reader was slower than the writer.
        #[getter]
        fn missed(&mut self) -> PyResult<u64> {
            Ok(self.get()?.missed())
        }
    }
);

reader_class!(
    /// Reader of the fifo pattern: every entry in order; zero-copy while it keeps up, spilled to
    /// private memory (bounded by `spill_limit` bytes) when it falls behind; losses beyond that
    /// are counted in `dropped`. Iterable like `SyncReader`.
    ///
    /// Args:
    ///     topic: the topic (the segment must exist).
    ///     spin: busy-wait instead of sleeping on a futex.
    ///     spill: copy entries to private memory when the reader falls behind (else count them
    ///         as dropped).
    ///     spill_limit: bytes of private memory the spilled entries may take.
    ///     trust_uids: as for `SyncReader`.
    ///     name: a named reader, re-opened with the same name (say after a crash), continues
    ///         after the last entry it returned, counting what was overwritten meanwhile in
    ///         `dropped`.
    ///
    /// Raises:
    ///     SegmentOpenError: the segment is missing, not initialized, or not trusted.
    ///     ReaderOpenError: too many readers, or a bad or live `name`.
    ///     ValueError: too many `trust_uids`.
    FifoReader,
    FifoReader,
    {
        /// Opens a fifo reader on `topic`. `trust_uids` as for `SyncReader`. With `name`, the
        /// reader is named: re-opened with the same name (say after a crash) it continues after
        /// the last entry it returned, counting what was overwritten meanwhile in `dropped`.
        #[new]
        #[pyo3(signature = (topic, spin = false, spill = true, spill_limit = 256 << 20, trust_uids = None, name = None), text_signature = "(topic, spin=False, spill=True, spill_limit=268435456, trust_uids=None, name=None)")]
        fn new(
            topic: &str,
            spin: bool,
            spill: bool,
            spill_limit: usize,
            trust_uids: Option<Vec<u32>>,
            name: Option<&str>,
        ) -> PyResult<FifoReader> {
            let options = syncscan_shm::FifoOptions {
                wait: wait_mode(spin),
                spill,
                spill_limit,
                trust: trust(trust_uids)?,
            };
            let inner = match name {
                Some(n) => syncscan_shm::FifoReader::open_named(topic, n, options),
                None => syncscan_shm::FifoReader::open(topic, options),
            }
            .map_err(ToPyErr::to_py)?;
            Ok(FifoReader { inner: Some(inner), topic: topic.to_owned() })
        }

        /// The next entry in order if one is ready, else `None`. Never blocks.
        fn try_next(&mut self, py: Python<'_>) -> PyResult<Option<Entry>> {
            let got = self.get()?.try_next().map_err(ToPyErr::to_py)?;
            entry_of(py, got, Entry::new)
        }

        /// Waits (GIL released) up to `timeout` seconds (`None`: forever) for the next entry;
        /// `None` on timeout. Raises `RecvError` when the writer closed or died and all is read.
        #[pyo3(signature = (timeout = None))]
        fn next(&mut self, py: Python<'_>, timeout: Option<f64>) -> PyResult<Option<Entry>> {
            self.wait_entry(py, timeout)
        }

        /// Entries lost (the spill bound was exceeded).
        #[getter]
        fn dropped(&mut self) -> PyResult<u64> {
            Ok(self.get()?.dropped())
        }

        /// Entries copied to private memory because this reader fell behind.
        #[getter]
        fn spilled(&mut self) -> PyResult<u64> {
            Ok(self.get()?.spilled())
        }

        /// Sequence number of the next entry this reader returns.
        #[getter]
        fn next_seq(&mut self) -> PyResult<u64> {
            Ok(self.get()?.next_seq())
        }
    }
);

reader_class!(
    /// Reader of the latest pattern: the newest entry on demand, never torn. Iterating waits for
    /// each newer entry and ends once the writer closed.
    ///
    /// Args:
    ///     topic: the topic (the segment must exist).
    ///     spin: busy-wait instead of sleeping on a futex.
    ///     trust_uids: as for `SyncReader`.
    ///
    /// Raises:
    ///     SegmentOpenError: the segment is missing, not initialized, or not trusted.
    ///     ReaderOpenError: too many readers.
    ///     ValueError: too many `trust_uids`.
    LatestReader,
    LatestReader,
    {
        /// Opens a latest reader on `topic`. `trust_uids` as for `SyncReader`.
        #[new]
        #[pyo3(signature = (topic, spin = false, trust_uids = None))]
        fn new(topic: &str, spin: bool, trust_uids: Option<Vec<u32>>) -> PyResult<LatestReader> {
            let options = syncscan_shm::ReaderOptions { wait: wait_mode(spin), trust: trust(trust_uids)? };
            let inner = syncscan_shm::LatestReader::open(topic, options).map_err(ToPyErr::to_py)?;
            Ok(LatestReader { inner: Some(inner), topic: topic.to_owned() })
        }

        /// The newest entry, or `None` if nothing was published yet. Never blocks.
        fn latest(&mut self, py: Python<'_>) -> PyResult<Option<Entry>> {
            let got = self.get()?.latest().map_err(ToPyErr::to_py)?;
            entry_of(py, got, Entry::from_lease)
        }

        /// Waits (GIL released) up to `timeout` seconds (`None`: forever) for an entry newer
        /// than the last one returned; `None` on timeout.
        #[pyo3(signature = (timeout = None))]
        fn wait_newer(&mut self, py: Python<'_>, timeout: Option<f64>) -> PyResult<Option<Entry>> {
            self.wait_entry(py, timeout)
        }
    }
);

impl SyncReader {
    fn wait_entry(&mut self, py: Python<'_>, timeout: Option<f64>) -> PyResult<Option<Entry>> {
        let reader = self.get()?;
        let got = blocking(py, reader, timeout, |r, d| r.next_timeout(d))?.map_err(ToPyErr::to_py)?;
        entry_of(py, got, Entry::from_lease)
    }
}

impl FifoReader {
    fn wait_entry(&mut self, py: Python<'_>, timeout: Option<f64>) -> PyResult<Option<Entry>> {
        let reader = self.get()?;
        let got = blocking(py, reader, timeout, |r, d| r.next_timeout(d))?.map_err(ToPyErr::to_py)?;
        entry_of(py, got, Entry::new)
    }
}

impl LatestReader {
    fn wait_entry(&mut self, py: Python<'_>, timeout: Option<f64>) -> PyResult<Option<Entry>> {
        let reader = self.get()?;
        let got = blocking(py, reader, timeout, |r, d| r.wait_newer(d))?.map_err(ToPyErr::to_py)?;
        entry_of(py, got, Entry::from_lease)
    }
}

/// Waits (GIL released, signals seen every few milliseconds) until `topic`'s segment exists
/// and is initialized.
///
/// Args:
///     topic: the topic name.
///     timeout: seconds to wait; `None` or `inf` wait forever.
///
/// Raises:
///     SegmentTimeoutError: the segment did not appear in time (also a `TimeoutError` and a
///         `SegmentOpenError`).
///     SegmentOpenError: the segment exists but cannot be opened (bad magic, owner, ...).
///     ValueError: a negative or NaN timeout.
#[pyfunction]
#[pyo3(signature = (topic, timeout = 5.0))]
pub fn wait_for_segment(py: Python<'_>, topic: &str, timeout: Option<f64>) -> PyResult<()> {
    let deadline = deadline(timeout)?;
    loop {
        let chunk = match deadline {
            Some(d) => d.saturating_duration_since(Instant::now()).min(WAIT_CHUNK),
            None => WAIT_CHUNK,
        };
        match py.allow_threads(|| syncscan_shm::wait_for_segment(topic, chunk)) {
            Ok(()) => return Ok(()),
            Err(
                e @ (syncscan_shm::SegmentOpenError::DoesNotExist { .. }
                | syncscan_shm::SegmentOpenError::NotInitialized { .. }),
            ) => {
                if deadline.is_some_and(|d| Instant::now() >= d) {
                    return Err(SegmentTimeoutError::new_err(format!(
                        "waited {}s for {}: {e}",
                        timeout.unwrap_or_default(),
                        syncscan_shm::segment_path(topic)
                    )));
                }
            }
            Err(e) => return Err(e.to_py()),
        }
        py.check_signals()?;
    }
}

/// The path of `topic`'s segment (`/dev/shm/syncscan.<topic>`).
#[pyfunction]
pub fn segment_path(topic: &str) -> String {
    syncscan_shm::segment_path(topic)
}
