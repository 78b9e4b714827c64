//! Writers and readers in separate processes: the test binary re-executes itself with
//! `SYNCSCAN_SHM_HELPER` set, and the `helper` test then plays one role and exits.
//!
//! Every wait has a watchdog; nothing asserts how long anything took.
#![cfg(not(loom))]

mod common;

use common::{eventually, publish_synthetic, topic, Cleanup};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use syncscan_shm::synthetic::verify;
use syncscan_shm::*;

const ENV: &str = "SYNCSCAN_SHM_HELPER";
const WATCHDOG: Duration = Duration::from_secs(240);

/// Entry point of the helper processes (does nothing in a normal test run).
#[test]
fn helper() {
    let Ok(spec) = std::env::var(ENV) else {
        return;
    };
    let a: Vec<String> = spec.split_whitespace().map(str::to_owned).collect();
    let n = |i: usize| a[i].parse::<u64>().unwrap();
    let t = a[1].clone();
    match a[0].as_str() {
        "writer" => role_writer(&t, n(2), n(3) as usize, n(4) as u32, n(5) as usize),
        "fifo" => role_fifo(&t),
        "sync" => role_sync(&t),
        "latest" => role_latest(&t),
        "hold" => role_hold(&t),
        "forever" => role_forever(&t, n(2) as usize, n(3) as u32),
        "readn" => role_readn(&t, n(2)),
        r => panic!("unknown role {r}"),
    }
    std::process::exit(0);
}

fn role_writer(t: &str, count: u64, bytes: usize, slots: u32, readers: usize) {
    let mut w = WriterOptions::new(t).slots(slots).capacity(bytes).create().unwrap();
    eventually("readers attached", WATCHDOG, || {
        admin::inspect(t).unwrap().readers.len() >= readers
    });
    for _ in 0..count {
        publish_synthetic(&mut w, bytes, true);
    }
    println!("RESULT writer steals={}", w.steals());
}

fn attach(t: &str) {
    wait_for_segment(t, WATCHDOG).unwrap();
}

fn role_fifo(t: &str) {
    attach(t);
    let mut r = FifoReader::open(t, FifoOptions::default()).unwrap();
    let (mut got, mut bad, mut disorder, mut expect, mut shared) = (0u64, 0u64, 0u64, 1u64, 0u64);
    loop {
        match r.next_timeout(WATCHDOG) {
            Ok(Some(e)) => {
                if verify(e.bytes()) != Ok(e.seq()) {
                    bad += 1;
                }
                if e.seq() != expect {
                    disorder += 1;
                }
                shared += u64::from(e.is_zero_copy());
                expect = e.seq() + 1;
                got += 1;
            }
            Err(RecvError::WriterClosed { .. }) => break,
            other => panic!("fifo reader: {other:?}"),
        }
    }
    println!(
        "RESULT fifo got={got} bad={bad} disorder={disorder} dropped={} zero_copy={shared} last={}",
        r.dropped(),
        expect - 1
    );
}

fn role_sync(t: &str) {
    attach(t);
    let mut r = SyncReader::open(t, ReaderOptions::default()).unwrap();
    let (mut got, mut bad, mut disorder, mut last) = (0u64, 0u64, 0u64, 0u64);
    loop {
        match r.next_timeout(WATCHDOG) {
            Ok(Some(l)) => {
                if verify(l.bytes()) != Ok(l.seq()) {
                    bad += 1;
                }
                if l.seq() <= last {
                    disorder += 1;
                }
                last = l.seq();
                got += 1;
            }
            Err(RecvError::WriterClosed { .. }) => break,
            other => panic!("sync reader: {other:?}"),
        }
    }
    println!(
        "RESULT sync got={got} bad={bad} disorder={disorder} missed={}",
        r.missed()
    );
}

fn role_latest(t: &str) {
    attach(t);
    let mut r = LatestReader::open(t, ReaderOptions::default()).unwrap();
    let (mut got, mut bad, mut disorder, mut last) = (0u64, 0u64, 0u64, 0u64);
    loop {
        match r.wait_newer(WATCHDOG) {
            Ok(Some(l)) => {
                if verify(l.bytes()) != Ok(l.seq()) {
                    bad += 1;
                }
                if l.seq() <= last {
                    disorder += 1;
                }
                last = l.seq();
                got += 1;
            }
            Err(RecvError::WriterClosed { .. }) => break,
            other => panic!("latest reader: {other:?}"),
        }
    }
    println!("RESULT latest got={got} bad={bad} disorder={disorder} missed=0");
}

