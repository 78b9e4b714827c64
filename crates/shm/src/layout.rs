//! The segment layout: the types placed in shared memory and the sizes every opener checks.
//!
//! ```text
//!  offset 0                 Header (magic, version, sizes; writer block; notify block)
//!  READERS_OFFSET (4096)    MAX_READERS x ReaderEntry (128 B each: identity, counters, the
//!                           resume record of a named fifo reader)
//!  log_offset               log_len x u64 publish log: entry s is at log[s % log_len] as
//!                           (s << 16) | slot
//!  slots_offset (page)      slot_count x (SlotHeader (64 B) + capacity rounded up to 64 B)
//! ```
//!
//! Every type here is `#[repr(C)]`, fixed size and pointer-free, and implements [`ShmSafe`].
//! Fields that more than one process writes are atomics; the immutable description of the
//! layout is written once before `init` is set and is copied out with volatile reads and
//! validated ([`Layout::read_and_check`]) before anything else is touched.

use crate::primitive::{AtomicI64, AtomicU32, AtomicU64};

/// `b"SYNCSCAN"` as a little-endian u64.
pub(crate) const MAGIC: u64 = u64::from_le_bytes(*b"SYNCSCAN");
/// Version of this layout; bumped on every incompatible change (3: reader entries of 128 B with
/// a name and the last delivered sequence, for named fifo readers that resume).
pub const LAYOUT_VERSION: u32 = 3;
/// Readers per buffer: one bit each in a slot's control word (bit 63 is the writer's).
pub const MAX_READERS: u32 = 63;
/// Most slots a buffer can have (the publish log packs the slot index in 16 bits).
pub const MAX_SLOTS: u32 = 4096;
/// Fewest slots a buffer can have.
pub const MIN_SLOTS: u32 = 2;
/// Largest slot capacity in bytes (4 GiB).
pub const MAX_CAPACITY: u64 = 1 << 32;
/// Largest segment in bytes (1 TiB of address space).
pub(crate) const MAX_TOTAL: u64 = 1 << 40;

pub(crate) const PAGE: u64 = 4096;
pub(crate) const READERS_OFFSET: u64 = PAGE;
pub(crate) const SLOT_HEADER_SIZE: u64 = 64;

/// `init` values.
pub(crate) const INIT_READY: u32 = 0x5EAD_1E55;

/// Writer `state` values.
pub(crate) const WRITER_ALIVE: u32 = 1;
pub(crate) const WRITER_CLOSED: u32 = 2;

/// Reader entry `pid` value while a reclaimer owns the entry.
pub(crate) const PID_RECLAIMING: u64 = crate::protocol::ENTRY_RECLAIMING;
/// Longest reader name in bytes (the `name` words of a `ReaderEntry`).
pub const MAX_READER_NAME: usize = 80;

/// Marker for types that may be placed in, and read from, shared memory.
///
/// # Safety
/// Implementors are `#[repr(C)]`, contain no pointers or references, have no padding whose
/// contents matter, and every bit pattern is a valid value (so memory scribbled over by another
/// process is still a valid value of the type, never undefined behaviour).
pub(crate) unsafe trait ShmSafe: Sized {}

/// The first block of a segment.
#[repr(C, align(64))]
pub(crate) struct Header {
    /// [`MAGIC`].
    pub magic: u64,
    /// [`LAYOUT_VERSION`].
    pub version: u32,
    /// `size_of::<Header>()`.
    pub header_size: u32,
    /// `size_of::<SlotHeader>()`.
    pub slot_header_size: u32,
    /// `size_of::<ReaderEntry>()`.
    pub reader_entry_size: u32,
    /// Number of slots.
    pub slot_count: u32,
    /// Number of reader entries ([`MAX_READERS`]).
    pub max_readers: u32,
    /// Number of publish-log words (a power of two, at least `2 * slot_count`).
    pub log_len: u32,
    /// Mode bits the segment was created with (informational).
    pub mode: u32,
    /// Data bytes per slot.
    pub capacity: u64,
    /// Bytes from one slot header to the next.
    pub slot_stride: u64,
    /// Offset of the reader table.
    pub readers_offset: u64,
    /// Offset of the publish log.
    pub log_offset: u64,
    /// Offset of the first slot.
    pub slots_offset: u64,
    /// Size of the whole segment.
    pub total_size: u64,
    /// Creation time, nanoseconds since the Unix epoch (informational).
    pub created_unix_ns: u64,
    /// [`INIT_READY`] once the creator has written everything above.
    pub init: AtomicU32,
    pub _reserved: u32,
    /// Who writes, and the writer's view of the readers.
    pub writer: WriterBlock,
    /// The write sequence and the newest entry.
    pub notify: NotifyBlock,
    /// The futex words readers and spill threads sleep on.
    pub wake: WakeBlock,
}

