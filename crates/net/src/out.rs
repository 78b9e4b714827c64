//! `bridge out`: reads local Multi-Buffers and puts their entries on Zenoh.
//!
//! One thread per topic attaches to the local buffer with the reader pattern that matches the
//! topic's [`Qos`]: a [`FifoReader`] for `fifo` topics (every entry, in order; when the link
//! pushes back it spills to private memory up to its bound, and counts what it loses beyond),
//! a [`LatestReader`] for `latest` topics (only the newest entry each time the link is free).
//! Each entry is checked to be one wire message. A large entry (over [`BATCH_ENTRY_MAX`]) is
//! handed to Zenoh *without a copy*: the sample's bytes are the shared-memory lease itself (a
//! `bytes::Bytes` owning the lease), which Zenoh releases once it has serialized the sample into
//! its transmission batches. Small entries of a fifo topic are *batched*: the entries already
//! waiting in the buffer when one is taken (never more; the thread does not wait for more, so
//! batching adds no latency) are copied back to back into one sample of at most
//! [`BATCH_BYTES`]. Wire messages are self-delimiting and 8-byte padded, so a sample is one or
//! more whole messages; `bridge in` splits it. Under a stream of small entries this divides
//! Zenoh's per-sample cost (routing, serialization, the receiver's dispatch) by the batch size.
//!
//! While its input is busy (an entry came within [`BridgeOutOptions::spin`], 50 us by default,
//! of the end of the burst before), a thread keeps polling the input for that long after
//! forwarding before it sleeps on the futex: the next entry is taken without a wake-up (and the
//! producer's publish makes no `FUTEX_WAKE` call). A paced stream (entries further apart) finds
//! the thread asleep and never spins: on a machine with few cores, a spinning thread right
//! after a put would take the CPU that the entry's own path (Zenoh's threads, the remote
//! bridge) needs next.
//!
//! For late joiners each topic has a queryable on `<prefix>/<topic>/@info` answering with the
//! stream description ([`StreamDesc`] as the attachment) and the last `SensorInfo` message seen
//! in the stream (or given with [`BridgeOutOptions::sensor_info`]) as the payload; a liveliness
//! token `<prefix>/<topic>/@out` tells `bridge in` when this side (re)appears.

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, MsgType};
use syncscan_core::{SensorInfo, Stamp};
use syncscan_shm::{
    Entry, FifoOptions, FifoReader, LatestReader, Lease, ReaderOpenError, ReaderOptions, RecvError, SegmentOpenError,
    WaitMode, WriterStatus,
};
use zenoh::qos::{CongestionControl, Priority, Reliability};
use zenoh::Wait;

use crate::error::NetError;
use crate::keys::{KeySpace, Qos, TopicSpec};
use crate::stats::{Counter, Flag, LastError, OutCounters};
use crate::NetConfig;

/// How long the local writer may be dead or closed before `bridge out` lets go of the buffer
/// (so that a restarted producer may recreate it with another layout).
const WRITER_GRACE: Duration = Duration::from_secs(1);
/// How long a reader call waits before the thread checks for shutdown.
const POLL: Duration = Duration::from_millis(100);
/// Entries of a fifo topic up to this size are batched with the entries waiting behind them;
/// larger ones are sent alone, zero-copy.
pub(crate) const BATCH_ENTRY_MAX: usize = 4096;
/// Most bytes of one batched sample: well inside one Zenoh transport batch (64 KiB), so a
/// batch is never fragmented.
pub(crate) const BATCH_BYTES: usize = 32 * 1024;
/// Most entries forwarded in one burst before the thread looks at its stop flag again.
const BURST_MAX: usize = 4096;
/// How long a topic thread polls its input after forwarding a burst before it sleeps on the
/// futex (the default of [`BridgeOutOptions::spin`]).
pub const DEFAULT_SPIN: Duration = Duration::from_micros(50);
/// Spin-loop hints between two polls of the input while spinning.
const SPIN_HINTS: u32 = 64;

