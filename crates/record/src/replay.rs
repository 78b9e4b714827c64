//! [`Replayer`]: publishes a recording's `syncscan/<topic>` channels back into Multi-Buffers,
//! entry for entry, with the recorded inter-arrival timing scaled by a rate.
//!
//! A split recording (`FILE`, `FILE_1`, ... of [`crate::split`]) is replayed whole, part after
//! part. [`Replayer::open`] reads and checks the whole file first (every record of it), so a corrupt
//! or truncated file is refused with [`ReplayError::Mcap`] before anything is published, and
//! then creates one writer per topic, shaped as the recorded buffer was (slots, and a capacity
//! of at least the largest recorded entry). Readers can attach between `open` and
//! [`Replayer::run`]. The file is read into memory whole (recordings of a demo are small; a
//! streaming reader over the chunk index would lift that limit).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use syncscan_core::{wire, Stamp};
use syncscan_shm::{Writer, WriterOptions};

use crate::convert::{WIRE_CHANNEL_PREFIX, WIRE_ENCODING};
use crate::ReplayError;

/// Options of a replay.
#[derive(Clone, Debug)]
pub struct ReplayOptions {
    /// Speed factor: 2.0 plays twice as fast, 0.5 half as fast, `f64::INFINITY` without pauses.
    pub rate: f64,
    /// Replay only these topics (all when empty).
    pub only: Vec<String>,
    /// Publish topic `T` as `prefix + T` (e.g. `"replay."`) to run beside the live buffers.
    pub topic_prefix: String,
    /// Slots of a replayed buffer whose recording did not say (default 8).
    pub default_slots: u32,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            rate: 1.0,
            only: Vec::new(),
            topic_prefix: String::new(),
            default_slots: 8,
        }
    }
}

/// What one replayed topic carried.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ReplayedTopic {
    /// The Multi-Buffer topic written.
    pub topic: String,
    /// Entries in the recording (for [`Replayer::topics`]) or published (after a run).
    pub entries: u64,
    /// Wire bytes.
    pub bytes: u64,
}

/// The outcome of [`Replayer::run`].
#[derive(Clone, Debug, PartialEq)]
pub struct ReplaySummary {
    /// Per topic, sorted.
    pub topics: Vec<ReplayedTopic>,
    /// Time between the first and the last recorded entry.
    pub recorded_span: Duration,
    /// Wall-clock time the replay took.
    pub elapsed: Duration,
    /// Whether it was stopped before the end.
    pub stopped: bool,
}

struct Plan {
    target: String,
    slots: u32,
    capacity: usize,
    entries: u64,
    bytes: u64,
}

/// A recording opened for replay, with its Multi-Buffers created.
pub struct Replayer {
    path: PathBuf,
    /// The bytes of each part of the recording (see [`crate::split`]), in order.
    data: Vec<Vec<u8>>,
    plans: BTreeMap<String, Plan>,
    writers: BTreeMap<String, Writer>,
    first_ns: u64,
    last_ns: u64,
    /// Log time of the recording's first wire entry of any topic: the replay's time origin.
    origin_ns: u64,
    rate: f64,
}

impl std::fmt::Debug for Replayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replayer")
            .field("path", &self.path)
            .field("topics", &self.plans.keys())
            .finish()
    }
}

fn wire_topic(ch: &mcap::Channel<'_>) -> Option<String> {
    if ch.message_encoding != WIRE_ENCODING {
        return None;
    }
    ch.metadata
        .get("syncscan.topic")
        .cloned()
        .or_else(|| ch.topic.strip_prefix(WIRE_CHANNEL_PREFIX).map(str::to_owned))
}

