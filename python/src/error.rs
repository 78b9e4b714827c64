//! Python exception classes: one per Rust error enum of `syncscan-shm`, all deriving from
//! `SyncscanError`. Each conversion keeps the Rust error's message, which names the segment.
//!
//! The classes themselves are defined in Python (`syncscan/errors.py`), so that they are
//! ordinary picklable classes named `syncscan.<Name>` with builtin bases where they fit
//! (`PoseLookupError` is a `LookupError`, timeouts are `TimeoutError`s); this module imports
//! them on first use.

use pyo3::prelude::*;

pyo3::import_exception!(syncscan.errors, SegmentOpenError);
pyo3::import_exception!(syncscan.errors, SegmentTimeoutError);
pyo3::import_exception!(syncscan.errors, WriterOpenError);
pyo3::import_exception!(syncscan.errors, ReaderOpenError);
pyo3::import_exception!(syncscan.errors, LoanError);
pyo3::import_exception!(syncscan.errors, PublishError);
pyo3::import_exception!(syncscan.errors, RecvError);
pyo3::import_exception!(syncscan.errors, EncodeError);
pyo3::import_exception!(syncscan.errors, DecodeError);
pyo3::import_exception!(syncscan.errors, MessageTypeError);
pyo3::import_exception!(syncscan.errors, ConfigError);
pyo3::import_exception!(syncscan.errors, PoseLookupError);
pyo3::import_exception!(syncscan.errors, TumError);
pyo3::import_exception!(syncscan.errors, ClosedError);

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
