//! Python exception classes: one per Rust error enum of `syncscan-shm`, all deriving from
//! `SyncscanError`. Each conversion keeps the Rust error's message, which names the segment.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    _syncscan,
    SyncscanError,
    PyException,
    "Base class of every syncscan error."
);
create_exception!(
    _syncscan,
    SegmentOpenError,
    SyncscanError,
    "Opening a segment failed (missing, not initialized, bad magic, version or layout mismatch)."
);
create_exception!(
    _syncscan,
    WriterOpenError,
    SyncscanError,
    "Creating a writer failed (bad configuration, another live writer, incompatible takeover)."
);
create_exception!(
    _syncscan,
    ReaderOpenError,
    SyncscanError,
    "Opening a reader failed (segment problem or too many readers)."
);
create_exception!(
    _syncscan,
    LoanError,
    SyncscanError,
    "The writer could not loan a slot (all slots leased, or a lossless fifo reader is behind)."
);
create_exception!(
    _syncscan,
    PublishError,
    SyncscanError,
    "Publishing failed (entry larger than the slot capacity, or no slot to loan)."
);
create_exception!(
    _syncscan,
    RecvError,
    SyncscanError,
    "Receiving failed (writer dead or closed, or the segment is corrupt)."
);
create_exception!(_syncscan, EncodeError, SyncscanError, "Encoding a wire message failed.");
create_exception!(
    _syncscan,
    DecodeError,
    SyncscanError,
    "Decoding a wire message failed (truncated, bad magic, ...)."
);
create_exception!(
    _syncscan,
    ConfigError,
    SyncscanError,
    "A fusion configuration (PoseTrack bounds) is invalid."
);
create_exception!(
    _syncscan,
    LookupError,
    SyncscanError,
    "A pose lookup failed (too old, not yet available, gap too large)."
);
create_exception!(
    _syncscan,
    TumError,
    SyncscanError,
    "Reading a TUM RGB-D sequence or trajectory failed."
);
create_exception!(
    _syncscan,
    ClosedError,
    SyncscanError,
    "The object was closed (a reader or writer after close(), an entry after its `with` block)."
);

/// Adds the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SyncscanError", py.get_type::<SyncscanError>())?;
    m.add("SegmentOpenError", py.get_type::<SegmentOpenError>())?;
    m.add("WriterOpenError", py.get_type::<WriterOpenError>())?;
    m.add("ReaderOpenError", py.get_type::<ReaderOpenError>())?;
    m.add("LoanError", py.get_type::<LoanError>())?;
    m.add("PublishError", py.get_type::<PublishError>())?;
    m.add("RecvError", py.get_type::<RecvError>())?;
    m.add("EncodeError", py.get_type::<EncodeError>())?;
    m.add("DecodeError", py.get_type::<DecodeError>())?;
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    m.add("LookupError", py.get_type::<LookupError>())?;
    m.add("TumError", py.get_type::<TumError>())?;
    m.add("ClosedError", py.get_type::<ClosedError>())?;
    Ok(())
}

/// Converts a Rust error into its Python exception.
pub trait ToPyErr {
    /// The Python exception for this error.
    fn to_py(self) -> PyErr;
}

macro_rules! map_error {
    ($rust:ty => $py:ty) => {
        impl ToPyErr for $rust {
            fn to_py(self) -> PyErr {
                <$py>::new_err(self.to_string())
            }
        }
    };
}

map_error!(syncscan_shm::SegmentOpenError => SegmentOpenError);
map_error!(syncscan_shm::WriterOpenError => WriterOpenError);
map_error!(syncscan_shm::ReaderOpenError => ReaderOpenError);
map_error!(syncscan_shm::LoanError => LoanError);
map_error!(syncscan_shm::PublishError => PublishError);
map_error!(syncscan_shm::RecvError => RecvError);

/// The error raised when using a closed object.
pub fn closed(what: &str) -> PyErr {
    ClosedError::new_err(format!("{what} is closed"))
}
