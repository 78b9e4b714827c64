//! [`MessageSource`]s over Multi-Buffer readers, so that a [`crate::Fuser`] is fed straight from
//! shared memory with any of the three coupling patterns:
//!
//! - [`FifoReader`]: every entry, in order (what fusion normally wants for range and pose);
//! - [`SyncReader`]: the entry that woke the reader, skipping what arrived while it was busy;
//! - [`LatestReader`]: only the newest entry, and only when it is new.
//!
//! Entries are decoded in place from the lease (zero-copy). Fifo entries that spilled to the
//! reader's private memory may be misaligned for the wire decoder; those, and only those, are
//! copied into a reused aligned scratch buffer. Entries that do not decode are counted
//! ([`ShmSource::undecodable`]) and skipped, never fatal: shared memory is untrusted input.

use std::time::Duration;

use syncscan_core::wire::{self, AlignedBuf, Header, Message};
use syncscan_shm::{FifoReader, LatestReader, RecvError, SyncReader};

use crate::fuser::MessageSource;

/// A Multi-Buffer reader a [`ShmSource`] can take entries from, one at a time.
pub trait EntryReader {
    /// Calls `f` with the bytes of the next entry if one is available now; `Ok(false)` if not.
    fn next_entry(&mut self, f: &mut dyn FnMut(&[u8])) -> Result<bool, RecvError>;

    /// Blocks up to `timeout` until an entry is (probably) available. `Ok(false)` on timeout.
    /// The entry is not consumed: the next [`EntryReader::next_entry`] returns it.
    fn wait(&mut self, timeout: Duration) -> Result<bool, RecvError>;
}

impl EntryReader for FifoReader {
    fn next_entry(&mut self, f: &mut dyn FnMut(&[u8])) -> Result<bool, RecvError> {
        match self.try_next()? {
            Some(e) => {
                f(e.bytes());
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, RecvError> {
        self.wait_available(timeout)
    }
}

impl EntryReader for SyncReader {
    fn next_entry(&mut self, f: &mut dyn FnMut(&[u8])) -> Result<bool, RecvError> {
        match self.try_next()? {
            Some(l) => {
                f(l.bytes());
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, RecvError> {
        self.wait_available(timeout)
    }
}

/// A [`LatestReader`] that yields the newest entry once (not again until a newer one exists).
#[derive(Debug)]
pub struct NewestOnly {
    reader: LatestReader,
    last: Option<u64>,
}

impl NewestOnly {
    /// Wraps `reader`.
    pub fn new(reader: LatestReader) -> NewestOnly {
        NewestOnly { reader, last: None }
    }
}

impl EntryReader for NewestOnly {
    fn next_entry(&mut self, f: &mut dyn FnMut(&[u8])) -> Result<bool, RecvError> {
        match self.reader.latest()? {
            Some(l) if self.last != Some(l.seq()) => {
                self.last = Some(l.seq());
                f(l.bytes());
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, RecvError> {
        self.reader.wait_available(timeout)
    }
}

/// A [`MessageSource`] over one Multi-Buffer reader.
#[derive(Debug)]
pub struct ShmSource<R> {
    reader: R,
    undecodable: u64,
    max_per_drain: usize,
    scratch: AlignedBuf,
}

impl<R: EntryReader> ShmSource<R> {
    /// Wraps `reader`; one [`MessageSource::drain`] delivers at most 1024 entries, so that a
    /// fast stream cannot starve the other sources of a loop.
    pub fn new(reader: R) -> ShmSource<R> {
        ShmSource {
            reader,
            undecodable: 0,
            max_per_drain: 1024,
            scratch: AlignedBuf::zeroed(0),
        }
    }

    /// Sets the most entries one `drain` delivers (at least 1).
    pub fn max_per_drain(mut self, n: usize) -> ShmSource<R> {
        self.max_per_drain = n.max(1);
        self
    }

    /// Entries skipped because they did not decode as wire messages.
    pub fn undecodable(&self) -> u64 {
        self.undecodable
    }

    /// Blocks up to `timeout` until the reader probably has an entry (see [`EntryReader::wait`]).
    pub fn wait(&mut self, timeout: Duration) -> Result<bool, RecvError> {
        self.reader.wait(timeout)
    }

    /// The reader.
    pub fn reader(&self) -> &R {
        &self.reader
    }

    /// The reader, mutably.
    pub fn reader_mut(&mut self) -> &mut R {
        &mut self.reader
    }
}

impl<R: EntryReader> MessageSource for ShmSource<R> {
    type Error = RecvError;

    fn drain(&mut self, sink: &mut dyn FnMut(&Header, &Message<'_>)) -> Result<usize, RecvError> {
        let mut delivered = 0;
        for _ in 0..self.max_per_drain {
            let (scratch, undecodable) = (&mut self.scratch, &mut self.undecodable);
            let got = self.reader.next_entry(&mut |bytes| {
                let decoded = if bytes.as_ptr().align_offset(wire::ALIGN) == 0 {
                    wire::decode(bytes).map(|(h, m)| sink(&h, &m))
                } else {
                    // A spilled fifo entry in private memory: copy it to aligned scratch.
                    *scratch = AlignedBuf::from_bytes(bytes);
                    wire::decode(scratch.as_slice()).map(|(h, m)| sink(&h, &m))
                };
                match decoded {
                    Ok(()) => delivered += 1,
                    Err(_) => *undecodable += 1,
                }
            })?;
            if !got {
                break;
            }
        }
        Ok(delivered)
    }
}
