//! The `fifo` pattern: every entry, in order; zero-copy while the reader keeps up, spilled to
//! private memory when it falls behind, and counted (never silent) losses beyond a memory bound.
//!
//! # How "zero-copy" and "the writer never blocks" fit together
//! Each entry is born *pending* for every registered fifo reader (one bit per reader in the
//! slot's `pending` word, set by the writer from the header's `fifo_mask` with one load and one
//! store: no per-reader work). The writer prefers slots nobody leases and no fifo reader still
//! needs, so while a fifo reader keeps up its entries stay in shared memory and it reads them
//! in place ([`Entry::Shared`]).
//!
//! When the reader falls half a ring behind, the writer's publish sees a pending slot half a
//! ring ahead and wakes the reader's *spill thread* (futex `pressure`). The spill thread pins
//! the oldest entries the consumer has not taken yet, copies them into a private queue
//! ([`Entry::Owned`]) and drops their pending bit, until the reader is a quarter ring behind.
//! The consumer then drains the queue before it returns to shared memory, so order is kept.
//!
//! The queue is bounded ([`FifoOptions::spill_limit`], in bytes). Beyond it, and if the spill
//! thread does not get CPU time before the writer laps the whole ring (the writer then takes
//! the oldest slot: it never waits), entries are lost: each one is counted in
//! [`FifoReader::dropped`] and logged with a `tracing` warning when noticed, and in the reader
//! table (`syncscan topics`) once the reader's position passes it, so that the table's position
//! and loss count always go together (a named reader restarted after a crash counts each lost
//! entry once, also when its position is committed in batches: [`FifoReader::defer_commit`]).

use crate::error::{ReaderOpenError, RecvError};
use crate::futex;
use crate::owner::TrustUids;
use crate::primitive::Ordering;
use crate::reader::{open_shared, Lease, Pattern, ReaderShared, WaitMode};
use crate::tend::WriterStatus;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use syncscan_core::Stamp;

/// Options of a [`FifoReader`].
#[derive(Debug, Clone, Copy)]
pub struct FifoOptions {
    /// How to wait for new entries.
    pub wait: WaitMode,
    /// Most bytes of spilled entries held in private memory (default 256 MiB).
    pub spill_limit: usize,
    /// Whether to run the spill thread (default true). Without it, a reader that falls a whole
    /// ring behind loses entries (counted).
    pub spill: bool,
    /// Owners of the segment accepted besides this process's effective uid (see
    /// [`crate::ReaderOptions::trust`]).
    pub trust: TrustUids,
}

impl Default for FifoOptions {
    fn default() -> FifoOptions {
        FifoOptions {
            wait: WaitMode::Futex,
            spill_limit: 256 << 20,
            spill: true,
            trust: TrustUids::none(),
        }
    }
}

/// An entry copied out of shared memory by the spill thread.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OwnedEntry {
    /// Sequence number.
    pub seq: u64,
    /// Stamp.
    pub stamp: Stamp,
    /// The bytes.
    pub data: Vec<u8>,
}

/// An entry delivered by a [`FifoReader`]: in shared memory, or spilled.
#[derive(Debug)]
pub enum Entry {
    /// Zero-copy, in shared memory.
    Shared(Lease),
    /// Copied to private memory because the reader was behind.
    Owned(OwnedEntry),
}

impl Entry {
    /// The entry's bytes.
    pub fn bytes(&self) -> &[u8] {
        match self {
            Entry::Shared(l) => l.bytes(),
            Entry::Owned(o) => &o.data,
        }
    }

    /// Sequence number.
    pub fn seq(&self) -> u64 {
        match self {
            Entry::Shared(l) => l.seq(),
            Entry::Owned(o) => o.seq,
        }
    }

    /// Stamp.
    pub fn stamp(&self) -> Stamp {
        match self {
            Entry::Shared(l) => l.stamp(),
            Entry::Owned(o) => o.stamp,
        }
    }

    /// Whether the entry is read in place in shared memory.
    pub fn is_zero_copy(&self) -> bool {
        matches!(self, Entry::Shared(_))
    }
}

