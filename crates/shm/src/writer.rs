//! The one writer of a buffer: creates (or takes over) the segment, loans slots and publishes.
//!
//! The publishing path does no per-reader work: one CAS to claim a slot (the next one in round
//! robin order is almost always free), the data copy or in-place encoding, a handful of stores,
//! and a `FUTEX_WAKE` only when some reader is asleep.
//!
//! # Slot choice and fifo readers
//! The writer takes the next slot in round-robin order that no reader leases and no fifo reader
//! still needs (`pending == 0`). If every unleased slot is still needed by some fifo reader, the
//! writer takes the oldest one anyway (it never waits) and counts a *steal*; the fifo reader that
//! needed the entry finds it gone and counts the loss. Fifo readers avoid this by spilling to
//! private memory as soon as they fall half a ring behind (see [`crate::FifoReader`]); the writer
//! signals that moment on the `pressure` futex. If every slot is leased, [`Writer::loan`] fails
//! with [`LoanError::AllSlotsLeased`] instead of overwriting.

use crate::error::{LoanError, PublishError, SegmentOpenError, WriterOpenError};
use crate::futex;
use crate::layout::{
    Header, Layout, INIT_READY, LAYOUT_VERSION, MAGIC, MAX_READERS, READERS_OFFSET, SLOT_HEADER_SIZE, WRITER_ALIVE,
    WRITER_CLOSED,
};
use crate::liveness::{self, is_alive};
use crate::primitive::Ordering;
use crate::protocol::{self, WRITING};
use crate::segment::{segment_path, Access, Segment};
use crate::tend;
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use syncscan_core::Stamp;

/// How often the writer's janitor thread releases the leases of dead readers.
pub const RECLAIM_PERIOD: std::time::Duration = std::time::Duration::from_millis(200);

/// Configuration of a [`Writer`]; validated by [`WriterOptions::create`].
#[derive(Debug, Clone)]
pub struct WriterOptions {
    topic: String,
    slots: u32,
    capacity: usize,
    mode: u32,
}

impl WriterOptions {
    /// Options for `topic` with 16 slots of 64 KiB, mode 0600.
    pub fn new(topic: impl Into<String>) -> WriterOptions {
        WriterOptions {
            topic: topic.into(),
            slots: 16,
            capacity: 64 * 1024,
            mode: 0o600,
        }
    }

    /// Number of slots (2 to [`crate::MAX_SLOTS`]). It bounds how many entries readers can hold
    /// at once plus how far a fifo reader may lag before it spills.
    pub fn slots(mut self, slots: u32) -> WriterOptions {
        self.slots = slots;
        self
    }

    /// Largest entry in bytes (at most [`crate::MAX_CAPACITY`]).
    pub fn capacity(mut self, bytes: usize) -> WriterOptions {
        self.capacity = bytes;
        self
    }

    /// Lets the owner's group open the segment too (mode 0660 instead of 0600).
    pub fn group_access(mut self, yes: bool) -> WriterOptions {
        self.mode = if yes { 0o660 } else { 0o600 };
        self
    }

