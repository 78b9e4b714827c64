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
//!
//! **Time.** The entries are published unchanged: their stamps stay on the recorded run's
//! global clock. [`Replayer::wall_clock_offset_ns`] is the recording's tie of that clock to the
//! wall clock (the MCAP metadata `syncscan`/`wall_clock_offset_ns`), so a viewer of the replay
//! (`syncscan replay mcap --live`, or `syncscan record --wall-clock-offset-ns` on the replayed
//! buffers) shows the original times; [`Replayer::time_shift_ns`] is what a viewer adds to
//! show them as if the recording were made now (`--shift-time`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use syncscan_core::{wire, Stamp};
use syncscan_shm::{Writer, WriterOptions};

use crate::convert::{METADATA_NAME, OFFSET_KEY, WIRE_ENCODING};
use crate::entries::Entries;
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
    /// The recording's wall-clock offset and where it came from.
    offset: Option<(i64, OffsetSource)>,
    /// The first message of every replayed sensor description (`*.info`): topic, bytes, log time.
    infos: Vec<(String, Vec<u8>, u64)>,
}

/// Where [`Replayer::wall_clock_offset_ns`] came from.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum OffsetSource {
    /// The recording's MCAP metadata `syncscan`/`wall_clock_offset_ns`.
    Metadata,
    /// No metadata (a recording older than the field): the smallest log time minus stamp over
    /// its data entries (the earliest arrival at the recorder), as `rosbag export` does.
    Entries,
}

impl OffsetSource {
    /// `"metadata"` or `"entries"`.
    pub fn name(self) -> &'static str {
        match self {
            OffsetSource::Metadata => "metadata",
            OffsetSource::Entries => "entries",
        }
    }
}

/// What the parts of a recording tell about time and descriptions (besides the plans).
#[derive(Default)]
struct Scan {
    metadata_offset: Option<i64>,
    entries_offset: Option<i64>,
    infos: BTreeMap<String, (Vec<u8>, u64)>,
}

/// The wall-clock offset a recording carries (the MCAP metadata
/// `syncscan`/`wall_clock_offset_ns` of its first part), read without replaying it: what a run
/// whose every sensor is replayed from it takes as its own, so that what it records shows the
/// session's original times. `Ok(None)` when the recording has no such metadata.
pub fn recorded_wall_clock_offset(path: &Path) -> Result<Option<i64>, ReplayError> {
    use std::io::Read;
    /// The recorder writes the metadata record first, so a prefix almost always holds it; only
    /// when it does not is the whole file read.
    const PREFIX: u64 = 8 << 20;
    let path = path.to_owned();
    let io = |source| ReplayError::Io {
        path: path.clone(),
        source,
    };
    let mut prefix = Vec::new();
    std::fs::File::open(&path)
        .and_then(|f| f.take(PREFIX).read_to_end(&mut prefix))
        .map_err(io)?;
    let whole = (prefix.len() as u64) < PREFIX;
    match offset_in(&path, &prefix) {
        Ok(Some(o)) => return Ok(Some(o)),
        Ok(None) if whole => return Ok(None),
        Err(e) if whole => return Err(e),
        // Not in the prefix (or the prefix ends inside a record): read it all.
        _ => {}
    }
    let data = std::fs::read(&path).map_err(io)?;
    offset_in(&path, &data)
}

/// The `syncscan`/`wall_clock_offset_ns` metadata of the MCAP bytes `data` of `path`.
fn offset_in(path: &Path, data: &[u8]) -> Result<Option<i64>, ReplayError> {
    // A corrupt chunk size would abort the process in the `mcap` crate's allocation.
    crate::check::check_chunk_sizes(data).map_err(|e| ReplayError::Corrupt {
        path: path.to_owned(),
        detail: e.detail,
    })?;
    // The `mcap` crate can panic on some malformed inputs (see `Replayer::scan`).
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let found = std::panic::catch_unwind(|| -> Result<Option<i64>, mcap::McapError> {
        for rec in mcap::read::LinearReader::new(data)? {
            if let mcap::records::Record::Metadata(md) = rec? {
                if md.name == METADATA_NAME {
                    return Ok(md.metadata.get(OFFSET_KEY).and_then(|v| v.trim().parse().ok()));
                }
            }
        }
        Ok(None)
    });
    std::panic::set_hook(hook);
    match found {
        Ok(r) => r.map_err(|source| ReplayError::Mcap {
            path: path.to_owned(),
            source,
        }),
        Err(_) => Err(ReplayError::Corrupt {
            path: path.to_owned(),
            detail: "the MCAP reader failed on malformed data".into(),
        }),
    }
}

