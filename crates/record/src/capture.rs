//! [`Capture`]: reader threads that feed the entries of Multi-Buffer topics to a [`Logger`].
//!
//! Each data topic gets a `fifo` reader on its own thread (every entry, in order; a recorder
//! that falls behind spills to private memory, and losses beyond that are counted by the reader
//! and reported in [`CaptureStats::dropped`]). A topic `T` whose bridge also publishes `T.info`
//! gets that stream's [`SensorInfo`](syncscan_core::SensorInfo) read once, before its first
//! entry, so that range images become point clouds from the start. Topics named `*.info` that
//! are listed explicitly are followed with a `latest` reader.
//!
//! The log time of an entry is its arrival at the capture thread (wall clock, Unix epoch):
//! that is the timing a replay reproduces. Acquisition stamps stay inside the wire bytes.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use syncscan_shm::{admin, CommitPoint, FifoCommit, FifoOptions, FifoReader, LatestReader, ReaderOptions, RecvError};

use crate::convert::{BufferShape, Logger};
use crate::split::TopicCommit;
use crate::RecordError;

/// Options of a [`Capture`].
#[derive(Clone, Debug)]
pub struct CaptureOptions {
    /// How long to wait for each topic's Multi-Buffer to appear (default 5 s).
    pub wait_for_segment: Duration,
    /// How long a reader thread sleeps in one wait before checking the stop flag (default 50 ms).
    pub poll: Duration,
    /// Whether the fifo readers' recorded positions (where named readers continue after a
    /// restart) advance only through [`Capture::positions`] and [`CommitPoints::commit`]
    /// instead of on delivery (default false; a [`crate::Recorder`] sets it and commits after
    /// each write of its file).
    pub commit_on_flush: bool,
    /// Where the named fifo readers of a recorder restarted into the next part of a split
    /// recording resume: the predecessor's last commit ([`crate::split::last_commit_before`]).
    /// A reader whose record in the Multi-Buffer is older (its predecessor was killed after
    /// making the entries durable and before committing them there) is brought up to it before
    /// its first entry, so the entries already in the earlier part are not received again.
    pub resume: BTreeMap<String, TopicCommit>,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        CaptureOptions {
            wait_for_segment: Duration::from_secs(5),
            poll: Duration::from_millis(50),
            commit_on_flush: false,
            resume: BTreeMap::new(),
        }
    }
}

/// Per-topic totals of a finished capture.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CaptureStats {
    /// The topic.
    pub topic: String,
    /// Entries captured.
    pub entries: u64,
    /// Entries the fifo reader lost (it fell behind by more than its spill bound, or they were
    /// overwritten while a named reader was not running). For a named reader, the count of its
    /// name across restarts (the earlier processes' losses included).
    pub dropped: u64,
}

/// The positions of a capture's fifo readers at one moment ([`Capture::positions`]): every
/// entry up to them has been handed to the logger. [`CommitPoints::commit`] records them once
/// those entries are durable.
#[derive(Debug, Default)]
pub struct CommitPoints(Vec<(Arc<Committer>, CommitPoint)>);

impl CommitPoints {
    /// Records each reader's position and the losses up to it (see [`FifoCommit::commit`]).
    pub fn commit(self) {
        for (c, point) in self.0 {
            c.commit.commit(point);
        }
    }

    /// Per topic, the position and the reader name's loss count up to it (across its
    /// restarts): a line of the part's commit log ([`crate::split::CommitRecord`]).
    pub fn topics(&self) -> BTreeMap<String, TopicCommit> {
        self.0
            .iter()
            .map(|(c, p)| {
                (
                    c.topic.clone(),
                    TopicCommit {
                        position: p.position,
                        dropped: c.base_dropped + p.lost,
                    },
                )
            })
            .collect()
    }
}

/// A fifo reader thread's commit handle and its position (with the losses up to it) after the
/// last entry it logged.
#[derive(Debug)]
struct Committer {
    topic: String,
    commit: FifoCommit,
    /// The loss count of the reader's name when it opened (the earlier processes').
    base_dropped: u64,
    position: Arc<Mutex<CommitPoint>>,
}

/// Reader threads capturing topics into a [`Logger`] until [`Capture::stop`].
#[derive(Debug)]
pub struct Capture {
    stop: Arc<AtomicBool>,
    threads: Vec<(String, Arc<AtomicU64>, JoinHandle<u64>)>,
    committers: Vec<Arc<Committer>>,
    /// Held shared by a reader thread while it logs an entry and stores its position, and
    /// exclusively by [`Capture::flush_with`]: the positions taken there match what the flush
    /// writes, entry for entry.
    gate: Arc<RwLock<()>>,
}