/// Identity of the current writer, on its own cache line.
#[repr(C, align(64))]
pub(crate) struct WriterBlock {
    /// Pid of the process that owns the writer side; 0 when none. Taken by CAS.
    pub pid: AtomicU64,
    /// Start time (clock ticks since boot, `/proc/<pid>/stat` field 22) of that process.
    pub start_time: AtomicU64,
    /// Incremented each time a writer takes the segment (1 for the creator).
    pub epoch: AtomicU64,
    /// [`WRITER_ALIVE`] or [`WRITER_CLOSED`] (a dead writer leaves `ALIVE` with a dead pid).
    pub state: AtomicU32,
    pub _reserved: u32,
    /// Bit r set: reader entry r is a fifo reader; new entries are born pending for it.
    pub fifo_mask: AtomicU64,
    /// Entries written over while a fifo reader still needed them (the ring was full).
    pub steals: AtomicU64,
    /// Loans refused because every slot was leased.
    pub refused: AtomicU64,
}

/// The write sequence and the newest entry, on their own cache line: a spinning reader polls
/// only this line, and the writer touches nothing else of it on publish.
#[repr(C, align(64))]
pub(crate) struct NotifyBlock {
    /// Sequence number of the newest published entry (0: none yet).
    pub write_seq: AtomicU64,
    /// The newest entry as `(seq << 16) | slot` (the publish-log word of `write_seq`), so a
    /// sync or latest reader finds it without reading the log. Stored before `write_seq`.
    pub newest: AtomicU64,
}

/// The futex words, on a cache line of their own (apart from [`NotifyBlock`], so that the
/// writer's wake-up bookkeeping does not steal the line spinning readers poll).
#[repr(C, align(64))]
pub(crate) struct WakeBlock {
    /// Bumped on every publish (and on writer changes): readers futex-wait on it.
    pub futex: AtomicU32,
    /// Readers sleeping (or about to) on `futex`; the writer calls `FUTEX_WAKE` only if > 0.
    pub waiters: AtomicU32,
    /// Bumped by the writer when a fifo reader falls half a ring behind; spill threads wait on it.
    pub pressure: AtomicU32,
    /// Spill threads sleeping on `pressure`.
    pub pressure_waiters: AtomicU32,
    /// Newest sequence whose wake-up a reader has relayed to all other sleepers (see
    /// `ReaderShared::wait_for`).
    pub relayed: AtomicU64,
}

/// One entry of the reader table.
#[repr(C, align(64))]
pub(crate) struct ReaderEntry {
    /// Owner pid; 0 = free, [`PID_RECLAIMING`] while a reclaimer releases its leases.
    pub pid: AtomicU64,
    /// Owner start time; 0 while the owner is still registering.
    pub start_time: AtomicU64,
    /// The reader's pattern (`Pattern as u32`).
    pub pattern: AtomicU32,
    /// Length of `name` in bytes; 0 for an anonymous reader (untrusted: a value above
    /// [`MAX_READER_NAME`] is treated as no name).
    pub name_len: AtomicU32,
    /// Entries delivered to this reader.
    pub consumed: AtomicU64,
    /// Entries this reader lost (fifo: counted drops; sync: skipped entries).
    pub dropped: AtomicU64,
    /// Sequence number of the last entry delivered to the application (fifo readers). A named
    /// fifo reader that re-opens continues after it (untrusted: checked against `write_seq`).
    pub last_seq: AtomicU64,
    /// The reader's name (fifo readers opened with [`crate::FifoReader::open_named`]), bytes
    /// packed little-endian into words. Kept when the entry is freed, so that a restarted
    /// reader of the same name finds its record.
    pub name: [AtomicU64; MAX_READER_NAME / 8],
}

