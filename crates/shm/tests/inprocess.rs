//! In-process behaviour of the writer and the three reader patterns.
#![cfg(not(loom))]

mod common;

use common::{eventually, publish_synthetic, topic, Cleanup};
use std::time::Duration;
use syncscan_shm::synthetic::verify;
use syncscan_shm::*;

const T: Duration = Duration::from_secs(5);

#[test]
fn fifo_gets_every_entry_in_order_zero_copy() {
    let t = topic("fifo");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(8).capacity(256).create().unwrap();
    let mut r = FifoReader::open(&t, FifoOptions::default()).unwrap();
    for i in 1..=100u64 {
        publish_synthetic(&mut w, 64, false);
        let e = r.next_timeout(T).unwrap().unwrap();
        assert_eq!(e.seq(), i);
        assert_eq!(verify(e.bytes()), Ok(i));
        assert!(e.is_zero_copy());
    }
    assert_eq!(r.dropped(), 0);
    assert_eq!(r.try_next().unwrap().map(|e| e.seq()), None);
}

#[test]
fn fifo_spills_when_behind_and_keeps_order() {
    let t = topic("spill");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(8).capacity(128).create().unwrap();
    let mut r = FifoReader::open(&t, FifoOptions::default()).unwrap();
    // The reader reads nothing while 200 entries go by: the spill thread copies them out.
    for _ in 0..200 {
        publish_synthetic(&mut w, 100, true);
    }
    let mut owned = 0;
    for i in 1..=200u64 {
        let e = r.next_timeout(T).unwrap().expect("entry");
        assert_eq!(e.seq(), i);
        assert_eq!(verify(e.bytes()), Ok(i));
        owned += usize::from(!e.is_zero_copy());
    }
    assert!(owned > 100, "most entries were spilled ({owned})");
    assert_eq!(r.dropped(), 0);
    assert_eq!(w.steals(), 0);
}

#[test]
fn fifo_losses_beyond_the_bound_are_counted() {
    let t = topic("bound");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(8).capacity(128).create().unwrap();
    let opts = FifoOptions {
        spill_limit: 0,
        ..FifoOptions::default()
    };
    let mut r = FifoReader::open(&t, opts).unwrap();
    for _ in 0..100 {
        publish_synthetic(&mut w, 100, true);
    }
    let mut got = Vec::new();
    while let Some(e) = r.try_next().unwrap() {
        assert_eq!(verify(e.bytes()), Ok(e.seq()));
        got.push(e.seq());
    }
    assert!(got.windows(2).all(|p| p[0] < p[1]), "in order");
    assert!(r.dropped() > 0, "losses are counted");
    assert_eq!(got.len() as u64 + r.dropped(), 100, "nothing silent");
    let info = admin::inspect(&t).unwrap();
    assert_eq!(info.readers[0].dropped, r.dropped());
}

#[test]
fn fifo_without_spill_counts_lapped_entries() {
    let t = topic("lap");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let opts = FifoOptions {
        spill: false,
        ..FifoOptions::default()
    };
    let mut r = FifoReader::open(&t, opts).unwrap();
    for _ in 0..20 {
        publish_synthetic(&mut w, 32, false);
    }
    let mut got = 0;
    while let Some(e) = r.try_next().unwrap() {
        assert_eq!(verify(e.bytes()), Ok(e.seq()));
        got += 1;
    }
    assert!(w.steals() > 0);
    assert_eq!(got + r.dropped(), 20);
}

#[test]
fn latest_returns_newest_and_leases_block_reuse() {
    let t = topic("latest");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(2).capacity(64).create().unwrap();
    let mut r = LatestReader::open(&t, ReaderOptions::default()).unwrap();
    assert!(r.latest().unwrap().is_none());
    publish_synthetic(&mut w, 32, false);
    let held = r.latest().unwrap().unwrap();
    assert_eq!(held.seq(), 1);
    // A second reader holding the same entry shares it (the same slot: the same physical
    // memory, mapped at another address by the second reader's own mapping).
    let mut r2 = LatestReader::open(&t, ReaderOptions::default()).unwrap();
    let shared = r2.latest().unwrap().unwrap();
    assert_eq!((shared.seq(), shared.slot()), (held.seq(), held.slot()));
    // With one of two slots leased, the writer keeps publishing into the other one.
    for _ in 0..10 {
        publish_synthetic(&mut w, 32, false);
    }
    assert_eq!(verify(held.bytes()), Ok(1));
    let newest = r.latest().unwrap().unwrap();
    assert_eq!(newest.seq(), 11);
    // Both slots leased: the writer refuses instead of overwriting or waiting.
    assert!(matches!(w.loan(), Err(LoanError::AllSlotsLeased { .. })));
    drop((held, shared, newest));
    publish_synthetic(&mut w, 32, false);
    assert_eq!(r.wait_newer(T).unwrap().unwrap().seq(), 12);
}

