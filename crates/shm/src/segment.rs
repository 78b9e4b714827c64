//! A mapped segment: `shm_open` + `mmap`, validation on open, and bounds-checked access to the
//! header, reader table, publish log and slots.
//!
//! Only this module turns offsets into pointers. Every index passed in is checked against the
//! validated private [`Layout`] copy, never against a value re-read from shared memory.

use crate::error::SegmentOpenError;
use crate::layout::{
    Header, HeaderCheck, Layout, ReaderEntry, ShmSafe, SlotHeader, LAYOUT_VERSION, MAX_READERS, READERS_OFFSET,
};
use crate::primitive::AtomicU64;
use std::ffi::CString;
use std::io;

/// Prefix of every segment name in `/dev/shm`.
pub const SEGMENT_PREFIX: &str = "syncscan.";

/// Checks a topic name: 1 to 200 of `[A-Za-z0-9_.-]`, not starting with `.`.
pub(crate) fn check_topic(topic: &str) -> Result<(), SegmentOpenError> {
    let bad = |reason| {
        Err(SegmentOpenError::InvalidTopic {
            topic: topic.to_owned(),
            reason,
        })
    };
    if topic.is_empty() || topic.len() > 200 {
        return bad("must be 1 to 200 characters");
    }
    if topic.starts_with('.') {
        return bad("must not start with '.'");
    }
    if !topic
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
    {
        return bad("may contain only ASCII letters, digits, '_', '-' and '.'");
    }
    Ok(())
}

/// The `/dev/shm` path of a topic's segment (for messages and `syncscan clean`).
pub fn segment_path(topic: &str) -> String {
    format!("/dev/shm/{SEGMENT_PREFIX}{topic}")
}

fn shm_name(topic: &str) -> CString {
    // check_topic has ruled out NUL bytes.
    CString::new(format!("/{SEGMENT_PREFIX}{topic}")).expect("topic has no NUL")
}

/// A mapping of one segment.
pub(crate) struct Segment {
    topic: String,
    path: String,
    base: *mut u8,
    len: usize,
    layout: Layout,
    owner: u32,
    mode: u32,
    /// Device and inode of the file mapped: tells whether the name still names this segment.
    file_id: (u64, u64),
}

// SAFETY: the mapping is shared memory meant for concurrent use: every field other processes
// (or threads) write is an atomic, data areas are accessed only under the slot protocol, and
// the private fields are immutable after construction.
unsafe impl Send for Segment {}
// SAFETY: as for Send; `&Segment` only hands out shared references to atomics and raw data
// pointers whose use is governed by the slot protocol.
unsafe impl Sync for Segment {}

/// How `Segment::map` treats the file.
#[derive(Clone, Copy)]
pub(crate) enum Create {
    /// Create exclusively with this mode and layout.
    New { mode: u32, layout: Layout },
    /// Open an existing segment, with this check of its owner and mode.
    Existing(Access),
}

/// Who an existing segment must belong to (checked with `fstat` on the opened descriptor,
/// before anything of it is mapped).
#[derive(Clone, Copy)]
pub(crate) enum Access {
    /// Any owner: inspection (`syncscan topics`, `clean`, waiting for a segment), which
    /// reports the owner but reads no entry.
    Inspect,
    /// A reader: the effective uid, or one of these trusted uids (and the process's).
    Read(crate::owner::TrustUids),
    /// A writer taking the segment over: the effective uid, with exactly this mode.
    TakeOver { mode: u32 },
}

fn os_err(path: &str, op: &'static str, source: io::Error) -> SegmentOpenError {
    SegmentOpenError::Io {
        segment: path.to_owned(),
        op,
        source,
    }
}

impl Segment {
    /// Opens and validates an existing segment whose owner `access` accepts.
    pub fn open(topic: &str, access: Access) -> Result<Segment, SegmentOpenError> {
        Self::map(topic, Create::Existing(access))
    }