    /// Creates the segment, or takes over the segment of a writer that died or closed.
    ///
    /// Only a segment this process's effective uid owns, with exactly the mode asked for
    /// (0600, or 0660 with [`WriterOptions::group_access`]), is taken over (checked with
    /// `fstat` on the opened descriptor); any other is refused with
    /// [`SegmentOpenError::TakeoverRefused`], naming its owner and mode. Root is no exception.
    ///
    /// Taking over keeps the segment (and its write sequence), so readers that stay attached
    /// continue with the new writer's entries. It needs the same slot count and capacity unless
    /// no live reader is attached, in which case the segment is recreated.
    pub fn create(self) -> Result<Writer, WriterOpenError> {
        let path = segment_path(&self.topic);
        crate::segment::check_topic(&self.topic)?;
        let layout = Layout::new(self.slots, self.capacity as u64).ok_or_else(|| WriterOpenError::InvalidConfig {
            segment: path.clone(),
            reason: format!(
                "slots must be {}..={} and capacity 1..={} B (got {} slots of {} B)",
                crate::MIN_SLOTS,
                crate::MAX_SLOTS,
                crate::MAX_CAPACITY,
                self.slots,
                self.capacity
            ),
        })?;
        let mut not_ready = 0;
        loop {
            match Segment::create(&self.topic, self.mode, layout) {
                Ok(seg) => return Ok(Writer::start(init_new(seg, self.mode))),
                Err(SegmentOpenError::Io { source, .. }) if source.raw_os_error() == Some(libc::EEXIST) => {}
                Err(e) => return Err(e.into()),
            }
            let seg = match Segment::open(&self.topic, Access::TakeOver { mode: self.mode }) {
                Ok(seg) => seg,
                Err(SegmentOpenError::DoesNotExist { .. }) => continue,
                Err(SegmentOpenError::NotInitialized { .. }) if not_ready < 50 => {
                    // Another creator is between shm_open and its Release of `init`.
                    not_ready += 1;
                    std::thread::sleep(std::time::Duration::from_millis(10));
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            match take_over(&seg, &layout)? {
                TakeOver::Done => return Ok(Writer::start(seg)),
                TakeOver::Recreate => {
                    seg.unlink();
                    continue;
                }
                TakeOver::Retry => continue,
            }
        }
    }
}

enum TakeOver {
    Done,
    Recreate,
    Retry,
}

fn take_over(seg: &Segment, layout: &Layout) -> Result<TakeOver, WriterOpenError> {
    let h = seg.header();
    // Acquire pairs with the Release stores of a previous writer's identity.
    let pid = h.writer.pid.load(Ordering::Acquire);
    let start = h.writer.start_time.load(Ordering::Acquire);
    if pid != 0 && is_alive(pid, start) {
        return Err(WriterOpenError::WriterAlive {
            segment: seg.path().to_owned(),
            pid,
        });
    }
    tend::reclaim_dead_readers(seg);
    if seg.layout() != layout {
        if tend::has_live_readers(seg) {
            return Err(WriterOpenError::IncompatibleTakeover {
                segment: seg.path().to_owned(),
                found_slots: seg.layout().slot_count,
                found_capacity: seg.layout().capacity,
                slots: layout.slot_count,
                capacity: layout.capacity,
            });
        }
        return Ok(TakeOver::Recreate);
    }
    let me = liveness::current();
    // AcqRel: exclusive ownership against a concurrent taker; Acquire pairs with the previous
    // writer's Release stores, so its slot states are visible below.
    if h.writer
        .pid
        .compare_exchange(pid, u64::from(me.pid), Ordering::AcqRel, Ordering::Relaxed)
        .is_err()
    {
        return Ok(TakeOver::Retry);
    }
    // Release pairs with the Acquire loads in `writer_status` / `take_over`.
    h.writer.start_time.store(me.start_time, Ordering::Release);
    // Slots the dead writer was filling, or had filled but not announced, hold nothing.
    // Acquire pairs with the previous writer's SeqCst (release) store in `Loan::publish`.
    let announced = h.notify.write_seq.load(Ordering::Acquire);
    for i in 0..seg.layout().slot_count {
        let s = seg.slot(i);
        if s.ctl.load(Ordering::Relaxed) & WRITING != 0 {
            s.seq.store(0, Ordering::Relaxed);
            // Release pairs with the Acquire CAS in `protocol::pin`.
            s.ctl.fetch_and(!WRITING, Ordering::Release);
        } else if s.seq.load(Ordering::Relaxed) > announced {
            // No reader can pin it for that seq: readers only ask for announced entries.
            s.seq.store(0, Ordering::Relaxed);
        }
    }
    h.writer.epoch.fetch_add(1, Ordering::Relaxed);
    // Release pairs with the Acquire load in `writer_status`.
    h.writer.state.store(WRITER_ALIVE, Ordering::Release);
    // SeqCst pairs with the readers' SeqCst increments of `waiters` (see `Loan::publish`).
    h.wake.futex.fetch_add(1, Ordering::SeqCst);
    futex::wake_all(&h.wake.futex);
    Ok(TakeOver::Done)
}

/// Writes the immutable header of a freshly created (zero-filled, exclusively created) segment
/// and marks it ready.
fn init_new(seg: Segment, mode: u32) -> Segment {
    let l = *seg.layout();
    let me = liveness::current();
    let h: *const Header = seg.header();
    let h = h.cast_mut();
    // SAFETY: we created the segment exclusively (O_EXCL) a moment ago; no opener reads these
    // plain fields before `init` is INIT_READY (they get NotInitialized), and a concurrent
    // scribbler could only make us publish a header that openers then reject. The pointer is
    // valid and aligned (segment base).
    unsafe {
        (*h).magic = MAGIC;
        (*h).version = LAYOUT_VERSION;
        (*h).header_size = core::mem::size_of::<Header>() as u32;
        (*h).slot_header_size = SLOT_HEADER_SIZE as u32;
        (*h).reader_entry_size = core::mem::size_of::<crate::layout::ReaderEntry>() as u32;
        (*h).slot_count = l.slot_count;
        (*h).max_readers = MAX_READERS;
        (*h).log_len = l.log_len;
        (*h).mode = mode;
        (*h).capacity = l.capacity;
        (*h).slot_stride = l.slot_stride;
        (*h).readers_offset = READERS_OFFSET;
        (*h).log_offset = l.log_offset;
        (*h).slots_offset = l.slots_offset;
        (*h).total_size = l.total_size;
        (*h).created_unix_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
    }
    let h = seg.header();
    h.writer.pid.store(u64::from(me.pid), Ordering::Relaxed);
    h.writer.start_time.store(me.start_time, Ordering::Relaxed);
    h.writer.epoch.store(1, Ordering::Relaxed);
    h.writer.state.store(WRITER_ALIVE, Ordering::Relaxed);
    // Release pairs with the Acquire load of `init` in `Layout::read_and_check`: everything
    // above is visible to an opener that sees INIT_READY.
    h.init.store(INIT_READY, Ordering::Release);
    seg
}

/// The one writer of a buffer.
///
/// Created with [`WriterOptions::create`]. [`Writer::loan`] gives a slot to fill in place;
/// [`Writer::publish_bytes`] copies a ready buffer. Dropping the writer marks the buffer closed
/// (readers get [`crate::RecvError::WriterClosed`] once drained) and removes the segment name
/// if no live reader is attached.
pub struct Writer {
    seg: Arc<Segment>,
    cursor: u32,
    janitor: Option<(mpsc::Sender<()>, JoinHandle<()>)>,
}

impl std::fmt::Debug for Writer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Writer")
            .field("segment", &self.seg.path())
            .field("written", &self.written())
            .finish()
    }
}

