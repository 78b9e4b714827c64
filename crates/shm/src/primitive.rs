//! The atomics the slot protocol is built from, in one place so that loom can replace them.
//!
//! Under `--cfg loom` the types come from `loom::sync::atomic`; otherwise from `core`. Only the
//! in-process protocol model ([`crate::protocol`]) is compiled under loom: loom atomics cannot
//! live in a shared-memory segment.

#[cfg(loom)]
#[allow(unused_imports)]
pub(crate) use loom::sync::atomic::{AtomicI64, AtomicU32, AtomicU64, Ordering};

#[cfg(not(loom))]
pub(crate) use core::sync::atomic::{AtomicI64, AtomicU32, AtomicU64, Ordering};

/// A spin-loop hint that loom understands as a yield point.
#[inline]
#[cfg_attr(loom, allow(dead_code))]
pub(crate) fn spin_hint() {
    #[cfg(loom)]
    loom::thread::yield_now();
    #[cfg(not(loom))]
    core::hint::spin_loop();
}
