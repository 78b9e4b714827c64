//! The reader side shared by every pattern: registration in the reader table, pinning entries
//! as [`Lease`]s, and waiting for the writer (futex or spin).

use crate::error::{ReaderOpenError, RecvError, SegmentOpenError};
use crate::futex;
use crate::layout::{MAX_READERS, MAX_READER_NAME, PID_RECLAIMING, WRITER_CLOSED};
use crate::liveness;
use crate::owner::TrustUids;
use crate::primitive::{spin_hint, Ordering};
use crate::protocol::{self, Pin};
use crate::segment::{Access, Segment};
use crate::tend::{self, WriterStatus};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use syncscan_core::Stamp;

/// The reader patterns (stored in the reader table, shown by `syncscan topics`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Pattern {
    /// Woken for each new entry ([`crate::SyncReader`]).
    Sync,
    /// Every entry, in order ([`crate::FifoReader`]).
    Fifo,
    /// The newest entry on demand ([`crate::LatestReader`]).
    Latest,
}

impl Pattern {
    /// The code stored in shared memory.
    pub const fn code(self) -> u32 {
        match self {
            Pattern::Sync => 1,
            Pattern::Fifo => 2,
            Pattern::Latest => 3,
        }
    }

    /// The pattern for a stored code (`None` for an unknown code).
    pub const fn from_code(code: u32) -> Option<Pattern> {
        match code {
            1 => Some(Pattern::Sync),
            2 => Some(Pattern::Fifo),
            3 => Some(Pattern::Latest),
            _ => None,
        }
    }

    /// Lower-case name: `sync`, `fifo`, `latest`.
    pub const fn name(self) -> &'static str {
        match self {
            Pattern::Sync => "sync",
            Pattern::Fifo => "fifo",
            Pattern::Latest => "latest",
        }
    }
}

/// A name that is not a [`Pattern`] (`sync`, `fifo` or `latest`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown pattern {0:?} (expected sync, fifo or latest)")]
pub struct UnknownPattern(pub String);

impl std::str::FromStr for Pattern {
    type Err = UnknownPattern;
    fn from_str(s: &str) -> Result<Pattern, UnknownPattern> {
        match s {
            "sync" => Ok(Pattern::Sync),
            "fifo" => Ok(Pattern::Fifo),
            "latest" => Ok(Pattern::Latest),
            _ => Err(UnknownPattern(s.to_string())),
        }
    }
}

/// How a reader waits for the writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Sleep on the segment's futex (no busy loop).
    #[default]
    Futex,
    /// Busy-poll the write sequence (lowest latency, burns a core).
    Spin,
}

/// One registered reader: its table entry, lease bit and local lease counts.
pub(crate) struct ReaderShared {
    pub seg: Arc<Segment>,
    pub index: u32,
    pub bit: u64,
    /// Per slot: how many [`Lease`]s of this reader point at it (the shared-memory bit is set
    /// while the count is non-zero).
    local: Mutex<Vec<u32>>,
    pub mode: WaitMode,
    /// For a named reader that took over its previous entry: the last sequence delivered then.
    pub resumed: Option<u64>,
    /// When the reader registered: the origin of `writer_checked_ns`.
    opened: Instant,
    /// When `wait_for` last looked whether the writer is alive (ns since `opened`). Kept across
    /// calls, so that a caller waiting in short slices (the Python bindings wait in 20 ms
    /// chunks to see signals) still notices a dead writer within the check period.
    writer_checked_ns: std::sync::atomic::AtomicU64,
}

/// How often a waiting reader checks that the writer process is alive (a `/proc` read).
const WRITER_CHECK_PERIOD: Duration = Duration::from_millis(100);

impl ReaderShared {
    /// Opens the segment (if `access` accepts its owner), releases the leases of dead readers
    /// and takes a reader entry: a free one, or for a `name`d reader the entry a previous
    /// reader of that name left (then [`ReaderShared::resumed`] is its last delivered sequence).
    pub fn register(
        topic: &str,
        pattern: Pattern,
        mode: WaitMode,
        trust: TrustUids,
        name: Option<&str>,
    ) -> Result<Arc<ReaderShared>, ReaderOpenError> {
        let seg = Arc::new(Segment::open(topic, Access::Read(trust))?);
        Self::register_in(seg, pattern, mode, name)
    }

