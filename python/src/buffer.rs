//! Filling a CPython `Py_buffer` for a 1-D byte area, shared by the read-only entry export
//! (`reader::Pin`) and the writable loan export (`writer::Loan`).

use pyo3::ffi;
use std::ffi::{c_int, c_void};

/// Fills `view` as a 1-D buffer of `len` unsigned bytes at `buf`, owned by `owner`.
///
/// `shape`, `strides` and `format` are set only when `flags` ask for them, as the buffer
/// protocol requires; `shape`/`strides` point into the view itself (allowed for 1-D buffers)
/// and `format` to a static C string.
///
/// # Safety
/// `view` must be a non-null `Py_buffer` that CPython hands to `__getbuffer__` to fill; `owner`
/// must be a new strong reference (it is stored in `view.obj` and dropped by CPython when the
/// view is released); `buf..buf + len` must stay valid (and, if `readonly` is false, writable by
/// this view alone) until then.
pub unsafe fn fill_bytes_view(
    view: *mut ffi::Py_buffer,
    owner: *mut ffi::PyObject,
    buf: *mut c_void,
    len: usize,
    readonly: bool,
    flags: c_int,
) {
    let asks = |flag: c_int| flags & flag == flag;
    // SAFETY: the caller guarantees `view` is a live, writable Py_buffer and the area outlives
    // the view; every pointer stored is either the caller's, into `view` itself, or static.
    unsafe {
        (*view).obj = owner;
        (*view).buf = buf;
        (*view).len = len as isize;
        (*view).readonly = c_int::from(readonly);
        (*view).itemsize = 1;
        (*view).format = if asks(ffi::PyBUF_FORMAT) {
            c"B".as_ptr() as *mut _
        } else {
            std::ptr::null_mut()
        };
        (*view).ndim = 1;
        (*view).shape = if asks(ffi::PyBUF_ND) {
            &mut (*view).len
        } else {
            std::ptr::null_mut()
        };
        (*view).strides = if asks(ffi::PyBUF_STRIDES) {
            &mut (*view).itemsize
        } else {
            std::ptr::null_mut()
        };
        (*view).suboffsets = std::ptr::null_mut();
        (*view).internal = std::ptr::null_mut();
    }
}
