//! Bad segments: random bytes, a wrong version, a wrong layout, and scribbling under live
//! readers. Each gives an error naming the segment, never a panic or undefined behaviour.
#![cfg(not(loom))]

mod common;

use common::{publish_synthetic, topic, Cleanup};
use std::io::{Seek, SeekFrom, Write};
use syncscan_shm::*;

fn random_bytes(n: usize, mut x: u64) -> Vec<u8> {
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect()
}

fn scribble(topic: &str, offset: u64, bytes: &[u8]) {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(segment_path(topic))
        .unwrap();
    f.seek(SeekFrom::Start(offset)).unwrap();
    f.write_all(bytes).unwrap();
}

#[test]
fn random_segment_is_bad_magic_for_readers_and_writers() {
    let t = topic("random");
    let _c = Cleanup(t.clone());
    std::fs::write(segment_path(&t), random_bytes(64 * 1024, 7)).unwrap();
    let err = FifoReader::open(&t, FifoOptions::default()).unwrap_err();
    assert!(
        matches!(&err, ReaderOpenError::Open(SegmentOpenError::BadMagic { segment, .. }) if segment.ends_with(&t)),
        "{err}"
    );
    assert!(err.to_string().contains(&segment_path(&t)), "{err}");
    // Written with mode 0644: not a mode a writer creates, so not taken over at all.
    let err = WriterOptions::new(&t).create().unwrap_err();
    assert!(
        matches!(
            err,
            WriterOpenError::Open(SegmentOpenError::TakeoverRefused { mode: 0o644, .. })
        ),
        "{err}"
    );
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(segment_path(&t), std::fs::Permissions::from_mode(0o600)).unwrap();
    let err = WriterOptions::new(&t).create().unwrap_err();
    assert!(
        matches!(err, WriterOpenError::Open(SegmentOpenError::BadMagic { .. })),
        "{err}"
    );
    // Too short to hold a header.
    std::fs::write(segment_path(&t), [1u8; 100]).unwrap();
    assert!(matches!(
        admin::inspect(&t),
        Err(SegmentOpenError::LayoutMismatch { field: "file size", .. })
    ));
}

