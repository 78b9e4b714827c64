//! `bridge in`: subscribes to topics on Zenoh and writes each sample into a local Multi-Buffer
//! of the same name (optionally prefixed), so remote applications use the same readers, the
//! same three patterns and the same code as local ones.
//!
//! # Per sample
//! A sample is one wire message or, from a batching `bridge out`, several back to back (wire
//! messages are self-delimiting and 8-byte padded). The subscriber callback first checks that
//! the sample is exactly whole messages (every header valid, nothing missing, nothing
//! trailing), then copies each message straight into a loaned slot of the local writer (the one
//! copy a network hop needs; no intermediate buffer), validates it there with
//! [`syncscan_core::wire::decode`] (the slot is aligned, so the check is zero-copy), and
//! publishes it with the message's acquisition stamp. A sample that is not whole valid wire
//! messages is rejected and counted ([`InCounters::rejected`]), never written and never a
//! crash. The writer never waits, so the callback never stalls the link. The messages of a
//! sample are published without waking the local readers one by one
//! ([`syncscan_shm::Loan::publish_quiet`]) and woken once at the end of the sample, so a batch
//! of small entries costs one wake-up system call, not one each.
//!
//! # Sequence numbers and gaps
//! The wire header's sequence number gives loss accounting: a jump forward counts the missing
//! messages as [`InCounters::gaps`] (lost while a side was down, or dropped upstream); a jump
//! back is a producer restart ([`InCounters::resets`]). On start, the last sequence is read
//! from the newest entry of the local buffer if it survived, so a restarted `bridge in` counts
//! what it missed while it was down.
//!
//! # Late joiners and reconnection
//! A worker thread asks `<prefix>/<topic>/@info` for the [`StreamDesc`](crate::StreamDesc)
//! until it is answered, creates the local writer with the source's layout (or takes over the
//! segment of a previous `bridge in`), and writes the stream's `SensorInfo` message first. A
//! liveliness subscriber on `<prefix>/*/@out` notices a restarted `bridge out` and asks again,
//! writing the `SensorInfo` anew if it changed. Zenoh re-establishes the link by itself (the
//! connect endpoints are retried forever; see [`crate::NetConfig`]).

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, AlignedBuf, MsgType};
use syncscan_shm::{LatestReader, ReaderOptions, Writer, WriterOpenError, WriterOptions};
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::error::{NetError, Reject};
use crate::keys::{KeySpace, TopicSpec};
use crate::out::StreamDesc;
use crate::stats::{Counter, Flag, InCounters, LastError};
use crate::NetConfig;

/// How often the worker asks for a missing stream description.
const INFO_RETRY: Duration = Duration::from_millis(250);
/// How long one description query waits for its reply.
const INFO_TIMEOUT: Duration = Duration::from_millis(1000);
/// Samples up to this size are split into the wire messages they hold (a batch of `bridge
/// out` is at most [`crate::out::BATCH_BYTES`]); larger samples are one message each, copied
/// from Zenoh's slices straight into a slot.
const FRAMED_MAX: usize = 64 * 1024;

/// Default of [`BridgeInOptions::max_segment_bytes`]: 4 GiB of slots (a 4K RGB camera with 64
/// slots of 25 MB needs 1.6 GiB).
pub const DEFAULT_MAX_SEGMENT_BYTES: u64 = 4 << 30;

/// How the local buffers are sized: the source's layout unless overridden, within a bound.
#[derive(Debug, Clone, Copy)]
struct Sizing {
    slots: Option<u32>,
    capacity: Option<usize>,
    max_segment_bytes: u64,
}

/// Configuration of a [`BridgeIn`]; validated by [`BridgeInOptions::start`].
#[derive(Debug, Clone)]
pub struct BridgeInOptions {
    net: NetConfig,
    topics: Vec<TopicSpec>,
    keys: KeySpace,
    local_prefix: String,
    slots: Option<u32>,
    capacity: Option<usize>,
    max_segment_bytes: u64,
}

