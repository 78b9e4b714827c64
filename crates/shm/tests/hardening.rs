//! Other users' segments and named fifo readers that resume, across processes: the test binary
//! re-executes itself with `SYNCSCAN_SHM_HARDENING` set (as user `nobody` through `setpriv`
//! for the ownership tests), and the `helper` test then plays one role and exits.
//!
//! Every wait has a watchdog; nothing asserts how long anything took.
#![cfg(not(loom))]

mod common;

use common::{eventually, publish_synthetic, topic, Cleanup};
use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use syncscan_core::Stamp;
use syncscan_shm::synthetic::verify;
use syncscan_shm::*;

const ENV: &str = "SYNCSCAN_SHM_HARDENING";
const WATCHDOG: Duration = Duration::from_secs(240);
const NOBODY: u32 = 65534;

/// Held by the tests that set or depend on the process-wide trust list (tests run in threads
/// of one process).
static PROCESS_TRUST: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    PROCESS_TRUST.lock().unwrap_or_else(|p| p.into_inner())
}

/// Entry point of the helper processes (does nothing in a normal test run).
#[test]
fn helper() {
    let Ok(spec) = std::env::var(ENV) else {
        return;
    };
    let a: Vec<String> = spec.split_whitespace().map(str::to_owned).collect();
    match a[0].as_str() {
        "abandon" => role_abandon(&a[1], u32::from_str_radix(&a[2], 8).unwrap()),
        "named" => role_named(&a[1], &a[2], a[3].parse().unwrap()),
        r => panic!("unknown role {r}"),
    }
    std::process::exit(0);
}

/// Creates a writer, publishes one entry, sets the file's mode and exits without closing (as
/// after `kill -9`): the segment stays, with a dead writer.
fn role_abandon(t: &str, mode: u32) {
    let mut w = WriterOptions::new(t).slots(4).capacity(64).create().unwrap();
    w.publish_bytes(b"from another user", Stamp::from_nanos(1)).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(segment_path(t), std::fs::Permissions::from_mode(mode)).unwrap();
    std::mem::forget(w);
    println!("ABANDONED");
}

/// A named fifo reader: prints every entry it gets (`GOT seq ok`), stops reading after
/// `limit` entries (0: until the writer closes) and then waits to be killed.
fn role_named(t: &str, name: &str, limit: u64) {
    wait_for_segment(t, WATCHDOG).unwrap();
    let mut r = FifoReader::open_named(t, name, FifoOptions::default()).unwrap();
    println!("OPENED resumed={}", r.resumed_after().map_or(-1, |s| s as i64));
    let mut got = 0;
    loop {
        match r.next_timeout(WATCHDOG) {
            Ok(Some(e)) => {
                println!("GOT {} {}", e.seq(), verify(e.bytes()) == Ok(e.seq()));
                got += 1;
                if got == limit {
                    println!("STOPPED");
                    std::thread::sleep(WATCHDOG);
                }
            }
            Err(RecvError::WriterClosed { .. }) => break,
            other => panic!("named reader: {other:?}"),
        }
    }
    println!("DONE dropped={}", r.dropped());
}

/// A helper process; killed on drop if still running.
struct Helper {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
}

impl Helper {
    /// Runs the helper role `spec`, as user `nobody` if `as_nobody`; `None` if `setpriv`
    /// cannot be run.
    fn spawn(spec: &str, as_nobody: bool) -> Option<Helper> {
        let exe = std::env::current_exe().unwrap();
        let mut cmd = if as_nobody {
            let mut c = Command::new("setpriv");
            c.args(["--reuid=nobody", "--regid=nogroup", "--clear-groups"]).arg(exe);
            c
        } else {
            Command::new(exe)
        };
        let mut child = cmd
            .args(["--exact", "helper", "--nocapture", "--test-threads=1"])
            .env(ENV, spec)
            .stdout(Stdio::piped())
            .spawn()
            .ok()?;
        let out = child.stdout.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Some(Helper { child, lines })
    }

    /// The next line containing `tag`, from `tag` on; `None` if the helper ended first.
    fn line(&self, tag: &str) -> Option<String> {
        let deadline = Instant::now() + WATCHDOG;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                // The harness prints "test helper ... " without a newline before our output.
                Ok(l) => {
                    if let Some(i) = l.find(tag) {
                        return Some(l[i..].to_owned());
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return None,
                Err(_) => panic!("watchdog: no {tag:?} line from helper"),
            }
        }
    }