impl std::fmt::Debug for Replayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replayer")
            .field("path", &self.path)
            .field("topics", &self.plans.keys())
            .finish()
    }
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
        let mut seen = Scan::default();
        for (part, path) in data.iter().zip(files) {
            Self::scan(
                part,
                path,
                options,
                &mut plans,
                (&mut first_ns, &mut last_ns, &mut origin_ns),
                &mut seen,
            )?;
        }
        let offset = match (seen.metadata_offset, seen.entries_offset) {
            (Some(o), _) => Some((o, OffsetSource::Metadata)),
            (None, Some(o)) => Some((o, OffsetSource::Entries)),
            (None, None) => None,
        };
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
            offset,
            infos: seen.infos.into_iter().map(|(t, (b, l))| (t, b, l)).collect(),
        })
    }

    /// Checks one part and adds its wire messages to the plans.
    fn scan(
        data: &[u8],
        path: PathBuf,
        options: &ReplayOptions,
        plans: &mut BTreeMap<String, Plan>,
        (first_ns, last_ns, origin_ns): (&mut u64, &mut u64, &mut u64),
        seen: &mut Scan,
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
        // The first part's metadata ties its global clock to the wall clock (a restarted
        // recorder's later parts carry the same offset).
        if seen.metadata_offset.is_none() {
            for rec in mcap::read::LinearReader::new(data).map_err(mcap_err)? {
                if let mcap::records::Record::Metadata(md) = rec.map_err(mcap_err)? {
                    if md.name == METADATA_NAME {
                        seen.metadata_offset = md.metadata.get(OFFSET_KEY).and_then(|v| v.trim().parse().ok());
                    }
                }
            }
        }
        // Entries stored once are rebuilt from their Foxglove message (`crate::entries`).
        let mut entries = Entries::new();
        for m in mcap::MessageStream::new(data).map_err(mcap_err)? {
            let m = m.map_err(mcap_err)?;
            let Some(m) = entries.push(m).map_err(|e| ReplayError::Corrupt {
                path: path.clone(),
                detail: e.to_string(),
            })?
            else {
                continue;
            };
            let topic = m.topic.to_string();
            *origin_ns = (*origin_ns).min(m.log_time);
            if let Ok(h) = wire::decode_header(&m.data) {
                if syncscan_core::info_parent(&topic).is_none() {
                    let o = (m.log_time as i64).saturating_sub(h.meta.stamp.nanos());
                    seen.entries_offset = Some(seen.entries_offset.map_or(o, |x: i64| x.min(o)));
                }
            }
            if !options.only.is_empty() && !options.only.contains(&topic) {
                continue;
            }
            if syncscan_core::info_parent(&topic).is_some() && wire::decode_header(&m.data).is_ok() {
                seen.infos
                    .entry(topic.clone())
                    .or_insert_with(|| (m.data.to_vec(), m.log_time));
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
        if entries.pending() > 0 {
            tracing::warn!(
                path = %path.display(),
                entries = entries.pending(),
                "entries stored once whose Foxglove message is missing (a torn end) are not replayed"
            );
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

    /// The recorded topics that are replayed (their names in the recording, before
    /// [`ReplayOptions::topic_prefix`]), sorted.
    pub fn source_topics(&self) -> Vec<String> {
        self.plans.keys().cloned().collect()
    }

    /// The recording's wall-clock offset (Unix-epoch ns of its global time 0) and its source;
    /// `None` for a recording without metadata or stamped entries.
    pub fn wall_clock_offset_ns(&self) -> Option<(i64, OffsetSource)> {
        self.offset
    }

    /// The log time of the first replayed entry (Unix-epoch ns of its arrival at the recorder).
    pub fn first_log_time_ns(&self) -> Option<u64> {
        (self.first_ns != u64::MAX).then_some(self.first_ns)
    }

    /// The shift that moves the recording's times to a replay whose time origin (the
    /// recording's first entry of any topic, see [`Replayer::run_from`]) plays at
    /// `start_unix_ns`. A viewer that adds it to the wall-clock offset and to every log time
    /// shows the replay as if it were recorded now.
    pub fn time_shift_ns(&self, start_unix_ns: u64) -> i64 {
        if self.origin_ns == u64::MAX {
            return 0;
        }
        (start_unix_ns as i64).saturating_sub(self.origin_ns as i64)
    }

    /// The first recorded message of every replayed sensor description (`<topic>.info`):
    /// `(topic, wire bytes, log time)`, sorted by topic. A viewer logs them before
    /// [`Replayer::run`] so that it knows every stream's kind and mounting from the start.
    pub fn sensor_infos(&self) -> &[(String, Vec<u8>, u64)] {
        &self.infos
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

    /// [`Replayer::run`], calling `on_entry(topic, wire bytes, recorded log time)` after each
    /// entry is published.
    pub fn run_with(
        &mut self,
        stop: &AtomicBool,
        on_entry: impl FnMut(&str, &[u8], u64),
    ) -> Result<ReplaySummary, ReplayError> {
        self.run_from_with(stop, Instant::now(), on_entry)
    }

    /// [`Replayer::run`] with the recording's first entry due at `start` (past entries are
    /// published at once): replayers of the same recording in separate processes, given the
    /// same instant, play one timeline, as the streams were recorded.
    pub fn run_from(&mut self, stop: &AtomicBool, start: Instant) -> Result<ReplaySummary, ReplayError> {
        self.run_from_with(stop, start, |_, _, _| {})
    }

    /// [`Replayer::run_from`], calling `on_entry(topic, wire bytes, recorded log time)` after
    /// each entry is published (a live view of the replay logs it there).
    pub fn run_from_with(
        &mut self,
        stop: &AtomicBool,
        start: Instant,
        mut on_entry: impl FnMut(&str, &[u8], u64),
    ) -> Result<ReplaySummary, ReplayError> {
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
        // One rebuilder per part: channel ids are the part's own.
        let mut entries: Vec<Entries<'_>> = streams.iter().map(|_| Entries::new()).collect();
        let streams = streams
            .into_iter()
            .enumerate()
            .flat_map(|(part, s)| s.map(move |m| (part, m)));
        'messages: for (part, m) in streams {
            let m = m.map_err(mcap_err)?;
            // `open` rebuilt every entry once already.
            let Some(m) = entries[part].push(m).map_err(|e| ReplayError::Corrupt {
                path: self.path.clone(),
                detail: e.to_string(),
            })?
            else {
                continue;
            };
            let topic = m.topic.to_string();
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
            on_entry(&topic, &m.data, m.log_time);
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