impl Writer {
    fn start(seg: Segment) -> Writer {
        let seg = Arc::new(seg);
        let (tx, rx) = mpsc::channel::<()>();
        let jseg = Arc::clone(&seg);
        let janitor = std::thread::Builder::new()
            .name("syncscan-janitor".into())
            .spawn(move || {
                while let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(RECLAIM_PERIOD) {
                    tend::reclaim_dead_readers(&jseg);
                }
            })
            .ok()
            .map(|h| (tx, h));
        let cursor =
            (seg.header().notify.write_seq.load(Ordering::Relaxed) % u64::from(seg.layout().slot_count)) as u32;
        Writer { seg, cursor, janitor }
    }

    /// The topic.
    pub fn topic(&self) -> &str {
        self.seg.topic()
    }

    /// The segment path in `/dev/shm`.
    pub fn segment(&self) -> &str {
        self.seg.path()
    }

    /// Slot capacity in bytes.
    pub fn capacity(&self) -> usize {
        self.seg.layout().capacity as usize
    }

    /// Number of slots.
    pub fn slots(&self) -> u32 {
        self.seg.layout().slot_count
    }

    /// Sequence number of the newest published entry (entries are numbered from 1, and a
    /// taken-over segment continues its predecessor's numbering).
    pub fn written(&self) -> u64 {
        self.seg.header().notify.write_seq.load(Ordering::Relaxed)
    }