    fn kill9_and_reap(&mut self) {
        // SAFETY: sending SIGKILL to our own child, whose pid is valid until we reap it.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGKILL) };
        let _ = self.child.wait();
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Makes a segment owned by `nobody` (mode `mode`) with a dead writer, as `nobody` would with
/// `syncscan pub` and `kill -9`; `None` (with the reason printed) where that is impossible.
fn nobody_segment(t: &str, mode: u32) -> Option<()> {
    if effective_uid() != 0 {
        eprintln!(
            "skipped: needs root to run a helper as user nobody (euid {})",
            effective_uid()
        );
        return None;
    }
    let Some(mut h) = Helper::spawn(&format!("abandon {t} {mode:o}"), true) else {
        eprintln!("skipped: setpriv cannot be run");
        return None;
    };
    let done = h.line("ABANDONED");
    let status = h.child.wait().unwrap();
    if done.is_none() || !status.success() {
        eprintln!("skipped: the helper did not run as nobody ({status}; is the test binary readable by nobody?)");
        return None;
    }
    Some(())
}

#[test]
fn another_users_segment_is_neither_taken_over_nor_read_unless_trusted() {
    let _serial = serial();
    let t = topic("foreign");
    let _c = Cleanup(t.clone());
    if nobody_segment(&t, 0o666).is_none() {
        return;
    }
    let info = admin::inspect(&t).unwrap();
    assert_eq!((info.owner_uid, info.mode), (NOBODY, 0o666));
    assert_eq!(info.owner_name.as_deref(), Some("nobody"));

    // The writer (root here) refuses the takeover, naming the owner and the mode.
    let err = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap_err();
    match &err {
        WriterOpenError::Open(SegmentOpenError::TakeoverRefused {
            owner_uid,
            mode,
            expected_mode,
            euid,
            ..
        }) => assert_eq!((*owner_uid, *mode, *expected_mode, *euid), (NOBODY, 0o666, 0o600, 0)),
        other => panic!("expected TakeoverRefused, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("uid 65534 (nobody)") && msg.contains("0666") && msg.contains(&t),
        "{msg}"
    );
    // Nothing was taken: the epoch is still the creator's.
    assert_eq!(admin::inspect(&t).unwrap().epoch, 1);

    // Every reader pattern refuses it.
    let untrusted = |e: ReaderOpenError| match e {
        ReaderOpenError::Open(SegmentOpenError::UntrustedOwner { owner_uid, mode, .. }) => {
            assert_eq!((owner_uid, mode), (NOBODY, 0o666))
        }
        other => panic!("expected UntrustedOwner, got {other:?}"),
    };
    untrusted(FifoReader::open(&t, FifoOptions::default()).unwrap_err());
    untrusted(SyncReader::open(&t, ReaderOptions::default()).unwrap_err());
    untrusted(LatestReader::open(&t, ReaderOptions::default()).unwrap_err());
    let msg = LatestReader::open(&t, ReaderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("nobody") && msg.contains("--trust-uid 65534"), "{msg}");

    // Trusted per reader: it opens and reads nobody's entry.
    let trust = TrustUids::new(&[NOBODY]).unwrap();
    let mut r = LatestReader::open(
        &t,
        ReaderOptions {
            trust,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(r.latest().unwrap().unwrap().bytes(), b"from another user");
    drop(r);
    let f = FifoReader::open(
        &t,
        FifoOptions {
            trust,
            ..Default::default()
        },
    )
    .unwrap();
    drop(f);
    // Trusted for the process (what --trust-uid sets); trust does not extend to takeovers.
    set_process_trust(trust);
    let opened = SyncReader::open(&t, ReaderOptions::default()).map(drop);
    let writer = WriterOptions::new(&t).slots(4).capacity(64).create().map(drop);
    set_process_trust(TrustUids::none());
    opened.unwrap();
    assert!(matches!(
        writer,
        Err(WriterOpenError::Open(SegmentOpenError::TakeoverRefused { .. }))
    ));

    // `clean` leaves another user's segment alone, even when its writer is dead.
    let outcome = admin::clean()
        .unwrap()
        .into_iter()
        .find(|(topic, _)| *topic == t)
        .expect("clean reports the segment");
    assert!(
        matches!(outcome.1, admin::CleanOutcome::Foreign { owner_uid: NOBODY, .. }),
        "{outcome:?}"
    );
    assert!(admin::inspect(&t).is_ok());
}

#[test]
fn a_mode_0600_segment_of_another_user_is_refused_to_root_too() {
    let _serial = serial();
    // The default mode: root could open the file anyway (it bypasses permissions), so only
    // the ownership check stops it.
    let t = topic("foreign600");
    let _c = Cleanup(t.clone());
    if nobody_segment(&t, 0o600).is_none() {
        return;
    }
    assert!(matches!(
        FifoReader::open(&t, FifoOptions::default()),
        Err(ReaderOpenError::Open(SegmentOpenError::UntrustedOwner {
            owner_uid: NOBODY,
            mode: 0o600,
            ..
        }))
    ));
    assert!(matches!(
        WriterOptions::new(&t).slots(4).capacity(64).create(),
        Err(WriterOpenError::Open(SegmentOpenError::TakeoverRefused {
            owner_uid: NOBODY,
            mode: 0o600,
            ..
        }))
    ));
}

#[test]
fn own_segment_with_another_mode_is_not_taken_over() {
    let t = topic("mode");
    let _c = Cleanup(t.clone());
    let w = WriterOptions::new(&t)
        .slots(4)
        .capacity(64)
        .group_access(true)
        .create()
        .unwrap();
    // A reader keeps the closed segment from being removed.
    let r = LatestReader::open(&t, ReaderOptions::default()).unwrap();
    drop(w);
    match WriterOptions::new(&t).slots(4).capacity(64).create() {
        Err(WriterOpenError::Open(SegmentOpenError::TakeoverRefused {
            owner_uid,
            mode: 0o660,
            expected_mode: 0o600,
            ..
        })) => assert_eq!(owner_uid, effective_uid()),
        other => panic!("expected TakeoverRefused, got {other:?}"),
    }
    // With the same mode it is taken over.
    let w = WriterOptions::new(&t)
        .slots(4)
        .capacity(64)
        .group_access(true)
        .create()
        .unwrap();
    assert_eq!(w.epoch(), 2);
    drop(r);
    drop(w);
}

#[test]
fn a_symlink_in_dev_shm_is_not_followed() {
    let t = topic("symlink");
    let _c = Cleanup(t.clone());
    let target = std::env::temp_dir().join(format!("syncscan-symlink-target-{}", std::process::id()));
    std::fs::write(&target, vec![0u8; 8192]).unwrap();
    std::os::unix::fs::symlink(&target, segment_path(&t)).unwrap();
    let reader = FifoReader::open(&t, FifoOptions::default());
    let writer = WriterOptions::new(&t).slots(4).capacity(64).create();
    let _ = std::fs::remove_file(&target);
    assert!(
        matches!(
            reader,
            Err(ReaderOpenError::Open(SegmentOpenError::NotARegularFile { .. }))
        ),
        "{reader:?}"
    );
    assert!(
        matches!(
            writer,
            Err(WriterOpenError::Open(SegmentOpenError::NotARegularFile { .. }))
        ),
        "{writer:?}"
    );
}

/// Reads a helper's `GOT seq ok` lines until `end` (exclusive of the end line).
fn collect(h: &Helper, end: &str) -> (Vec<u64>, String) {
    let mut seqs = Vec::new();
    loop {
        let l = h.line("").expect("helper output");
        if let Some(rest) = l.find("GOT ").map(|i| &l[i + 4..]) {
            let mut it = rest.split_whitespace();
            let seq: u64 = it.next().unwrap().parse().unwrap();
            assert_eq!(it.next(), Some("true"), "entry {seq} failed its checksum");
            seqs.push(seq);
        } else if let Some(i) = l.find(end) {
            return (seqs, l[i..].to_owned());
        }
    }
}

#[test]
fn named_fifo_reader_killed_mid_stream_resumes_in_a_new_process() {
    const SLOTS: u32 = 16;
    const FIRST: u64 = 40; // read by the first process before it is killed
    const AWAY: u64 = 100; // published while no process of the name runs
    const LAST: u64 = 60; // published after the second process opened
    let t = topic("resume");
    let _c = Cleanup(t.clone());
    let name = format!("test/{}", std::process::id());
    let mut w = WriterOptions::new(&t).slots(SLOTS).capacity(256).create().unwrap();

    let mut a = Helper::spawn(&format!("named {t} {name} {FIRST}"), false).unwrap();
    assert_eq!(a.line("OPENED").as_deref(), Some("OPENED resumed=-1"));
    // A second live reader of the same name is refused.
    assert!(matches!(
        FifoReader::open_named(&t, &name, FifoOptions::default()),
        Err(ReaderOpenError::NameInUse { .. })
    ));
    for _ in 0..FIRST + 10 {
        publish_synthetic(&mut w, 256, true);
    }
    let (got_a, _) = collect(&a, "STOPPED");
    a.kill9_and_reap();
    // While the name is away the writer laps the ring several times (never waiting).
    for _ in 0..AWAY {
        publish_synthetic(&mut w, 256, false);
    }
    let away_end = w.written();

    let b = Helper::spawn(&format!("named {t} {name} 0"), false).unwrap();
    let opened = b.line("OPENED").unwrap();
    // Let it catch up with what is left of the ring before the writer goes on (new entries
    // are pending for it, the old ones are not, so the writer would take their slots first).
    eventually("second reader caught up", WATCHDOG, || {
        admin::inspect(&t)
            .unwrap()
            .readers
            .iter()
            .any(|r| r.alive && r.name.as_deref() == Some(name.as_str()) && r.last_seq >= away_end)
    });
    for _ in 0..LAST {
        publish_synthetic(&mut w, 256, true);
    }
    let total = w.written();
    drop(w);
    let (got_b, done) = collect(&b, "DONE");
    let dropped: u64 = done.trim_start_matches("DONE dropped=").trim().parse().unwrap();
    eprintln!(
        "first process: {} entries; second: {opened}, {} entries, {dropped} counted lost",
        got_a.len(),
        got_b.len()
    );

    assert_eq!(
        got_a,
        (1..=FIRST).collect::<Vec<_>>(),
        "first process: 1..={FIRST} in order"
    );
    assert_eq!(
        opened,
        format!("OPENED resumed={FIRST}"),
        "resumes after the last delivered"
    );
    assert!(got_b.windows(2).all(|p| p[0] < p[1]), "second process: in order");
    let a_set: BTreeSet<u64> = got_a.iter().copied().collect();
    let b_set: BTreeSet<u64> = got_b.iter().copied().collect();
    assert!(a_set.is_disjoint(&b_set), "nothing delivered twice");
    assert_eq!(
        got_a.len() as u64 + got_b.len() as u64 + dropped,
        total,
        "received by both + counted lost = published"
    );
    // Both regimes happened: entries still in the ring were delivered, overwritten ones lost.
    assert!(dropped > 0, "the writer lapped the ring while the name was away");
    assert!(
        got_b.iter().any(|&s| s > FIRST && s <= away_end),
        "entries of the away time still in the ring were delivered"
    );
    assert!(
        (away_end + 1..=total).all(|s| b_set.contains(&s)),
        "everything after the reopen arrived"
    );
}

#[test]
fn named_record_survives_a_clean_close_and_is_validated() {
    let t = topic("named-close");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(8).capacity(64).create().unwrap();
    let mut r = FifoReader::open_named(&t, "me", FifoOptions::default()).unwrap();
    assert_eq!(r.resumed_after(), None);
    for _ in 0..5 {
        publish_synthetic(&mut w, 64, true);
    }
    for s in 1..=3 {
        assert_eq!(r.next_timeout(WATCHDOG).unwrap().unwrap().seq(), s);
    }
    drop(r);
    // An anonymous reader does not take the record while other entries are free.
    let anon = FifoReader::open(&t, FifoOptions::default()).unwrap();
    let mut r = FifoReader::open_named(&t, "me", FifoOptions::default()).unwrap();
    assert_eq!(r.resumed_after(), Some(3));
    assert_eq!(r.next_timeout(WATCHDOG).unwrap().unwrap().seq(), 4);
    assert_eq!(r.dropped(), 0);
    drop(r);
    drop(anon);
    // Names are checked.
    assert!(matches!(
        FifoReader::open_named(&t, "", FifoOptions::default()),
        Err(ReaderOpenError::InvalidName { .. })
    ));
    let long = "x".repeat(MAX_READER_NAME + 1);
    assert!(matches!(
        FifoReader::open_named(&t, &long, FifoOptions::default()),
        Err(ReaderOpenError::InvalidName { .. })
    ));
    let info = admin::inspect(&t).unwrap();
    assert!(info.readers.is_empty());
    drop(w);
}

#[test]
fn a_deferred_commit_is_where_a_named_reader_resumes() {
    let t = topic("named-commit");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(16).capacity(64).create().unwrap();
    let mut r = FifoReader::open_named(&t, "rec", FifoOptions::default()).unwrap();
    let commit = r.defer_commit();
    for _ in 0..8 {
        publish_synthetic(&mut w, 64, true);
    }
    for s in 1..=6 {
        assert_eq!(r.next_timeout(WATCHDOG).unwrap().unwrap().seq(), s);
    }
    assert_eq!(r.position(), 6);
    // Delivery does not move the record; the commit does, and never backwards.
    assert_eq!(commit.committed(), 0);
    commit.commit(CommitPoint { position: 4, lost: 0 });
    commit.commit(CommitPoint { position: 2, lost: 0 });
    assert_eq!(commit.committed(), 4);
    // The process "dies" with 5 and 6 delivered but not committed: its successor gets them again.
    drop(r);
    drop(commit);
    let mut r = FifoReader::open_named(&t, "rec", FifoOptions::default()).unwrap();
    assert_eq!(r.resumed_after(), Some(4));
    let got: Vec<u64> = (0..4)
        .map(|_| r.next_timeout(WATCHDOG).unwrap().unwrap().seq())
        .collect();
    assert_eq!(got, vec![5, 6, 7, 8]);
    assert_eq!((r.dropped(), r.dropped_total()), (0, 0));
    // Without a deferred commit, delivery records the position as before.
    drop(r);
    let r = FifoReader::open_named(&t, "rec", FifoOptions::default()).unwrap();
    assert_eq!(r.resumed_after(), Some(8));
}

#[test]
fn the_loss_count_of_a_name_adds_up_across_its_restarts() {
    let t = topic("named-lost");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let mut r = FifoReader::open_named(
        &t,
        "rec",
        FifoOptions {
            spill: false,
            ..Default::default()
        },
    )
    .unwrap();
    // Lapped while attached: 10 published into 4 slots, the oldest 6 are gone.
    for _ in 0..10 {
        publish_synthetic(&mut w, 64, false);
    }
    while r.try_next().unwrap().is_some() {}
    let first = r.dropped();
    assert!(first > 0, "the writer lapped the ring");
    drop(r);
    // Lapped again while the name is away.
    for _ in 0..10 {
        publish_synthetic(&mut w, 64, false);
    }
    let mut r = FifoReader::open_named(&t, "rec", FifoOptions::default()).unwrap();
    while r.try_next().unwrap().is_some() {}
    assert!(r.dropped() > 0, "lost while away");
    assert_eq!(r.dropped_total(), first + r.dropped());
}

#[test]
fn a_loss_passed_after_the_last_commit_is_counted_once_across_restarts() {
    let t = topic("named-lost-once");
    let _c = Cleanup(t.clone());
    let mut w = WriterOptions::new(&t).slots(4).capacity(64).create().unwrap();
    let no_spill = FifoOptions {
        spill: false,
        ..Default::default()
    };
    let mut r = FifoReader::open_named(&t, "rec", no_spill).unwrap();
    let commit = r.defer_commit();
    // 10 published into 4 slots: the reader finds 6 gone and gets the last 4.
    for _ in 0..10 {
        publish_synthetic(&mut w, 64, false);
    }
    let drain = |r: &mut FifoReader| {
        let mut got = Vec::new();
        while let Some(e) = r.try_next().unwrap() {
            got.push(e.seq());
        }
        got
    };
    assert_eq!(drain(&mut r), vec![7, 8, 9, 10]);
    assert_eq!((r.dropped(), r.dropped_total()), (6, 6));
    assert_eq!(r.commit_point(), CommitPoint { position: 10, lost: 6 });
    // Nothing committed: the table holds neither the position nor the losses yet.
    let table = |t: &str| {
        let info = syncscan_shm::admin::inspect(t).unwrap();
        let e = info.readers.iter().find(|e| e.name.as_deref() == Some("rec")).unwrap();
        (e.last_seq, e.dropped)
    };
    assert_eq!(table(&t), (0, 0));
    // The process dies: its successor resumes at the same place and finds the same 6 gone.
    drop(r);
    drop(commit);
    let mut r = FifoReader::open_named(&t, "rec", no_spill).unwrap();
    let commit = r.defer_commit();
    assert_eq!(drain(&mut r), vec![7, 8, 9, 10]);
    // Committed once they are durable: counted once, not once per process that saw them.
    commit.commit(r.commit_point());
    assert_eq!(table(&t), (10, 6));
    assert_eq!(r.dropped_total(), 6);
    // Two more lost and two delivered after the commit, then a crash: the next process counts
    // only those two on top of the committed six.
    for _ in 0..6 {
        publish_synthetic(&mut w, 64, false);
    }
    assert_eq!(drain(&mut r), vec![13, 14, 15, 16]);
    assert_eq!(r.dropped_total(), 8);
    drop(r);
    drop(commit);
    let mut r = FifoReader::open_named(&t, "rec", no_spill).unwrap();
    assert_eq!(r.resumed_after(), Some(10));
    assert_eq!(drain(&mut r), vec![13, 14, 15, 16]);
    assert_eq!((r.dropped(), r.dropped_total()), (2, 8));
    // Without a deferred commit the table follows the position as it goes.
    assert_eq!(table(&t), (16, 8));
}
