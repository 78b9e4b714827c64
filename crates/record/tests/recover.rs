//! `split::recover` on torn MCAP files: a recording cut at every chunk boundary and inside
//! chunks becomes a valid MCAP (summary, statistics, indexes) holding exactly the messages whose
//! record was complete before the cut, in order; and the split-set helpers.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::PathBuf;

use syncscan_record::split::{self, RecoverError};
use syncscan_record::{recover, WIRE_CHANNEL_PREFIX, WIRE_ENCODING};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("syncscan-recover-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The payload of message `k`: unique bytes, so that its position in the file is findable.
fn payload(k: u32) -> Vec<u8> {
    let mut p = format!("entry-{k:06}-").into_bytes();
    p.resize(40 + (k as usize % 7) * 3, b'x' ^ (k as u8));
    p
}

/// A recording of `n` messages on two raw wire channels, in small uncompressed chunks.
fn recording_bytes(n: u32) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(2048))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w.add_schema("syncscan.Wire", "", b"").unwrap();
    let mut ids = Vec::new();
    for t in ["a.lsp", "a.tracker"] {
        let md = BTreeMap::from([("syncscan.topic".to_string(), t.to_string())]);
        ids.push(
            w.add_channel(schema, &format!("{WIRE_CHANNEL_PREFIX}{t}"), WIRE_ENCODING, &md)
                .unwrap(),
        );
    }
    for k in 0..n {
        let header = mcap::records::MessageHeader {
            channel_id: ids[(k % 3 == 0) as usize],
            sequence: k,
            log_time: 1_000_000 + u64::from(k) * 1000,
            publish_time: 1_000_000 + u64::from(k) * 1000,
        };
        w.write_to_known_channel(&header, &payload(k)).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// The messages of a complete file, checked by the strict reader.
fn messages(bytes: &[u8]) -> Vec<(u32, Vec<u8>)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.sequence, m.data.into_owned())
        })
        .collect()
}

