//! Tending a segment: who writes, who reads, and releasing what dead readers held.
//!
//! Any opener may run [`reclaim_dead_readers`]; the writer also runs it from its janitor thread
//! every [`crate::RECLAIM_PERIOD`], so the leases of a reader killed with `kill -9` are released
//! within that period even if nobody else opens the buffer.

use crate::layout::{ReaderEntry, MAX_READERS, MAX_READER_NAME, PID_RECLAIMING, WRITER_CLOSED};
use crate::liveness::is_alive;
use crate::primitive::Ordering;
use crate::protocol;
use crate::segment::Segment;

/// The state of a buffer's writer, as seen by a reader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriterStatus {
    /// A live process writes; `epoch` counts the writers the segment has had (1 = creator).
    Alive {
        /// The writer's pid.
        pid: u64,
        /// Writer generation.
        epoch: u64,
    },
    /// The writer closed the buffer (dropped its [`crate::Writer`]).
    Closed,
    /// The writer process died without closing.
    Dead {
        /// The dead writer's pid.
        pid: u64,
    },
}

pub(crate) fn writer_status(seg: &Segment) -> WriterStatus {
    let w = &seg.header().writer;
    // Acquire pairs with the Release stores in `Writer::create` / `Writer::drop`.
    let state = w.state.load(Ordering::Acquire);
    let pid = w.pid.load(Ordering::Acquire);
    let start = w.start_time.load(Ordering::Acquire);
    let epoch = w.epoch.load(Ordering::Relaxed);
    if pid == 0 || state == WRITER_CLOSED {
        WriterStatus::Closed
    } else if is_alive(pid, start) {
        WriterStatus::Alive { pid, epoch }
    } else {
        WriterStatus::Dead { pid }
    }
}

/// One registered reader.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReaderInfo {
    /// Reader table index (its lease bit).
    pub index: u32,
    /// Owning pid.
    pub pid: u64,
    /// Whether the owner is alive (pid and start time match).
    pub alive: bool,
    /// The reader's pattern, if the stored code is valid.
    pub pattern: Option<crate::Pattern>,
    /// Entries delivered.
    pub consumed: u64,
    /// Entries lost (fifo) or skipped (sync).
    pub dropped: u64,
    /// Sequence number of the last entry delivered to the application (fifo readers).
    pub last_seq: u64,
    /// The reader's name, for named fifo readers (`None` for anonymous readers or a stored
    /// name that is not valid UTF-8).
    pub name: Option<String>,
}

/// The name stored in reader entry `e`, as raw bytes (empty: anonymous). A stored length out
/// of range counts as no name.
pub(crate) fn entry_name(e: &ReaderEntry) -> Vec<u8> {
    let len = e.name_len.load(Ordering::Relaxed) as usize;
    if len > MAX_READER_NAME {
        return Vec::new();
    }
    let mut out: Vec<u8> = e
        .name
        .iter()
        .flat_map(|w| w.load(Ordering::Relaxed).to_le_bytes())
        .collect();
    out.truncate(len);
    out
}

/// Stores `name` (at most [`MAX_READER_NAME`] bytes) in reader entry `e`, which the caller owns.
pub(crate) fn set_entry_name(e: &ReaderEntry, name: &[u8]) {
    debug_assert!(name.len() <= MAX_READER_NAME);
    let name = &name[..name.len().min(MAX_READER_NAME)];
    for (i, w) in e.name.iter().enumerate() {
        let mut b = [0u8; 8];
        for (k, byte) in b.iter_mut().enumerate() {
            *byte = name.get(i * 8 + k).copied().unwrap_or(0);
        }
        w.store(u64::from_le_bytes(b), Ordering::Relaxed);
    }
    e.name_len.store(name.len() as u32, Ordering::Relaxed);
}

pub(crate) fn readers(seg: &Segment) -> Vec<ReaderInfo> {
    (0..MAX_READERS)
        .filter_map(|r| {
            let e = seg.reader(r);
            // Acquire pairs with the Release store of start_time in registration.
            let pid = e.pid.load(Ordering::Acquire);
            if pid == 0 || pid == PID_RECLAIMING {
                return None;
            }
            let start = e.start_time.load(Ordering::Acquire);
            Some(ReaderInfo {
                index: r,
                pid,
                alive: is_alive(pid, start),
                pattern: crate::Pattern::from_code(e.pattern.load(Ordering::Relaxed)),
                consumed: e.consumed.load(Ordering::Relaxed),
                dropped: e.dropped.load(Ordering::Relaxed),
                last_seq: e.last_seq.load(Ordering::Relaxed),
                name: Some(entry_name(e))
                    .filter(|n| !n.is_empty())
                    .and_then(|n| String::from_utf8(n).ok()),
            })
        })
        .collect()
}

/// Releases every lease and pending mark of reader bit `r` (idempotent).
pub(crate) fn release_reader_bits(seg: &Segment, r: u32) {
    let bit = 1u64 << r;
    // SeqCst pairs with the SeqCst load of fifo_mask in `Loan::publish`.
    seg.header().writer.fifo_mask.fetch_and(!bit, Ordering::SeqCst);
    for i in 0..seg.layout().slot_count {
        let s = seg.slot(i);
        protocol::unpin(&s.ctl, bit);
        // Relaxed: `pending` is a hint for the writer's slot choice, never a lease.
        s.pending.fetch_and(!bit, Ordering::Relaxed);
    }
}

/// Releases the leases of readers whose process is gone; returns how many were reclaimed.
///
/// A reclaimed entry is free again but keeps its name and resume record (`last_seq`,
/// counters), so that a named fifo reader that restarts finds them.
pub(crate) fn reclaim_dead_readers(seg: &Segment) -> u32 {
    (0..MAX_READERS).filter(|&r| reclaim_if_dead(seg, r)).count() as u32
}

/// Reclaims reader entry `r` if its owner is dead; whether it did.
pub(crate) fn reclaim_if_dead(seg: &Segment, r: u32) -> bool {
    let e = seg.reader(r);
    // Acquire pairs with the Release stores in registration.
    let pid = e.pid.load(Ordering::Acquire);
    if pid == 0 || pid == PID_RECLAIMING {
        return false;
    }
    let start = e.start_time.load(Ordering::Acquire);
    if is_alive(pid, start) {
        return false;
    }
    // Take the entry exclusively, so that two reclaimers never clear the bits of a reader that
    // registered at this index in between.
    if !protocol::begin_reclaim(&e.pid, pid) {
        return false;
    }
    release_reader_bits(seg, r);
    e.start_time.store(0, Ordering::Relaxed);
    // The bits are clear before the entry can be taken again (see `protocol::free_entry`).
    protocol::free_entry(&e.pid);
    true
}

/// Whether any live reader is registered.
pub(crate) fn has_live_readers(seg: &Segment) -> bool {
    readers(seg).iter().any(|r| r.alive)
}