#[test]
fn wrong_version_and_layout_are_named() {
    let t = topic("version");
    let _c = Cleanup(t.clone());
    let _w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    scribble(&t, 8, &99u32.to_le_bytes());
    let err = LatestReader::open(&t, ReaderOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            ReaderOpenError::Open(SegmentOpenError::VersionMismatch {
                found: 99,
                expected: LAYOUT_VERSION,
                ..
            })
        ),
        "{err}"
    );
    scribble(&t, 8, &LAYOUT_VERSION.to_le_bytes());
    // slot_count is at offset 24: a segment claiming more slots than its size holds.
    scribble(&t, 24, &5u32.to_le_bytes());
    let err = SyncReader::open(&t, ReaderOptions::default()).unwrap_err();
    assert!(
        matches!(err, ReaderOpenError::Open(SegmentOpenError::LayoutMismatch { .. })),
        "{err}"
    );
    scribble(&t, 24, &100_000u32.to_le_bytes());
    let err = admin::inspect(&t).unwrap_err();
    assert!(
        matches!(
            err,
            SegmentOpenError::LayoutMismatch {
                field: "slot_count",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn scribbling_under_live_readers_is_an_error_not_ub() {
    let t = topic("scribble");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(8).capacity(256).create().unwrap();
    let mut fifo = FifoReader::open(
        &t,
        FifoOptions {
            spill: false,
            ..FifoOptions::default()
        },
    )
    .unwrap();
    let mut latest = LatestReader::open(&t, ReaderOptions::default()).unwrap();
    let mut sync = SyncReader::open(&t, ReaderOptions::default()).unwrap();
    for _ in 0..20 {
        publish_synthetic(&mut w, 200, false);
    }
    let len = std::fs::metadata(segment_path(&t)).unwrap().len() as usize;
    let mut corrupt = 0;
    for round in 0..50u64 {
        // Everything after the header: reader table, publish log, slot headers and data.
        scribble(&t, 4096, &random_bytes(len - 4096, round + 1));
        for _ in 0..20 {
            for r in [
                fifo.try_next().map(|e| e.map(|e| e.bytes().len())),
                latest.latest().map(|l| l.map(|l| l.bytes().len())),
                sync.try_next().map(|l| l.map(|l| l.bytes().len())),
            ] {
                match r {
                    Ok(Some(n)) => assert!(n <= 256),
                    Ok(None) => {}
                    Err(RecvError::Corrupt { segment, .. }) => {
                        assert!(segment.ends_with(&t));
                        corrupt += 1;
                    }
                    Err(e) => panic!("unexpected {e}"),
                }
            }
            // The writer neither panics nor blocks: it publishes or refuses.
            let _ = w.publish_bytes(&[7; 100], syncscan_core::Stamp::from_nanos(0));
        }
    }
    eprintln!("{corrupt} reads reported corruption");
    scribble(&t, 0, &random_bytes(64, 99));
    assert!(matches!(admin::inspect(&t), Err(SegmentOpenError::BadMagic { .. })));
}

#[test]
fn out_of_range_index_and_length_are_reported() {
    // Offsets from the documented layout for 8 slots of 256 B: reader table at 4096 (63 x 128 B),
    // publish log at 12160 (64 words), slots from 16384 with a stride of 64 + 256 B.
    const LOG: u64 = 12160;
    const SLOTS: u64 = 16384;
    const STRIDE: u64 = 320;
    // The newest-entry word, after the write sequence in the header's third 64-byte line.
    const NEWEST: u64 = 200;
    let t = topic("index");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(8).capacity(256).create().unwrap();
    let mut latest = LatestReader::open(&t, ReaderOptions::default()).unwrap();
    let mut fifo = FifoReader::open(&t, FifoOptions::default()).unwrap();
    let seq = publish_synthetic(&mut w, 200, false);
    let slot = latest.latest().unwrap().unwrap().slot();
    // The newest-entry word names slot 999 of 8; then (restored) the log entry does.
    for at in [NEWEST, LOG + 8 * (seq % 64)] {
        let good = (seq << 16) | u64::from(slot);
        scribble(&t, at, &((seq << 16) | 999).to_le_bytes());
        let err = if at == NEWEST {
            latest.latest().unwrap_err()
        } else {
            fifo.try_next().map(|e| e.is_some()).unwrap_err()
        };
        assert!(
            matches!(&err, RecvError::Corrupt { what, .. } if what.contains("slot 999")),
            "{err}"
        );
        scribble(&t, at, &good.to_le_bytes());
    }
    // Now the slot claims a length above its capacity.
    scribble(&t, SLOTS + STRIDE * u64::from(slot) + 24, &(1u64 << 40).to_le_bytes());
    let err = latest.latest().unwrap_err();
    assert!(
        matches!(&err, RecvError::Corrupt { what, .. } if what.contains("capacity")),
        "{err}"
    );
    assert!(err.to_string().contains(&segment_path(&t)), "{err}");
    // The failed reads released their leases: the writer can use every slot.
    drop(fifo);
    assert_eq!(w.busy_slots(), 0);
}

#[test]
fn scribbled_write_sequence_is_reported_not_looped_over() {
    // The notify block (write sequence first) is the header's third 64-byte line.
    const WRITE_SEQ: u64 = 192;
    let t = topic("wseq");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let mut fifo = FifoReader::open(&t, FifoOptions::default()).unwrap();
    publish_synthetic(&mut w, 32, false);
    scribble(&t, WRITE_SEQ, &u64::MAX.to_le_bytes());
    let err = fifo.try_next().unwrap_err();
    assert!(
        matches!(&err, RecvError::Corrupt { what, .. } if what.contains("write sequence")),
        "{err}"
    );
    // A huge but plausible lag is counted in one step, not entry by entry.
    scribble(&t, WRITE_SEQ, &(1u64 << 40).to_le_bytes());
    assert!(fifo.try_next().unwrap().is_none());
    assert!(fifo.dropped() >= (1 << 40) - 100);
}