struct Inner {
    /// Next sequence number to deliver.
    next: u64,
    /// First sequence number not yet taken from shared memory
    /// (`end == next + queue.len() + copying`).
    end: u64,
    /// The spill thread is copying entry `end - 1`.
    copying: bool,
    /// Spilled entries `next..`, `None` for a lost one (already counted).
    queue: VecDeque<Option<OwnedEntry>>,
    /// Bytes held in `queue`.
    bytes: usize,
    /// Lost entries the position has passed (counted at `next` moving past them, not when
    /// the spill thread noticed them): the reader table's loss count moves with its position.
    passed_lost: u64,
}

struct FifoState {
    inner: Mutex<Inner>,
    cv: Condvar,
    dropped: AtomicU64,
    spilled: AtomicU64,
    limit: usize,
    stop: AtomicBool,
}

impl FifoState {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Counts `n` lost entries in this process's count (and warns); the reader table's count
    /// follows when the position passes them (see [`Inner::passed_lost`]).
    fn lost(&self, shared: &ReaderShared, n: u64, why: &str) {
        use std::sync::atomic::Ordering::Relaxed;
        let before = self.dropped.fetch_add(n, Relaxed);
        let after = before + n;
        // Warn on the first loss and then at every power of two.
        if before == 0 || (after.is_power_of_two() && n > 0) {
            tracing::warn!(
                segment = shared.seg.path(),
                dropped = after,
                "fifo reader lost entries: {why}"
            );
        }
    }
}

/// A `fifo` reader: every entry in order, zero-copy while it keeps up (see the module docs).
pub struct FifoReader {
    shared: Arc<ReaderShared>,
    state: Arc<FifoState>,
    spill: Option<JoinHandle<()>>,
    /// For a resumed named reader: the newest entry at open (losses up to it happened while
    /// the reader was not running); 0 otherwise.
    resume_end: u64,
    /// Whether the position in the reader's table entry is advanced by [`FifoCommit::commit`]
    /// only (see [`FifoReader::defer_commit`]), not on delivery.
    deferred: bool,
    /// The reader table's loss count at open (a resumed name's earlier losses).
    base_dropped: u64,
}

/// A [`FifoReader`]'s position and the losses it passed to get there
/// ([`FifoReader::commit_point`]), to record with [`FifoCommit::commit`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CommitPoint {
    /// The last entry delivered or counted lost ([`FifoReader::position`]).
    pub position: u64,
    /// Entries up to `position` that this reader counted lost.
    pub lost: u64,
}

/// The handle that advances a [`FifoReader`]'s recorded position after
/// [`FifoReader::defer_commit`]: a named reader restarted after a crash continues after the
/// last position committed. Cheap to clone; usable from any thread.
#[derive(Clone)]
pub struct FifoCommit {
    shared: Arc<ReaderShared>,
    base_dropped: u64,
}

impl std::fmt::Debug for FifoCommit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FifoCommit")
            .field("segment", &self.shared.seg.path())
            .finish()
    }
}

impl FifoCommit {
    /// Records `point` (a [`FifoReader::commit_point`] taken after the entries up to it were
    /// made durable) as the reader's last consumed entry, and its losses up to there in the
    /// reader table's loss count (so that a successor that resumes here and finds the same
    /// entries gone does not count them a second time). A point older than the one recorded is
    /// ignored.
    pub fn commit(&self, point: CommitPoint) {
        let e = self.shared.seg.reader(self.shared.index);
        // Relaxed: as the reader's own marks in `try_next` (a successor reads the record after
        // taking over the entry, ordered by its pid word). fetch_max keeps the record monotonic.
        e.dropped.fetch_max(self.base_dropped + point.lost, Ordering::Relaxed);
        e.last_seq.fetch_max(point.position, Ordering::Relaxed);
    }

    /// The position recorded now.
    pub fn committed(&self) -> u64 {
        self.shared
            .seg
            .reader(self.shared.index)
            .last_seq
            .load(Ordering::Relaxed)
    }
}