    /// Writer generation: 1 for the creator, +1 for each takeover.
    pub fn epoch(&self) -> u64 {
        self.seg.header().writer.epoch.load(Ordering::Relaxed)
    }

    /// Entries overwritten while a fifo reader still needed them (it counts them as dropped).
    pub fn steals(&self) -> u64 {
        self.seg.header().writer.steals.load(Ordering::Relaxed)
    }

    /// Slots that are leased or still needed by a fifo reader, out of [`Writer::slots`]
    /// (a diagnostic scan of every slot; not used on the publishing path).
    pub fn busy_slots(&self) -> u32 {
        (0..self.slots())
            .filter(|&i| {
                let s = self.seg.slot(i);
                s.ctl.load(Ordering::Relaxed) != 0 || s.pending.load(Ordering::Relaxed) != 0
            })
            .count() as u32
    }

    /// Releases the leases of dead readers now (the janitor thread also does it periodically).
    pub fn reclaim_dead_readers(&self) -> u32 {
        tend::reclaim_dead_readers(&self.seg)
    }

    /// Loans a free slot to fill in place. Never waits: skips leased slots, and fails with
    /// [`LoanError::AllSlotsLeased`] if every slot is leased.
    pub fn loan(&mut self) -> Result<Loan<'_>, LoanError> {
        let n = self.seg.layout().slot_count;
        // Pass 1: a slot nobody leases and no fifo reader still needs.
        for k in 0..n {
            let i = (self.cursor + k) % n;
            let s = self.seg.slot(i);
            if s.ctl.load(Ordering::Relaxed) == 0
                && s.pending.load(Ordering::Relaxed) == 0
                && protocol::try_claim(&s.ctl, &s.seq)
            {
                return Ok(Loan::new(self, i));
            }
        }
        // Pass 2: the oldest unleased slot, even if a lagging fifo reader still needs it.
        for k in 0..n {
            let i = (self.cursor + k) % n;
            let s = self.seg.slot(i);
            if s.ctl.load(Ordering::Relaxed) == 0 && protocol::try_claim(&s.ctl, &s.seq) {
                if s.pending.swap(0, Ordering::Relaxed) != 0 {
                    self.seg.header().writer.steals.fetch_add(1, Ordering::Relaxed);
                }
                return Ok(Loan::new(self, i));
            }
        }
        self.seg.header().writer.refused.fetch_add(1, Ordering::Relaxed);
        Err(LoanError::AllSlotsLeased {
            segment: self.seg.path().to_owned(),
            slots: n,
        })
    }

    /// Like [`Writer::loan`], but the loan owns the writer: for holders that cannot keep a
    /// borrow (a handle given to another language, a loan stored next to its writer). The writer
    /// comes back from [`OwnedLoan::publish`] or [`OwnedLoan::abandon`]; on error it comes back
    /// with the error. Owning the writer, rather than sharing its segment, keeps the one-writer
    /// rule by construction: nothing else can publish while the loan is open, so the publishing
    /// path needs no lock.
    pub fn into_loan(mut self) -> Result<OwnedLoan, (Writer, LoanError)> {
        let claimed = match self.loan() {
            Ok(mut loan) => {
                // The slot stays claimed; `OwnedLoan` takes over the duty to publish or abandon.
                loan.done = true;
                Ok(loan.slot)
            }
            Err(e) => Err(e),
        };
        match claimed {
            Ok(slot) => Ok(OwnedLoan {
                inner: Some((self, slot)),
            }),
            Err(e) => Err((self, e)),
        }
    }

    /// Like [`Writer::loan`], but instead of taking a slot that a lagging fifo reader still
    /// needs, fails with [`LoanError::FifoReaderBehind`]. For writers that prefer to retry
    /// later (backpressure chosen by the application) over a counted loss; still never waits.
    pub fn loan_lossless(&mut self) -> Result<Loan<'_>, LoanError> {
        let n = self.seg.layout().slot_count;
        let mut unleased = false;
        for k in 0..n {
            let i = (self.cursor + k) % n;
            let s = self.seg.slot(i);
            if s.ctl.load(Ordering::Relaxed) == 0 {
                unleased = true;
                if s.pending.load(Ordering::Relaxed) == 0 && protocol::try_claim(&s.ctl, &s.seq) {
                    return Ok(Loan::new(self, i));
                }
            }
        }
        Err(if unleased {
            LoanError::FifoReaderBehind {
                segment: self.seg.path().to_owned(),
            }
        } else {
            LoanError::AllSlotsLeased {
                segment: self.seg.path().to_owned(),
                slots: n,
            }
        })
    }

    /// Wakes the readers sleeping on the futex, if any (what every [`Loan::publish`] does; needed
    /// only after [`Loan::publish_quiet`]).
    pub fn wake_readers(&self) {
        let h = self.seg.header();
        // SeqCst pairs with the readers' SeqCst loads of write_seq after they announce
        // themselves in `waiters` (store-load ordering on both sides: no lost wake-up); the
        // write_seq store it orders after is the SeqCst store of the last publish.
        h.wake.futex.fetch_add(1, Ordering::SeqCst);
        if h.wake.waiters.load(Ordering::SeqCst) > 0 {
            // One wake-up, not one per reader: the first woken reader relays it to the others
            // (`ReaderShared::wait_for`), so the writer's cost does not grow with readers.
            futex::wake_one(&h.wake.futex);
        }
    }

    /// Copies `bytes` into a slot and publishes it; returns its sequence number. Refuses an
    /// entry larger than the capacity with [`PublishError::TooLarge`].
    pub fn publish_bytes(&mut self, bytes: &[u8], stamp: Stamp) -> Result<u64, PublishError> {
        if bytes.len() > self.capacity() {
            return Err(PublishError::TooLarge {
                segment: self.seg.path().to_owned(),
                len: bytes.len(),
                capacity: self.capacity(),
            });
        }
        let mut loan = self.loan()?;
        loan.buf_mut()[..bytes.len()].copy_from_slice(bytes);
        loan.publish(bytes.len(), stamp)
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        if let Some((tx, h)) = self.janitor.take() {
            drop(tx);
            let _ = h.join();
        }
        let h = self.seg.header();
        // Release pairs with the Acquire load in `writer_status`.
        h.writer.state.store(WRITER_CLOSED, Ordering::Release);
        // Release pairs with the Acquire load in `take_over`: our slot states are final.
        h.writer.pid.store(0, Ordering::Release);
        // SeqCst: see `Loan::publish`; wakes readers so they notice the close.
        h.wake.futex.fetch_add(1, Ordering::SeqCst);
        futex::wake_all(&h.wake.futex);
        // SeqCst fence: pairs with the one in the reader's close (`ReaderShared::drop`). Either
        // we see the closing reader's entry freed, or it sees our WRITER_CLOSED: whichever
        // side closes last removes the name.
        std::sync::atomic::fence(std::sync::atomic::Ordering::SeqCst);
        if !tend::has_live_readers(&self.seg) {
            self.seg.unlink();
        }
    }
}

