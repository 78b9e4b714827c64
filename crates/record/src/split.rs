//! Split recordings and torn files.
//!
//! A recording may be a set of files: `recording.mcap`, then `recording_1.mcap`,
//! `recording_2.mcap`, ... A recorder restarted after a crash continues into the next free part
//! ([`next_part`]); [`parts`] lists the set in order, and replay and the run summary read all of it.
//!
//! A recorder killed with `kill -9` leaves its part torn: no summary, no footer, and a last chunk
//! cut anywhere. [`recover`] rewrites such a file into a valid MCAP (summary, chunk and message
//! indexes, statistics) holding every complete message of it, in order. It reads the file with the
//! `mcap` crate's sans-io `LinearReader`, which streams the records inside a chunk one by one, so
//! the complete messages of the torn last chunk are kept too; what the recorder held in memory
//! (its current chunk buffer) when it was killed is lost. Recovery, [`is_complete`] and the
//! counts stream the file (a recorder restarted after a crash repairs a part of any size in a
//! few MiB of memory): the whole file is never read into memory.
//!
//! A part's *commit log* (`.<part>.commits` beside it, one JSON line per flush: [`CommitRecord`])
//! says what of the part is committed: its length after the flush's write, and each fifo
//! reader's position and loss count as of that write. A recorder appends the line after the
//! write and before it commits the positions in the Multi-Buffers, so the log is the truth and
//! the Multi-Buffers' reader records can only lag it. A repair within a set
//! ([`repair_before`]) cuts a torn part back to its last logged length: what a recorder killed
//! in the middle of a flush wrote after its last commit is received again by its successor,
//! and would be recorded twice otherwise. The successor first brings the reader records up to
//! the predecessor's last line ([`last_commit_before`], [`crate::CaptureOptions::resume`]),
//! for a kill between the line and the commit.

use std::collections::{BTreeMap, HashSet};
use std::io::{BufReader, BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::convert::{WIRE_CHANNEL_PREFIX, WIRE_ENCODING};

/// Why a recording could not be read or recovered.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic, or nothing of it could be read.
    #[error("{path}: not an MCAP file ({detail})")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        detail: String,
    },
    /// Writing the recovered file failed.
    #[error("{path}: writing the recovered MCAP: {source}")]
    Write {
        /// The output file.
        path: PathBuf,
        /// The cause.
        source: mcap::McapError,
    },
    /// The recovery was cancelled ([`recover_cancellable`]); the file is left as it was.
    #[error("{path}: recovery cancelled")]
    Cancelled {
        /// The file.
        path: PathBuf,
    },
}

/// A flag that is never set (for the recoveries that cannot be cancelled).
static NEVER: AtomicBool = AtomicBool::new(false);

/// Part `n` of the split recording whose first file is `first` (`n = 0`: `first` itself;
/// otherwise `<stem>_<n>.<ext>`).
pub fn part_path(first: &Path, n: usize) -> PathBuf {
    if n == 0 {
        return first.to_owned();
    }
    let stem = first
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match first.extension() {
        Some(ext) => format!("{stem}_{n}.{}", ext.to_string_lossy()),
        None => format!("{stem}_{n}"),
    };
    first.with_file_name(name)
}

/// The existing parts of the recording `first`, in order: `first`, `<stem>_1`, ... up to the
/// first missing one.
pub fn parts(first: &Path) -> Vec<PathBuf> {
    (0..).map(|n| part_path(first, n)).take_while(|p| p.exists()).collect()
}

/// The first part of `first`'s set that does not exist yet.
pub fn next_part(first: &Path) -> PathBuf {
    part_path(first, parts(first).len())
}

/// Removes every part of the set `first` (a new run starting in the same directory), and
/// their commit logs.
pub fn remove_parts(first: &Path) -> std::io::Result<()> {
    for p in parts(first) {
        std::fs::remove_file(&p)?;
        remove_commit_log(&p)?;
    }
    Ok(())
}

/// The commit log of the part `part`: `.<file name>.commits` beside it.
pub fn commit_log_path(part: &Path) -> PathBuf {
    let name = part.file_name().map(|s| s.to_string_lossy()).unwrap_or_default();
    part.with_file_name(format!(".{name}.commits"))
}