impl BridgeInOptions {
    /// Subscribes to `topics` with the network settings `net`, under the default key space.
    pub fn new(net: NetConfig, topics: Vec<TopicSpec>) -> BridgeInOptions {
        BridgeInOptions {
            net,
            topics,
            keys: KeySpace::default(),
            local_prefix: String::new(),
            slots: None,
            capacity: None,
            max_segment_bytes: DEFAULT_MAX_SEGMENT_BYTES,
        }
    }

    /// Uses another key space.
    pub fn keys(mut self, keys: KeySpace) -> BridgeInOptions {
        self.keys = keys;
        self
    }

    /// Writes topic `T` into the local buffer `<prefix>T` (the default is no prefix: the same
    /// name; a prefix lets both sides share one machine).
    pub fn local_prefix(mut self, prefix: impl Into<String>) -> BridgeInOptions {
        self.local_prefix = prefix.into();
        self
    }

    /// Slot count of the local buffers (default: the source buffer's).
    pub fn slots(mut self, slots: u32) -> BridgeInOptions {
        self.slots = Some(slots);
        self
    }

    /// Slot capacity of the local buffers (default: the source buffer's).
    pub fn capacity(mut self, bytes: usize) -> BridgeInOptions {
        self.capacity = Some(bytes);
        self
    }

    /// The largest local buffer a stream description may ask for, in bytes of slots (slot
    /// count × slot capacity, after [`BridgeInOptions::slots`] and
    /// [`BridgeInOptions::capacity`]); default [`DEFAULT_MAX_SEGMENT_BYTES`]. The description
    /// comes from the network: a larger one is rejected and counted, naming the stream and
    /// the size asked, and no buffer is created for it.
    pub fn max_segment_bytes(mut self, bytes: u64) -> BridgeInOptions {
        self.max_segment_bytes = bytes;
        self
    }

    /// Opens the session, subscribes, and starts the worker that creates the local writers as
    /// soon as the stream descriptions arrive (`bridge out` may start later).
    pub fn start(self) -> Result<BridgeIn, NetError> {
        if self.topics.is_empty() {
            return Err(crate::ConfigError::NoTopics.into());
        }
        let mut shared = Vec::new();
        for spec in &self.topics {
            let local = format!("{}{}", self.local_prefix, spec.name);
            crate::keys::check_topic(&local)?;
            shared.push(Arc::new(InShared {
                spec: spec.clone(),
                local_topic: local,
                writer: Mutex::new(None),
                last_seq: Mutex::new(None),
                frames: Mutex::new(Vec::new()),
                last_info: Mutex::new(None),
                need_info: Flag::default(),
                live: InLive::default(),
            }));
        }
        let session = zenoh::open(self.net.to_zenoh()?)
            .wait()
            .map_err(|e| NetError::zenoh("open session", e))?;
        let mut subscribers = Vec::new();
        for s in &shared {
            let key = self.keys.data(&s.spec.name);
            let cb = Arc::clone(s);
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    if sample.kind() == SampleKind::Put {
                        cb.on_sample(sample.payload());
                    }
                })
                .wait()
                .map_err(|e| NetError::zenoh(format!("declare subscriber on {key}"), e))?;
            subscribers.push(sub);
        }
        let tokens = format!("{}/*/@out", self.keys.prefix());
        let (lshared, lkeys) = (shared.clone(), self.keys.clone());
        let liveliness = session
            .liveliness()
            .declare_subscriber(tokens.clone())
            .history(true)
            .callback(move |sample| {
                let Some(topic) = lkeys.topic_of_token(sample.key_expr().as_str()) else {
                    return;
                };
                for s in lshared.iter().filter(|s| s.spec.name == topic) {
                    match sample.kind() {
                        SampleKind::Put => {
                            s.live.remote_alive.set(true);
                            s.live.remote_appeared.inc();
                            s.need_info.set(true);
                        }
                        SampleKind::Delete => s.live.remote_alive.set(false),
                    }
                }
            })
            .wait()
            .map_err(|e| NetError::zenoh(format!("declare liveliness subscriber on {tokens}"), e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let worker = {
            let (session, shared, stop, keys) = (session.clone(), shared.clone(), Arc::clone(&stop), self.keys.clone());
            let sizing = Sizing {
                slots: self.slots,
                capacity: self.capacity,
                max_segment_bytes: self.max_segment_bytes,
            };
            std::thread::Builder::new()
                .name("syncscan-in-worker".into())
                .spawn(move || work(&session, &shared, &keys, sizing, &stop))
                .map_err(|source| NetError::Spawn {
                    name: "syncscan-in-worker".into(),
                    source,
                })?
        };
        Ok(BridgeIn {
            session,
            shared,
            _subscribers: subscribers,
            _liveliness: liveliness,
            worker: Some(worker),
            stop,
        })
    }
}

