//! The `sync` and `latest` reader patterns (the `fifo` pattern is in [`crate::fifo`]).

use crate::error::{ReaderOpenError, RecvError};
use crate::reader::{open_shared, Lease, Pattern, ReaderOptions, ReaderShared};
use crate::tend::WriterStatus;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How many times a reader retries pinning the newest entry while the writer keeps lapping it.
const PIN_RETRIES: usize = 10_000;

/// A `sync` reader: woken for each new entry, it gets the entry that woke it.
///
/// If the reader is slower than the writer, the entries published while it was busy are
/// skipped and counted ([`SyncReader::missed`]); use a [`crate::FifoReader`] for every entry.
/// [`SyncReader::spawn`] runs a callback per entry on its own thread.
pub struct SyncReader {
    shared: Arc<ReaderShared>,
    last: u64,
    missed: u64,
}

impl std::fmt::Debug for SyncReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SyncReader")
            .field("segment", &self.shared.seg.path())
            .field("last", &self.last)
            .finish()
    }
}

impl SyncReader {
    /// Attaches to `topic`; the first entry delivered is the first one published after this.
    pub fn open(topic: &str, options: ReaderOptions) -> Result<SyncReader, ReaderOpenError> {
        let shared = open_shared(topic, Pattern::Sync, options.wait, options.trust, None)?;
        let last = shared.write_seq();
        Ok(SyncReader {
            shared,
            last,
            missed: 0,
        })
    }

    /// Non-blocking: the newest entry if one arrived since the last call.
    pub fn try_next(&mut self) -> Result<Option<Lease>, RecvError> {
        // Fast path: the newest entry straight from the notify line (one cache line to poll).
        let (s, word) = self.shared.newest();
        if s > self.last && s <= self.shared.write_seq() + 1 {
            if let Some(lease) = self.shared.pin_word(s, word)? {
                self.take(s);
                return Ok(Some(lease));
            }
        } else if self.shared.write_seq() <= self.last {
            return Ok(None);
        }
        for _ in 0..PIN_RETRIES {
            let w = self.shared.write_seq();
            if w <= self.last {
                return Ok(None);
            }
            if let Some(lease) = self.shared.pin(w)? {
                self.take(w);
                return Ok(Some(lease));
            }
        }
        Ok(None)
    }

    /// Records that entry `seq` was delivered, counting the entries skipped since the last.
    fn take(&mut self, seq: u64) {
        let skipped = seq - self.last - 1;
        if skipped > 0 {
            self.missed += skipped;
            self.shared.add_dropped(skipped);
        }
        self.last = seq;
    }

    /// Blocks until a new entry arrives, for at most `timeout` (`Ok(None)` on timeout).
    pub fn next_timeout(&mut self, timeout: Duration) -> Result<Option<Lease>, RecvError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(l) = self.try_next()? {
                return Ok(Some(l));
            }
            if !self.shared.wait_for(self.last + 1, Some(deadline))? {
                return Ok(None);
            }
        }
    }

    /// Blocks up to `timeout` until an entry newer than the last one delivered exists, without
    /// taking it. `Ok(false)` on timeout.
    pub fn wait_available(&mut self, timeout: Duration) -> Result<bool, RecvError> {
        self.shared.wait_for(self.last + 1, Some(Instant::now() + timeout))
    }

    /// Entries published while this reader was busy, which it therefore never saw.
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// The writer's state.
    pub fn writer_status(&self) -> WriterStatus {
        self.shared.writer_status()
    }

    /// Runs `callback` for each entry on a new thread until [`SyncHandle::stop`] (or until the
    /// callback returns `false`). Writer death and restarts are waited out.
    pub fn spawn<F>(mut self, mut callback: F) -> std::io::Result<SyncHandle>
    where
        F: FnMut(&Lease) -> bool + Send + 'static,
    {
        let stop = Arc::new(AtomicBool::new(false));
        let s = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("syncscan-sync".into())
            .spawn(move || {
                use std::sync::atomic::Ordering::Relaxed;
                while !s.load(Relaxed) {
                    match self.next_timeout(Duration::from_millis(100)) {
                        Ok(Some(lease)) => {
                            if !callback(&lease) {
                                break;
                            }
                        }
                        Ok(None) => {}
                        Err(RecvError::Corrupt { .. }) => break,
                        Err(_) => std::thread::sleep(Duration::from_millis(50)),
                    }
                }
                self
            })?;
        Ok(SyncHandle { stop, thread })
    }
}

/// The thread started by [`SyncReader::spawn`].
#[derive(Debug)]
pub struct SyncHandle {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<SyncReader>,
}

impl SyncHandle {
    /// Stops the thread (within about 100 ms) and returns the reader.
    pub fn stop(self) -> SyncReader {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        match self.thread.join() {
            Ok(r) => r,
            Err(p) => std::panic::resume_unwind(p),
        }
    }
}

/// A `latest` reader: the newest entry on demand, skipping the rest; never a torn entry (the
/// lease keeps the writer out of the slot).
pub struct LatestReader {
    shared: Arc<ReaderShared>,
    last: u64,
}

impl std::fmt::Debug for LatestReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatestReader")
            .field("segment", &self.shared.seg.path())
            .field("last", &self.last)
            .finish()
    }
}

impl LatestReader {
    /// Attaches to `topic`.
    pub fn open(topic: &str, options: ReaderOptions) -> Result<LatestReader, ReaderOpenError> {
        let shared = open_shared(topic, Pattern::Latest, options.wait, options.trust, None)?;
        Ok(LatestReader { shared, last: 0 })
    }

    /// Non-blocking: the newest entry (`None` before the first publish). It may be the same
    /// entry as last time.
    pub fn latest(&mut self) -> Result<Option<Lease>, RecvError> {
        // Fast path: the newest entry straight from the notify line.
        let (s, word) = self.shared.newest();
        if s > 0 && s <= self.shared.write_seq() + 1 {
            if let Some(lease) = self.shared.pin_word(s, word)? {
                self.last = s;
                return Ok(Some(lease));
            }
        }
        for _ in 0..PIN_RETRIES {
            let w = self.shared.write_seq();
            if w == 0 {
                return Ok(None);
            }
            if let Some(lease) = self.shared.pin(w)? {
                self.last = w;
                return Ok(Some(lease));
            }
        }
        Ok(None)
    }

    /// Blocks until an entry newer than the last one returned exists, then returns the newest.
    pub fn wait_newer(&mut self, timeout: Duration) -> Result<Option<Lease>, RecvError> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.shared.write_seq() > self.last {
                if let Some(l) = self.latest()? {
                    return Ok(Some(l));
                }
            }
            if !self.shared.wait_for(self.last + 1, Some(deadline))? {
                return Ok(None);
            }
        }
    }

    /// Blocks up to `timeout` until an entry newer than the last one returned exists, without
    /// taking it. `Ok(false)` on timeout.
    pub fn wait_available(&mut self, timeout: Duration) -> Result<bool, RecvError> {
        self.shared.wait_for(self.last + 1, Some(Instant::now() + timeout))
    }

    /// The writer's state.
    pub fn writer_status(&self) -> WriterStatus {
        self.shared.writer_status()
    }
}