/// Removes the commit log of `part` if there is one.
pub fn remove_commit_log(part: &Path) -> std::io::Result<()> {
    match std::fs::remove_file(commit_log_path(part)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Removes the commit logs of every part of the set `first` (once every part is complete and
/// no recorder of the set runs any more: the run's summary).
pub fn remove_commit_logs(first: &Path) -> std::io::Result<()> {
    for p in parts(first) {
        remove_commit_log(&p)?;
    }
    Ok(())
}

/// A fifo reader's committed state in a [`CommitRecord`].
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct TopicCommit {
    /// The last entry recorded or counted lost (the Multi-Buffer sequence number).
    pub position: u64,
    /// The reader name's loss count up to `position`, across its restarts.
    pub dropped: u64,
}

/// One line of a part's commit log: after a flush, the part held `len` bytes, which hold every
/// entry of each topic up to its position (and none after it).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CommitRecord {
    /// Bytes of the part after the flush's write.
    pub len: u64,
    /// Per Multi-Buffer topic.
    pub topics: BTreeMap<String, TopicCommit>,
}

impl CommitRecord {
    fn to_line(&self) -> String {
        let topics: serde_json::Map<String, serde_json::Value> = self
            .topics
            .iter()
            .map(|(t, c)| (t.clone(), serde_json::json!([c.position, c.dropped])))
            .collect();
        let mut line = serde_json::json!({ "len": self.len, "topics": topics }).to_string();
        line.push('\n');
        line
    }

    /// A line written by [`CommitRecord::to_line`]; None for anything else (a line cut by a
    /// kill, or damage: the log is a file anyone with access to the directory can edit).
    fn from_line(line: &str) -> Option<CommitRecord> {
        let v: serde_json::Value = serde_json::from_str(line).ok()?;
        let len = v.get("len")?.as_u64()?;
        let mut topics = BTreeMap::new();
        for (t, c) in v.get("topics")?.as_object()? {
            let c = c.as_array()?;
            let [position, dropped] = c.as_slice() else {
                return None;
            };
            topics.insert(
                t.clone(),
                TopicCommit {
                    position: position.as_u64()?,
                    dropped: dropped.as_u64()?,
                },
            );
        }
        Some(CommitRecord { len, topics })
    }
}

/// Appends `record` to the commit log of `part` (one `write` of one line, so that a kill leaves
/// whole lines and at most one cut last line, which [`last_commit`] ignores).
pub fn append_commit(part: &Path, record: &CommitRecord) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(commit_log_path(part))?;
    f.write_all(record.to_line().as_bytes())
}

/// The last complete line of the commit log of `part`; None if it has no log or no complete
/// line in it (a recorder killed before its first flush).
pub fn last_commit(part: &Path) -> Result<Option<CommitRecord>, RecoverError> {
    let path = commit_log_path(part);
    let text = match std::fs::read(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(RecoverError::Io { path, source }),
    };
    // Only newline-terminated lines are whole; a damaged line is skipped.
    let whole = text
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(&text[..0], |end| &text[..end]);
    Ok(whole
        .split(|&b| b == b'\n')
        .rev()
        .filter_map(|l| std::str::from_utf8(l).ok())
        .find_map(CommitRecord::from_line))
}

/// The last commit of the parts of `first` before part `n` (the latest part that has one): a
/// recorder that starts part `n` of a set resumes its readers there (see
/// [`crate::CaptureOptions::resume`]).
pub fn last_commit_before(first: &Path, n: usize) -> Result<Option<CommitRecord>, RecoverError> {
    for p in parts(first).into_iter().take(n).rev() {
        if let Some(r) = last_commit(&p)? {
            return Ok(Some(r));
        }
    }
    Ok(None)
}

/// What [`recover`] found and kept.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Recovered {
    /// The file read.
    pub input: PathBuf,
    /// The file written.
    pub output: PathBuf,
    /// Bytes of the input.
    pub input_bytes: u64,
    /// Whether the input was already complete (footer and end magic).
    pub was_complete: bool,
    /// Messages kept (every complete message of the input).
    pub messages: u64,
    /// Messages kept per raw wire topic (`syncscan/<topic>` channels, by Multi-Buffer topic).
    pub topics: BTreeMap<String, u64>,
    /// Why reading stopped before the footer (None for a complete file).
    pub torn: Option<String>,
    /// Bytes after the part's last commit that were dropped (a repair within a set, see
    /// [`repair_before`]; 0 otherwise).
    pub uncommitted_bytes: u64,
}

