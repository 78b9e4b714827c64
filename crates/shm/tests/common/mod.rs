//! Helpers shared by the integration tests (included with `mod common;`).
#![allow(dead_code)]

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// A topic name unique to this process and call.
pub fn topic(name: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "test-{name}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Removes the topic's segment when dropped.
pub struct Cleanup(pub String);

impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = syncscan_shm::admin::remove(&self.0);
    }
}

/// Polls `cond` until it holds; panics after `limit` (a watchdog, not a timing assertion).
pub fn eventually(what: &str, limit: Duration, mut cond: impl FnMut() -> bool) -> Duration {
    let t0 = Instant::now();
    while !cond() {
        assert!(t0.elapsed() < limit, "watchdog: {what} did not happen within {limit:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
    t0.elapsed()
}

/// Publishes a synthetic payload of `len` bytes numbered with its sequence number. With `pace`,
/// uses [`syncscan_shm::Writer::loan_lossless`] and retries while a fifo reader is a whole ring
/// behind (the application's choice of backpressure; the writer itself never blocks).
pub fn publish_synthetic(w: &mut syncscan_shm::Writer, len: usize, pace: bool) -> u64 {
    let t0 = Instant::now();
    loop {
        let loan = if pace { w.loan_lossless() } else { w.loan() };
        let mut loan = match loan {
            Ok(l) => l,
            Err(syncscan_shm::LoanError::FifoReaderBehind { .. }) if t0.elapsed() < Duration::from_secs(30) => {
                std::thread::yield_now();
                continue;
            }
            Err(e) => panic!("{e}"),
        };
        let seq = loan.seq();
        syncscan_shm::synthetic::fill(&mut loan.buf_mut()[..len], seq);
        let got = loan
            .publish(len, syncscan_core::Stamp::from_nanos(seq as i64))
            .expect("publish");
        assert_eq!(got, seq);
        return seq;
    }
}