/// A running `bridge in`: writes remote topics into local Multi-Buffers until dropped or
/// [shut down](BridgeIn::shutdown).
pub struct BridgeIn {
    session: zenoh::Session,
    shared: Vec<Arc<InShared>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _liveliness: zenoh::pubsub::Subscriber<()>,
    worker: Option<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
}

impl std::fmt::Debug for BridgeIn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BridgeIn")
            .field("zid", &self.session.zid())
            .field(
                "topics",
                &self.shared.iter().map(|s| &s.local_topic).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl BridgeIn {
    /// The counters of every topic, in the order given.
    pub fn stats(&self) -> Vec<InCounters> {
        self.shared.iter().map(|s| s.snapshot()).collect()
    }

    /// Whether every local writer exists (every stream description has arrived).
    pub fn ready(&self) -> bool {
        self.shared.iter().all(|s| lock(&s.writer).is_some())
    }

    /// Waits until [`BridgeIn::ready`], for at most `timeout`; returns whether it is.
    pub fn wait_ready(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while !self.ready() {
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    /// This node's Zenoh id.
    pub fn zid(&self) -> String {
        self.session.zid().to_string()
    }

    /// Stops the worker, undeclares the subscribers, closes the session and then the local
    /// writers (their readers see the buffers closed).
    pub fn shutdown(mut self) {
        self.stop_all();
    }

    fn stop_all(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(h) = self.worker.take() {
            let _ = h.join();
        }
        let _ = self.session.close().wait();
        for s in &self.shared {
            lock(&s.writer).take();
        }
    }
}

impl Drop for BridgeIn {
    fn drop(&mut self) {
        self.stop_all();
    }
}

#[derive(Debug, Default)]
struct InLive {
    remote_alive: Flag,
    received: Counter,
    written: Counter,
    written_bytes: Counter,
    rejected: Counter,
    too_large: Counter,
    gaps: Counter,
    resets: Counter,
    not_ready: Counter,
    loan_failed: Counter,
    local_steals: Counter,
    local_fifo_dropped: Counter,
    info_written: Counter,
    remote_appeared: Counter,
    last_error: LastError,
    /// Stream descriptions rejected (also in `rejected`; their own count rate-limits the warning).
    info_rejected: std::sync::atomic::AtomicU64,
    /// Failed attempts to create the local writer (rate-limits the warning).
    writer_failed: std::sync::atomic::AtomicU64,
}

struct InShared {
    spec: TopicSpec,
    local_topic: String,
    writer: Mutex<Option<Writer>>,
    /// Wire sequence number of the last message written.
    last_seq: Mutex<Option<u64>>,
    /// Lengths of the messages of the sample being written (kept to reuse the allocation).
    frames: Mutex<Vec<usize>>,
    /// The `SensorInfo` message last written from a stream description.
    last_info: Mutex<Option<Vec<u8>>>,
    need_info: Flag,
    live: InLive,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The length of the wire message at the start of `bytes` (header checked, the padded message
/// present in full).
fn frame(bytes: &[u8]) -> Result<usize, Reject> {
    let header = wire::decode_header(bytes)?;
    let n = header.message_len();
    if n > bytes.len() {
        return Err(Reject::Length {
            sample: bytes.len(),
            message: n,
        });
    }
    Ok(n)
}

/// Validates that `bytes` is exactly one wire message, payload included.
pub(crate) fn validate(bytes: &[u8]) -> Result<wire::Header, Reject> {
    let (header, _msg) = wire::decode(bytes)?;
    if header.message_len() != bytes.len() {
        return Err(Reject::Length {
            sample: bytes.len(),
            message: header.message_len(),
        });
    }
    Ok(header)
}

impl InShared {
    fn snapshot(&self) -> InCounters {
        let c = &self.live;
        InCounters {
            topic: self.spec.name.clone(),
            local_topic: self.local_topic.clone(),
            remote_alive: c.remote_alive.get(),
            writer_ready: lock(&self.writer).is_some(),
            received: c.received.get(),
            written: c.written.get(),
            written_bytes: c.written_bytes.get(),
            rejected: c.rejected.get(),
            too_large: c.too_large.get(),
            gaps: c.gaps.get(),
            resets: c.resets.get(),
            not_ready: c.not_ready.get(),
            loan_failed: c.loan_failed.get(),
            local_steals: c.local_steals.get(),
            local_fifo_dropped: c.local_fifo_dropped.get(),
            info_written: c.info_written.get(),
            remote_appeared: c.remote_appeared.get(),
            last_error: c.last_error.get(),
        }
    }

    fn reject(&self, why: &Reject) {
        let c = &self.live;
        match why {
            Reject::TooLarge { .. } => c.too_large.inc(),
            _ => c.rejected.inc(),
        }
        let n = c.rejected.get() + c.too_large.get();
        // Log the first rejection and then every power of two, never per sample.
        if n.is_power_of_two() {
            tracing::warn!(
                topic = self.spec.name,
                rejected = n,
                "bridge in rejected a sample: {why}"
            );
        }
        c.last_error.set(format!("rejected sample: {why}"));
    }

    /// The subscriber callback: split the sample into its messages, copy each into a slot,
    /// validate it in place, publish; wake the local readers once per sample.
    fn on_sample(&self, payload: &zenoh::bytes::ZBytes) {
        let c = &self.live;
        c.received.inc();
        let mut guard = lock(&self.writer);
        let Some(writer) = guard.as_mut() else {
            c.not_ready.inc();
            self.need_info.set(true);
            return;
        };
        let mut last_seq = lock(&self.last_seq);
        let len = payload.len();
        if len > FRAMED_MAX {
            // One large message, possibly in several slices: straight into the slot.
            if len > writer.capacity() {
                self.reject(&Reject::TooLarge {
                    len,
                    capacity: writer.capacity(),
                });
                return;
            }
            self.write(writer, &mut last_seq, len, |buf| {
                let mut at = 0;
                for s in payload.slices() {
                    buf[at..at + s.len()].copy_from_slice(s);
                    at += s.len();
                }
            });
            writer.wake_readers();
            return;
        }
        // Small: one message or a batch of them (contiguous unless Zenoh fragmented it).
        let bytes = payload.to_bytes();
        let mut frames = lock(&self.frames);
        frames.clear();
        let mut at = 0;
        // At least once: an empty sample is rejected too.
        while at < len || at == 0 {
            match frame(&bytes[at..]) {
                Ok(n) => {
                    frames.push(n);
                    at += n;
                }
                Err(why) => {
                    // Nothing of a sample that is not whole messages is written.
                    if at == 0 && len > writer.capacity() {
                        self.reject(&Reject::TooLarge {
                            len,
                            capacity: writer.capacity(),
                        });
                    } else {
                        self.reject(&why);
                    }
                    return;
                }
            }
        }
        let mut at = 0;
        for &n in frames.iter() {
            let msg = &bytes[at..at + n];
            at += n;
            if n > writer.capacity() {
                self.reject(&Reject::TooLarge {
                    len: n,
                    capacity: writer.capacity(),
                });
                continue;
            }
            self.write(writer, &mut last_seq, n, |buf| buf.copy_from_slice(msg));
        }
        // One wake-up for the whole batch (the entries are visible to polling readers at once).
        writer.wake_readers();
    }

    /// Loans a slot, lets `fill` write `len` bytes into it, validates them in place (the slot
    /// is aligned, so this is zero-copy) and publishes the message with its stamp, without
    /// waking sleeping readers (the caller does, once per sample).
    fn write(&self, writer: &mut Writer, last_seq: &mut Option<u64>, len: usize, fill: impl FnOnce(&mut [u8])) {
        let c = &self.live;
        let mut loan = match writer.loan() {
            Ok(l) => l,
            Err(e) => {
                c.loan_failed.inc();
                c.last_error.set(e.to_string());
                return;
            }
        };
        let buf = &mut loan.buf_mut()[..len];
        fill(buf);
        let header = match validate(buf) {
            Ok(h) => h,
            Err(why) => {
                drop(loan);
                self.reject(&why);
                return;
            }
        };
        match loan.publish_quiet(len, header.meta.stamp) {
            Ok(_) => {
                c.written.inc();
                c.written_bytes.add(len as u64);
                self.track(last_seq, header.meta.sequence);
            }
            Err(e) => c.last_error.set(e.to_string()),
        }
    }

    fn track(&self, last: &mut Option<u64>, seq: u64) {
        if let Some(l) = *last {
            if seq > l.saturating_add(1) {
                self.live.gaps.add(seq - l - 1);
            } else if seq <= l {
                self.live.resets.inc();
            }
        }
        *last = Some(seq);
    }

    /// Asks for the stream description; creates the writer and writes the `SensorInfo`.
    fn fetch_info(&self, session: &zenoh::Session, keys: &KeySpace, sizing: Sizing) -> bool {
        let key = keys.info(&self.spec.name);
        let replies = match session.get(key.clone()).timeout(INFO_TIMEOUT).wait() {
            Ok(r) => r,
            Err(e) => {
                self.live.last_error.set(format!("query {key}: {e}"));
                return false;
            }
        };
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else {
                continue;
            };
            let desc: StreamDesc = match sample.attachment().map(|a| serde_json::from_slice(&a.to_bytes())) {
                Some(Ok(d)) => d,
                _ => {
                    self.reject_info("the reply has no valid stream description");
                    continue;
                }
            };
            let info = if sample.payload().is_empty() {
                None
            } else {
                let buf = AlignedBuf::from_bytes(&sample.payload().to_bytes());
                match validate(buf.as_slice()) {
                    Ok(h) if h.msg_type == MsgType::SensorInfo => Some(buf),
                    Ok(h) => {
                        self.reject_info(&format!("the description holds a {} message", h.msg_type.name()));
                        continue;
                    }
                    Err(e) => {
                        self.reject(&e);
                        continue;
                    }
                }
            };
            let slots = sizing.slots.unwrap_or(desc.slots);
            let capacity = sizing.capacity.unwrap_or(desc.capacity as usize);
            let asked = u64::from(slots).saturating_mul(capacity as u64);
            if asked > sizing.max_segment_bytes {
                self.reject_info(&format!(
                    "stream {:?} asks for a local buffer of {slots} slots x {capacity} bytes = {asked} bytes, \
                     over the limit of {} bytes (--max-segment-bytes)",
                    self.spec.name, sizing.max_segment_bytes
                ));
                continue;
            }
            if !self.ensure_writer(slots, capacity) {
                return false;
            }
            if let Some(info) = info {
                self.write_info(info.as_slice());
            }
            return true;
        }
        false
    }

    fn reject_info(&self, why: &str) {
        let c = &self.live;
        c.rejected.inc();
        let n = c.info_rejected.fetch_add(1, Relaxed) + 1;
        // A peer answering every query (four a second) with garbage: the first rejection and
        // then every power of two, as for samples.
        if n.is_power_of_two() {
            tracing::warn!(
                topic = self.spec.name,
                rejected = n,
                "bridge in rejected a stream description: {why}"
            );
        }
        c.last_error.set(format!("info reply rejected: {why}"));
    }

    fn write_info(&self, info: &[u8]) {
        let mut last = lock(&self.last_info);
        if last.as_deref() == Some(info) {
            return;
        }
        let mut guard = lock(&self.writer);
        let Some(writer) = guard.as_mut() else { return };
        let stamp = wire::decode_header(info).map(|h| h.meta.stamp).unwrap_or_default();
        match writer.publish_bytes(info, stamp) {
            Ok(_) => {
                self.live.info_written.inc();
                *last = Some(info.to_vec());
            }
            Err(e) => self.live.last_error.set(format!("write sensor info: {e}")),
        }
    }

    fn ensure_writer(&self, slots: u32, capacity: usize) -> bool {
        if lock(&self.writer).is_some() {
            return true;
        }
        let topic = &self.local_topic;
        // The newest entry a previous bridge in left tells where the stream stood.
        if lock(&self.last_seq).is_none() {
            if let Ok(mut r) = LatestReader::open(topic, ReaderOptions::default()) {
                if let Ok(Some(lease)) = r.latest() {
                    if let Ok(h) = wire::decode_header(lease.bytes()) {
                        *lock(&self.last_seq) = Some(h.meta.sequence);
                    }
                }
            }
        }
        let (mut slots, mut cap) = (slots, capacity);
        for _ in 0..2 {
            match WriterOptions::new(topic).slots(slots).capacity(cap).create() {
                Ok(w) => {
                    *lock(&self.writer) = Some(w);
                    return true;
                }
                Err(WriterOpenError::IncompatibleTakeover {
                    found_slots,
                    found_capacity,
                    ..
                }) if found_capacity as usize >= cap => {
                    // Local readers hold the old layout; it is large enough, keep it.
                    slots = found_slots;
                    cap = found_capacity as usize;
                }
                Err(e) => {
                    self.live.last_error.set(format!("create local writer {topic}: {e}"));
                    // Retried four times a second: the first failure and then every power of two.
                    let n = self.live.writer_failed.fetch_add(1, Relaxed) + 1;
                    if n.is_power_of_two() {
                        tracing::warn!(topic, error = %e, failures = n, "bridge in cannot create the local writer");
                    }
                    return false;
                }
            }
        }
        false
    }

    fn refresh_local(&self) {
        if let Some(w) = lock(&self.writer).as_ref() {
            self.live.local_steals.set(w.steals());
        }
        if let Ok(info) = syncscan_shm::admin::inspect(&self.local_topic) {
            let fifo = info
                .readers
                .iter()
                .filter(|r| r.pattern == Some(syncscan_shm::Pattern::Fifo))
                .map(|r| r.dropped)
                .sum();
            self.live.local_fifo_dropped.set(fifo);
        }
    }
}

fn work(session: &zenoh::Session, shared: &[Arc<InShared>], keys: &KeySpace, sizing: Sizing, stop: &AtomicBool) {
    let mut asked: Vec<Option<Instant>> = vec![None; shared.len()];
    let mut refreshed = Instant::now();
    while !stop.load(Relaxed) {
        for (s, asked) in shared.iter().zip(asked.iter_mut()) {
            let missing = lock(&s.writer).is_none();
            if !(missing || s.need_info.get()) || asked.is_some_and(|t| t.elapsed() < INFO_RETRY) {
                continue;
            }
            *asked = Some(Instant::now());
            s.need_info.set(false);
            if !s.fetch_info(session, keys, sizing) {
                s.need_info.set(true);
            }
        }
        if refreshed.elapsed() >= Duration::from_millis(500) {
            refreshed = Instant::now();
            for s in shared {
                s.refresh_local();
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