    pub fn register_in(
        seg: Arc<Segment>,
        pattern: Pattern,
        mode: WaitMode,
        name: Option<&str>,
    ) -> Result<Arc<ReaderShared>, ReaderOpenError> {
        if let Some(n) = name {
            if n.is_empty() || n.len() > MAX_READER_NAME {
                return Err(ReaderOpenError::InvalidName {
                    segment: seg.path().to_owned(),
                    name: n.to_owned(),
                    max: MAX_READER_NAME,
                });
            }
        }
        tend::reclaim_dead_readers(&seg);
        let me = liveness::current();
        let slots = seg.layout().slot_count as usize;
        let make = |index: u32, resumed: Option<u64>| {
            Arc::new(ReaderShared {
                seg: Arc::clone(&seg),
                index,
                bit: 1 << index,
                local: Mutex::new(vec![0; slots]),
                mode,
                resumed,
                opened: Instant::now(),
                writer_checked_ns: std::sync::atomic::AtomicU64::new(0),
            })
        };
        // A fresh entry: counters from zero, our name (or none).
        let fresh = |r: u32| {
            let e = seg.reader(r);
            e.pattern.store(pattern.code(), Ordering::Relaxed);
            e.consumed.store(0, Ordering::Relaxed);
            e.dropped.store(0, Ordering::Relaxed);
            e.last_seq.store(0, Ordering::Relaxed);
            tend::set_entry_name(e, name.map_or(&[][..], str::as_bytes));
            // Release pairs with the Acquire load in `reclaim_dead_readers` / `readers`.
            e.start_time.store(me.start_time, Ordering::Release);
        };
        for _attempt in 0..100 {
            if let Some(n) = name {
                let mut parked = None;
                let mut busy = false;
                for r in 0..MAX_READERS {
                    let e = seg.reader(r);
                    if tend::entry_name(e) != n.as_bytes() {
                        continue;
                    }
                    // Acquire pairs with the Release stores of registration and freeing.
                    match e.pid.load(Ordering::Acquire) {
                        0 => {
                            parked.get_or_insert(r);
                        }
                        PID_RECLAIMING => busy = true,
                        pid => {
                            if tend::reclaim_if_dead(&seg, r) {
                                parked.get_or_insert(r);
                            } else if e.pid.load(Ordering::Acquire) == pid {
                                return Err(ReaderOpenError::NameInUse {
                                    segment: seg.path().to_owned(),
                                    name: n.to_owned(),
                                    pid,
                                });
                            } else {
                                busy = true;
                            }
                        }
                    }
                }
                if let Some(r) = parked {
                    let e = seg.reader(r);
                    if protocol::claim_entry(&e.pid, u64::from(me.pid)) {
                        // The entry is ours now, so its name cannot change under us.
                        if tend::entry_name(e) == n.as_bytes() {
                            let last = e.last_seq.load(Ordering::Relaxed);
                            e.pattern.store(pattern.code(), Ordering::Relaxed);
                            // Release: as in `fresh`.
                            e.start_time.store(me.start_time, Ordering::Release);
                            return Ok(make(r, Some(last)));
                        }
                        fresh(r);
                        return Ok(make(r, None));
                    }
                    continue;
                }
                if busy {
                    std::thread::sleep(Duration::from_millis(1));
                    continue;
                }
            }
            // A free entry: first one that holds no other reader's record, then any.
            for keep_records in [true, false] {
                for r in 0..MAX_READERS {
                    let e = seg.reader(r);
                    if keep_records && e.name_len.load(Ordering::Relaxed) != 0 {
                        continue;
                    }
                    if protocol::claim_entry(&e.pid, u64::from(me.pid)) {
                        fresh(r);
                        return Ok(make(r, None));
                    }
                }
            }
            break;
        }
        Err(ReaderOpenError::TooManyReaders {
            segment: seg.path().to_owned(),
            max: MAX_READERS,
        })
    }

