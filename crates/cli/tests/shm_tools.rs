//! End-to-end tests of the Multi-Buffer tools: `syncscan pub`, `echo`, `hz`, `topics`, `clean`
//! and their `--json` contracts. Waits have watchdogs; no test asserts a duration.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn syncscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_syncscan"))
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = syncscan().args(args).output().expect("run syncscan");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON document")
}

struct Pub(Child);

impl Drop for Pub {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_for_topic(topic: &str) {
    let t0 = Instant::now();
    while !std::path::Path::new(&format!("/dev/shm/syncscan.{topic}")).exists() {
        assert!(t0.elapsed() < Duration::from_secs(60), "watchdog: no segment");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn pub_echo_hz_topics_clean() {
    let topic = format!("cli-test-{}", std::process::id());
    let mut p = Pub(syncscan()
        .args(["pub", &topic, "--bytes", "256", "--rate", "500", "--slots", "32"])
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn pub"));
    wait_for_topic(&topic);

    for pattern in ["fifo", "sync", "latest"] {
        let e = json(&["echo", &topic, "--pattern", pattern, "--count", "20", "--json"]);
        assert_eq!(e["entries"], 20, "{pattern}: {e}");
        assert_eq!(e["bad"], 0, "{pattern}: {e}");
        assert_eq!(e["pattern"], pattern);
    }

    let hz = json(&["hz", &topic, "--seconds", "1", "--json"]);
    assert_eq!(hz["topic"], topic.as_str());
    assert!(hz["rate_hz"].as_f64().unwrap() > 0.0, "{hz}");
    assert!(hz["entries"].as_u64().unwrap() > 0, "{hz}");

    let topics = json(&["topics", "--json"]);
    let row = topics
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["topic"] == topic.as_str())
        .expect("our topic is listed")
        .clone();
    assert_eq!(row["writer_pid"], p.0.id());
    assert_eq!(row["writer_alive"], true);
    assert_eq!(row["slots"], 32);
    assert_eq!(row["capacity"], 256);
    assert!(row["entries"].as_u64().unwrap() > 0);
    for key in ["rate_hz", "readers", "writer_state", "segment"] {
        assert!(row.get(key).is_some(), "missing {key}: {row}");
    }
    assert_eq!(row["owner_uid"], syncscan_shm::effective_uid(), "{row}");
    assert_eq!(row["mode"], "0600", "{row}");

    // A live writer's segment is kept; after kill -9 it is dead and `clean` removes it.
    let kept = json(&["clean", "--json"]);
    assert!(kept
        .as_array()
        .unwrap()
        .iter()
        .any(|r| r["topic"] == topic.as_str() && r["action"] == "kept"));
    let _ = p.0.kill();
    let _ = p.0.wait();
    let cleaned = json(&["clean", "--json"]);
    assert!(
        cleaned
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["topic"] == topic.as_str() && r["action"] == "removed"),
        "{cleaned}"
    );
    assert!(!std::path::Path::new(&format!("/dev/shm/syncscan.{topic}")).exists());
}

/// Runs `syncscan ARGS`; (success, stdout, stderr).
fn output(args: &[&str]) -> (bool, String, String) {
    let out = syncscan().args(args).output().expect("run syncscan");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn another_users_segment_is_refused_by_pub_echo_hz_and_kept_by_clean() {
    if syncscan_shm::effective_uid() != 0 {
        eprintln!("skipped: needs root to run `syncscan pub` as user nobody");
        return;
    }
    let topic = format!("cli-test-foreign-{}", std::process::id());
    let path = format!("/dev/shm/syncscan.{topic}");
    struct Remove(String);
    impl Drop for Remove {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }
    let _rm = Remove(path.clone());
    // `nobody` publishes, is killed with kill -9, and opens the segment to everyone.
    let spawned = Command::new("setpriv")
        .args(["--reuid=nobody", "--regid=nogroup", "--clear-groups"])
        .arg(env!("CARGO_BIN_EXE_syncscan"))
        .args(["pub", &topic, "--bytes", "64", "--rate", "200"])
        .stderr(Stdio::null())
        .spawn();
    let Ok(child) = spawned else {
        eprintln!("skipped: setpriv cannot be run");
        return;
    };
    let mut p = Pub(child);
    let t0 = Instant::now();
    while !std::path::Path::new(&path).exists() {
        if let Ok(Some(st)) = p.0.try_wait() {
            eprintln!("skipped: `syncscan pub` as nobody exited ({st}); is the binary readable by nobody?");
            return;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "watchdog: no segment");
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(100));
    let _ = p.0.kill();
    let _ = p.0.wait();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o666)).unwrap();

    let (ok, _, err) = output(&["pub", &topic, "--bytes", "64", "--count", "1"]);
    assert!(!ok, "root's pub must not take nobody's segment over");
    assert!(
        err.contains("uid 65534 (nobody)") && err.contains("0666") && err.contains("refusing to take it over"),
        "{err}"
    );
    let (ok, _, err) = output(&["echo", &topic, "--count", "1", "--wait", "1"]);
    assert!(
        !ok && err.contains("uid 65534 (nobody)") && err.contains("--trust-uid 65534"),
        "{err}"
    );
    let (ok, _, err) = output(&["hz", &topic, "--seconds", "0.1", "--json"]);
    assert!(!ok && err.contains("65534"), "{err}");
    let (ok, out, err) = output(&["hz", &topic, "--seconds", "0.1", "--json", "--trust-uid", "65534"]);
    assert!(ok, "{err}");
    assert!(out.contains(&topic), "{out}");

    let topics = json(&["topics", "--json"]);
    let row = topics
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["topic"] == topic.as_str())
        .expect("listed")
        .clone();
    assert_eq!(
        (row["owner_uid"].as_u64(), row["owner"].as_str(), row["mode"].as_str()),
        (Some(65534), Some("nobody"), Some("0666")),
        "{row}"
    );
    let cleaned = json(&["clean", "--json"]);
    let r = cleaned
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["topic"] == topic.as_str())
        .expect("reported")
        .clone();
    assert_eq!(r["action"], "kept", "{r}");
    assert!(r["detail"].as_str().unwrap().contains("owned by uid 65534"), "{r}");
    assert!(std::path::Path::new(&path).exists());
}
