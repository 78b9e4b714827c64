//! The machine's limits (`impl` = `limit`), measured by the same processes, placement and
//! lockstep as the other rows, so that every row can be read as a ratio to what no transport
//! can beat:
//!
//! - **notified** (`limit: "futex"`): the writer writes the 16-byte header into a shared page
//!   and bumps a 32-bit word in the same cache line, then one `FUTEX_WAKE`; a reader sleeps in
//!   `FUTEX_WAIT` on that word. One wake-up, no buffer management, no slot protocol.
//! - **spinning** (`limit: "cacheline"`): the same word and header in one cache line, the reader
//!   polls it (with the same `spin_loop` / yield-every-64 as every spinning row): a cache-line
//!   ping-pong.
//! - **copy** (`limit: "memcpy"`, `mode: "memcpy"`): one process, placed as reader 0, copies the
//!   payload from a shared mapping into private, pre-faulted memory; `p50_ns` is one copy. A
//!   copying transport cannot deliver an entry faster than one wake-up plus this.
//!
//! The payload follows the word in the same mapping (`bytes` bytes from offset 16), so a touching
//! reader checksums the same number of bytes as in every other row.

use crate::ctl::{self, now_ns, Ctl};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use crate::peers::Spec;

/// Offset of the payload in the mapping (the word is at 0; header and word share a line).
const PAYLOAD: usize = 16;

/// The shared mapping of a limit run: the word and the payload.
struct Shared {
    base: *mut u8,
    len: usize,
    bytes: usize,
}

/// The path of a run's limit mapping (next to its control file).
pub fn path(s: &Spec) -> String {
    format!("{}-limit", s.ctl)
}

impl Shared {
    fn map(s: &Spec, create: bool) -> std::io::Result<Shared> {
        use std::os::fd::AsRawFd;
        let len = PAYLOAD + s.bytes;
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(create)
            .truncate(create)
            .open(path(s))?;
        if create {
            f.set_len(len as u64)?;
        } else if f.metadata()?.len() < len as u64 {
            return Err(std::io::Error::other("limit mapping too small"));
        }
        // SAFETY: mapping `len` bytes of a file at least that long, shared, read-write, with
        // every page populated (no page fault inside a measured cycle).
        let base = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED | libc::MAP_POPULATE,
                f.as_raw_fd(),
                0,
            )
        };
        if base == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error());
        }
        Ok(Shared {
            base: base.cast(),
            len,
            bytes: s.bytes,
        })
    }

    fn word(&self) -> &AtomicU32 {
        // SAFETY: offset 0 of a page-aligned mapping of at least 16 bytes; any bit pattern is
        // a valid AtomicU32.
        unsafe { &*self.base.cast::<AtomicU32>() }
    }

    /// The payload. Writers and readers of the lockstep never overlap in time: the writer
    /// writes only after every reader acknowledged the previous cycle, and a reader reads only
    /// after the word (release / acquire) announced the new one.
    fn payload(&self) -> &[u8] {
        // SAFETY: `bytes` bytes from offset 16 lie inside the mapping of 16 + bytes bytes; the
        // memory is plain bytes, read only between the writer's publication and the next
        // cycle's write (see above).
        unsafe { core::slice::from_raw_parts(self.base.add(PAYLOAD), self.bytes) }
    }

    fn write_header(&self, h: &[u8; 16]) {
        // SAFETY: 16 bytes at offset 16 inside the mapping (`bytes` >= 16, checked by the
        // argument parser); no reader reads them until the word announces the cycle.
        unsafe { core::ptr::copy_nonoverlapping(h.as_ptr(), self.base.add(PAYLOAD), 16) };
    }

    fn wake(&self) {
        // SAFETY: a valid, aligned futex word inside our shared mapping.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.word().as_ptr(),
                libc::FUTEX_WAKE,
                i32::MAX,
                core::ptr::null::<libc::timespec>(),
                core::ptr::null::<u32>(),
                0u32,
            );
        }
    }

    fn wait(&self, v: u32, timeout: Duration) {
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: a valid, aligned futex word inside our mapping; a valid timespec.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.word().as_ptr(),
                libc::FUTEX_WAIT,
                v,
                &ts as *const libc::timespec,
                core::ptr::null::<u32>(),
                0u32,
            );
        }
    }
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: unmapping our own mapping; references into it borrow `self`.
        unsafe { libc::munmap(self.base.cast(), self.len) };
    }
}

/// The writer of a futex / cache-line limit run.
pub fn writer(ctl: &Ctl, s: &Spec) {
    let sh = Shared::map(s, true).expect("limit mapping");
    crate::peers::writer_loop(ctl, s, |c| {
        sh.write_header(&crate::peers::header(c));
        sh.word().store(c as u32, Ordering::Release);
        if !s.spin {
            sh.wake();
        }
    });
    // Wake notified readers so that they see STOP.
    sh.word().fetch_add(1, Ordering::Release);
    sh.wake();
}

/// A reader of a futex / cache-line limit run.
pub fn reader(ctl: &Ctl, s: &Spec, idx: usize) {
    crate::peers::wait_word(ctl, ctl::WRITER_READY, 1);
    let sh = Shared::map(s, false).expect("limit mapping");
    let mut last = sh.word().load(Ordering::Acquire);
    crate::peers::reader_loop(ctl, s, idx, |f| {
        let mut v = sh.word().load(Ordering::Acquire);
        if v == last && !s.spin {
            sh.wait(v, Duration::from_millis(50));
            v = sh.word().load(Ordering::Acquire);
        }
        if v == last {
            return false;
        }
        last = v;
        f(sh.payload());
        true
    });
}

/// The copy limit: `s.cycles` timed copies of the payload from the shared mapping into private
/// memory; the samples go to reader 0's series, their number to `CYCLES`.
pub fn memcpy(ctl: &Ctl, s: &Spec) {
    let sh = Shared::map(s, true).expect("limit mapping");
    // SAFETY: the mapping is ours alone in this run (no other process maps it); filling it
    // with a pattern makes every page resident and its contents non-zero.
    unsafe { core::ptr::write_bytes(sh.base.add(PAYLOAD), 0x5a, s.bytes) };
    let mut private = vec![1u8; s.bytes];
    let n = (s.cycles as usize).min(ctl.cap);
    for i in 0..(n + 20) {
        let t0 = now_ns();
        private.copy_from_slice(sh.payload());
        std::hint::black_box(&mut private);
        let t = now_ns() - t0;
        if i >= 20 {
            ctl.sample(1, i - 20).store(t.max(1), Ordering::SeqCst);
        }
    }
    ctl.word(ctl::CYCLES).store(n as u64, Ordering::SeqCst);
}