    pub fn corrupt(&self, what: String) -> RecvError {
        RecvError::Corrupt {
            segment: self.seg.path().to_owned(),
            what,
        }
    }

    /// Sequence number of the newest published entry.
    pub fn write_seq(&self) -> u64 {
        // Acquire pairs with the SeqCst (release) store in `Loan::publish`: the log entry for
        // this seq is visible.
        self.seg.header().notify.write_seq.load(Ordering::Acquire)
    }

    /// The newest published entry as `(seq, log word)` from the notify line (one cache line
    /// for a polling reader, no log read). `seq` is the low 48 bits of the sequence; it is
    /// untrusted like everything in the segment, and [`ReaderShared::pin_word`] checks it.
    pub fn newest(&self) -> (u64, u64) {
        // Acquire pairs with the Release store of `newest` in `Loan::publish`.
        let word = self.seg.header().notify.newest.load(Ordering::Acquire);
        (word >> 16, word)
    }

    /// Pins entry `seq` (which must have been announced); `None` if it has been overwritten.
    pub fn pin(self: &Arc<Self>, seq: u64) -> Result<Option<Lease>, RecvError> {
        // Acquire pairs with the Release store of the log in `Loan::publish`.
        let word = self.seg.log(seq).load(Ordering::Acquire);
        self.pin_word(seq, word)
    }

    /// Pins entry `seq` in the slot named by `word` (a publish-log word `(seq << 16) | slot`,
    /// from the log or from [`ReaderShared::newest`]); `None` if the word does not name `seq`
    /// or the slot has moved on.
    pub fn pin_word(self: &Arc<Self>, seq: u64, word: u64) -> Result<Option<Lease>, RecvError> {
        if word >> 16 != seq & ((1 << 48) - 1) {
            return Ok(None);
        }
        let slot = (word & 0xffff) as u32;
        let layout = *self.seg.layout();
        if slot >= layout.slot_count {
            return Err(self.corrupt(format!(
                "publish log names slot {slot}, but there are {} slots",
                layout.slot_count
            )));
        }
        let s = self.seg.slot(slot);
        {
            let mut local = self.local.lock().unwrap_or_else(|p| p.into_inner());
            if local[slot as usize] > 0 {
                // We already hold this slot, so its entry cannot change under us.
                if s.seq.load(Ordering::Relaxed) != seq {
                    return Ok(None);
                }
                local[slot as usize] += 1;
            } else {
                match protocol::pin(&s.ctl, &s.seq, self.bit, seq) {
                    Pin::Pinned => local[slot as usize] = 1,
                    Pin::Writing | Pin::Other => return Ok(None),
                }
            }
        }
        // The lease is held from here on: build it so that every early return releases it.
        let mut lease = Lease {
            shared: Arc::clone(self),
            slot,
            seq,
            stamp: Stamp::from_nanos(0),
            data: self.seg.slot_data(slot),
            len: 0,
        };
        let len = s.len.load(Ordering::Relaxed);
        if len > layout.capacity {
            return Err(self.corrupt(format!(
                "entry {seq} in slot {slot} claims {len} B, capacity is {} B",
                layout.capacity
            )));
        }
        lease.len = len as usize;
        lease.stamp = Stamp::from_nanos(s.stamp.load(Ordering::Relaxed));
        self.seg.reader(self.index).consumed.fetch_add(1, Ordering::Relaxed);
        Ok(Some(lease))
    }

    fn unpin(&self, slot: u32) {
        let mut local = self.local.lock().unwrap_or_else(|p| p.into_inner());
        let c = &mut local[slot as usize];
        *c -= 1;
        if *c == 0 {
            protocol::unpin(&self.seg.slot(slot).ctl, self.bit);
        }
    }

