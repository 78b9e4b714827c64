//! A run removes what a supervisor killed with `kill -9` left in `/dev/shm`. Waits have
//! watchdogs; no test asserts a duration.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const WATCHDOG: Duration = Duration::from_secs(120);

fn syncscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_syncscan"))
}

/// Removes the directory and the named segments when dropped.
struct Cleanup {
    dir: PathBuf,
    topics: Vec<String>,
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        for t in &self.topics {
            let _ = syncscan_shm::admin::remove(t);
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(t0.elapsed() < WATCHDOG, "watchdog: {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn exists(topic: &str) -> bool {
    Path::new(&syncscan_shm::segment_path(topic)).exists()
}

#[test]
fn a_run_removes_the_segments_of_a_supervisor_killed_with_kill_9() {
    let me = std::process::id();
    let dir = std::env::temp_dir().join(format!("syncscan-test-stale-{me}"));
    std::fs::create_dir_all(&dir).unwrap();
    let name = format!("test-stale-{me}");
    let live_topic = format!("test-stale-live-{me}");
    let mut cleanup = Cleanup {
        dir: dir.clone(),
        topics: vec![live_topic.clone()],
    };
    let pipeline = dir.join("p.toml");
    std::fs::write(
        &pipeline,
        format!("[pipeline]\nname = \"{name}\"\nseconds = 60.0\n\n[[sensors]]\nname = \"tracker\"\ndriver = \"sim_tracker\"\n"),
    )
    .unwrap();

    // Run 1, with an outside reader process on its stream (`syncscan echo`). The reader, the
    // run's bridge (the writer) and the supervisor are all killed with SIGKILL, so nobody
    // closes the segment (whoever closes last removes it) and it is left behind.
    let mut first = syncscan()
        .arg("run")
        .arg(&pipeline)
        .arg("--out")
        .arg(dir.join("run1"))
        .args(["--json"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Stable names: `<pipeline>.<stream>`, the same in every run.
    let old = format!("{name}.tracker");
    cleanup.topics.extend([old.clone(), format!("{old}.info")]);
    wait_until("run 1 creates its buffer", || exists(&old));
    syncscan_shm::wait_for_segment(&old, WATCHDOG).unwrap();
    let mut echo = syncscan()
        .args(["echo", "--quiet", &old])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let echo_pid = u64::from(echo.id());
    wait_until("the outside reader attaches", || {
        syncscan_shm::admin::inspect(&old).is_ok_and(|i| i.readers.iter().any(|r| r.pid == echo_pid && r.alive))
    });
    let writer_pid = syncscan_shm::admin::inspect(&old).unwrap().writer_pid;
    // SAFETY: SIGKILL to our own children (reaped right after) and to run 1's bridge, the
    // writer of a segment this test created the pipeline for (its pid read from the segment;
    // a grandchild of this test).
    unsafe {
        libc::kill(echo.id() as i32, libc::SIGKILL);
        libc::kill(writer_pid as i32, libc::SIGKILL);
        libc::kill(first.id() as i32, libc::SIGKILL);
    }
    echo.wait().unwrap();
    first.wait().unwrap();
    wait_until("run 1's bridge is gone", || {
        !Path::new(&format!("/proc/{writer_pid}")).exists()
    });
    assert!(
        exists(&old),
        "the killed run left its buffer (the precondition of this test)"
    );

    // A buffer of a live writer of this uid is not touched.
    let live = syncscan_shm::WriterOptions::new(&live_topic)
        .slots(4)
        .capacity(64)
        .create()
        .unwrap();

    // Run 2 removes what run 1 left and says so.
    let out = syncscan()
        .arg("run")
        .arg(&pipeline)
        .arg("--out")
        .arg(dir.join("run2"))
        .args(["--seconds", "1", "--json"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "run 2: {stderr}");
    assert!(!exists(&old), "run 2 removed run 1's buffer; stderr: {stderr}");
    assert!(
        stderr.contains("stale") && stderr.contains(&old),
        "run 2 says so: {stderr}"
    );
    assert!(exists(&live_topic), "a live writer's buffer stays");
    drop(live);
}