#[test]
fn a_file_cut_anywhere_keeps_exactly_its_complete_messages() {
    let n = 400;
    let full = recording_bytes(n);
    let summary = mcap::Summary::read(&full).unwrap().unwrap();
    assert!(
        summary.chunk_indexes.len() > 10,
        "{} chunks",
        summary.chunk_indexes.len()
    );
    // Where each message's record ends in the file (its data is the record's last field).
    let ends: Vec<usize> = (0..n)
        .map(|k| {
            let p = payload(k);
            find(&full, &p).unwrap() + p.len()
        })
        .collect();
    let mut cuts = Vec::new();
    for c in &summary.chunk_indexes {
        let (start, len) = (c.chunk_start_offset as usize, c.chunk_length as usize);
        // At the boundaries, just inside the chunk header, and inside the records.
        cuts.extend([
            start,
            start + 1,
            start + 40,
            start + len / 3,
            start + len / 2,
            start + len - 1,
            start + len,
        ]);
    }
    // The summary section and footer torn too.
    let data_end = summary
        .chunk_indexes
        .last()
        .map(|c| (c.chunk_start_offset + c.chunk_length) as usize)
        .unwrap();
    cuts.extend([data_end + 5, full.len() - 9, full.len() - 1]);
    let dir = scratch("cuts");
    let (torn, fixed) = (dir.join("torn.mcap"), dir.join("fixed.mcap"));
    let all = messages(&full);
    for cut in cuts {
        std::fs::write(&torn, &full[..cut]).unwrap();
        let r = recover(&torn, &fixed).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        let expected = ends.iter().filter(|&&e| e <= cut).count();
        assert_eq!(r.messages as usize, expected, "cut at {cut} of {}", full.len());
        assert!(
            r.torn.is_some() && !r.was_complete,
            "cut at {cut} of {}: {r:?}",
            full.len()
        );
        let out = std::fs::read(&fixed).unwrap();
        assert!(mcap::Summary::read(&out).unwrap().is_some(), "cut at {cut}: a summary");
        let got = messages(&out);
        assert_eq!(got[..], all[..expected], "cut at {cut}: the first messages, in order");
        // The per-topic counts agree with the recovered file's statistics.
        assert_eq!(
            split::wire_counts(&fixed).unwrap().values().sum::<u64>(),
            expected as u64
        );
        assert_eq!(r.topics.values().sum::<u64>(), expected as u64);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_complete_file_is_kept_whole_and_in_place_recovery_works() {
    let full = recording_bytes(50);
    let dir = scratch("whole");
    let f = dir.join("rec.mcap");
    std::fs::write(&f, &full).unwrap();
    assert!(split::is_complete(&f).unwrap());
    let r = recover(&f, &f).unwrap();
    assert!(r.was_complete && r.torn.is_none());
    assert_eq!(r.messages, 50);
    assert_eq!(
        r.topics,
        BTreeMap::from([("a.lsp".into(), 33), ("a.tracker".into(), 17)])
    );
    assert_eq!(messages(&std::fs::read(&f).unwrap()), messages(&full));
    // Torn in place, then repaired as part of a set.
    std::fs::write(&f, &full[..full.len() / 2]).unwrap();
    assert!(!split::is_complete(&f).unwrap());
    let fixed = split::repair_set(&f).unwrap();
    assert_eq!(fixed.len(), 1);
    assert!(fixed[0].1.as_ref().is_some_and(|r| r.messages > 0 && r.messages < 50));
    assert!(split::is_complete(&f).unwrap());
    // No stray temporary file is left beside it.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn what_is_not_an_mcap_is_refused_by_name() {
    let dir = scratch("bad");
    let f = dir.join("x.mcap");
    std::fs::write(&f, b"hello, not a recording").unwrap();
    let e = recover(&f, &dir.join("y.mcap")).unwrap_err();
    assert!(matches!(e, RecoverError::NotMcap { .. }), "{e}");
    assert!(e.to_string().contains("x.mcap"), "{e}");
    let e = recover(&dir.join("missing.mcap"), &dir.join("y.mcap")).unwrap_err();
    assert!(matches!(e, RecoverError::Io { .. }), "{e}");
    assert!(!dir.join("y.mcap").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn split_parts_are_named_listed_and_counted_across_the_set() {
    let dir = scratch("set");
    let first = dir.join("recording.mcap");
    assert_eq!(split::part_path(&first, 0), first);
    assert_eq!(split::part_path(&first, 2), dir.join("recording_2.mcap"));
    assert_eq!(split::next_part(&first), first);
    std::fs::write(&first, recording_bytes(30)).unwrap();
    assert_eq!(split::next_part(&first), dir.join("recording_1.mcap"));
    std::fs::write(dir.join("recording_1.mcap"), recording_bytes(12)).unwrap();
    // A gap ends the set: part 3 without part 2 is not part of it.
    std::fs::write(dir.join("recording_3.mcap"), recording_bytes(5)).unwrap();
    assert_eq!(split::parts(&first).len(), 2);
    let counts = split::set_counts(&first).unwrap();
    assert_eq!(counts.values().sum::<u64>(), 42);
    split::remove_parts(&first).unwrap();
    assert!(split::parts(&first).is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_part_torn_before_its_first_record_becomes_an_empty_recording_and_the_set_stays_whole() {
    // A recorder killed before it wrote anything (empty file) or within the magic.
    let dir = scratch("empty");
    let first = dir.join("recording.mcap");
    std::fs::write(&first, recording_bytes(7)).unwrap();
    let empty = dir.join("recording_1.mcap");
    std::fs::write(&empty, b"").unwrap();
    let cut = dir.join("recording_2.mcap");
    std::fs::write(&cut, &mcap::MAGIC[..3]).unwrap();
    std::fs::write(dir.join("recording_3.mcap"), recording_bytes(4)).unwrap();
    let fixed = split::repair_set(&first).unwrap();
    assert_eq!(fixed.len(), 4);
    for p in [&empty, &cut] {
        let r = fixed
            .iter()
            .find(|(q, _)| q == p)
            .unwrap()
            .1
            .clone()
            .expect("recovered");
        assert_eq!((r.messages, r.was_complete), (0, false), "{r:?}");
        assert!(split::is_complete(p).unwrap(), "{} is a valid MCAP now", p.display());
    }
    assert_eq!(split::set_counts(&first).unwrap().values().sum::<u64>(), 11);
    // Garbage in one part is an error naming it, and the parts after it are repaired anyway.
    std::fs::write(&empty, b"hello, not a recording").unwrap();
    let torn = recording_bytes(6);
    std::fs::write(dir.join("recording_3.mcap"), &torn[..torn.len() - 30]).unwrap();
    let e = split::repair_set(&first).unwrap_err();
    assert!(e.to_string().contains("recording_1.mcap"), "{e}");
    assert!(split::is_complete(&dir.join("recording_3.mcap")).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_cancelled_recovery_leaves_the_part_as_it_was_and_no_temporary_file() {
    let dir = scratch("cancel");
    let first = dir.join("recording.mcap");
    let whole = recording_bytes(50);
    let torn = &whole[..whole.len() - 30];
    std::fs::write(&first, torn).unwrap();
    // What a recovery killed midway leaves (no process has that pid).
    let stale = dir.join(".recording.mcap.recover-999999999");
    std::fs::write(&stale, b"half a recovery").unwrap();
    let temporaries = || {
        std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(".recording.mcap.recover-"))
            .count()
    };
    let cancel = std::sync::atomic::AtomicBool::new(true);
    let e = split::recover_cancellable(&first, &first, &cancel).unwrap_err();
    assert!(matches!(e, RecoverError::Cancelled { .. }), "{e}");
    assert!(e.to_string().contains("recording.mcap"), "{e}");
    assert_eq!(std::fs::read(&first).unwrap(), torn, "the part is untouched");
    assert_eq!(temporaries(), 0, "neither its own temporary nor the dead one's is left");
    let e = split::repair_before_cancellable(&first, 1, &cancel).unwrap_err();
    assert!(matches!(e, RecoverError::Cancelled { .. }), "{e}");
    // Not cancelled, the same part is repaired.
    let fixed = split::repair_set(&first).unwrap();
    assert!(!fixed[0].1.as_ref().expect("recovered").was_complete);
    assert!(split::is_complete(&first).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}