    /// Waits until an entry with sequence `target` or later is announced. `Ok(false)` on
    /// timeout; an error if the writer died or closed and nothing at `target` exists.
    pub fn wait_for(&self, target: u64, deadline: Option<Instant>) -> Result<bool, RecvError> {
        let n = &self.seg.header().notify;
        let w = &self.seg.header().wake;
        // The last check, possibly in an earlier call (0: at registration, so a reader opened
        // on a dead writer's segment finds out within the first period).
        let mut checked =
            self.opened + Duration::from_nanos(self.writer_checked_ns.load(std::sync::atomic::Ordering::Relaxed));
        loop {
            // SeqCst (both loads): the futex value is read before the sequence, so a publish
            // after the sequence load changes the futex word and our FUTEX_WAIT returns.
            let f = w.futex.load(Ordering::SeqCst);
            if n.write_seq.load(Ordering::SeqCst) >= target {
                return Ok(true);
            }
            let now = Instant::now();
            // Acquire pairs with the Release store of WRITER_CLOSED in `Writer::drop`.
            if self.seg.header().writer.state.load(Ordering::Acquire) == WRITER_CLOSED
                || now.duration_since(checked) >= WRITER_CHECK_PERIOD
            {
                checked = now;
                let since = now.duration_since(self.opened).as_nanos();
                // Relaxed: a rate limit, not a synchronization.
                self.writer_checked_ns.store(
                    u64::try_from(since).unwrap_or(u64::MAX),
                    std::sync::atomic::Ordering::Relaxed,
                );
                match tend::writer_status(&self.seg) {
                    WriterStatus::Alive { .. } => {}
                    WriterStatus::Closed => {
                        // Re-check: the writer may have published right before closing.
                        if n.write_seq.load(Ordering::SeqCst) >= target {
                            return Ok(true);
                        }
                        return Err(RecvError::WriterClosed {
                            segment: self.seg.path().to_owned(),
                        });
                    }
                    WriterStatus::Dead { pid } => {
                        if n.write_seq.load(Ordering::SeqCst) >= target {
                            return Ok(true);
                        }
                        return Err(RecvError::WriterDead {
                            segment: self.seg.path().to_owned(),
                            pid,
                        });
                    }
                }
            }
            let remaining = match deadline {
                Some(d) if now >= d => return Ok(false),
                Some(d) => d - now,
                None => Duration::from_secs(3600),
            };
            match self.mode {
                WaitMode::Spin => spin_hint(),
                WaitMode::Futex => {
                    // SeqCst pairs with the SeqCst load of `waiters` in `Loan::publish`: either
                    // the writer sees us waiting and wakes, or we see its new sequence.
                    w.waiters.fetch_add(1, Ordering::SeqCst);
                    if n.write_seq.load(Ordering::SeqCst) < target {
                        futex::wait(&w.futex, f, remaining.min(Duration::from_millis(100)));
                        // Two-level wake-up: the writer wakes one sleeper per publish (its
                        // cost does not grow with readers); the first reader to wake to a new
                        // sequence relays it to all other sleepers with one FUTEX_WAKE(all).
                        // `relayed` makes that one relay per sequence, not one per reader. (A
                        // reader killed before relaying delays the rest by at most their
                        // 100 ms timeout.) SeqCst: pairs with the SeqCst increments above.
                        if w.waiters.fetch_sub(1, Ordering::SeqCst) > 1 {
                            let seq = n.write_seq.load(Ordering::SeqCst);
                            if seq >= target && w.relayed.fetch_max(seq, Ordering::SeqCst) < seq {
                                futex::wake_all(&w.futex);
                            }
                        }
                        continue;
                    }
                    w.waiters.fetch_sub(1, Ordering::SeqCst);
                }
            }
        }
    }

    /// The writer's state.
    pub fn writer_status(&self) -> WriterStatus {
        tend::writer_status(&self.seg)
    }

    pub fn add_dropped(&self, n: u64) {
        self.seg.reader(self.index).dropped.fetch_add(n, Ordering::Relaxed);
    }
}