impl std::fmt::Debug for FifoReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FifoReader")
            .field("segment", &self.shared.seg.path())
            .field("dropped", &self.dropped())
            .finish()
    }
}

fn clear_pending(shared: &ReaderShared, slot: u32) {
    // Relaxed: `pending` is a hint for the writer's slot choice, not a lease; we hold the
    // lease on this slot, so the bit still belongs to this entry.
    shared.seg.slot(slot).pending.fetch_and(!shared.bit, Ordering::Relaxed);
}

impl FifoReader {
    /// Attaches to `topic`; the first entry delivered is the first one published after this.
    pub fn open(topic: &str, options: FifoOptions) -> Result<FifoReader, ReaderOpenError> {
        Self::open_with(topic, None, options)
    }

    /// Attaches to `topic` as the reader called `name` (1 to [`crate::MAX_READER_NAME`] bytes,
    /// unique among the live readers of the buffer: a second live reader of the name gets
    /// [`ReaderOpenError::NameInUse`]).
    ///
    /// The reader's table entry records the last entry it delivered, and keeps that record
    /// when the reader closes or its process dies. Opened again with the same name (after a
    /// crash: once the old owner is dead), the reader takes that entry over and continues
    /// after it: what is still in the ring is delivered, what the writer overwrote meanwhile
    /// is counted in [`FifoReader::dropped`] and logged, never silent. The first open of a
    /// name starts, like [`FifoReader::open`], after the newest entry. An entry the process
    /// had been handed but not finished with when it died is not delivered again.
    ///
    /// The record lives in the segment: a writer that recreates the segment (another layout,
    /// no live reader) or removes it ends it, and so does an anonymous reader that needs an
    /// entry when the table holds nothing but records.
    pub fn open_named(topic: &str, name: &str, options: FifoOptions) -> Result<FifoReader, ReaderOpenError> {
        Self::open_with(topic, Some(name), options)
    }

    /// [`FifoReader::open_named`] with the name `<component>/<stream>` if this process has a
    /// component name ([`crate::set_component_name`], set by `syncscan node` and
    /// `syncscan record` under `syncscan run`), else [`FifoReader::open`]. `<stream>` is the
    /// topic after its first `.` (the run prefix), or the whole topic.
    pub fn open_as_component(topic: &str, options: FifoOptions) -> Result<FifoReader, ReaderOpenError> {
        match crate::component_reader_name(topic) {
            Some(name) => Self::open_with(topic, Some(&name), options),
            None => Self::open_with(topic, None, options),
        }
    }

    fn open_with(topic: &str, name: Option<&str>, options: FifoOptions) -> Result<FifoReader, ReaderOpenError> {
        let shared = open_shared(topic, Pattern::Fifo, options.wait, options.trust, name)?;
        let h = shared.seg.header();
        // SeqCst pairs with the SeqCst load of fifo_mask in `Loan::publish`: every entry whose
        // publish loads the mask after this is born pending for us.
        h.writer.fifo_mask.fetch_or(shared.bit, Ordering::SeqCst);
        // SeqCst: ordered after the fetch_or in the single total order, so entries after this
        // one (all of them but possibly the one being published right now) are pending for us.
        let w = h.notify.write_seq.load(Ordering::SeqCst);
        // A resumed record is untrusted like everything in the segment: it must name an entry
        // that was published.
        let (next, resume_end) = match shared.resumed {
            Some(last) if last <= w => {
                if last < w {
                    tracing::info!(
                        segment = shared.seg.path(),
                        reader = name.unwrap_or(""),
                        last,
                        behind = w - last,
                        "named fifo reader resumes after its last delivered entry"
                    );
                }
                (last + 1, w)
            }
            Some(last) => {
                tracing::warn!(
                    segment = shared.seg.path(),
                    reader = name.unwrap_or(""),
                    last,
                    written = w,
                    "named fifo reader's record is past the newest entry (segment reset or \
                     corrupt): starting after the newest entry"
                );
                (w + 1, 0)
            }
            None => (w + 1, 0),
        };
        shared
            .seg
            .reader(shared.index)
            .last_seq
            .store(next - 1, Ordering::Relaxed);
        let state = Arc::new(FifoState {
            inner: Mutex::new(Inner {
                next,
                end: next,
                copying: false,
                queue: VecDeque::new(),
                bytes: 0,
                passed_lost: 0,
            }),
            cv: Condvar::new(),
            dropped: AtomicU64::new(0),
            spilled: AtomicU64::new(0),
            limit: options.spill_limit,
            stop: AtomicBool::new(false),
        });
        let spill = if options.spill {
            let (sh, st) = (Arc::clone(&shared), Arc::clone(&state));
            Some(
                std::thread::Builder::new()
                    .name("syncscan-spill".into())
                    .spawn(move || spill_loop(&sh, &st))
                    .map_err(|e| {
                        ReaderOpenError::Open(crate::SegmentOpenError::Io {
                            segment: shared.seg.path().to_owned(),
                            op: "spawn spill thread",
                            source: e,
                        })
                    })?,
            )
        } else {
            None
        };
        Ok(FifoReader {
            base_dropped: shared.seg.reader(shared.index).dropped.load(Ordering::Relaxed),
            shared,
            state,
            spill,
            resume_end,
            deferred: false,
        })
    }