/// The description of a stream that `bridge out` serves to late joiners (JSON, as the
/// attachment of the `@info` reply).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StreamDesc {
    /// The topic.
    pub topic: String,
    /// How it is sent.
    pub qos: Qos,
    /// Slot count of the source buffer.
    pub slots: u32,
    /// Slot capacity of the source buffer, bytes.
    pub capacity: u64,
}

/// Configuration of a [`BridgeOut`]; validated by [`BridgeOutOptions::start`].
#[derive(Debug, Clone)]
pub struct BridgeOutOptions {
    net: NetConfig,
    topics: Vec<TopicSpec>,
    keys: KeySpace,
    wait: WaitMode,
    spin: Duration,
    spill_limit: usize,
    infos: Vec<(String, SensorInfo)>,
}

impl BridgeOutOptions {
    /// Publishes `topics` with the network settings `net`, under the default key space.
    pub fn new(net: NetConfig, topics: Vec<TopicSpec>) -> BridgeOutOptions {
        BridgeOutOptions {
            net,
            topics,
            keys: KeySpace::default(),
            wait: WaitMode::Futex,
            spin: DEFAULT_SPIN,
            spill_limit: FifoOptions::default().spill_limit,
            infos: Vec::new(),
        }
    }

    /// Uses another key space.
    pub fn keys(mut self, keys: KeySpace) -> BridgeOutOptions {
        self.keys = keys;
        self
    }

    /// How the local readers wait for entries ([`WaitMode::Spin`] lowers latency and burns a
    /// core per topic).
    pub fn wait_mode(mut self, wait: WaitMode) -> BridgeOutOptions {
        self.wait = wait;
        self
    }

    /// How long a topic thread keeps polling its busy input after it forwarded something, before
    /// it sleeps on the futex (default [`DEFAULT_SPIN`]; zero: sleep at once). The input counts
    /// as busy when its last entry came within this time of the end of the burst before; then
    /// the thread takes the next one without a wake-up, and the producer's publish makes no
    /// `FUTEX_WAKE` system call. A paced or idle input is not polled (it costs at most this
    /// much CPU time after the last entry of a busy spell). With [`WaitMode::Spin`] it does
    /// not matter.
    pub fn spin(mut self, spin: Duration) -> BridgeOutOptions {
        self.spin = spin;
        self
    }

    /// The spill bound of the local fifo readers, bytes: how far the link may fall behind the
    /// producer before entries are lost (and counted).
    pub fn spill_limit(mut self, bytes: usize) -> BridgeOutOptions {
        self.spill_limit = bytes;
        self
    }

    /// Serves `info` as the topic's `SensorInfo` until one is seen in the stream (for a
    /// `bridge out` started after the producer wrote its `SensorInfo`).
    pub fn sensor_info(mut self, topic: &str, info: SensorInfo) -> BridgeOutOptions {
        self.infos.push((topic.to_owned(), info));
        self
    }