/// The header in front of each slot's data area.
#[repr(C, align(64))]
pub(crate) struct SlotHeader {
    /// See [`crate::protocol`]: bit 63 = writing, bit r = reader r holds a lease.
    pub ctl: AtomicU64,
    /// Bit r: fifo reader r has not yet taken this entry (a hint that makes the writer prefer
    /// other slots; it is not a lease).
    pub pending: AtomicU64,
    /// Sequence number of the entry held, 0 if none.
    pub seq: AtomicU64,
    /// Length of the entry in bytes (untrusted: checked against the capacity on every read).
    pub len: AtomicU64,
    /// The entry's stamp (nanoseconds of the global clock).
    pub stamp: AtomicI64,
}

// SAFETY: repr(C), only integer atomics (every bit pattern valid), no pointers.
unsafe impl ShmSafe for Header {}
// SAFETY: repr(C), only integer atomics and integers, no pointers.
unsafe impl ShmSafe for ReaderEntry {}
// SAFETY: repr(C), only integer atomics, no pointers.
unsafe impl ShmSafe for SlotHeader {}
// SAFETY: an integer atomic: every bit pattern is valid, no pointers.
unsafe impl ShmSafe for AtomicU64 {}

const _: () = {
    assert!(core::mem::size_of::<Header>() as u64 <= READERS_OFFSET);
    assert!(core::mem::size_of::<ReaderEntry>() == 128);
    assert!(core::mem::size_of::<SlotHeader>() as u64 == SLOT_HEADER_SIZE);
};

/// Rounds `v` up to a multiple of `a` (a power of two).
pub(crate) const fn round_up(v: u64, a: u64) -> u64 {
    (v + a - 1) & !(a - 1)
}

/// The sizes and offsets of a segment, computed from its slot count and capacity, in private
/// memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Layout {
    pub slot_count: u32,
    pub capacity: u64,
    pub log_len: u32,
    pub slot_stride: u64,
    pub log_offset: u64,
    pub slots_offset: u64,
    pub total_size: u64,
}

/// Why a header did not match (turned into [`crate::SegmentOpenError`] by the caller).
#[derive(Debug)]
pub(crate) enum HeaderCheck {
    NotReady,
    BadMagic(u64),
    Version(u32),
    Field {
        field: &'static str,
        found: u64,
        expected: u64,
    },
}

impl Layout {
    /// Computes the layout; `None` if the parameters are out of range.
    pub fn new(slot_count: u32, capacity: u64) -> Option<Layout> {
        if !(MIN_SLOTS..=MAX_SLOTS).contains(&slot_count) || capacity == 0 || capacity > MAX_CAPACITY {
            return None;
        }
        let log_len = (2 * slot_count).next_power_of_two().max(64);
        let log_offset = round_up(
            READERS_OFFSET + u64::from(MAX_READERS) * core::mem::size_of::<ReaderEntry>() as u64,
            64,
        );
        let slots_offset = round_up(log_offset + u64::from(log_len) * 8, PAGE);
        let slot_stride = SLOT_HEADER_SIZE + round_up(capacity, 64);
        let total_size = slots_offset.checked_add(slot_stride.checked_mul(u64::from(slot_count))?)?;
        if total_size > MAX_TOTAL {
            return None;
        }
        Some(Layout {
            slot_count,
            capacity,
            log_len,
            slot_stride,
            log_offset,
            slots_offset,
            total_size,
        })
    }

