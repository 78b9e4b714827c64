//! Inspecting and tending the buffers of this machine (`syncscan topics`, `syncscan clean`).

use crate::error::SegmentOpenError;
use crate::primitive::Ordering;
use crate::segment::{self, Access, Segment, SEGMENT_PREFIX};
use crate::tend::{self, ReaderInfo, WriterStatus};
use std::io;

/// What a segment's header and reader table say.
#[derive(Debug, Clone)]
pub struct TopicInfo {
    /// The topic.
    pub topic: String,
    /// The segment path.
    pub segment: String,
    /// The uid that owns the segment file.
    pub owner_uid: u32,
    /// The owner's user name, if the password database has one.
    pub owner_name: Option<String>,
    /// The file's permission bits (e.g. `0o600`).
    pub mode: u32,
    /// The writer's state.
    pub writer: WriterStatus,
    /// The pid recorded for the writer (0 if none).
    pub writer_pid: u64,
    /// Writer generation.
    pub epoch: u64,
    /// Number of slots.
    pub slots: u32,
    /// Slot capacity in bytes.
    pub capacity: u64,
    /// Sequence number of the newest entry (= entries written).
    pub written: u64,
    /// Entries the writer took from lagging fifo readers.
    pub steals: u64,
    /// Registered readers.
    pub readers: Vec<ReaderInfo>,
}

/// Topics that have a segment in `/dev/shm`, sorted.
pub fn list_topics() -> io::Result<Vec<String>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/dev/shm")? {
        let name = e?.file_name();
        if let Some(t) = name.to_str().and_then(|n| n.strip_prefix(SEGMENT_PREFIX)) {
            if segment::check_topic(t).is_ok() {
                out.push(t.to_owned());
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Opens (and validates) a topic's segment and reads its state, without registering.
pub fn inspect(topic: &str) -> Result<TopicInfo, SegmentOpenError> {
    let seg = Segment::open(topic, Access::Inspect)?;
    let h = seg.header();
    Ok(TopicInfo {
        topic: topic.to_owned(),
        segment: seg.path().to_owned(),
        owner_uid: seg.owner(),
        owner_name: crate::owner::user_name(seg.owner()),
        mode: seg.mode(),
        writer: tend::writer_status(&seg),
        writer_pid: h.writer.pid.load(Ordering::Relaxed),
        epoch: h.writer.epoch.load(Ordering::Relaxed),
        slots: seg.layout().slot_count,
        capacity: seg.layout().capacity,
        written: h.notify.write_seq.load(Ordering::Relaxed),
        steals: h.writer.steals.load(Ordering::Relaxed),
        readers: tend::readers(&seg),
    })
}

/// What [`clean`] did with one segment.
#[derive(Debug)]
#[non_exhaustive]
pub enum CleanOutcome {
    /// Writer and readers were all dead (or absent): removed.
    Removed,
    /// Kept: a live process uses it.
    InUse {
        /// Who.
        reason: String,
    },
    /// Kept: it cannot be read as a Multi-Buffer and some process still maps it.
    Unreadable {
        /// Why it cannot be read.
        error: SegmentOpenError,
    },
    /// Removed although unreadable: no process maps it.
    RemovedUnreadable {
        /// Why it could not be read.
        error: SegmentOpenError,
    },
    /// Kept: another uid owns it (only the owner's own tools remove a segment, root's too).
    Foreign {
        /// The owner's uid.
        owner_uid: u32,
        /// The owner's user name, if the password database has one.
        owner_name: Option<String>,
    },
}

/// Which segments [`clean_with`] considers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CleanOptions {
    /// Also remove segments that cannot be read as a Multi-Buffer (bad magic, version or
    /// layout, not initialized) when no process maps them. `syncscan clean` does; a run that
    /// tidies up at its start does not (a segment that another process is creating right now
    /// is briefly in that state).
    pub unreadable: bool,
}

/// Removes every segment of this uid whose writer and readers are all dead. A segment that
/// cannot be read (bad magic, version or layout) is removed only if no process has it mapped.
/// Segments of other uids are kept ([`CleanOutcome::Foreign`]).
pub fn clean() -> io::Result<Vec<(String, CleanOutcome)>> {
    clean_with(CleanOptions { unreadable: true })
}

/// [`clean`] with options.
pub fn clean_with(options: CleanOptions) -> io::Result<Vec<(String, CleanOutcome)>> {
    let euid = crate::owner::effective_uid();
    let mut out = Vec::new();
    for topic in list_topics()? {
        let outcome = match inspect(&topic) {
            Ok(info) if info.owner_uid != euid => CleanOutcome::Foreign {
                owner_uid: info.owner_uid,
                owner_name: info.owner_name,
            },
            Ok(info) => {
                let live: Vec<u64> = info.readers.iter().filter(|r| r.alive).map(|r| r.pid).collect();
                if let WriterStatus::Alive { pid, .. } = info.writer {
                    CleanOutcome::InUse {
                        reason: format!("writer pid {pid} is alive"),
                    }
                } else if !live.is_empty() {
                    CleanOutcome::InUse {
                        reason: format!("live readers: {live:?}"),
                    }
                } else {
                    match segment::unlink_topic(&topic) {
                        Ok(()) => CleanOutcome::Removed,
                        // Someone else removed it in between.
                        Err(e) if e.raw_os_error() == Some(libc::ENOENT) => continue,
                        Err(e) => return Err(e),
                    }
                }
            }
            Err(SegmentOpenError::DoesNotExist { .. }) => continue,
            Err(error) => match owner_of(&topic) {
                None => continue,
                Some((uid, _)) if uid != euid => CleanOutcome::Foreign {
                    owner_uid: uid,
                    owner_name: crate::owner::user_name(uid),
                },
                Some(_) if !options.unreadable || mapped_by_any_process(&segment::segment_path(&topic)) => {
                    CleanOutcome::Unreadable { error }
                }
                Some(_) => match segment::unlink_topic(&topic) {
                    Ok(()) => CleanOutcome::RemovedUnreadable { error },
                    Err(e) if e.raw_os_error() == Some(libc::ENOENT) => continue,
                    Err(e) => return Err(e),
                },
            },
        };
        out.push((topic, outcome));
    }
    Ok(out)
}

/// Owner uid and permission bits of a topic's segment file, from `lstat` of its path (for
/// reports about segments that cannot be opened; `None` if it does not exist).
pub fn owner_of(topic: &str) -> Option<(u32, u32)> {
    use std::os::unix::fs::MetadataExt;
    segment::check_topic(topic).ok()?;
    let m = std::fs::symlink_metadata(segment::segment_path(topic)).ok()?;
    Some((m.uid(), m.mode() & 0o7777))
}

/// Removes a topic's segment name unconditionally (for tests and tools that know it is unused).
pub fn remove(topic: &str) -> io::Result<()> {
    segment::unlink_topic(topic)
}

/// Whether any process (that we may inspect) has `path` mapped, per `/proc/<pid>/maps`.
fn mapped_by_any_process(path: &str) -> bool {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return true;
    };
    dir.filter_map(Result::ok)
        .filter(|e| {
            e.file_name()
                .to_str()
                .is_some_and(|n| n.bytes().all(|b| b.is_ascii_digit()))
        })
        .any(|e| {
            std::fs::read_to_string(e.path().join("maps")).is_ok_and(|maps| maps.lines().any(|l| l.ends_with(path)))
        })
}