fn role_hold(t: &str) {
    attach(t);
    let mut r = LatestReader::open(t, ReaderOptions::default()).unwrap();
    let l = r.wait_newer(WATCHDOG).unwrap().unwrap();
    println!("HOLDING seq={} slot={}", l.seq(), l.slot());
    std::thread::sleep(WATCHDOG);
}

fn role_forever(t: &str, bytes: usize, slots: u32) {
    let mut w = WriterOptions::new(t).slots(slots).capacity(bytes).create().unwrap();
    println!("STARTED epoch={} written={}", w.epoch(), w.written());
    let t0 = Instant::now();
    while t0.elapsed() < WATCHDOG {
        publish_synthetic(&mut w, bytes, true);
        if w.written() % 64 == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// Reads `count` entries with a fifo reader, then closes it (before the writer) and exits.
fn role_readn(t: &str, count: u64) {
    attach(t);
    let mut r = FifoReader::open(t, FifoOptions::default()).unwrap();
    println!("OPENED readers=1");
    for _ in 0..count {
        r.next_timeout(WATCHDOG).unwrap().expect("entry");
    }
    drop(r);
    println!("CLOSED count={count}");
}

/// A helper process; killed on drop if still running.
struct Helper {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
}

impl Helper {
    fn spawn(spec: &str) -> Helper {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "helper", "--nocapture", "--test-threads=1"])
            .env(ENV, spec)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Helper { child, lines }
    }

    /// The first line starting with `prefix`, as `key=value` pairs.
    fn line(&self, prefix: &str) -> Vec<(String, u64)> {
        let deadline = Instant::now() + WATCHDOG;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let l = self
                .lines
                .recv_timeout(left)
                .unwrap_or_else(|_| panic!("watchdog: no {prefix:?} line from helper"));
            // The harness prints "test helper ... " without a newline before our output.
            if let Some(rest) = l.find(prefix).map(|i| &l[i + prefix.len()..]) {
                return rest
                    .split_whitespace()
                    .filter_map(|kv| kv.split_once('='))
                    .filter_map(|(k, v)| Some((k.to_owned(), v.parse().ok()?)))
                    .collect();
            }
        }
    }

    fn wait(&mut self) {
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                assert!(st.success(), "helper failed: {st}");
                return;
            }
            assert!(t0.elapsed() < WATCHDOG, "watchdog: helper did not exit");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn kill9(&mut self) {
        // SAFETY: sending SIGKILL to our own child, whose pid is valid until we reap it.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGKILL) };
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn get(kv: &[(String, u64)], k: &str) -> u64 {
    kv.iter()
        .find(|(n, _)| n == k)
        .map(|(_, v)| *v)
        .unwrap_or_else(|| panic!("no {k}"))
}

#[test]
fn one_writer_five_readers_100k_entries() {
    let t = topic("mp");
    let _c = Cleanup(t.clone());
    const COUNT: u64 = 100_000;
    let mut writer = Helper::spawn(&format!("writer {t} {COUNT} 256 256 5"));
    let mut readers: Vec<(&str, Helper)> = ["fifo", "fifo", "sync", "latest", "sync"]
        .into_iter()
        .map(|p| (p, Helper::spawn(&format!("{p} {t}"))))
        .collect();
    let w = writer.line("RESULT writer");
    writer.wait();
    for (p, h) in &mut readers {
        let r = h.line(&format!("RESULT {p}"));
        h.wait();
        eprintln!("{p}: {r:?}");
        assert_eq!(get(&r, "bad"), 0, "{p} saw a torn or corrupt entry");
        assert_eq!(get(&r, "disorder"), 0, "{p} saw entries out of order");
        match *p {
            "fifo" => {
                assert_eq!(get(&r, "got"), COUNT, "fifo got every entry");
                assert_eq!(get(&r, "last"), COUNT);
                assert_eq!(get(&r, "dropped"), 0);
            }
            _ => assert!(get(&r, "got") > 0),
        }
        if *p == "sync" {
            assert_eq!(get(&r, "got") + get(&r, "missed"), COUNT, "sync: seen + missed = all");
        }
    }
    assert_eq!(get(&w, "steals"), 0);
}

#[test]
fn killed_readers_leases_are_reclaimed() {
    let t = topic("kill-reader");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(2).capacity(64).create().unwrap();
    let mut survivor = Helper::spawn(&format!("fifo {t}"));
    eventually("fifo reader attached", WATCHDOG, || {
        admin::inspect(&t).unwrap().readers.len() == 1
    });

    publish_synthetic(&mut w, 64, false);
    let mut a = Helper::spawn(&format!("hold {t}"));
    assert_eq!(get(&a.line("HOLDING"), "seq"), 1);
    publish_synthetic(&mut w, 64, true);
    let mut b = Helper::spawn(&format!("hold {t}"));
    assert_eq!(get(&b.line("HOLDING"), "seq"), 2);
    // Both slots are leased by live readers: the writer refuses, it does not wait.
    eventually("survivor released its leases", WATCHDOG, || {
        admin::inspect(&t)
            .unwrap()
            .readers
            .iter()
            .all(|r| r.consumed >= 2 || r.pattern != Some(Pattern::Fifo))
    });
    assert!(matches!(w.loan(), Err(LoanError::AllSlotsLeased { .. })));

    // kill -9 both holders; `a` stays an unreaped zombie for a while, which counts as dead.
    a.kill9();
    b.kill9();
    let _ = b.child.wait();
    let took = eventually("dead readers' leases reclaimed", WATCHDOG, || w.busy_slots() == 0);
    eprintln!("leases of killed readers reclaimed after {took:?}");
    for _ in 3..=50 {
        publish_synthetic(&mut w, 64, true);
    }
    drop(w);
    let r = survivor.line("RESULT fifo");
    survivor.wait();
    assert_eq!((get(&r, "got"), get(&r, "bad"), get(&r, "disorder")), (50, 0, 0));
    drop(a);
}

#[test]
fn killed_writer_is_reported_and_restart_is_picked_up() {
    let t = topic("kill-writer");
    let _c = Cleanup(t.clone());
    let mut w1 = Helper::spawn(&format!("forever {t} 128 16"));
    assert_eq!(get(&w1.line("STARTED"), "epoch"), 1);
    let mut r = FifoReader::open(&t, FifoOptions::default()).unwrap();
    let mut expect = None;
    let mut check = |e: &Entry| {
        assert_eq!(verify(e.bytes()), Ok(e.seq()), "checksum");
        if let Some(x) = expect {
            assert_eq!(e.seq(), x, "no gap, no reordering");
        }
        expect = Some(e.seq() + 1);
    };
    for _ in 0..300 {
        check(&r.next_timeout(WATCHDOG).unwrap().expect("entry"));
    }
    w1.kill9();
    // Drain what the dead writer published; then the distinct state is reported.
    let t0 = Instant::now();
    let dead_pid = loop {
        match r.next_timeout(Duration::from_secs(1)) {
            Ok(Some(e)) => check(&e),
            Ok(None) => {}
            Err(RecvError::WriterDead { pid, .. }) => break pid,
            Err(e) => panic!("{e}"),
        }
        assert!(t0.elapsed() < WATCHDOG, "watchdog: writer death not reported");
    };
    assert_eq!(dead_pid, u64::from(w1.child.id()));
    assert!(matches!(r.writer_status(), WriterStatus::Dead { .. }));

    let mut w2 = Helper::spawn(&format!("forever {t} 128 16"));
    assert_eq!(get(&w2.line("STARTED"), "epoch"), 2);
    for _ in 0..300 {
        let e = loop {
            match r.next_timeout(WATCHDOG) {
                Ok(Some(e)) => break e,
                Err(RecvError::WriterDead { .. }) => std::thread::sleep(Duration::from_millis(5)),
                other => panic!("{other:?}"),
            }
        };
        check(&e);
    }
    assert!(matches!(r.writer_status(), WriterStatus::Alive { epoch: 2, .. }));
    assert_eq!(r.dropped(), 0);
    w2.kill9();
}

/// Whether the topic's segment name still exists in /dev/shm.
fn segment_exists(t: &str) -> bool {
    std::path::Path::new(&segment_path(t)).exists()
}

#[test]
fn writer_closing_first_the_last_reader_removes_the_segment() {
    let t = topic("close-wfirst");
    let _c = Cleanup(t.clone());
    let mut w = Helper::spawn(&format!("writer {t} 20 64 4 1"));
    wait_for_segment(&t, WATCHDOG).unwrap();
    let mut r = FifoReader::open(&t, FifoOptions::default()).unwrap();
    let mut got = 0;
    loop {
        match r.next_timeout(WATCHDOG) {
            Ok(Some(_)) => got += 1,
            Err(RecvError::WriterClosed { .. }) => break,
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(got, 20);
    w.wait();
    assert!(segment_exists(&t), "a reader is still attached: the segment stays");
    assert!(matches!(r.writer_status(), WriterStatus::Closed));
    drop(r);
    assert!(
        !segment_exists(&t),
        "the last reader out must remove the closed segment"
    );
}

#[test]
fn reader_closing_first_the_writer_removes_the_segment() {
    let t = topic("close-rfirst");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let mut r = Helper::spawn(&format!("readn {t} 5"));
    r.line("OPENED");
    for _ in 0..5 {
        publish_synthetic(&mut w, 64, true);
    }
    r.line("CLOSED");
    r.wait();
    assert!(segment_exists(&t));
    drop(w);
    assert!(!segment_exists(&t), "the writer closing last must remove the segment");
}

#[test]
fn killed_writer_the_last_reader_removes_the_segment() {
    let t = topic("close-wkilled");
    let _c = Cleanup(t.clone());
    let mut w = Helper::spawn(&format!("forever {t} 64 8"));
    w.line("STARTED");
    let r = SyncReader::open(&t, ReaderOptions::default()).unwrap();
    w.kill9();
    let _ = w.child.wait();
    eventually("writer reported dead", WATCHDOG, || {
        matches!(r.writer_status(), WriterStatus::Dead { .. })
    });
    assert!(segment_exists(&t));
    drop(r);
    assert!(
        !segment_exists(&t),
        "the last reader out must remove a dead writer's segment"
    );
}

#[test]
fn killed_reader_the_closing_writer_removes_the_segment() {
    let t = topic("close-rkilled");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let mut r = Helper::spawn(&format!("hold {t}"));
    publish_synthetic(&mut w, 64, false);
    r.line("HOLDING");
    r.kill9();
    let _ = r.child.wait();
    publish_synthetic(&mut w, 64, false);
    drop(w);
    assert!(!segment_exists(&t), "a killed reader must not keep the segment");
}

#[test]
fn writer_and_reader_closing_in_process_leave_no_segment() {
    for writer_first in [true, false] {
        let t = topic("close-inproc");
        let _c = Cleanup(t.clone());
        let w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
        let r = LatestReader::open(&t, ReaderOptions::default()).unwrap();
        if writer_first {
            drop(w);
            assert!(segment_exists(&t));
            drop(r);
        } else {
            drop(r);
            assert!(segment_exists(&t));
            drop(w);
        }
        assert!(!segment_exists(&t), "writer_first={writer_first}: segment left");
    }
}

#[test]
fn killed_writer_is_seen_by_waits_shorter_than_the_check_period() {
    // A caller waiting in short slices (the Python bindings wait in 20 ms chunks to see
    // signals) must still get WriterDead: the liveness check period spans calls.
    let t = topic("dead-short-waits");
    let _c = Cleanup(t.clone());
    let mut w = Helper::spawn(&format!("forever {t} 64 8"));
    w.line("STARTED");
    let mut r = SyncReader::open(&t, ReaderOptions::default()).unwrap();
    w.kill9();
    let _ = w.child.wait();
    let started = Instant::now();
    loop {
        match r.next_timeout(Duration::from_millis(5)) {
            Err(RecvError::WriterDead { .. }) => break,
            Ok(_) => {}
            other => panic!("{other:?}"),
        }
        assert!(
            started.elapsed() < WATCHDOG,
            "a dead writer never reported to 5 ms waits"
        );
    }
}