impl Replayer {
    /// Reads and checks `path` and creates a Multi-Buffer for each recorded topic.
    pub fn open(path: impl AsRef<Path>, options: &ReplayOptions) -> Result<Replayer, ReplayError> {
        let path = path.as_ref().to_owned();
        if options.rate.is_nan() || options.rate <= 0.0 {
            return Err(ReplayError::BadRate(options.rate));
        }
        // A split recording (a restarted recorder continued into `<stem>_1.mcap`, ...) is
        // replayed whole, part after part.
        let mut files = crate::split::parts(&path);
        if files.is_empty() {
            files.push(path.clone());
        }
        let mut data = Vec::with_capacity(files.len());
        for f in &files {
            data.push(std::fs::read(f).map_err(|source| ReplayError::Io {
                path: f.clone(),
                source,
            })?);
        }
        let mut plans: BTreeMap<String, Plan> = BTreeMap::new();
        let (mut first_ns, mut last_ns, mut origin_ns) = (u64::MAX, 0u64, u64::MAX);
        for (part, path) in data.iter().zip(files) {
            Self::scan(
                part,
                path,
                options,
                &mut plans,
                &mut first_ns,
                &mut last_ns,
                &mut origin_ns,
            )?;
        }
        if plans.is_empty() {
            return Err(ReplayError::NothingToReplay {
                path,
                encoding: WIRE_ENCODING,
            });
        }
        let mut writers = BTreeMap::new();
        for (topic, plan) in &plans {
            let w = WriterOptions::new(&plan.target)
                .slots(plan.slots)
                .capacity(plan.capacity.max(64))
                .create()
                .map_err(|source| ReplayError::Writer {
                    topic: plan.target.clone(),
                    source,
                })?;
            writers.insert(topic.clone(), w);
        }
        Ok(Replayer {
            path,
            data,
            plans,
            writers,
            first_ns,
            last_ns,
            origin_ns,
            rate: options.rate,
        })
    }

    /// Checks one part and adds its wire messages to the plans.
    fn scan(
        data: &[u8],
        path: PathBuf,
        options: &ReplayOptions,
        plans: &mut BTreeMap<String, Plan>,
        first_ns: &mut u64,
        last_ns: &mut u64,
        origin_ns: &mut u64,
    ) -> Result<(), ReplayError> {
        let mcap_err = |source| ReplayError::Mcap {
            path: path.clone(),
            source,
        };
        // A corrupt chunk size would abort the process in the `mcap` crate's allocation.
        crate::check::check_chunk_sizes(data).map_err(|e| ReplayError::Corrupt {
            path: path.clone(),
            detail: e.detail,
        })?;
        // The `mcap` crate can panic on some truncated inputs: check the whole file once under
        // `catch_unwind` (with the panic message silenced) so a bad file is an error, not a
        // crash. `run` then reads the same, already checked, bytes.
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let checked = std::panic::catch_unwind(|| -> Result<(), mcap::McapError> {
            for m in mcap::MessageStream::new(data)? {
                m?;
            }
            Ok(())
        });
        std::panic::set_hook(hook);
        match checked {
            Ok(r) => r.map_err(mcap_err)?,
            Err(panic) => {
                let detail = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown".into());
                return Err(ReplayError::Corrupt { path, detail });
            }
        }
        for m in mcap::MessageStream::new(data).map_err(mcap_err)? {
            let m = m.map_err(mcap_err)?;
            let Some(topic) = wire_topic(&m.channel) else {
                continue;
            };
            *origin_ns = (*origin_ns).min(m.log_time);
            if !options.only.is_empty() && !options.only.contains(&topic) {
                continue;
            }
            let plan = plans.entry(topic.clone()).or_insert_with(|| {
                let md = &m.channel.metadata;
                Plan {
                    target: format!("{}{topic}", options.topic_prefix),
                    slots: md
                        .get("syncscan.slots")
                        .and_then(|s| s.parse().ok())
                        .unwrap_or(options.default_slots),
                    capacity: md.get("syncscan.capacity").and_then(|s| s.parse().ok()).unwrap_or(0),
                    entries: 0,
                    bytes: 0,
                }
            });
            plan.entries += 1;
            plan.bytes += m.data.len() as u64;
            plan.capacity = plan.capacity.max(m.data.len());
            *first_ns = (*first_ns).min(m.log_time);
            *last_ns = (*last_ns).max(m.log_time);
        }
        Ok(())
    }