    /// Reads the immutable part of a header (volatile: another process may scribble on it) and
    /// checks it against this build's layout rules and the mapped size.
    ///
    /// # Safety
    /// `header` must point to at least `size_of::<Header>()` readable bytes.
    pub unsafe fn read_and_check(header: *const Header, mapped: u64) -> Result<Layout, HeaderCheck> {
        // SAFETY: (for every read below) the caller guarantees `header` points to a readable
        // `Header`; every field is an integer, so any bit pattern is a valid value; the reads
        // are volatile copies into locals, so nothing is assumed stable between them.
        let rd64 = |p: *const u64| unsafe { core::ptr::read_volatile(p) };
        // SAFETY: as above.
        let rd32 = |p: *const u32| unsafe { core::ptr::read_volatile(p) };
        // SAFETY: `header` is valid for reads (caller); taking field addresses does not read.
        let (init, magic, version) = unsafe {
            (
                (*header).init.load(crate::primitive::Ordering::Acquire),
                rd64(core::ptr::addr_of!((*header).magic)),
                rd32(core::ptr::addr_of!((*header).version)),
            )
        };
        // Acquire above pairs with the Release store of INIT_READY by the creator: the fields
        // below are complete if `init` is ready.
        if magic != MAGIC {
            if init != INIT_READY && magic == 0 {
                return Err(HeaderCheck::NotReady);
            }
            return Err(HeaderCheck::BadMagic(magic));
        }
        if version != LAYOUT_VERSION {
            return Err(HeaderCheck::Version(version));
        }
        if init != INIT_READY {
            return Err(HeaderCheck::NotReady);
        }
        // SAFETY: as above.
        let f = unsafe {
            [
                (
                    "header_size",
                    u64::from(rd32(core::ptr::addr_of!((*header).header_size))),
                ),
                (
                    "slot_header_size",
                    u64::from(rd32(core::ptr::addr_of!((*header).slot_header_size))),
                ),
                (
                    "reader_entry_size",
                    u64::from(rd32(core::ptr::addr_of!((*header).reader_entry_size))),
                ),
                (
                    "max_readers",
                    u64::from(rd32(core::ptr::addr_of!((*header).max_readers))),
                ),
                ("readers_offset", rd64(core::ptr::addr_of!((*header).readers_offset))),
            ]
        };
        let expected = [
            core::mem::size_of::<Header>() as u64,
            SLOT_HEADER_SIZE,
            core::mem::size_of::<ReaderEntry>() as u64,
            u64::from(MAX_READERS),
            READERS_OFFSET,
        ];
        for ((field, found), expected) in f.into_iter().zip(expected) {
            if found != expected {
                return Err(HeaderCheck::Field { field, found, expected });
            }
        }
        // SAFETY: as above.
        let (slot_count, capacity) = unsafe {
            (
                rd32(core::ptr::addr_of!((*header).slot_count)),
                rd64(core::ptr::addr_of!((*header).capacity)),
            )
        };
        let layout = match Layout::new(slot_count, capacity) {
            Some(l) => l,
            None if !(MIN_SLOTS..=MAX_SLOTS).contains(&slot_count) => {
                return Err(HeaderCheck::Field {
                    field: "slot_count",
                    found: u64::from(slot_count),
                    expected: u64::from(MAX_SLOTS),
                })
            }
            None => {
                return Err(HeaderCheck::Field {
                    field: "capacity",
                    found: capacity,
                    expected: MAX_CAPACITY,
                })
            }
        };
        // SAFETY: as above.
        let stored = unsafe {
            [
                ("log_len", u64::from(rd32(core::ptr::addr_of!((*header).log_len)))),
                ("slot_stride", rd64(core::ptr::addr_of!((*header).slot_stride))),
                ("log_offset", rd64(core::ptr::addr_of!((*header).log_offset))),
                ("slots_offset", rd64(core::ptr::addr_of!((*header).slots_offset))),
                ("total_size", rd64(core::ptr::addr_of!((*header).total_size))),
            ]
        };
        let computed = [
            u64::from(layout.log_len),
            layout.slot_stride,
            layout.log_offset,
            layout.slots_offset,
            layout.total_size,
        ];
        for ((field, found), expected) in stored.into_iter().zip(computed) {
            if found != expected {
                return Err(HeaderCheck::Field { field, found, expected });
            }
        }
        if mapped != layout.total_size {
            return Err(HeaderCheck::Field {
                field: "file size",
                found: mapped,
                expected: layout.total_size,
            });
        }
        Ok(layout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_aligned_and_bounded() {
        let l = Layout::new(16, 1_351_680).unwrap();
        assert_eq!(l.slots_offset % PAGE, 0);
        assert_eq!(l.slot_stride % 64, 0);
        assert!(l.log_len >= 32 && l.log_len.is_power_of_two());
        assert!(Layout::new(1, 10).is_none());
        assert!(Layout::new(16, 0).is_none());
        assert!(Layout::new(MAX_SLOTS + 1, 10).is_none());
        assert!(Layout::new(16, MAX_CAPACITY + 1).is_none());
    }
}