    /// Creates a new segment exclusively and maps it; the header is zero (not initialized).
    pub fn create(topic: &str, mode: u32, layout: Layout) -> Result<Segment, SegmentOpenError> {
        Self::map(topic, Create::New { mode, layout })
    }

    fn map(topic: &str, how: Create) -> Result<Segment, SegmentOpenError> {
        /// Largest mapping a reader pre-faults at open (see below).
        const POPULATE_READ_LIMIT: usize = 1 << 30;
        check_topic(topic)?;
        let path = segment_path(topic);
        let name = shm_name(topic);
        let (flags, mode) = match how {
            Create::New { mode, .. } => (libc::O_RDWR | libc::O_CREAT | libc::O_EXCL, mode),
            Create::Existing(_) => (libc::O_RDWR, 0),
        };
        // O_NOFOLLOW: a symlink planted in /dev/shm is not followed (glibc adds it too).
        // SAFETY: `name` is a valid NUL-terminated string; shm_open has no memory preconditions.
        let fd = unsafe { libc::shm_open(name.as_ptr(), flags | libc::O_NOFOLLOW | libc::O_CLOEXEC, mode) };
        if fd < 0 {
            let e = io::Error::last_os_error();
            return Err(match e.raw_os_error() {
                Some(libc::ENOENT) => SegmentOpenError::DoesNotExist { segment: path },
                Some(libc::EACCES) | Some(libc::EPERM) => SegmentOpenError::PermissionDenied { segment: path },
                Some(libc::ELOOP) => SegmentOpenError::NotARegularFile { segment: path },
                _ => os_err(&path, "shm_open", e),
            });
        }
        // SAFETY: `fd` is an open descriptor we own; OwnedFd closes it on every path.
        let fd = unsafe { <std::os::fd::OwnedFd as std::os::fd::FromRawFd>::from_raw_fd(fd) };
        use std::os::fd::AsRawFd;
        // The owner and mode of the file we opened (not of whatever the path names now).
        // SAFETY: an all-zero `stat` is a valid value; fstat fills it.
        let mut st: libc::stat = unsafe { core::mem::zeroed() };
        // SAFETY: `st` is a valid out-pointer; `fd` is ours.
        if unsafe { libc::fstat(fd.as_raw_fd(), &mut st) } != 0 {
            return Err(os_err(&path, "fstat", io::Error::last_os_error()));
        }
        if st.st_mode & libc::S_IFMT != libc::S_IFREG {
            return Err(SegmentOpenError::NotARegularFile { segment: path });
        }
        let (owner, file_mode) = (st.st_uid, st.st_mode & 0o7777);
        if let Create::Existing(access) = how {
            check_owner(&path, owner, file_mode, access)?;
        }
        let size = match how {
            Create::New { mode, layout } => {
                // The umask may have cleared bits of `mode`; set them exactly.
                // SAFETY: fchmod on a descriptor we own.
                if unsafe { libc::fchmod(fd.as_raw_fd(), mode as libc::mode_t) } != 0 {
                    return Err(os_err(&path, "fchmod", io::Error::last_os_error()));
                }
                // SAFETY: ftruncate on a descriptor we own.
                if unsafe { libc::ftruncate(fd.as_raw_fd(), layout.total_size as libc::off_t) } != 0 {
                    let e = io::Error::last_os_error();
                    // SAFETY: `name` is valid; we created the object and remove it again.
                    unsafe { libc::shm_unlink(name.as_ptr()) };
                    return Err(os_err(&path, "ftruncate", e));
                }
                layout.total_size
            }
            Create::Existing(_) => st.st_size as u64,
        };
        if size < READERS_OFFSET {
            return Err(if size == 0 {
                SegmentOpenError::NotInitialized { segment: path }
            } else {
                SegmentOpenError::LayoutMismatch {
                    segment: path,
                    field: "file size",
                    found: size,
                    expected: READERS_OFFSET,
                }
            });
        }
        let len = usize::try_from(size).map_err(|_| SegmentOpenError::LayoutMismatch {
            segment: path.clone(),
            field: "file size",
            found: size,
            expected: usize::MAX as u64,
        })?;
        // The writer allocates and maps every page now (MAP_POPULATE), not on first touch: the
        // first pass through the ring would otherwise take one page fault per 4 KiB (about
        // 330 for a 1.35 MB frame, half a millisecond) inside `publish`.
        let populate = match how {
            Create::New { .. } => libc::MAP_POPULATE,
            Create::Existing(_) => 0,
        };
        // SAFETY: mapping `len` bytes of a descriptor we own, shared, read-write; the kernel
        // picks the address. The result is checked against MAP_FAILED.
        let base = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED | populate,
                fd.as_raw_fd(),
                0,
            )
        };
        if base == libc::MAP_FAILED {
            return Err(os_err(&path, "mmap", io::Error::last_os_error()));
        }
        let base = base.cast::<u8>();
        let layout = match how {
            Create::New { layout, .. } => layout,
            Create::Existing(_) => {
                // SAFETY: the mapping is at least READERS_OFFSET >= size_of::<Header>() bytes.
                match unsafe { Layout::read_and_check(base.cast::<Header>(), size) } {
                    Ok(l) => l,
                    Err(check) => {
                        // SAFETY: unmapping the mapping made above, which nothing else uses.
                        unsafe { libc::munmap(base.cast(), len) };
                        return Err(check_error(path, check));
                    }
                }
            }
        };
        if matches!(how, Create::Existing(_)) && len <= POPULATE_READ_LIMIT {
            // A reader maps the writer's (already allocated) pages now, for the same reason;
            // only after the layout checked out, and only up to a bound, so that a foreign
            // sparse file cannot make us allocate memory. Best effort: kernels before 5.14
            // answer EINVAL and the pages are then mapped on first touch as before.
            // SAFETY: `base..base + len` is the mapping made above; MADV_POPULATE_READ only
            // faults its pages in and changes no contents.
            unsafe { libc::madvise(base.cast(), len, libc::MADV_POPULATE_READ) };
        }
        let mode = match how {
            Create::New { mode, .. } => mode,
            Create::Existing(_) => file_mode,
        };
        Ok(Segment {
            topic: topic.to_owned(),
            path,
            base,
            len,
            layout,
            owner: if matches!(how, Create::New { .. }) {
                crate::owner::effective_uid()
            } else {
                owner
            },
            mode,
            file_id: (st.st_dev, st.st_ino),
        })
    }

    /// The uid that owns the segment file (from `fstat` at open).
    pub fn owner(&self) -> u32 {
        self.owner
    }

    /// The file's permission bits (from `fstat` at open, or as created).
    pub fn mode(&self) -> u32 {
        self.mode
    }

    /// The topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The `/dev/shm` path (used in every error).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The validated layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// A shared reference to the `T` at byte `off` of the mapping.
    fn at<T: ShmSafe>(&self, off: usize) -> &T {
        assert!(
            off.checked_add(core::mem::size_of::<T>())
                .is_some_and(|end| end <= self.len)
                && off % core::mem::align_of::<T>() == 0,
            "offset {off} out of the mapping or misaligned"
        );
        // SAFETY: in bounds and aligned (asserted above; the base is page-aligned); T is
        // ShmSafe, so whatever bytes another process left there form a valid T; the reference
        // lives no longer than `&self`, and the mapping no shorter.
        unsafe { &*self.base.add(off).cast::<T>() }
    }

    /// The header.
    pub fn header(&self) -> &Header {
        self.at(0)
    }

    /// Reader entry `r` (`r < MAX_READERS`, checked).
    pub fn reader(&self, r: u32) -> &ReaderEntry {
        assert!(r < MAX_READERS, "reader index out of range");
        self.at(READERS_OFFSET as usize + r as usize * core::mem::size_of::<ReaderEntry>())
    }

    /// The publish-log word for sequence number `seq`.
    pub fn log(&self, seq: u64) -> &AtomicU64 {
        let i = (seq % u64::from(self.layout.log_len)) as usize;
        self.at(self.layout.log_offset as usize + i * 8)
    }

    fn slot_base(&self, i: u32) -> *mut u8 {
        assert!(i < self.layout.slot_count, "slot index out of range");
        // SAFETY: i < slot_count, so slots_offset + i * stride + stride <= total_size == len
        // (validated in `map`).
        unsafe {
            self.base
                .add(self.layout.slots_offset as usize + i as usize * self.layout.slot_stride as usize)
        }
    }

    /// Slot header `i` (`i < slot_count`, checked).
    pub fn slot(&self, i: u32) -> &SlotHeader {
        assert!(i < self.layout.slot_count, "slot index out of range");
        self.at(self.layout.slots_offset as usize + i as usize * self.layout.slot_stride as usize)
    }

    /// Start of slot `i`'s data area, `capacity` bytes long.
    pub fn slot_data(&self, i: u32) -> *mut u8 {
        // SAFETY: the data area follows the 64-byte slot header inside the slot's stride.
        unsafe { self.slot_base(i).add(crate::layout::SLOT_HEADER_SIZE as usize) }
    }

    /// Removes the segment's name (the mapping stays valid for whoever has it).
    pub fn unlink(&self) {
        let _ = unlink_topic(&self.topic);
    }

    /// Removes the segment's name if it still names this segment (not one a new writer
    /// created under the same topic meanwhile). Used by the last reader out; a writer that
    /// takes the name over between the check and the unlink is the remaining window, which a
    /// takeover closes by the writer-status check the caller makes just before.
    pub fn unlink_if_same(&self) {
        let same = std::fs::symlink_metadata(&self.path).is_ok_and(|m| {
            use std::os::unix::fs::MetadataExt;
            (m.dev(), m.ino()) == self.file_id
        });
        if same {
            let _ = unlink_topic(&self.topic);
        }
    }
}