    /// Opens the Zenoh session, declares publishers, queryables and liveliness tokens, and
    /// starts one thread per topic. Topics whose buffer does not exist yet are attached when
    /// their writer creates it.
    pub fn start(self) -> Result<BridgeOut, NetError> {
        if self.topics.is_empty() {
            return Err(crate::ConfigError::NoTopics.into());
        }
        let mut infos = Vec::new();
        for (topic, info) in &self.infos {
            let meta = wire::Meta {
                sensor_id: info.id,
                sequence: 0,
                stamp: Stamp::from_nanos(0),
                sync: info.sync,
            };
            let msg = wire::Message::SensorInfo(std::borrow::Cow::Borrowed(info));
            let buf = wire::encode_to_buf(&msg, &meta).map_err(|e| crate::ConfigError::BadTopic {
                spec: topic.clone(),
                reason: format!("sensor info cannot be encoded: {e}"),
            })?;
            infos.push((topic.clone(), buf.as_slice().to_vec()));
        }
        let config = self.net.to_zenoh()?;
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| NetError::zenoh("open session", e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let mut topics = Vec::new();
        for spec in &self.topics {
            let shared = Arc::new(OutShared {
                spec: spec.clone(),
                counters: OutLive::default(),
                layout: Mutex::new(None),
                sensor_info: Mutex::new(infos.iter().find(|(t, _)| *t == spec.name).map(|(_, b)| b.clone())),
            });
            let key = self.keys.data(&spec.name);
            // Declared once: samples carry the key's numeric id, not its string, and receivers
            // route them through a resource with cached routes.
            let ke = session
                .declare_keyexpr(key.clone())
                .wait()
                .map_err(|e| NetError::zenoh(format!("declare key expression {key}"), e))?;
            let builder = session.declare_publisher(ke);
            let publisher = match spec.qos {
                Qos::Fifo => builder
                    .congestion_control(CongestionControl::Block)
                    .reliability(Reliability::Reliable)
                    .priority(Priority::Data)
                    .express(false),
                Qos::Latest => builder
                    .congestion_control(CongestionControl::Drop)
                    .reliability(Reliability::BestEffort)
                    .priority(Priority::DataHigh)
                    .express(true),
            }
            .wait()
            .map_err(|e| NetError::zenoh(format!("declare publisher on {key}"), e))?;
            let info_key = self.keys.info(&spec.name);
            let qshared = Arc::clone(&shared);
            let queryable = session
                .declare_queryable(info_key.clone())
                .callback(move |query| qshared.answer(&query))
                .wait()
                .map_err(|e| NetError::zenoh(format!("declare queryable on {info_key}"), e))?;
            let token_key = self.keys.token(&spec.name);
            let token = session
                .liveliness()
                .declare_token(token_key.clone())
                .wait()
                .map_err(|e| NetError::zenoh(format!("declare liveliness token {token_key}"), e))?;
            let name = format!("syncscan-out-{}", spec.name);
            let (tshared, tstop) = (Arc::clone(&shared), Arc::clone(&stop));
            let fifo = FifoOptions {
                wait: self.wait,
                spill_limit: self.spill_limit,
                spill: true,
                ..FifoOptions::default()
            };
            let spin = self.spin;
            let thread = std::thread::Builder::new()
                .name(name.clone())
                .spawn(move || forward(&tshared, &publisher, fifo, spin, &tstop))
                .map_err(|source| NetError::Spawn { name, source })?;
            topics.push(OutTopic {
                shared,
                thread: Some(thread),
                _queryable: queryable,
                _token: token,
            });
        }
        Ok(BridgeOut { session, topics, stop })
    }
}

/// A running `bridge out`: publishes the entries of local Multi-Buffers on Zenoh until dropped
/// or [shut down](BridgeOut::shutdown).
pub struct BridgeOut {
    session: zenoh::Session,
    topics: Vec<OutTopic>,
    stop: Arc<AtomicBool>,
}

impl std::fmt::Debug for BridgeOut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BridgeOut")
            .field("zid", &self.session.zid())
            .field(
                "topics",
                &self.topics.iter().map(|t| &t.shared.spec.name).collect::<Vec<_>>(),
            )
            .finish()
    }
}