impl Drop for ReaderShared {
    fn drop(&mut self) {
        // Every Lease holds an Arc of us, so none is left: release any stray bits and free
        // the entry.
        tend::release_reader_bits(&self.seg, self.index);
        let e = self.seg.reader(self.index);
        e.start_time.store(0, Ordering::Relaxed);
        // The name and record stay: a named reader re-opened later continues after them.
        protocol::free_entry(&e.pid);
        // The last one out removes a closed segment: when the writer closed (or died) and no
        // live reader is left, nobody else will. SeqCst fence: pairs with the one in
        // `Writer::drop` (it stores WRITER_CLOSED, fences, then looks for live readers; we
        // free our entry, fence, then look at the writer), so at least one side sees the other.
        std::sync::atomic::fence(std::sync::atomic::Ordering::SeqCst);
        // Only segments of our own uid, as `admin::clean` (another user's stays theirs).
        let ours = self.seg.owner() == crate::owner::effective_uid();
        let writer_gone = !matches!(tend::writer_status(&self.seg), WriterStatus::Alive { .. });
        if ours && writer_gone && !tend::has_live_readers(&self.seg) {
            self.seg.unlink_if_same();
        }
    }
}

/// An entry held in shared memory: zero-copy, shared with every other reader that holds it.
///
/// While a `Lease` lives the writer cannot reuse its slot. Dropping it releases the slot.
/// Holding many leases for long takes slots away from the writer (see
/// [`crate::LoanError::AllSlotsLeased`]).
pub struct Lease {
    shared: Arc<ReaderShared>,
    slot: u32,
    seq: u64,
    stamp: Stamp,
    data: *const u8,
    len: usize,
}

// SAFETY: a Lease is a handle to memory that stays mapped (Arc<Segment> inside ReaderShared)
// and unchanged by the writer while the lease's bit is set; releasing goes through a Mutex, so
// it may happen on any thread.
unsafe impl Send for Lease {}
// SAFETY: shared access only reads the entry, which nobody cooperating writes while leased.
unsafe impl Sync for Lease {}

impl Lease {
    /// The entry's bytes, in shared memory.
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: `data` points to the slot's data area inside the mapping, which is
        // `capacity` bytes long; `len <= capacity` was checked when pinning; the mapping lives
        // as long as `self.shared`; our lease bit keeps the writer from writing the slot.
        unsafe { core::slice::from_raw_parts(self.data, self.len) }
    }

    /// The entry's sequence number.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// The entry's stamp.
    pub fn stamp(&self) -> Stamp {
        self.stamp
    }

    /// The slot holding the entry.
    pub fn slot(&self) -> u32 {
        self.slot
    }
}

impl std::fmt::Debug for Lease {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lease")
            .field("seq", &self.seq)
            .field("slot", &self.slot)
            .field("len", &self.len)
            .finish()
    }
}

impl Drop for Lease {
    fn drop(&mut self) {
        self.shared.unpin(self.slot);
    }
}

/// Options shared by the reader constructors.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReaderOptions {
    /// How to wait for new entries.
    pub wait: WaitMode,
    /// Owners of the segment accepted besides this process's effective uid (and the uids set
    /// with [`crate::set_process_trust`]); any other owner is refused with
    /// [`SegmentOpenError::UntrustedOwner`].
    pub trust: TrustUids,
}

pub(crate) fn open_shared(
    topic: &str,
    pattern: Pattern,
    mode: WaitMode,
    trust: TrustUids,
    name: Option<&str>,
) -> Result<Arc<ReaderShared>, ReaderOpenError> {
    ReaderShared::register(topic, pattern, mode, trust, name)
}

/// Waits until `topic`'s segment exists and is initialized, up to `timeout` (for readers
/// started before their writer).
pub fn wait_for_segment(topic: &str, timeout: Duration) -> Result<(), SegmentOpenError> {
    let deadline = Instant::now() + timeout;
    loop {
        match Segment::open(topic, Access::Inspect) {
            Ok(_) => return Ok(()),
            Err(e @ (SegmentOpenError::DoesNotExist { .. } | SegmentOpenError::NotInitialized { .. })) => {
                if Instant::now() >= deadline {
                    return Err(e);
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => return Err(e),
        }
    }
}
