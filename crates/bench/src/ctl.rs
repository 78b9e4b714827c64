//! The control block shared by one benchmark run's processes: readiness, acknowledgements
//! (the lockstep that makes a "cycle"), and the raw samples each process records.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

/// Word indices.
pub const WRITER_READY: usize = 0;
pub const READERS_READY: usize = 1;
pub const STOP: usize = 2;
pub const CYCLES: usize = 3;
pub const ELAPSED_NS: usize = 4;
pub const FIRST_MEASURED: usize = 5;
pub const DROPPED: usize = 6;
pub const RECEIVED: usize = 7;
pub const READER_ELAPSED_NS: usize = 8;
pub const LAST_LATENCY: usize = 9;
pub const RATE_CYCLES: usize = 10;
/// Latency cycles published while some reader was not yet asleep (see `peers::writer_loop`).
pub const AWAKE_CYCLES: usize = 11;
const ACKS: usize = 16; // one per reader, 8 words apart (own cache line)
const FUTEX_BYTE: usize = 1024;
const SAMPLES_BYTE: usize = 2048;

/// Largest number of readers.
pub const MAX_READERS: usize = 8;
/// Sample series of the writer's publish CPU time.
pub const PUBLISH_CPU: usize = 1 + MAX_READERS;

/// A mapped control file.
pub struct Ctl {
    base: *mut u8,
    len: usize,
    /// Samples per series.
    pub cap: usize,
}

// SAFETY: the mapping is only accessed through atomics.
unsafe impl Send for Ctl {}
// SAFETY: as above.
unsafe impl Sync for Ctl {}

impl Ctl {
    /// Bytes needed for `cap` samples per series (1 writer + MAX_READERS readers).
    pub fn size(cap: usize) -> usize {
        SAMPLES_BYTE + 8 * cap * (2 + MAX_READERS)
    }

    /// Creates (zeroed) and maps the control file.
    pub fn create(path: &str, cap: usize) -> std::io::Result<Ctl> {
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)?;
        f.set_len(Self::size(cap) as u64)?;
        Self::map(f, cap)
    }

    /// Maps an existing control file.
    pub fn open(path: &str, cap: usize) -> std::io::Result<Ctl> {
        let f = std::fs::OpenOptions::new().read(true).write(true).open(path)?;
        Self::map(f, cap)
    }

    fn map(f: std::fs::File, cap: usize) -> std::io::Result<Ctl> {
        use std::os::fd::AsRawFd;
        let len = Self::size(cap);
        if f.metadata()?.len() < len as u64 {
            return Err(std::io::Error::other("control file too small"));
        }
        // SAFETY: mapping `len` bytes of a file at least that long, shared, read-write.
        let base = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                f.as_raw_fd(),
                0,
            )
        };
        if base == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error());
        }
        Ok(Ctl {
            base: base.cast(),
            len,
            cap,
        })
    }

    fn u64_at(&self, byte: usize) -> &AtomicU64 {
        assert!(byte + 8 <= self.len && byte.is_multiple_of(8));
        // SAFETY: in bounds and aligned (asserted; the base is page-aligned); any bit pattern
        // is a valid AtomicU64.
        unsafe { &*self.base.add(byte).cast::<AtomicU64>() }
    }

    /// A control word.
    pub fn word(&self, i: usize) -> &AtomicU64 {
        self.u64_at(i * 8)
    }

    /// Reader `r`'s acknowledged cycle.
    pub fn ack(&self, r: usize) -> &AtomicU64 {
        self.u64_at((ACKS + r * 8) * 8)
    }

    /// Reader `r`'s process id (0 until it is ready), on the line of its acknowledgement.
    pub fn reader_pid(&self, r: usize) -> &AtomicU64 {
        self.u64_at((ACKS + r * 8 + 1) * 8)
    }

    /// The futex word readers bump after acknowledging (the writer sleeps on it).
    pub fn futex(&self) -> &AtomicU32 {
        // SAFETY: in bounds (FUTEX_BYTE + 4 < SAMPLES_BYTE <= len) and aligned.
        unsafe { &*self.base.add(FUTEX_BYTE).cast::<AtomicU32>() }
    }

    /// Sample `i` of series `s` (0 = writer publish wall time, 1 + r = reader r's latency,
    /// [`PUBLISH_CPU`] = writer publish CPU time).
    pub fn sample(&self, s: usize, i: usize) -> &AtomicU64 {
        let i = i.min(self.cap - 1);
        self.u64_at(SAMPLES_BYTE + 8 * (s * self.cap + i))
    }

    /// Waits while the futex word equals `v` (at most `ms` milliseconds).
    pub fn futex_wait(&self, v: u32, ms: u64) {
        let ts = libc::timespec {
            tv_sec: (ms / 1000) as libc::time_t,
            tv_nsec: ((ms % 1000) * 1_000_000) as libc::c_long,
        };
        // SAFETY: a valid, aligned futex word inside our mapping; a valid timespec.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.futex().as_ptr(),
                libc::FUTEX_WAIT,
                v,
                &ts as *const libc::timespec,
                core::ptr::null::<u32>(),
                0u32,
            );
        }
    }

    /// Bumps the futex word and wakes the writer.
    pub fn futex_wake(&self) {
        self.futex().fetch_add(1, Ordering::SeqCst);
        // SAFETY: a valid, aligned futex word inside our mapping.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.futex().as_ptr(),
                libc::FUTEX_WAKE,
                i32::MAX,
                core::ptr::null::<libc::timespec>(),
                core::ptr::null::<u32>(),
                0u32,
            );
        }
    }
}

impl Drop for Ctl {
    fn drop(&mut self) {
        // SAFETY: unmapping our own mapping; references into it borrow `self`.
        unsafe { libc::munmap(self.base.cast(), self.len) };
    }
}

/// CPU time of the calling thread in nanoseconds (excludes time it was preempted).
pub fn thread_cpu_ns() -> u64 {
    syncscan_core::time::thread_cpu_ns().max(0) as u64
}

/// CLOCK_MONOTONIC in nanoseconds (comparable across processes).
pub fn now_ns() -> u64 {
    syncscan_core::time::monotonic_ns().max(0) as u64
}
