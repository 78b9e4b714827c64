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
