//! Per-topic counters of the bridges: live atomics inside, plain snapshots outside.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::Mutex;

/// What `bridge out` did for one topic (a snapshot; see [`crate::BridgeOut::stats`]).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct OutCounters {
    /// The topic.
    pub topic: String,
    /// `fifo` or `latest`.
    pub qos: crate::Qos,
    /// Whether the local Multi-Buffer is open.
    pub attached: bool,
    /// Messages (local entries) put on Zenoh.
    pub sent: u64,
    /// Bytes put on Zenoh.
    pub sent_bytes: u64,
    /// Zenoh samples put: fewer than `sent` when small entries were batched.
    pub samples: u64,
    /// Local entries that are not one syncscan wire message; not sent.
    pub invalid: u64,
    /// Entries the local fifo reader lost (its spill bound exceeded or lapped): the link or the
    /// remote side was slower than the producer for longer than the bound allows.
    pub local_dropped: u64,
    /// Messages whose put Zenoh refused.
    pub send_errors: u64,
    /// Stream descriptions served to late joiners.
    pub info_served: u64,
    /// Whether a `SensorInfo` message has been seen in the stream (and is served).
    pub has_sensor_info: bool,
    /// The last problem, if any.
    pub last_error: Option<String>,
}

/// What `bridge in` did for one topic (a snapshot; see [`crate::BridgeIn::stats`]).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct InCounters {
    /// The remote topic.
    pub topic: String,
    /// The local Multi-Buffer written.
    pub local_topic: String,
    /// Whether a `bridge out` for the topic is alive (its liveliness token is seen).
    pub remote_alive: bool,
    /// Whether the local Multi-Buffer writer exists.
    pub writer_ready: bool,
    /// Samples received.
    pub received: u64,
    /// Entries written into the local Multi-Buffer.
    pub written: u64,
    /// Bytes written.
    pub written_bytes: u64,
    /// Samples rejected: not a syncscan wire message, or trailing bytes (foreign or corrupt).
    pub rejected: u64,
    /// Messages larger than the local slot capacity.
    pub too_large: u64,
    /// Messages missing according to the wire sequence numbers (lost upstream, or sent while
    /// a side was down).
    pub gaps: u64,
    /// Times the sequence went backwards (the producer restarted).
    pub resets: u64,
    /// Samples that arrived before the local writer was ready.
    pub not_ready: u64,
    /// Samples not written because every local slot was leased by a reader.
    pub loan_failed: u64,
    /// Entries the local writer took from lagging fifo readers (their bound was exceeded).
    pub local_steals: u64,
    /// Entries lost by local fifo readers, as their reader table entries report.
    pub local_fifo_dropped: u64,
    /// `SensorInfo` messages written from the stream description (late joining).
    pub info_written: u64,
    /// Times the remote `bridge out` (re)appeared.
    pub remote_appeared: u64,
    /// The last problem, if any.
    pub last_error: Option<String>,
}

/// Live counters shared between a bridge's threads and callbacks.
#[derive(Debug, Default)]
pub(crate) struct Counter(AtomicU64);

impl Counter {
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Relaxed);
    }
    pub fn inc(&self) {
        self.add(1);
    }
    pub fn get(&self) -> u64 {
        self.0.load(Relaxed)
    }
    pub fn set(&self, v: u64) {
        self.0.store(v, Relaxed);
    }
}

/// A flag shared between threads.
#[derive(Debug, Default)]
pub(crate) struct Flag(AtomicBool);

impl Flag {
    pub fn set(&self, v: bool) {
        self.0.store(v, Relaxed);
    }
    pub fn get(&self) -> bool {
        self.0.load(Relaxed)
    }
}

/// The last error message of a topic.
#[derive(Debug, Default)]
pub(crate) struct LastError(Mutex<Option<String>>);

impl LastError {
    pub fn set(&self, msg: String) {
        *self.0.lock().unwrap_or_else(|p| p.into_inner()) = Some(msg);
    }
    pub fn get(&self) -> Option<String> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}