struct OutTopic {
    shared: Arc<OutShared>,
    thread: Option<JoinHandle<()>>,
    _queryable: zenoh::query::Queryable<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl BridgeOut {
    /// The counters of every topic, in the order given.
    pub fn stats(&self) -> Vec<OutCounters> {
        self.topics.iter().map(|t| t.shared.snapshot()).collect()
    }

    /// This node's Zenoh id.
    pub fn zid(&self) -> String {
        self.session.zid().to_string()
    }

    /// Stops the threads, undeclares everything and closes the session.
    pub fn shutdown(mut self) {
        self.stop_threads();
    }

    fn stop_threads(&mut self) {
        self.stop.store(true, Relaxed);
        for t in &mut self.topics {
            if let Some(h) = t.thread.take() {
                let _ = h.join();
            }
        }
        let _ = self.session.close().wait();
    }
}

impl Drop for BridgeOut {
    fn drop(&mut self) {
        self.stop_threads();
    }
}

#[derive(Debug, Default)]
struct OutLive {
    attached: Flag,
    sent: Counter,
    sent_bytes: Counter,
    samples: Counter,
    invalid: Counter,
    local_dropped: Counter,
    send_errors: Counter,
    info_served: Counter,
    last_error: LastError,
}

struct OutShared {
    spec: TopicSpec,
    counters: OutLive,
    /// Slot count and capacity of the local buffer, once attached.
    layout: Mutex<Option<(u32, u64)>>,
    /// The encoded `SensorInfo` message served to late joiners.
    sensor_info: Mutex<Option<Vec<u8>>>,
}

impl OutShared {
    fn snapshot(&self) -> OutCounters {
        let c = &self.counters;
        OutCounters {
            topic: self.spec.name.clone(),
            qos: self.spec.qos,
            attached: c.attached.get(),
            sent: c.sent.get(),
            sent_bytes: c.sent_bytes.get(),
            samples: c.samples.get(),
            invalid: c.invalid.get(),
            local_dropped: c.local_dropped.get(),
            send_errors: c.send_errors.get(),
            info_served: c.info_served.get(),
            has_sensor_info: lock(&self.sensor_info).is_some(),
            last_error: c.last_error.get(),
        }
    }