/// The Multi-Buffer topic of a raw wire channel, if `ch` is one.
fn wire_topic(topic: &str, encoding: &str, metadata: &BTreeMap<String, String>) -> Option<String> {
    if encoding != WIRE_ENCODING {
        return None;
    }
    metadata
        .get("syncscan.topic")
        .cloned()
        .or_else(|| topic.strip_prefix(WIRE_CHANNEL_PREFIX).map(str::to_owned))
}

/// Rewrites `input` (complete or torn) into a valid MCAP at `output` (which may be `input`: the
/// new file is written beside it and renamed over it) with every complete message, its schemas
/// and channels (same ids), and a summary with statistics and indexes.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, RecoverError> {
    recover_cancellable(input, output, &NEVER)
}

/// [`recover`], stopping with [`RecoverError::Cancelled`] (the input untouched, the temporary
/// file removed) soon after `cancel` is set: a recorder that stops does not wait for the repair
/// of a large part (the run's summary repairs what is left torn).
pub fn recover_cancellable(input: &Path, output: &Path, cancel: &AtomicBool) -> Result<Recovered, RecoverError> {
    recover_with(input, output, cancel, None)
}

/// [`recover_cancellable`] of a part of a set, cut back to its last commit: the complete
/// messages after the last line of its commit log are not kept (the recorder's successor
/// received them again). A part without a commit log is recovered whole.
pub fn recover_committed(input: &Path, output: &Path, cancel: &AtomicBool) -> Result<Recovered, RecoverError> {
    let committed = last_commit(input)?.map(|r| r.len);
    recover_with(input, output, cancel, committed)
}

fn recover_with(
    input: &Path,
    output: &Path,
    cancel: &AtomicBool,
    committed: Option<u64>,
) -> Result<Recovered, RecoverError> {
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| RecoverError::Io { path, source }
    };
    let mut file = std::fs::File::open(input).map_err(io(input))?;
    let size = file.metadata().map_err(io(input))?.len();
    let mut head = Vec::with_capacity(8);
    (&mut file).take(8).read_to_end(&mut head).map_err(io(input))?;
    // A recorder killed before its first write leaves an empty file (or a cut magic): torn
    // before its first record, it is recovered as a valid MCAP holding nothing.
    let cut_in_magic = size < 8 && mcap::MAGIC.starts_with(&head);
    if !cut_in_magic && head != *mcap::MAGIC {
        return Err(RecoverError::NotMcap {
            path: input.to_owned(),
            detail: "no MCAP magic at the start".into(),
        });
    }
    // A chunk claiming an absurd size would abort the reader's allocation: what comes from it
    // on is as torn as a cut file. The check streams the file chunk by chunk.
    let mut limit = size;
    if cut_in_magic {
        limit = 0;
    }
    match crate::check::check_chunk_sizes_in(&mut file, limit) {
        Ok(()) => {}
        Err(crate::check::CheckError::Implausible(bad)) => {
            tracing::warn!(file = %input.display(), detail = %bad.detail, "recovering the records before a corrupt chunk");
            limit = bad.offset as u64;
        }
        Err(crate::check::CheckError::Io(source)) => {
            return Err(RecoverError::Io {
                path: input.to_owned(),
                source,
            })
        }
    }
    let mut uncommitted_bytes = 0;
    if let Some(c) = committed {
        if c < limit {
            uncommitted_bytes = limit - c;
            limit = c;
        }
    }
    file.seek(std::io::SeekFrom::Start(0)).map_err(io(input))?;
    let data = BufReader::with_capacity(1 << 16, file.take(limit));
    let tmp_prefix = format!(
        ".{}.recover-",
        output.file_name().map(|s| s.to_string_lossy()).unwrap_or_default()
    );
    remove_dead_temporaries(output, &tmp_prefix);
    let tmp = output.with_file_name(format!("{tmp_prefix}{}", std::process::id()));
    let file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    let result = rewrite(data, limit, BufWriter::new(file), &tmp, input, cancel);
    let mut rec = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    std::fs::rename(&tmp, output).map_err(io(output))?;
    rec.input = input.to_owned();
    rec.output = output.to_owned();
    rec.input_bytes = limit;
    rec.uncommitted_bytes = uncommitted_bytes;
    Ok(rec)
}

/// Removes the temporary files `<prefix><pid>` beside `output` that a recovery killed midway
/// (a recorder killed while repairing a part) left, those whose process is gone.
fn remove_dead_temporaries(output: &Path, prefix: &str) {
    let dir = match output.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(prefix)) else {
            continue;
        };
        let Ok(pid) = pid.parse::<u32>() else { continue };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Streams the first `len` bytes of an MCAP file from `data` into `w` (see [`recover`]): the
