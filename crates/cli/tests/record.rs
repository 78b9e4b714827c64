//! `syncscan record` and `syncscan replay mcap` end to end: the `--json` documents are a
//! contract, and a recording replays entry for entry.

use std::borrow::Cow;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{Pose, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_shm::{admin, WriterOptions};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_syncscan")
}

fn watchdog(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !cond() {
        assert!(Instant::now() < deadline, "watchdog: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn record_until_sigterm_then_replay_mcap() {
    let pid = std::process::id();
    let topic = format!("clirec{pid}.probe");
    let dir = std::env::temp_dir().join(format!("syncscan-cli-record-{pid}"));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("rec.mcap");

    let info = SensorInfo {
        id: 9,
        name: "probe".into(),
        kind: SensorKind::Pose,
        sync: SyncKind::SSynced,
        latency_ns: 0,
        local_t_sensor: Pose::identity(),
        model: SensorModel::None,
    };
    let meta = |i: u64| Meta {
        sensor_id: 9,
        sequence: i,
        stamp: Stamp(i as i64 * 1_000_000),
        sync: SyncKind::SSynced,
    };
    let mut info_w = WriterOptions::new(format!("{topic}.info"))
        .slots(2)
        .capacity(4096)
        .create()
        .unwrap();
    info_w
        .publish_bytes(
            wire::encode_to_buf(&Message::SensorInfo(Cow::Borrowed(&info)), &meta(0))
                .unwrap()
                .as_slice(),
            Stamp(0),
        )
        .unwrap();
    let mut w = WriterOptions::new(&topic).slots(32).capacity(4096).create().unwrap();

    let child = Command::new(bin())
        .args(["record", &topic, "--out", out.to_str().unwrap(), "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    watchdog("the recorder attached a reader", || {
        admin::inspect(&topic).is_ok_and(|i| !i.readers.is_empty())
    });
    for i in 0..20u64 {
        let p = wire::PoseMsg {
            quality: 1.0,
            world_t_local: Pose::from_translation_quaternion([i as f64, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap(),
        };
        w.publish_bytes(
            wire::encode_to_buf(&Message::Pose(p), &meta(i)).unwrap().as_slice(),
            meta(i).stamp,
        )
        .unwrap();
    }
    // SAFETY: sending a signal to our own child, whose pid we hold; no memory is involved.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let entries = |d: &serde_json::Value, t: &str| {
        d["topics"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["topic"] == t)
            .map(|x| x["entries"].as_u64().unwrap())
    };
    assert_eq!(entries(&doc, &topic), Some(20), "{doc}");
    assert_eq!(entries(&doc, &format!("{topic}.info")), Some(1), "{doc}");
    assert_eq!(doc["file_bytes"].as_u64(), Some(std::fs::metadata(&out).unwrap().len()));

    let prefix = format!("clirep{pid}.");
    let o = Command::new(bin())
        .args([
            "replay",
            "mcap",
            out.to_str().unwrap(),
            "--rate",
            "inf",
            "--prefix",
            &prefix,
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(entries(&doc, &format!("{prefix}{topic}")), Some(20), "{doc}");
    assert_eq!(entries(&doc, &format!("{prefix}{topic}.info")), Some(1), "{doc}");

    // A file that is not MCAP: exit code 1 and a clear message, no panic.
    std::fs::write(dir.join("bad.mcap"), b"nope").unwrap();
    let o = Command::new(bin())
        .args(["replay", "mcap", dir.join("bad.mcap").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("not a valid MCAP recording") && !err.contains("panicked"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