    /// Answers an `@info` query, once the local buffer's layout is known.
    fn answer(&self, query: &zenoh::query::Query) {
        let Some((slots, capacity)) = *lock(&self.layout) else {
            // Not attached yet: no answer; `bridge in` asks again.
            return;
        };
        let desc = StreamDesc {
            topic: self.spec.name.clone(),
            qos: self.spec.qos,
            slots,
            capacity,
        };
        let attachment = match serde_json::to_vec(&desc) {
            Ok(a) => a,
            Err(e) => {
                self.counters.last_error.set(format!("stream description: {e}"));
                return;
            }
        };
        let payload = lock(&self.sensor_info).clone().unwrap_or_default();
        match query
            .reply(query.key_expr().clone(), payload)
            .attachment(attachment)
            .wait()
        {
            Ok(()) => self.counters.info_served.inc(),
            Err(e) => self.counters.last_error.set(format!("reply to info query: {e}")),
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// An entry held in shared memory (or spilled) while Zenoh serializes it.
enum Held {
    Entry(Entry),
    Lease(Lease),
}

impl AsRef<[u8]> for Held {
    fn as_ref(&self) -> &[u8] {
        match self {
            Held::Entry(e) => e.bytes(),
            Held::Lease(l) => l.bytes(),
        }
    }
}

enum Source {
    Fifo(FifoReader),
    Latest(LatestReader),
}

impl Source {
    fn open(topic: &str, qos: Qos, fifo: FifoOptions) -> Result<Source, ReaderOpenError> {
        Ok(match qos {
            // Named `<component>/<stream>` when the process has a component name (`syncscan
            // bridge out --component`, as under `syncscan run`): a restarted bridge continues
            // after the last entry it forwarded, like the recorder.
            Qos::Fifo => Source::Fifo(FifoReader::open_as_component(topic, fifo)?),
            Qos::Latest => Source::Latest(LatestReader::open(
                topic,
                ReaderOptions {
                    wait: fifo.wait,
                    trust: fifo.trust,
                },
            )?),
        })
    }

    fn next(&mut self, timeout: Duration) -> Result<Option<Held>, RecvError> {
        Ok(match self {
            Source::Fifo(r) => r.next_timeout(timeout)?.map(Held::Entry),
            Source::Latest(r) => r.wait_newer(timeout)?.map(Held::Lease),
        })
    }

    /// The next entry if there is one now (fifo: the next in order; latest: the newest, if
    /// newer than the last taken), without sleeping.
    fn poll(&mut self) -> Result<Option<Held>, RecvError> {
        Ok(match self {
            Source::Fifo(r) => r.try_next()?.map(Held::Entry),
            Source::Latest(r) => r.wait_newer(Duration::ZERO)?.map(Held::Lease),
        })
    }

    /// Like [`Source::next`], but first polls for up to `spin` (busy, with spin-loop hints):
    /// an entry that comes within `spin` is taken without sleeping and without a wake-up.
    fn next_spinning(&mut self, spin: Duration, timeout: Duration) -> Result<Option<Held>, RecvError> {
        if !spin.is_zero() {
            let until = Instant::now() + spin;
            loop {
                if let Some(held) = self.poll()? {
                    return Ok(Some(held));
                }
                if Instant::now() >= until {
                    break;
                }
                for _ in 0..SPIN_HINTS {
                    std::hint::spin_loop();
                }
            }
        }
        self.next(timeout)
    }

    /// The next entry of a fifo topic if one is already waiting; `None` for latest topics.
    fn try_next(&mut self) -> Option<Held> {
        match self {
            // An error is reported by the next blocking call of the thread's loop.
            Source::Fifo(r) => r.try_next().ok().flatten().map(Held::Entry),
            Source::Latest(_) => None,
        }
    }

    fn dropped(&self) -> u64 {
        match self {
            Source::Fifo(r) => r.dropped(),
            Source::Latest(_) => 0,
        }
    }

    fn writer_status(&self) -> WriterStatus {
        match self {
            Source::Fifo(r) => r.writer_status(),
            Source::Latest(r) => r.writer_status(),
        }
    }
}

/// The thread of one topic: attach, forward, and re-attach after the producer went away.
fn forward(
    shared: &OutShared,
    publisher: &zenoh::pubsub::Publisher<'static>,
    fifo: FifoOptions,
    spin: Duration,
    stop: &AtomicBool,
) {
    let topic = shared.spec.name.as_str();
    let c = &shared.counters;
    // Losses of readers this thread dropped, so that `local_dropped` never goes backwards.
    let mut dropped_before = 0;
    while !stop.load(Relaxed) {
        let mut source = match Source::open(topic, shared.spec.qos, fifo) {
            Ok(s) => s,
            Err(ReaderOpenError::Open(
                SegmentOpenError::DoesNotExist { .. } | SegmentOpenError::NotInitialized { .. },
            )) => {
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            Err(e) => {
                c.last_error.set(format!("open local buffer {topic}: {e}"));
                tracing::warn!(topic, error = %e, "bridge out cannot open the local buffer");
                std::thread::sleep(Duration::from_millis(500));
                continue;
            }
        };
        if let Ok(info) = syncscan_shm::admin::inspect(topic) {
            *lock(&shared.layout) = Some((info.slots, info.capacity));
        }
        c.attached.set(true);
        let mut writer_gone: Option<Instant> = None;
        // When the last burst was forwarded, and whether to spin before sleeping: only while
        // the input is busy, i.e. its last entry came within `spin` of the burst before. An
        // entry after a longer pause (a paced stream) finds the thread asleep and leaves the
        // CPU free at once for the rest of its path (Zenoh's threads, the remote side).
        let mut last_burst: Option<Instant> = None;
        let mut busy = false;
        while !stop.load(Relaxed) {
            let next = source.next_spinning(if busy { spin } else { Duration::ZERO }, POLL);
            match next {
                Ok(Some(held)) => {
                    writer_gone = None;
                    busy = last_burst.is_some_and(|t| t.elapsed() <= spin);
                    forward_burst(shared, publisher, &mut source, held);
                    last_burst = Some(Instant::now());
                }
                Ok(None) => busy = false,
                Err(RecvError::WriterDead { .. } | RecvError::WriterClosed { .. }) => {
                    let since = *writer_gone.get_or_insert_with(Instant::now);
                    if since.elapsed() >= WRITER_GRACE {
                        break;
                    }
                    if matches!(source.writer_status(), WriterStatus::Alive { .. }) {
                        writer_gone = None;
                    } else {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
                Err(e) => {
                    c.last_error.set(format!("read local buffer {topic}: {e}"));
                    tracing::warn!(topic, error = %e, "bridge out re-attaches to the local buffer");
                    break;
                }
            }
            c.local_dropped.set(dropped_before + source.dropped());
        }
        dropped_before += source.dropped();
        c.local_dropped.set(dropped_before);
        c.attached.set(false);
    }
}

/// Checks that `bytes` is exactly one wire message (header, checksum, length) and returns its
/// header. The payload itself is validated by the receiving side, which must copy it anyway.
pub(crate) fn check_local(bytes: &[u8]) -> Result<wire::Header, crate::Reject> {
    let header = wire::decode_header(bytes)?;
    if header.message_len() != bytes.len() {
        return Err(crate::Reject::Length {
            sample: bytes.len(),
            message: header.message_len(),
        });
    }
    Ok(header)
}

/// Forwards `first` and the entries already waiting behind it (fifo topics): small entries
/// batched into samples of at most [`BATCH_BYTES`], large ones alone and zero-copy.
fn forward_burst(shared: &OutShared, publisher: &zenoh::pubsub::Publisher<'static>, source: &mut Source, first: Held) {
    let mut batch = Batch::default();
    let mut next = Some(first);
    let mut n = 0;
    while let Some(held) = next.take() {
        let len = held.as_ref().len();
        if len > BATCH_ENTRY_MAX || matches!(source, Source::Latest(_)) {
            batch.flush(shared, publisher);
            send(shared, publisher, held);
        } else {
            if batch.bytes.len() + len > BATCH_BYTES {
                batch.flush(shared, publisher);
            }
            batch.push(shared, held.as_ref());
        }
        n += 1;
        if n < BURST_MAX {
            next = source.try_next();
        }
    }
    batch.flush(shared, publisher);
}

/// Small entries copied back to back into one sample.
#[derive(Default)]
struct Batch {
    bytes: Vec<u8>,
    entries: u64,
}

impl Batch {
    fn push(&mut self, shared: &OutShared, entry: &[u8]) {
        if admit(shared, entry) {
            self.bytes.extend_from_slice(entry);
            self.entries += 1;
        }
    }

    /// Puts the batch (one sample; the buffer is moved into Zenoh, not copied).
    fn flush(&mut self, shared: &OutShared, publisher: &zenoh::pubsub::Publisher<'static>) {
        if self.entries == 0 {
            return;
        }
        let bytes = std::mem::take(&mut self.bytes);
        let entries = std::mem::take(&mut self.entries);
        put(shared, publisher, zenoh::bytes::ZBytes::from(bytes), entries);
    }
}

/// Checks a local entry before it is sent (counted as invalid if it is not one wire message)
/// and keeps the stream's `SensorInfo` for late joiners.
fn admit(shared: &OutShared, bytes: &[u8]) -> bool {
    let c = &shared.counters;
    let header = match check_local(bytes) {
        Ok(h) => h,
        Err(e) => {
            c.invalid.inc();
            c.last_error.set(format!("local entry is not sent: {e}"));
            return false;
        }
    };
    if header.msg_type == MsgType::SensorInfo {
        *lock(&shared.sensor_info) = Some(bytes.to_vec());
    }
    true
}

/// Sends one entry alone, zero-copy: the sample owns the lease.
fn send(shared: &OutShared, publisher: &zenoh::pubsub::Publisher<'static>, held: Held) {
    if !admit(shared, held.as_ref()) {
        return;
    }
    put(
        shared,
        publisher,
        zenoh::bytes::ZBytes::from(bytes::Bytes::from_owner(held)),
        1,
    );
}

fn put(shared: &OutShared, publisher: &zenoh::pubsub::Publisher<'static>, payload: zenoh::bytes::ZBytes, entries: u64) {
    let c = &shared.counters;
    let len = payload.len() as u64;
    match publisher.put(payload).wait() {
        Ok(()) => {
            c.sent.add(entries);
            c.sent_bytes.add(len);
            c.samples.inc();
        }
        Err(e) => {
            c.send_errors.add(entries);
            c.last_error.set(format!("put: {e}"));
        }
    }
}