/// reader holds one record (or one chunk's records, decompressed one by one) at a time.
fn rewrite<R: Read, W: Write + Seek>(
    mut data: R,
    len: u64,
    w: W,
    out: &Path,
    input: &Path,
    cancel: &AtomicBool,
) -> Result<Recovered, RecoverError> {
    let werr = |source| RecoverError::Write {
        path: out.to_owned(),
        source,
    };
    let mut writer = mcap::WriteOptions::new().compression(None).create(w).map_err(werr)?;
    // Records of any length up to the file's own size; chunks are read record by record.
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(false)
            .with_record_length_limit(usize::try_from(len).unwrap_or(usize::MAX)),
    );
    let mut rec = Recovered::default();
    let mut schemas = HashSet::new();
    let mut channels: BTreeMap<u16, Option<String>> = BTreeMap::new();
    let mut seen_footer = false;
    loop {
        // Relaxed: the flag carries no data.
        if cancel.load(Ordering::Relaxed) {
            return Err(RecoverError::Cancelled { path: input.to_owned() });
        }
        let Some(event) = reader.next_event() else {
            break;
        };
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                // At most 1 MiB per request: a record's stated length is only a bound.
                let buf = reader.insert(need.min(1 << 20));
                let n = loop {
                    match data.read(buf) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(source) => {
                            return Err(RecoverError::Io {
                                path: input.to_owned(),
                                source,
                            })
                        }
                    }
                };
                reader.notify_read(n);
            }
            Ok(LinearReadEvent::Record { data: body, opcode }) => {
                let record = match mcap::parse_record(opcode, body) {
                    Ok(r) => r,
                    Err(e) => {
                        rec.torn = Some(format!("bad record (opcode {opcode:#04x}): {e}"));
                        break;
                    }
                };
                match record {
                    // Schemas and channels are repeated in the summary section: written once.
                    Record::Schema { header, data } if schemas.insert(header.id) => {
                        writer
                            .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                            .map_err(werr)?;
                    }
                    Record::Channel(ch) => {
                        if let std::collections::btree_map::Entry::Vacant(e) = channels.entry(ch.id) {
                            if ch.schema_id != 0 && !schemas.contains(&ch.schema_id) {
                                rec.torn = Some(format!("channel {} names unknown schema {}", ch.id, ch.schema_id));
                                break;
                            }
                            writer
                                .add_channel_with_id(ch.id, ch.schema_id, &ch.topic, &ch.message_encoding, &ch.metadata)
                                .map_err(werr)?;
                            e.insert(wire_topic(&ch.topic, &ch.message_encoding, &ch.metadata));
                        }
                    }
                    Record::Message { header, data } => {
                        let Some(topic) = channels.get(&header.channel_id) else {
                            rec.torn = Some(format!("message on unknown channel {}", header.channel_id));
                            break;
                        };
                        if let Some(t) = topic {
                            *rec.topics.entry(t.clone()).or_default() += 1;
                        }
                        writer.write_to_known_channel(&header, &data).map_err(werr)?;
                        rec.messages += 1;
                    }
                    Record::DataEnd(_) => {}
                    Record::Footer(_) => {
                        seen_footer = true;
                    }
                    // The summary section repeats schemas and channels (handled above) and holds
                    // indexes and statistics, which the writer makes anew; metadata and
                    // attachments are not written by syncscan.
                    _ => {}
                }
            }
            Err(e) => {
                // After the footer only the end magic can be missing: every message is kept, but
                // the input was not a valid file either.
                rec.torn = Some(if seen_footer {
                    format!("after the footer: {e}")
                } else {
                    e.to_string()
                });
                break;
            }
        }
    }
    rec.was_complete = seen_footer && rec.torn.is_none();
    writer.finish().map_err(werr)?;
    Ok(rec)
}

/// Whether `path` is a complete MCAP (footer and a readable summary). Reads the footer and the
/// summary section only.
pub fn is_complete(path: &Path) -> Result<bool, RecoverError> {
    let file = std::fs::File::open(path).map_err(|source| RecoverError::Io {
        path: path.to_owned(),
        source,
    })?;
    Ok(catch(move || read_summary(file)).is_some_and(|r| matches!(r, Ok(Some(_)))))
}