/// Nanoseconds since the Unix epoch, now.
pub fn unix_nanos_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Capture {
    /// Attaches to every topic (waiting up to [`CaptureOptions::wait_for_segment`] for each)
    /// and starts capturing. Fails before starting any thread if a topic cannot be opened.
    pub fn start(logger: Arc<Logger>, topics: &[String], options: &CaptureOptions) -> Result<Capture, RecordError> {
        if topics.is_empty() {
            return Err(RecordError::NoTopics);
        }
        enum Port {
            Fifo(FifoReader),
            Latest(LatestReader, Option<u64>),
        }
        let mut ports = Vec::new();
        logger.hold_statics();
        for topic in topics {
            syncscan_shm::wait_for_segment(topic, options.wait_for_segment).map_err(|source| RecordError::Segment {
                topic: topic.clone(),
                source,
            })?;
            let info = admin::inspect(topic).map_err(|source| RecordError::Segment {
                topic: topic.clone(),
                source,
            })?;
            logger.declare(
                topic,
                BufferShape {
                    slots: info.slots,
                    capacity: info.capacity,
                },
            )?;
            let reader_err = |source| RecordError::Reader {
                topic: topic.clone(),
                source,
            };
            if syncscan_core::info_parent(topic).is_some() {
                // Log the current description now, before any data thread starts.
                let mut r = LatestReader::open(topic, ReaderOptions::default()).map_err(reader_err)?;
                let mut seen = None;
                if let Ok(Some(lease)) = r.latest() {
                    logger.log(topic, lease.bytes(), unix_nanos_now())?;
                    seen = Some(lease.seq());
                }
                ports.push((topic.clone(), Port::Latest(r, seen)));
                continue;
            }
            let info_topic = syncscan_core::info_topic(topic);
            if !topics.contains(&info_topic) {
                if let Ok(shape) = admin::inspect(&info_topic) {
                    logger.declare(
                        &info_topic,
                        BufferShape {
                            slots: shape.slots,
                            capacity: shape.capacity,
                        },
                    )?;
                    let mut r = LatestReader::open(&info_topic, ReaderOptions::default()).map_err(|source| {
                        RecordError::Reader {
                            topic: info_topic.clone(),
                            source,
                        }
                    })?;
                    if let Ok(Some(lease)) = r.latest() {
                        logger.log(&info_topic, lease.bytes(), unix_nanos_now())?;
                    }
                }
            }
            let mut reader = FifoReader::open_as_component(topic, FifoOptions::default()).map_err(reader_err)?;
            if let Some(to) = options.resume.get(topic) {
                if let Some(r) = catch_up(reader, topic, *to) {
                    reader = r;
                } else {
                    reader = FifoReader::open_as_component(topic, FifoOptions::default()).map_err(reader_err)?;
                }
            }
            ports.push((topic.clone(), Port::Fifo(reader)));
        }
        // Every channel advertised now (a live client sees them before the first entry), and
        // the static transforms written once, after every description.
        for topic in topics {
            logger.advertise(topic)?;
        }
        logger.release_statics()?;
        let stop = Arc::new(AtomicBool::new(false));
        let gate = Arc::new(RwLock::new(()));
        let mut threads = Vec::new();
        let mut committers = Vec::new();
        for (topic, port) in ports {
            let (stop2, logger2, poll) = (stop.clone(), logger.clone(), options.poll);
            let dropped = Arc::new(AtomicU64::new(0));
            let dropped2 = dropped.clone();
            let name = topic.clone();
            let spawn = std::thread::Builder::new().name(format!("record-{topic}"));
            let handle = match port {
                Port::Fifo(mut reader) => {
                    let base_dropped = reader.dropped_total();
                    let commit = options.commit_on_flush.then(|| reader.defer_commit());
                    let position = Arc::new(Mutex::new(reader.commit_point()));
                    if let Some(commit) = commit {
                        committers.push(Arc::new(Committer {
                            topic: topic.clone(),
                            commit,
                            base_dropped,
                            position: position.clone(),
                        }));
                    }
                    let gate = gate.clone();
                    spawn.spawn(move || fifo_loop(&name, reader, &logger2, &stop2, poll, &dropped2, &position, &gate))
                }
                Port::Latest(reader, seen) => {
                    spawn.spawn(move || latest_loop(&name, reader, seen, &logger2, &stop2, poll))
                }
            };
            match handle {
                Ok(h) => threads.push((topic, dropped, h)),
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    return Err(RecordError::Spawn(e));
                }
            }
        }
        Ok(Capture {
            stop,
            threads,
            committers,
            gate,
        })
    }

    /// The topics being captured.
    pub fn topics(&self) -> Vec<String> {
        self.threads.iter().map(|t| t.0.clone()).collect()
    }

    /// Runs `flush` (which makes every entry logged so far durable) while no reader thread
    /// logs, and returns the fifo readers' positions as of that moment: commit them once
    /// `flush` succeeded. The positions are empty without [`CaptureOptions::commit_on_flush`].
    pub fn flush_with<T>(&self, flush: impl FnOnce() -> T) -> (T, CommitPoints) {
        let _exclusive = self.gate.write().unwrap_or_else(|p| p.into_inner());
        let points = self.positions();
        (flush(), points)
    }

    /// The fifo readers' positions now (with [`CaptureOptions::commit_on_flush`]; empty
    /// otherwise): every entry up to them has been handed to the logger, and possibly some
    /// after them (use [`Capture::flush_with`] for positions that match a flush exactly).
    pub fn positions(&self) -> CommitPoints {
        CommitPoints(
            self.committers
                .iter()
                .map(|c| (Arc::clone(c), *lock(&c.position)))
                .collect(),
        )
    }

    /// Stops the threads after they have logged what is already in their buffers (a fifo
    /// reader drains the entries published before the stop), and returns per-topic totals.
    /// With [`CaptureOptions::commit_on_flush`], the final positions are committed: use
    /// [`Capture::stop_uncommitted`] to commit them once the entries are durable.
    pub fn stop(self) -> Vec<CaptureStats> {
        let (stats, points) = self.stop_uncommitted();
        points.commit();
        stats
    }

    /// [`Capture::stop`], returning the final positions of the readers uncommitted.
    pub fn stop_uncommitted(self) -> (Vec<CaptureStats>, CommitPoints) {
        // Relaxed: the flag carries no data; each thread's results come back through join.
        self.stop.store(true, Ordering::Relaxed);
        let stats = self
            .threads
            .into_iter()
            .map(|(topic, dropped, h)| {
                let entries = h.join().unwrap_or(0);
                CaptureStats {
                    topic,
                    entries,
                    dropped: dropped.load(Ordering::Relaxed),
                }
            })
            .collect();
        let points = CommitPoints(
            self.committers
                .into_iter()
                .map(|c| {
                    let point = *lock(&c.position);
                    (c, point)
                })
                .collect(),
        );
        (stats, points)
    }
}