#[test]
fn sync_reader_is_woken_and_callback_thread_runs() {
    let t = topic("sync");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let mut r = SyncReader::open(&t, ReaderOptions::default()).unwrap();
    assert!(r.try_next().unwrap().is_none());
    let h = std::thread::spawn({
        let t = t.clone();
        move || {
            let mut r2 = SyncReader::open(
                &t,
                ReaderOptions {
                    wait: WaitMode::Spin,
                    ..Default::default()
                },
            )
            .unwrap();
            let l = r2.next_timeout(T).unwrap().unwrap();
            verify(l.bytes()).unwrap()
        }
    });
    eventually("second reader registered", T, || {
        admin::inspect(&t).unwrap().readers.len() == 2
    });
    publish_synthetic(&mut w, 32, false);
    assert_eq!(r.next_timeout(T).unwrap().unwrap().seq(), 1);
    assert_eq!(h.join().unwrap(), 1);

    let (tx, rx) = std::sync::mpsc::channel();
    let handle = r
        .spawn(move |l| {
            tx.send(verify(l.bytes()).unwrap()).unwrap();
            true
        })
        .unwrap();
    let mut seen = 0;
    while seen < 3 {
        publish_synthetic(&mut w, 32, false);
        seen = rx.recv_timeout(T).expect("callback ran");
    }
    let r = handle.stop();
    assert!(r.missed() <= 3);
}

#[test]
fn oversized_entry_is_refused() {
    let t = topic("big");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(2).capacity(100).create().unwrap();
    let err = w.publish_bytes(&[0; 101], syncscan_core::Stamp::from_nanos(0));
    assert!(matches!(
        err,
        Err(PublishError::TooLarge {
            len: 101,
            capacity: 100,
            ..
        })
    ));
    let loan = w.loan().unwrap();
    assert!(matches!(
        loan.publish(101, syncscan_core::Stamp::from_nanos(0)),
        Err(PublishError::TooLarge { .. })
    ));
    assert_eq!(w.written(), 0);
    assert_eq!(
        w.publish_bytes(&[1; 100], syncscan_core::Stamp::from_nanos(0)).unwrap(),
        1
    );
    let msg = w
        .publish_bytes(&[0; 101], syncscan_core::Stamp::from_nanos(0))
        .unwrap_err()
        .to_string();
    assert!(msg.contains(&t) && msg.contains("101"), "{msg}");
}

#[test]
fn closed_writer_is_reported_after_draining_and_takeover_continues() {
    let t = topic("close");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let mut r = FifoReader::open(&t, FifoOptions::default()).unwrap();
    publish_synthetic(&mut w, 32, false);
    drop(w);
    assert_eq!(r.next_timeout(T).unwrap().unwrap().seq(), 1);
    assert!(matches!(r.next_timeout(T), Err(RecvError::WriterClosed { .. })));
    assert_eq!(r.writer_status(), WriterStatus::Closed);
    // Same layout: the new writer takes the segment over and the reader continues.
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    assert_eq!(w.epoch(), 2);
    publish_synthetic(&mut w, 32, false);
    let e = r.next_timeout(T).unwrap().unwrap();
    assert_eq!((e.seq(), verify(e.bytes())), (2, Ok(2)));
    // Another layout while a reader is attached is refused.
    drop(e);
    drop(w);
    let err = WriterOptions::new(&t).slots(8).capacity(64).create().unwrap_err();
    assert!(matches!(err, WriterOpenError::IncompatibleTakeover { .. }), "{err}");
}

#[test]
fn second_live_writer_is_refused() {
    let t = topic("two");
    let _c = Cleanup(t.clone());
    let _w = WriterOptions::new(&t).create().unwrap();
    let err = WriterOptions::new(&t).create().unwrap_err();
    assert!(matches!(err, WriterOpenError::WriterAlive { .. }), "{err}");
}

#[test]
fn segment_is_private_by_default() {
    use std::os::unix::fs::PermissionsExt;
    let t = topic("mode");
    let _c = Cleanup(t.clone());
    let _w = WriterOptions::new(&t).create().unwrap();
    let mode = std::fs::metadata(segment_path(&t)).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o600);
    let t2 = topic("mode-group");
    let _c2 = Cleanup(t2.clone());
    let _w2 = WriterOptions::new(&t2).group_access(true).create().unwrap();
    let mode = std::fs::metadata(segment_path(&t2)).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o660);
}