/// The summary section of an MCAP file, read through its footer (seeks; never the whole file).
fn read_summary(file: std::fs::File) -> mcap::McapResult<Option<mcap::Summary>> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    let size = file.metadata()?.len();
    let mut file = BufReader::with_capacity(1 << 16, file);
    // The end magic is checked first: a torn file (no footer) is not complete.
    let mut tail = [0u8; 8];
    if size < 8 + 8 + 29 {
        return Ok(None);
    }
    file.seek(std::io::SeekFrom::Start(size - 8))?;
    file.read_exact(&mut tail)?;
    if tail != *mcap::MAGIC {
        return Ok(None);
    }
    file.seek(std::io::SeekFrom::Start(0))?;
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(size)
            .with_record_length_limit(usize::try_from(size).unwrap_or(usize::MAX)),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Runs `f`, turning a panic of the `mcap` crate on a damaged file into `None` (silenced).
fn catch<T>(f: impl FnOnce() -> T + std::panic::UnwindSafe) -> Option<T> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let r = std::panic::catch_unwind(f);
    std::panic::set_hook(hook);
    r.ok()
}

/// Entries per Multi-Buffer topic (raw wire channels) of one complete MCAP file, from its
/// summary's statistics.
pub fn wire_counts(path: &Path) -> Result<BTreeMap<String, u64>, RecoverError> {
    let file = std::fs::File::open(path).map_err(|source| RecoverError::Io {
        path: path.to_owned(),
        source,
    })?;
    let bad = |detail: String| RecoverError::NotMcap {
        path: path.to_owned(),
        detail,
    };
    let summary = catch(move || read_summary(file))
        .ok_or_else(|| bad("the reader panicked".into()))?
        .map_err(|e| bad(e.to_string()))?
        .ok_or_else(|| bad("no summary section".into()))?;
    let stats = summary.stats.ok_or_else(|| bad("no statistics record".into()))?;
    let mut out = BTreeMap::new();
    for (id, ch) in &summary.channels {
        if let Some(t) = wire_topic(&ch.topic, &ch.message_encoding, &ch.metadata) {
            *out.entry(t).or_default() += stats.channel_message_counts.get(id).copied().unwrap_or(0);
        }
    }
    Ok(out)
}

/// Makes every part of the set `first` a complete MCAP ([`recover`] in place of each torn one)
/// and returns, per part, what was recovered (None: it was complete already).
pub fn repair_set(first: &Path) -> Result<Vec<(PathBuf, Option<Recovered>)>, RecoverError> {
    repair_before(first, usize::MAX)
}

/// Like [`repair_set`], for the parts before part `n` only (a restarted recorder that already
/// records into part `n` repairs the ones before it). A torn part is cut back to its last
/// commit ([`recover_committed`]).
/// Every part is tried: one that cannot be repaired does not keep the others torn (the first
/// such error is returned once all were tried).
pub fn repair_before(first: &Path, n: usize) -> Result<Vec<(PathBuf, Option<Recovered>)>, RecoverError> {
    repair_before_cancellable(first, n, &NEVER)
}

/// [`repair_before`], giving up (with [`RecoverError::Cancelled`] for the part being repaired
/// and the ones after it) soon after `cancel` is set.
pub fn repair_before_cancellable(
    first: &Path,
    n: usize,
    cancel: &AtomicBool,
) -> Result<Vec<(PathBuf, Option<Recovered>)>, RecoverError> {
    let mut out = Vec::new();
    let mut failed = None;
    for p in parts(first).into_iter().take(n) {
        if cancel.load(Ordering::Relaxed) {
            failed.get_or_insert(RecoverError::Cancelled { path: p });
            break;
        }
        let fixed = match is_complete(&p) {
            Ok(true) => Ok(None),
            Ok(false) => recover_committed(&p, &p, cancel).map(Some),
            Err(e) => Err(e),
        };
        match fixed {
            Ok(r) => out.push((p, r)),
            Err(e) => {
                failed.get_or_insert(e);
            }
        }
    }
    match failed {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

/// Entries per Multi-Buffer topic across every part of the set `first` (each must be complete:
/// see [`repair_set`]).
pub fn set_counts(first: &Path) -> Result<BTreeMap<String, u64>, RecoverError> {
    let mut total = BTreeMap::new();
    for p in parts(first) {
        for (t, n) in wire_counts(&p)? {
            *total.entry(t).or_default() += n;
        }
    }
    Ok(total)
}