/// Brings the reader record of a named fifo reader (just opened) up to `to`, the last commit of
/// its predecessor in the part's commit log, if the record is older. Returns the reader if it
/// can be kept (the record was up to date), or None once the record was advanced: the reader
/// must then be opened again, to resume after `to` with the loss count there.
///
/// The advance is only made for a reader that resumed a record (the same name in the same
/// Multi-Buffer) behind `to`: a first open, or a record already past `to`, keeps the reader.
fn catch_up(mut reader: FifoReader, topic: &str, to: TopicCommit) -> Option<FifoReader> {
    match reader.resumed_after() {
        Some(last) if last < to.position => {}
        _ => return Some(reader),
    }
    let base = reader.dropped_total();
    let commit = reader.defer_commit();
    commit.commit(CommitPoint {
        position: to.position,
        lost: to.dropped.saturating_sub(base),
    });
    tracing::info!(
        topic,
        from = reader.resumed_after().unwrap_or(0),
        to = to.position,
        "the predecessor made entries durable without committing them: resuming after its last commit"
    );
    drop(reader);
    None
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

#[allow(clippy::too_many_arguments)] // one thread's shared state, each piece owned by a different part of the recorder
fn fifo_loop(
    topic: &str,
    mut reader: FifoReader,
    logger: &Logger,
    stop: &AtomicBool,
    poll: Duration,
    dropped: &AtomicU64,
    position: &Mutex<CommitPoint>,
    gate: &RwLock<()>,
) -> u64 {
    let mut n = 0u64;
    loop {
        // After the stop flag is seen, drain without waiting, then leave.
        let stopping = stop.load(Ordering::Relaxed);
        let got = if stopping {
            reader.try_next()
        } else {
            reader.next_timeout(poll)
        };
        match got {
            Ok(Some(entry)) => {
                let _shared = gate.read().unwrap_or_else(|p| p.into_inner());
                if let Err(e) = logger.log(topic, entry.bytes(), unix_nanos_now()) {
                    tracing::error!(topic, error = %e, "cannot log entry; stopping this topic");
                    break;
                }
                n += 1;
                *lock(position) = reader.commit_point();
            }
            Ok(None) if stopping => break,
            Ok(None) => {}
            Err(RecvError::WriterClosed { .. } | RecvError::WriterDead { .. }) => {
                if stopping {
                    break;
                }
                // The reader stays attached and picks up a restarted writer.
                std::thread::sleep(poll);
            }
            Err(e) => {
                tracing::error!(topic, error = %e, "reader failed; stopping this topic");
                break;
            }
        }
        // Every entry up to the position has been logged (or counted lost).
        *lock(position) = reader.commit_point();
        dropped.store(reader.dropped_total(), Ordering::Relaxed);
    }
    dropped.store(reader.dropped_total(), Ordering::Relaxed);
    n
}

fn latest_loop(
    topic: &str,
    mut reader: LatestReader,
    seen: Option<u64>,
    logger: &Logger,
    stop: &AtomicBool,
    poll: Duration,
) -> u64 {
    let mut n = u64::from(seen.is_some());
    let mut last_seq = seen;
    let mut log = |lease: &syncscan_shm::Lease, n: &mut u64| {
        if last_seq != Some(lease.seq()) {
            last_seq = Some(lease.seq());
            if logger.log(topic, lease.bytes(), unix_nanos_now()).is_ok() {
                *n += 1;
            }
        }
    };
    if let Ok(Some(lease)) = reader.latest() {
        log(&lease, &mut n);
    }
    while !stop.load(Ordering::Relaxed) {
        match reader.wait_newer(poll) {
            Ok(Some(lease)) => log(&lease, &mut n),
            Ok(None) => {}
            Err(_) => std::thread::sleep(poll),
        }
    }
    n
}
