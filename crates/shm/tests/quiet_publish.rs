//! `Loan::publish_quiet` + `Writer::wake_readers`: entries published without a wake-up are
//! visible at once to readers that look, sleeping readers get them after the wake-up, and the
//! sequence continues across both kinds of publish.

use std::time::{Duration, Instant};

use syncscan_core::Stamp;
use syncscan_shm::{FifoOptions, FifoReader, LatestReader, ReaderOptions, WriterOptions};

const WATCHDOG: Duration = Duration::from_secs(30);

fn topic(name: &str) -> String {
    format!("shmtest-quiet-{name}-{}", std::process::id())
}

#[test]
fn quiet_entries_are_visible_at_once_and_in_sequence() {
    let t = topic("visible");
    let _ = syncscan_shm::admin::remove(&t);
    let mut w = WriterOptions::new(&t).slots(16).capacity(64).create().unwrap();
    let mut fifo = FifoReader::open(&t, FifoOptions::default()).unwrap();
    let mut latest = LatestReader::open(&t, ReaderOptions::default()).unwrap();
    let mut seqs = Vec::new();
    for i in 0..3u8 {
        let mut loan = w.loan().unwrap();
        loan.buf_mut()[..8].fill(i);
        seqs.push(loan.publish_quiet(8, Stamp::from_nanos(i64::from(i))).unwrap());
    }
    let mut loan = w.loan().unwrap();
    loan.buf_mut()[..8].fill(9);
    seqs.push(loan.publish(8, Stamp::from_nanos(9)).unwrap());
    w.wake_readers();
    assert_eq!(seqs, [1, 2, 3, 4]);
    assert_eq!(w.written(), 4);
    for i in [0u8, 1, 2, 9] {
        let e = fifo
            .try_next()
            .unwrap()
            .expect("a quietly published entry is there at once");
        assert_eq!(e.bytes(), &[i; 8]);
    }
    assert!(fifo.try_next().unwrap().is_none());
    assert_eq!(latest.latest().unwrap().expect("newest").bytes(), &[9u8; 8]);
    drop(w);
    let _ = syncscan_shm::admin::remove(&t);
}

#[test]
fn a_sleeping_reader_gets_a_quiet_batch_after_the_wake_up() {
    let t = topic("sleeper");
    let _ = syncscan_shm::admin::remove(&t);
    let mut w = WriterOptions::new(&t).slots(16).capacity(64).create().unwrap();
    let mut fifo = FifoReader::open(&t, FifoOptions::default()).unwrap();
    let reader = std::thread::spawn(move || {
        let deadline = Instant::now() + WATCHDOG;
        let mut got = Vec::new();
        while got.len() < 5 && Instant::now() < deadline {
            if let Some(e) = fifo.next_timeout(Duration::from_secs(1)).unwrap() {
                got.push(e.bytes()[0]);
            }
        }
        got
    });
    for i in 0..5u8 {
        let mut loan = w.loan().unwrap();
        loan.buf_mut()[..8].fill(i);
        loan.publish_quiet(8, Stamp::from_nanos(0)).unwrap();
    }
    w.wake_readers();
    assert_eq!(reader.join().unwrap(), [0, 1, 2, 3, 4]);
    drop(w);
    let _ = syncscan_shm::admin::remove(&t);
}