    /// Non-blocking: the next entry if it has been published.
    pub fn try_next(&mut self) -> Result<Option<Entry>, RecvError> {
        let st = &self.state;
        let resume_end = self.resume_end;
        let deferred = self.deferred;
        let entry = self.shared.seg.reader(self.shared.index);
        // The reader's position (last entry delivered or counted lost), in its table entry: a
        // named reader that restarts continues after it. Relaxed: only this reader writes it,
        // and a successor reads it after taking the entry (ordered by the entry's pid word).
        let mark = |next: u64| {
            if !deferred {
                entry.last_seq.store(next - 1, Ordering::Relaxed);
            }
        };
        // The position passes `n` lost entries: in the table's count with the position (at a
        // commit when deferred).
        let shared = &self.shared;
        let pass_lost = |g: &mut Inner, n: u64| {
            g.passed_lost += n;
            if !deferred {
                shared.add_dropped(n);
            }
        };
        let why = |s: u64| {
            if s <= resume_end {
                "overwritten while the named reader was not running"
            } else {
                "the writer lapped the ring"
            }
        };
        let mut g = st.lock();
        loop {
            if let Some(front) = g.queue.pop_front() {
                g.next += 1;
                mark(g.next);
                match front {
                    Some(e) => {
                        g.bytes -= e.data.len();
                        return Ok(Some(Entry::Owned(e)));
                    }
                    None => {
                        pass_lost(&mut g, 1);
                        continue;
                    }
                }
            }
            if g.copying {
                g = st.cv.wait(g).unwrap_or_else(|p| p.into_inner());
                continue;
            }
            let s = g.next;
            let w = self.shared.write_seq();
            if w < s {
                return Ok(None);
            }
            if w >= 1 << 48 {
                return Err(self.shared.corrupt(format!("write sequence {w} is out of range")));
            }
            // Entries more than a publish log behind are gone for sure: count them at once
            // instead of failing to pin them one by one.
            let log_len = u64::from(self.shared.seg.layout().log_len);
            if w - s >= log_len {
                let skip = w - s - log_len + 1;
                g.next += skip;
                g.end = g.next;
                st.lost(&self.shared, skip, why(s));
                pass_lost(&mut g, skip);
                mark(g.next);
                continue;
            }
            g.next += 1;
            g.end = g.next;
            match self.shared.pin(s) {
                Ok(Some(lease)) => {
                    clear_pending(&self.shared, lease.slot());
                    mark(g.next);
                    return Ok(Some(Entry::Shared(lease)));
                }
                Ok(None) => {
                    st.lost(&self.shared, 1, why(s));
                    pass_lost(&mut g, 1);
                    mark(g.next);
                }
                Err(e) => {
                    st.lost(&self.shared, 1, "corrupt entry");
                    pass_lost(&mut g, 1);
                    mark(g.next);
                    return Err(e);
                }
            }
        }
    }