/// Removes a topic's segment name from `/dev/shm`.
pub(crate) fn unlink_topic(topic: &str) -> io::Result<()> {
    check_topic(topic).map_err(io::Error::other)?;
    let name = shm_name(topic);
    // SAFETY: `name` is a valid NUL-terminated string.
    if unsafe { libc::shm_unlink(name.as_ptr()) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

impl Drop for Segment {
    fn drop(&mut self) {
        // SAFETY: unmapping our own mapping; every reference into it borrows `self` (or an Arc
        // of it), so none outlives this call.
        unsafe { libc::munmap(self.base.cast(), self.len) };
    }
}

/// Checks the owner and mode of an opened segment file against `access`.
fn check_owner(path: &str, owner: u32, mode: u32, access: Access) -> Result<(), SegmentOpenError> {
    let euid = crate::owner::effective_uid();
    match access {
        Access::Inspect => Ok(()),
        Access::Read(trust) if crate::owner::trusts_owner(owner, &trust) => Ok(()),
        Access::Read(_) => Err(SegmentOpenError::UntrustedOwner {
            segment: path.to_owned(),
            owner_uid: owner,
            owner_name: crate::owner::user_name(owner),
            mode,
            euid,
        }),
        Access::TakeOver { mode: wanted } if owner == euid && mode == wanted => Ok(()),
        Access::TakeOver { mode: wanted } => Err(SegmentOpenError::TakeoverRefused {
            segment: path.to_owned(),
            owner_uid: owner,
            owner_name: crate::owner::user_name(owner),
            mode,
            expected_mode: wanted,
            euid,
        }),
    }
}

fn check_error(segment: String, check: HeaderCheck) -> SegmentOpenError {
    match check {
        HeaderCheck::NotReady => SegmentOpenError::NotInitialized { segment },
        HeaderCheck::BadMagic(found) => SegmentOpenError::BadMagic { segment, found },
        HeaderCheck::Version(found) => SegmentOpenError::VersionMismatch {
            segment,
            found,
            expected: LAYOUT_VERSION,
        },
        HeaderCheck::Field { field, found, expected } => SegmentOpenError::LayoutMismatch {
            segment,
            field,
            found,
            expected,
        },
    }
}
