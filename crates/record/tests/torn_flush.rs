//! A recorder killed in the middle of a flush: its successor (the next part of the split
//! recording) and the repair of its torn part together hold every published entry exactly once.
//!
//! The kill is simulated at the two points where one flush's steps can be cut apart:
//! after the chunk reached the file and before the line of the part's commit log
//! ([`syncscan_record::PendingCommit`] dropped), and after that line but before the positions
//! reached the Multi-Buffer's reader table ([`syncscan_record::PendingCommit::log`] only). A
//! recorder of either kind is then [`Recorder::abandon`]ed, which leaves what `kill -9` does: the
//! file as written (no summary), the held chunk lost, the named readers' records as committed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta, PoseMsg};
use syncscan_core::{Pose, Stamp, SyncKind};
use syncscan_record::split;
use syncscan_record::{CaptureOptions, Recorder};
use syncscan_shm::{Writer, WriterOptions};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("syncscan-torn-flush-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Waits until `cond` holds; a watchdog (not a timing assertion) turns a hang into a failure.
fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !cond() {
        assert!(Instant::now() < deadline, "watchdog: {what} never happened");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Publishes the pose entry `k` (its wire sequence is `k`); returns its Multi-Buffer sequence.
fn publish(w: &mut Writer, k: u64) -> u64 {
    let pose = Pose::from_translation_quaternion([k as f64, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
    let meta = Meta {
        sensor_id: 3,
        sequence: k,
        stamp: Stamp(1_000_000_000 + k as i64 * 1_000_000),
        sync: SyncKind::HSynced,
    };
    let msg = Message::Pose(PoseMsg {
        quality: 1.0,
        world_t_local: pose,
    });
    let buf = wire::encode_to_buf(&msg, &meta).unwrap();
    w.publish_bytes(buf.as_slice(), meta.stamp).unwrap()
}

fn logged(rec: &Recorder, topic: &str) -> u64 {
    rec.logger().stats(topic).map_or(0, |s| s.entries)
}

/// The wire sequences of the raw entries of `topic` in every part of the set `first`, in order.
fn recorded_sequences(first: &Path, topic: &str) -> Vec<u64> {
    let mut out = Vec::new();
    for part in split::parts(first) {
        let bytes = std::fs::read(&part).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == format!("{}{topic}", syncscan_record::WIRE_CHANNEL_PREFIX) {
                let (header, _) = wire::decode(&m.data).unwrap();
                out.push(header.meta.sequence);
            }
        }
    }
    out
}

/// Where the recorder is killed within its second flush.
#[derive(Copy, Clone, Debug)]
enum Kill {
    /// The chunk is in the file, the commit log does not say so.
    AfterWrite,
    /// The commit log says so, the reader table does not.
    AfterLogLine,
}

fn killed_during_a_flush(kill: Kill, tag: &str) {
    syncscan_shm::set_component_name(Some("record"));
    let topic = format!("tf{}{tag}.tracker", std::process::id());
    let mut w = WriterOptions::new(&topic).slots(64).capacity(4096).create().unwrap();
    let dir = scratch(tag);
    let first = dir.join("recording.mcap");
    let options = CaptureOptions::default();

    // The first recorder: 10 entries flushed and committed, 10 more written to the file by a
    // flush that the kill interrupts, 5 more held in memory when it dies.
    let a = Recorder::create(&first).unwrap();
    let mut a = a;
    a.capture(std::slice::from_ref(&topic), &options).unwrap();
    for k in 0..10 {
        publish(&mut w, k);
    }
    wait_until("the first recorder logged 10 entries", || logged(&a, &topic) == 10);
    a.flush().unwrap();
    for k in 10..20 {
        publish(&mut w, k);
    }
    wait_until("the first recorder logged 20 entries", || logged(&a, &topic) == 20);
    let mut pending = a.flush_uncommitted().unwrap();
    if matches!(kill, Kill::AfterLogLine) {
        pending.log().unwrap();
    }
    drop(pending);
    for k in 20..25 {
        publish(&mut w, k);
    }
    wait_until("the first recorder logged 25 entries", || logged(&a, &topic) == 25);
    a.abandon();
    assert!(
        !split::is_complete(&first).unwrap(),
        "the killed recorder's part is torn"
    );

    // Its successor, as `syncscan record --split` and the run's recorder start one.
    let earlier = split::parts(&first).len();
    assert_eq!(earlier, 1);
    let resume = split::last_commit_before(&first, earlier)
        .unwrap()
        .expect("the first part has a commit log")
        .topics;
    let part = split::part_path(&first, earlier);
    let mut b = Recorder::create(&part).unwrap();
    b.capture(
        std::slice::from_ref(&topic),
        &CaptureOptions {
            resume,
            ..options.clone()
        },
    )
    .unwrap();
    let fixed = split::repair_before(&first, earlier).unwrap();
    let (_, recovered) = &fixed[0];
    let recovered = recovered.as_ref().expect("the torn part was recovered");
    let mut last = 0;
    for k in 25..30 {
        last = publish(&mut w, k);
    }
    // Until the successor's commit log reaches the last entry published.
    wait_until("the successor committed the last entry", || {
        b.flush().unwrap();
        split::last_commit(&part)
            .unwrap()
            .and_then(|r| r.topics.get(&topic).copied())
            .is_some_and(|c| c.position == last)
    });
    let summary = b.finish().unwrap();
    let lost = summary.topics.iter().find(|t| t.topic == topic).unwrap().dropped;

    let seqs = recorded_sequences(&first, &topic);
    let counts = split::set_counts(&first).unwrap();
    let expected: Vec<u64> = (0..30).collect();
    assert_eq!(
        (seqs.clone(), lost),
        (expected, 0),
        "{kill:?}: every entry exactly once and none lost (recovered part: {recovered:?})"
    );
    assert_eq!(counts.get(&topic), Some(&30), "{kill:?}: the summary's count");
    match kill {
        // The second flush's chunk was cut off the first part: the successor recorded it again.
        Kill::AfterWrite => assert!(recovered.uncommitted_bytes > 0, "{recovered:?}"),
        // It stays in the first part: the successor resumed after it.
        Kill::AfterLogLine => assert_eq!(recovered.uncommitted_bytes, 0, "{recovered:?}"),
    }
    let per_part: BTreeMap<PathBuf, u64> = split::parts(&first)
        .into_iter()
        .map(|p| {
            let n = split::wire_counts(&p).unwrap().get(&topic).copied().unwrap_or(0);
            (p, n)
        })
        .collect();
    let in_first = per_part[&first];
    match kill {
        Kill::AfterWrite => assert_eq!(in_first, 10, "{per_part:?}"),
        Kill::AfterLogLine => assert_eq!(in_first, 20, "{per_part:?}"),
    }
    split::remove_parts(&first).unwrap();
    assert!(!split::commit_log_path(&first).exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_kill_after_a_flush_wrote_its_chunk_but_before_its_commit_records_each_entry_once() {
    killed_during_a_flush(Kill::AfterWrite, "w");
}

#[test]
fn a_kill_after_the_commit_log_line_but_before_the_reader_table_records_each_entry_once() {
    killed_during_a_flush(Kill::AfterLogLine, "l");
}