    /// Blocks until the next entry is published, for at most `timeout` (`Ok(None)` on
    /// timeout). Once every entry of a dead or closed writer is delivered, returns
    /// [`RecvError::WriterDead`] / [`RecvError::WriterClosed`]; the reader stays attached and
    /// continues with a restarted writer.
    pub fn next_timeout(&mut self, timeout: Duration) -> Result<Option<Entry>, RecvError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(e) = self.try_next()? {
                return Ok(Some(e));
            }
            let target = self.state.lock().next;
            if !self.shared.wait_for(target, Some(deadline))? {
                return Ok(None);
            }
        }
    }

    /// Blocks up to `timeout` until the next entry is available (spilled or published),
    /// without taking it. `Ok(false)` on timeout; errors as [`FifoReader::next_timeout`].
    pub fn wait_available(&mut self, timeout: Duration) -> Result<bool, RecvError> {
        let target = {
            let g = self.state.lock();
            if !g.queue.is_empty() {
                return Ok(true);
            }
            g.next
        };
        self.shared.wait_for(target, Some(Instant::now() + timeout))
    }

    /// Entries lost so far (beyond the spill bound, or lapped by the writer).
    pub fn dropped(&self) -> u64 {
        self.state.dropped.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Entries copied to private memory so far.
    pub fn spilled(&self) -> u64 {
        self.state.spilled.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Bytes of spilled entries held now.
    pub fn spilled_bytes(&self) -> usize {
        self.state.lock().bytes
    }

    /// For a named reader that took over the record of an earlier one: the sequence number of
    /// the last entry delivered (or counted lost) before; `None` for a first or anonymous open.
    pub fn resumed_after(&self) -> Option<u64> {
        self.shared.resumed
    }

    /// Sequence number of the next entry this reader will deliver.
    pub fn next_seq(&self) -> u64 {
        self.state.lock().next
    }

    /// The reader's position: the last entry delivered or counted lost (`next_seq() - 1`).
    pub fn position(&self) -> u64 {
        self.state.lock().next - 1
    }

    /// Entries lost by this reader's name across its restarts, up to its position: the count
    /// its table entry had at open (a resumed name's earlier processes) plus the losses this
    /// reader passed. Without [`FifoReader::defer_commit`] the table entry holds this count;
    /// with it, the table catches up at each [`FifoCommit::commit`].
    pub fn dropped_total(&self) -> u64 {
        self.base_dropped + self.state.lock().passed_lost
    }

    /// The position and the losses passed to reach it, read together (see
    /// [`FifoCommit::commit`]).
    pub fn commit_point(&self) -> CommitPoint {
        let g = self.state.lock();
        CommitPoint {
            position: g.next - 1,
            lost: g.passed_lost,
        }
    }

    /// From now on the reader's recorded position (where a named reader restarted after a
    /// crash continues) advances only through the returned handle's [`FifoCommit::commit`],
    /// not when an entry is delivered. A consumer that makes entries durable in batches (the
    /// recorder writes its file every 250 ms) commits each batch once it is written, so that a
    /// crash before the write delivers the batch again to its successor instead of losing it.
    pub fn defer_commit(&mut self) -> FifoCommit {
        self.deferred = true;
        FifoCommit {
            shared: Arc::clone(&self.shared),
            base_dropped: self.base_dropped,
        }
    }

    /// The writer's state.
    pub fn writer_status(&self) -> WriterStatus {
        self.shared.writer_status()
    }
}

impl Drop for FifoReader {
    fn drop(&mut self) {
        self.state.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let h = self.shared.seg.header();
        if let Some(t) = self.spill.take() {
            // SeqCst: see `spill_loop`; wakes the spill thread so it sees `stop`.
            h.wake.pressure.fetch_add(1, Ordering::SeqCst);
            futex::wake_all(&h.wake.pressure);
            let _ = t.join();
        }
        // SeqCst pairs with the SeqCst load in `Loan::publish`.
        h.writer.fifo_mask.fetch_and(!self.shared.bit, Ordering::SeqCst);
        for i in 0..self.shared.seg.layout().slot_count {
            // Relaxed: a hint, see `clear_pending`. Leases still held by this process's
            // entries are released when they drop.
            self.shared
                .seg
                .slot(i)
                .pending
                .fetch_and(!self.shared.bit, Ordering::Relaxed);
        }
    }
}

fn spill_loop(shared: &Arc<ReaderShared>, st: &FifoState) {
    let n = u64::from(shared.seg.layout().slot_count);
    let high = (n / 2).max(1);
    let low = (n / 4).max(1);
    let log_len = u64::from(shared.seg.layout().log_len);
    let wake = &shared.seg.header().wake;
    let lag = |end: u64| (shared.write_seq() + 1).saturating_sub(end);
    while !st.stop.load(std::sync::atomic::Ordering::Relaxed) {
        // SeqCst (load, increment, re-check) pairs with the SeqCst load of pressure_waiters
        // and increment of pressure in `Loan::publish`: no lost wake-up.
        let p = wake.pressure.load(Ordering::SeqCst);
        if lag(st.lock().end) <= high {
            wake.pressure_waiters.fetch_add(1, Ordering::SeqCst);
            if lag(st.lock().end) <= high {
                futex::wait(&wake.pressure, p, Duration::from_millis(20));
            }
            wake.pressure_waiters.fetch_sub(1, Ordering::SeqCst);
        }
        loop {
            let (s, held) = {
                let mut g = st.lock();
                // Beyond a whole publish log the entries are gone: the consumer counts them
                // in one step (`try_next`).
                if lag(g.end) <= low || lag(g.end) > log_len || g.copying {
                    break;
                }
                let s = g.end;
                g.end += 1;
                g.copying = true;
                (s, g.bytes)
            };
            let item = match shared.pin(s) {
                Ok(Some(lease)) => {
                    let len = lease.bytes().len();
                    let item = if held + len <= st.limit {
                        st.spilled.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        Some(OwnedEntry {
                            seq: s,
                            stamp: lease.stamp(),
                            data: lease.bytes().to_vec(),
                        })
                    } else {
                        st.lost(shared, 1, "spill memory bound reached");
                        None
                    };
                    clear_pending(shared, lease.slot());
                    item
                }
                Ok(None) => {
                    st.lost(shared, 1, "the writer lapped the ring");
                    None
                }
                Err(_) => {
                    st.lost(shared, 1, "corrupt entry");
                    None
                }
            };
            let mut g = st.lock();
            g.bytes += item.as_ref().map_or(0, |e| e.data.len());
            g.queue.push_back(item);
            g.copying = false;
            drop(g);
            st.cv.notify_all();
        }
    }
}

static COMPONENT: Mutex<Option<String>> = Mutex::new(None);

/// Names this process as component `name` of a run (or clears it with `None`): from then on
/// [`FifoReader::open_as_component`] opens named readers `<name>/<stream>` that resume after a
/// restart. Set by `syncscan node` and `syncscan record` when the supervisor passes
/// `--component`.
pub fn set_component_name(name: Option<&str>) {
    *COMPONENT.lock().unwrap_or_else(|p| p.into_inner()) = name.map(str::to_owned);
}

/// The name set with [`set_component_name`].
pub fn component_name() -> Option<String> {
    COMPONENT.lock().unwrap_or_else(|p| p.into_inner()).clone()
}

/// `<component>/<stream>` for `topic` (see [`FifoReader::open_as_component`]), cut to
/// [`crate::MAX_READER_NAME`] bytes.
pub(crate) fn component_reader_name(topic: &str) -> Option<String> {
    let c = component_name()?;
    let stream = topic.split_once('.').map_or(topic, |(_, s)| s);
    let mut name = format!("{c}/{stream}");
    let mut cut = name.len().min(crate::MAX_READER_NAME);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    name.truncate(cut);
    Some(name)
}