/// A claimed slot, filled in place and then published. Dropping it without publishing gives
/// the slot back (nothing is published).
pub struct Loan<'w> {
    writer: &'w mut Writer,
    slot: u32,
    done: bool,
}

impl std::fmt::Debug for Loan<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loan").field("slot", &self.slot).finish()
    }
}

impl<'w> Loan<'w> {
    fn new(writer: &'w mut Writer, slot: u32) -> Loan<'w> {
        Loan {
            writer,
            slot,
            done: false,
        }
    }

    /// Slot capacity in bytes.
    pub fn capacity(&self) -> usize {
        self.writer.capacity()
    }

    /// The sequence number the entry will have once published (there is one writer, so it is
    /// known in advance and can be encoded into the entry).
    pub fn seq(&self) -> u64 {
        self.writer.written() + 1
    }

    /// The slot's whole data area, to encode the entry into.
    pub fn buf_mut(&mut self) -> &mut [u8] {
        let seg = &self.writer.seg;
        // SAFETY: we hold the slot's WRITING bit (claimed in `loan`), so no cooperating reader
        // reads it and no other writer exists; the area is `capacity` bytes inside the mapping
        // (Segment::slot_data), and the borrow is tied to `&mut self`, so it ends before
        // `publish` or drop.
        unsafe { core::slice::from_raw_parts_mut(seg.slot_data(self.slot), self.capacity()) }
    }

    /// Publishes the first `len` bytes of the slot with `stamp`; returns the entry's sequence
    /// number. A `len` above the capacity is refused and nothing is published.
    pub fn publish(self, len: usize, stamp: Stamp) -> Result<u64, PublishError> {
        self.publish_with(len, stamp, true)
    }

    /// Like [`Loan::publish`], but does not wake readers that sleep on the futex: the entry is
    /// visible at once to every reader that looks, and sleeping readers see it at the next
    /// [`Writer::wake_readers`] (or the next `publish`). For a writer that publishes several
    /// entries at once: one wake-up system call for all of them instead of one each. Call
    /// `wake_readers` after the last, or sleeping readers wait up to their timeout.
    pub fn publish_quiet(self, len: usize, stamp: Stamp) -> Result<u64, PublishError> {
        self.publish_with(len, stamp, false)
    }

    fn publish_with(mut self, len: usize, stamp: Stamp, wake: bool) -> Result<u64, PublishError> {
        let seg = Arc::clone(&self.writer.seg);
        if len > self.capacity() {
            return Err(PublishError::TooLarge {
                segment: seg.path().to_owned(),
                len,
                capacity: self.capacity(),
            });
        }
        let h = seg.header();
        let n = seg.layout().slot_count;
        let s = seg.slot(self.slot);
        // Only this writer stores write_seq.
        let seq = h.notify.write_seq.load(Ordering::Relaxed) + 1;
        s.len.store(len as u64, Ordering::Relaxed);
        s.stamp.store(stamp.nanos(), Ordering::Relaxed);
        // SeqCst pairs with the SeqCst fetch_or in `FifoReader::open`: a fifo reader whose
        // registration precedes this load in the single total order gets this entry pending.
        let mask = h.writer.fifo_mask.load(Ordering::SeqCst);
        s.pending.store(mask, Ordering::Relaxed);
        protocol::publish(&s.ctl, &s.seq, seq);
        // Release pairs with the Acquire load of the log in `ReaderShared::pin`.
        let word = (seq << 16) | u64::from(self.slot);
        seg.log(seq).store(word, Ordering::Release);
        // Release pairs with the Acquire load in `ReaderShared::newest`.
        h.notify.newest.store(word, Ordering::Release);
        // SeqCst pairs with the readers' SeqCst loads of write_seq after they announce
        // themselves in `waiters` (store-load ordering on both sides: no lost wake-up).
        h.notify.write_seq.store(seq, Ordering::SeqCst);
        if wake {
            self.writer.wake_readers();
        }
        // Pressure: the slot half a ring ahead is still needed by a fifo reader, which lags by
        // half a ring; wake its spill thread (only if one sleeps).
        let ahead = seg.slot((self.slot + n / 2) % n);
        if ahead.pending.load(Ordering::Relaxed) != 0 && h.wake.pressure_waiters.load(Ordering::SeqCst) > 0 {
            // SeqCst pairs with the spill threads' SeqCst increments of pressure_waiters.
            h.wake.pressure.fetch_add(1, Ordering::SeqCst);
            futex::wake_all(&h.wake.pressure);
        }
        self.writer.cursor = (self.slot + 1) % n;
        self.done = true;
        Ok(seq)
    }
}

impl Drop for Loan<'_> {
    fn drop(&mut self) {
        if !self.done {
            protocol::abandon(&self.writer.seg.slot(self.slot).ctl);
        }
    }
}