    /// The topics to be written and how much the recording holds for each.
    pub fn topics(&self) -> Vec<ReplayedTopic> {
        self.plans
            .values()
            .map(|p| ReplayedTopic {
                topic: p.target.clone(),
                entries: p.entries,
                bytes: p.bytes,
            })
            .collect()
    }

    /// The time between the first and the last recorded entry.
    pub fn recorded_span(&self) -> Duration {
        Duration::from_nanos(self.last_ns.saturating_sub(self.first_ns))
    }

    /// Publishes every entry at its recorded offset from the recording's first entry (of any
    /// topic, also when only some are replayed), divided by the rate, until the end or until
    /// `stop` is set. The writers close when the replayer is dropped (readers then see
    /// `WriterClosed` after the last entry).
    pub fn run(&mut self, stop: &AtomicBool) -> Result<ReplaySummary, ReplayError> {
        self.run_from(stop, Instant::now())
    }

    /// [`Replayer::run`] with the recording's first entry due at `start` (past entries are
    /// published at once): replayers of the same recording in separate processes, given the
    /// same instant, play one timeline, as the streams were recorded.
    pub fn run_from(&mut self, stop: &AtomicBool, start: Instant) -> Result<ReplaySummary, ReplayError> {
        let mut done: BTreeMap<String, ReplayedTopic> = BTreeMap::new();
        let mut stopped = false;
        let mcap_err = |source| ReplayError::Mcap {
            path: self.path.clone(),
            source,
        };
        // `open` read every record of these buffers already, so errors here are not expected.
        let streams = self
            .data
            .iter()
            .map(|d| mcap::MessageStream::new(d))
            .collect::<Result<Vec<_>, _>>()
            .map_err(mcap_err)?;
        'messages: for m in streams.into_iter().flatten() {
            let m = m.map_err(mcap_err)?;
            let Some(topic) = wire_topic(&m.channel) else {
                continue;
            };
            let Some(writer) = self.writers.get_mut(&topic) else {
                continue;
            };
            if self.rate.is_finite() {
                let offset = m.log_time.saturating_sub(self.origin_ns) as f64 / self.rate;
                let due = start + Duration::from_secs_f64(offset * 1e-9);
                loop {
                    // Relaxed: the flag carries no data.
                    if stop.load(Ordering::Relaxed) {
                        stopped = true;
                        break 'messages;
                    }
                    let now = Instant::now();
                    if now >= due {
                        break;
                    }
                    std::thread::sleep((due - now).min(Duration::from_millis(50)));
                }
            } else if stop.load(Ordering::Relaxed) {
                stopped = true;
                break;
            }
            let stamp = wire::decode_header(&m.data).map_or(Stamp(0), |h| h.meta.stamp);
            writer
                .publish_bytes(&m.data, stamp)
                .map_err(|source| ReplayError::Publish {
                    topic: topic.clone(),
                    source,
                })?;
            let t = done.entry(topic).or_insert_with_key(|k| ReplayedTopic {
                topic: self.plans[k].target.clone(),
                ..Default::default()
            });
            t.entries += 1;
            t.bytes += m.data.len() as u64;
        }
        Ok(ReplaySummary {
            topics: done.into_values().collect(),
            recorded_span: self.recorded_span(),
            elapsed: start.elapsed(),
            stopped,
        })
    }
}

/// Opens `path` and replays it to the end (see [`Replayer`]).
pub fn replay(path: impl AsRef<Path>, options: &ReplayOptions) -> Result<ReplaySummary, ReplayError> {
    Replayer::open(path, options)?.run(&AtomicBool::new(false))
}
