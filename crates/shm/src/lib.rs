//! syncscan-shm: the Multi-Buffer, a named shared-memory ring with one writer and any number of
//! zero-copy readers in any processes.
//!
//! # Brief overview
//! - A [`Writer`] (made by [`WriterOptions::create`]) owns the segment `/dev/shm/syncscan.<topic>`
//!   with `N` slots of fixed capacity. It [loans](Writer::loan) a slot, the caller encodes the
//!   entry in place, and [`Loan::publish`] makes it visible. The writer never waits for a reader
//!   and never overwrites a slot a reader holds.
//! - Readers pin entries as [`Lease`]s: the bytes stay in shared memory, shared by every reader
//!   that holds them, and the slot is not reused until the last lease is dropped. There are three
//!   patterns, each with a non-blocking port (`try_next`/`latest`) and a notification port that
//!   sleeps on a futex (or spins, with [`WaitMode::Spin`]):
//!   - [`SyncReader`]: woken for each new entry; [`SyncReader::spawn`] runs a callback per entry.
//!   - [`FifoReader`]: every entry in order; zero-copy while it keeps up, spilled to private
//!     memory up to a bound when it falls behind; losses beyond that are counted
//!     ([`FifoReader::dropped`]) and logged, never silent.
//!   - [`LatestReader`]: the newest entry on demand, never torn.
//! - Crash safety: a reader killed while holding leases is detected by pid plus process start
//!   time and its leases are released within [`RECLAIM_PERIOD`]; a dead writer is reported as
//!   [`RecvError::WriterDead`] (distinct from [`RecvError::WriterClosed`]); a restarted writer
//!   takes the segment over and attached readers continue with its entries.
//! - Ownership: a reader opens only segments its effective uid owns unless told to trust other
//!   uids ([`TrustUids`], [`set_process_trust`]); a writer takes over only its own segments with
//!   exactly its mode ([`SegmentOpenError::UntrustedOwner`], [`SegmentOpenError::TakeoverRefused`]).
//! - Named fifo readers ([`FifoReader::open_named`]) keep their position in the segment and,
//!   restarted after a crash, continue after the last entry they delivered.
//! - Shared memory is untrusted input: every header is checked on open ([`SegmentOpenError`]
//!   names the segment and the mismatch) and every index and length read from it is validated.
//! - [`admin`] lists, inspects and cleans the buffers of the machine.
//!
//! # Example
//! ```
//! use syncscan_shm::{FifoOptions, FifoReader, WriterOptions};
//! use syncscan_core::Stamp;
//! use std::time::Duration;
//! # let topic = format!("doc-example-{}", std::process::id());
//! let mut writer = WriterOptions::new(&topic).slots(8).capacity(1024).create()?;
//! let mut reader = FifoReader::open(&topic, FifoOptions::default())?;
//!
//! let mut loan = writer.loan()?;
//! loan.buf_mut()[..5].copy_from_slice(b"hello");
//! loan.publish(5, Stamp::from_nanos(42))?;
//!
//! let entry = reader.next_timeout(Duration::from_secs(1))?.expect("published");
//! assert_eq!(entry.bytes(), b"hello");
//! assert!(entry.is_zero_copy());
//! # drop(entry); drop(reader); drop(writer);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//! See `examples/writer.rs` and `examples/reader.rs` for a pair of processes.
//!
//! # Design
//! The segment layout is in `src/layout.rs` (module-private; its module docs draw the map),
//! the slot protocol in [`protocol`], the fifo spill design in the docs of [`FifoReader`]'s
//! module (`src/fifo.rs`).
//! Readers per buffer are limited to [`MAX_READERS`] (one lease bit each in a 64-bit slot word,
//! so that the leases of a dead reader can be released exactly, with no counts to repair).
#![deny(missing_docs)]
#![cfg(target_os = "linux")]

mod primitive;
#[doc(hidden)]
pub mod protocol;

#[cfg(not(loom))]
pub mod admin;
#[cfg(not(loom))]
mod error;
#[cfg(not(loom))]
mod fifo;
#[cfg(not(loom))]
mod futex;
#[cfg(not(loom))]
mod layout;
#[cfg(not(loom))]
mod liveness;
#[cfg(not(loom))]
mod owner;
#[cfg(not(loom))]
mod patterns;
#[cfg(not(loom))]
mod reader;
#[cfg(not(loom))]
mod segment;
#[cfg(not(loom))]
pub mod synthetic;
#[cfg(not(loom))]
mod tend;
#[cfg(not(loom))]
mod writer;

#[cfg(not(loom))]
pub use error::{LoanError, PublishError, ReaderOpenError, RecvError, SegmentOpenError, WriterOpenError};
#[cfg(not(loom))]
pub(crate) use fifo::component_reader_name;
#[cfg(not(loom))]
pub use fifo::{
    component_name, set_component_name, CommitPoint, Entry, FifoCommit, FifoOptions, FifoReader, OwnedEntry,
};
#[cfg(not(loom))]
pub use layout::{LAYOUT_VERSION, MAX_CAPACITY, MAX_READERS, MAX_READER_NAME, MAX_SLOTS, MIN_SLOTS};
#[cfg(not(loom))]
pub use liveness::{current as current_process, ProcessId};
#[cfg(not(loom))]
pub use owner::{
    effective_uid, process_trust, set_process_trust, trusts_owner, user_name, TooManyTrustedUids, TrustUids,
};
#[cfg(not(loom))]
pub use patterns::{LatestReader, SyncHandle, SyncReader};
#[cfg(not(loom))]
pub use reader::{wait_for_segment, Lease, Pattern, ReaderOptions, UnknownPattern, WaitMode};
#[cfg(not(loom))]
pub use segment::{segment_path, SEGMENT_PREFIX};
#[cfg(not(loom))]
pub use tend::{ReaderInfo, WriterStatus};
#[cfg(not(loom))]
pub use writer::{Loan, OwnedLoan, Writer, WriterOptions, RECLAIM_PERIOD};