/// A claimed slot that owns its [`Writer`] ([`Writer::into_loan`]): filled in place, then
/// published or abandoned, which gives the writer back. Dropping it abandons the slot and drops
/// the writer (closing the buffer, as dropping a writer does).
pub struct OwnedLoan {
    /// The writer and the claimed slot; `None` only inside the consuming methods.
    inner: Option<(Writer, u32)>,
}

impl std::fmt::Debug for OwnedLoan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OwnedLoan")
            .field("slot", &self.inner.as_ref().map(|(_, s)| *s))
            .finish()
    }
}

impl OwnedLoan {
    /// The writer and slot. Every method that takes them out consumes `self`, so they are
    /// present whenever a method runs.
    fn parts(&self) -> (&Writer, u32) {
        match &self.inner {
            Some((w, slot)) => (w, *slot),
            None => unreachable!("an OwnedLoan is emptied only by a method that consumes it"),
        }
    }

    /// Takes the writer and the claimed slot out; the caller publishes or abandons the slot.
    fn into_borrowed(mut self) -> (Writer, u32) {
        match self.inner.take() {
            Some(parts) => parts,
            None => unreachable!("an OwnedLoan is emptied only by a method that consumes it"),
        }
    }

    /// Slot capacity in bytes.
    pub fn capacity(&self) -> usize {
        self.parts().0.capacity()
    }

