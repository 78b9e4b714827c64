//! The binary's one logging setup: a Multi-Buffer loss warning reaches the stderr of a plain
//! command (`echo`), `-q` silences it, and a closed stdout (`| head`) ends a command quietly with
//! status 0.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_syncscan");

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} {pid}");
}

/// `echo` with a stopped reader: entries overwritten while it was stopped are lost; the warning
/// reaches stderr (with `extra` flags).
fn echo_with_a_loss(name: &str, extra: &[&str]) -> (String, serde_json::Value) {
    let topic = format!("test-log-{name}-{}", std::process::id());
    let _segments = syncscan_testdata::SegmentGuard::new([topic.clone()]);
    let mut w = syncscan_shm::WriterOptions::new(&topic)
        .slots(4)
        .capacity(256)
        .create()
        .unwrap();
    let mut args = vec![
        "echo",
        &topic,
        "--pattern",
        "fifo",
        "--spill-limit",
        "0",
        "--quiet",
        "--json",
    ];
    args.extend(extra);
    let echo = Command::new(BIN)
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the reader is attached.
    let deadline = Instant::now() + Duration::from_secs(30);
    while syncscan_shm::admin::inspect(&topic).unwrap().readers.is_empty() {
        assert!(Instant::now() < deadline, "echo did not attach");
        std::thread::sleep(Duration::from_millis(20));
    }
    signal(echo.id(), "-STOP");
    let mut published = 0;
    for _ in 0..4000 {
        if published == 40 {
            break;
        }
        match w.loan() {
            Ok(mut loan) => {
                let seq = loan.seq();
                syncscan_shm::synthetic::fill(&mut loan.buf_mut()[..64], seq);
                loan.publish(64, syncscan_core::Stamp(seq as i64)).unwrap();
                published += 1;
            }
            Err(_) => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    assert!(
        published > 8,
        "the writer published {published} entries past a stopped reader"
    );
    signal(echo.id(), "-CONT");
    std::thread::sleep(Duration::from_millis(500));
    drop(w);
    let out = echo.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    (stderr, serde_json::from_slice(&out.stdout).unwrap())
}

#[test]
fn a_fifo_loss_warning_reaches_the_stderr_of_echo() {
    let (stderr, json) = echo_with_a_loss("warn", &[]);
    assert!(json["dropped"].as_u64().unwrap() > 0, "{json}");
    assert!(
        stderr.contains("WARN") && stderr.contains("fifo reader lost entries"),
        "{stderr}"
    );
}

#[test]
fn minus_q_silences_warnings() {
    let (stderr, json) = echo_with_a_loss("quiet", &["-q"]);
    assert!(json["dropped"].as_u64().unwrap() > 0, "{json}");
    assert!(!stderr.contains("fifo reader lost entries"), "{stderr}");
}

#[test]
fn a_closed_stdout_ends_echo_quietly_with_status_zero() {
    let topic = format!("test-log-head-{}", std::process::id());
    let _segments = syncscan_testdata::SegmentGuard::new([topic.clone()]);
    let mut publisher = Command::new(BIN)
        .args(["pub", &topic, "--rate", "200", "--bytes", "64"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let script = format!(
        "'{BIN}' echo {topic} --wait 20 | head -1 >/dev/null; echo \"status=${{PIPESTATUS[0]}}\" >&2; \
         '{BIN}' topics --json | head -c 10 >/dev/null; echo \"status=${{PIPESTATUS[0]}}\" >&2"
    );
    let out = Command::new("bash").args(["-c", &script]).output().unwrap();
    let _ = publisher.kill();
    let _ = publisher.wait();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(stderr.matches("status=0").count(), 2, "{stderr}");
    assert!(!stderr.contains("error") && !stderr.contains("panicked"), "{stderr}");
}