#[test]
fn bad_topics_and_configs_are_refused() {
    assert!(matches!(
        WriterOptions::new("a/b").create(),
        Err(WriterOpenError::Open(SegmentOpenError::InvalidTopic { .. }))
    ));
    assert!(matches!(
        WriterOptions::new(topic("cfg")).slots(1).create(),
        Err(WriterOpenError::InvalidConfig { .. })
    ));
    assert!(matches!(
        FifoReader::open(&topic("none"), FifoOptions::default()),
        Err(ReaderOpenError::Open(SegmentOpenError::DoesNotExist { .. }))
    ));
}

/// Resident size in KiB of every mapping of `path` in this process, from /proc/self/smaps.
fn resident_kib_of_mappings(path: &str) -> Vec<u64> {
    let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap();
    let mut out = Vec::new();
    let mut inside = false;
    for line in smaps.lines() {
        let first = line.split_whitespace().next().unwrap_or("");
        if first.contains('-') && first.chars().all(|c| c.is_ascii_hexdigit() || c == '-') {
            inside = line.trim_end().ends_with(path);
        } else if inside && first == "Rss:" {
            out.push(line.split_whitespace().nth(1).unwrap().parse().unwrap());
        }
    }
    out
}

#[test]
fn writer_and_reader_map_every_page_at_open() {
    // Page faults in the first pass through the ring would cost ~0.5 ms per 1.35 MB entry:
    // the writer populates its mapping at creation, a reader maps the pages when it attaches.
    let t = topic("populate");
    let _c = Cleanup(t.clone());
    let (slots, capacity) = (4u32, 1_351_680usize);
    let w = WriterOptions::new(&t).slots(slots).capacity(capacity).create().unwrap();
    let data_kib = (slots as u64 * capacity as u64) / 1024;
    let path = segment_path(&t);
    let before = resident_kib_of_mappings(&path);
    assert_eq!(before.len(), 1, "one mapping (the writer's): {before:?}");
    assert!(
        before[0] >= data_kib,
        "writer mapping resident {} KiB < slots {data_kib} KiB",
        before[0]
    );
    let r = LatestReader::open(&t, ReaderOptions::default()).unwrap();
    let both = resident_kib_of_mappings(&path);
    assert_eq!(both.len(), 2, "writer and reader mappings: {both:?}");
    assert!(
        both.iter().all(|&k| k >= data_kib),
        "resident KiB {both:?} < slots {data_kib} KiB"
    );
    drop(r);
    drop(w);
}

#[test]
fn owned_loan_publishes_abandons_and_gives_the_writer_back() {
    let t = topic("owned");
    let _c = Cleanup(t.clone());
    let w = WriterOptions::new(&t).slots(2).capacity(64).create().unwrap();
    let mut r = FifoReader::open(&t, FifoOptions::default()).unwrap();

    // Published: the reader gets the bytes, the writer comes back and continues the sequence.
    let mut loan = w.into_loan().unwrap();
    assert_eq!((loan.seq(), loan.capacity()), (1, 64));
    loan.buf_mut()[..5].copy_from_slice(b"hello");
    let (w, seq) = loan.publish(5, syncscan_core::Stamp(7));
    assert_eq!(seq.unwrap(), 1);
    let e = r.next_timeout(T).unwrap().unwrap();
    assert_eq!(
        (e.seq(), e.bytes(), e.stamp()),
        (1, &b"hello"[..], syncscan_core::Stamp(7))
    );
    drop(e);

    // Abandoned: nothing is published, and the slot is free again (2 slots, 3 loans).
    let mut loan = w.into_loan().unwrap();
    loan.buf_mut()[0] = 1;
    let w = loan.abandon();
    assert_eq!(w.written(), 1);
    let loan = w.into_loan().unwrap();
    // Too large: refused, the writer comes back, nothing published.
    let (w, err) = loan.publish(65, syncscan_core::Stamp(8));
    assert!(matches!(err, Err(PublishError::TooLarge { len: 65, .. })), "{err:?}");
    assert_eq!(w.written(), 1);
    assert!(r.try_next().unwrap().is_none());

    // Dropping an open loan abandons its slot and closes the writer.
    let loan = w.into_loan().unwrap();
    drop(loan);
    assert!(matches!(r.next_timeout(T), Err(RecvError::WriterClosed { .. })));
}