    /// The sequence number the entry will have once published.
    pub fn seq(&self) -> u64 {
        self.parts().0.written() + 1
    }

    /// The topic of the writer.
    pub fn topic(&self) -> &str {
        self.parts().0.topic()
    }

    /// The slot's whole data area, to encode the entry into.
    pub fn buf_mut(&mut self) -> &mut [u8] {
        let (w, slot) = self.parts();
        let seg = &w.seg;
        // SAFETY: as in `Loan::buf_mut`: we hold the slot's WRITING bit (claimed in `into_loan`)
        // and own the only writer, the area is `capacity` bytes inside the mapping, which the
        // owned writer keeps alive, and the borrow is tied to `&mut self`, so it ends before
        // `publish`, `abandon` or drop.
        unsafe { core::slice::from_raw_parts_mut(seg.slot_data(slot), w.capacity()) }
    }

    /// Publishes the first `len` bytes with `stamp` (as [`Loan::publish`]) and gives the writer
    /// back with the entry's sequence number, or with the error (the slot is then abandoned).
    pub fn publish(self, len: usize, stamp: Stamp) -> (Writer, Result<u64, PublishError>) {
        let (mut writer, slot) = self.into_borrowed();
        let result = Loan::new(&mut writer, slot).publish(len, stamp);
        (writer, result)
    }

    /// Gives the slot back unpublished and returns the writer.
    pub fn abandon(self) -> Writer {
        let (mut writer, slot) = self.into_borrowed();
        drop(Loan::new(&mut writer, slot));
        writer
    }
}

impl Drop for OwnedLoan {
    fn drop(&mut self) {
        if let Some((mut writer, slot)) = self.inner.take() {
            drop(Loan::new(&mut writer, slot));
        }
    }
}
