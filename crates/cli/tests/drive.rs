//! End-to-end tests of `syncscan drive`: a real driver replaying a shared capture and listening
//! live on UDP, into a Multi-Buffer, with the `--json` counts; bad arguments fail clearly.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// A sample of the repository's `tests/data` (see `syncscan-testdata`).
fn data(rel: &str) -> String {
    syncscan_testdata::locate(rel)
        .unwrap_or_else(|e| panic!("{e}"))
        .display()
        .to_string()
}

fn drive(args: &[&str]) -> (bool, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .arg("drive")
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let json = if out.status.success() {
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}\n{stderr}"))
    } else {
        Value::Null
    };
    (out.status.success(), json, stderr)
}

#[test]
fn ouster_capture_replay_publishes_its_scan() {
    let prefix = format!("test-drive-{}", std::process::id());
    let pcap = data("lidar/OS-1-32-G_v2.1.1_1024x10.pcap");
    let meta = data("lidar/OS-1-32-G_v2.1.1_1024x10.json");
    let args = [
        "ouster",
        "--capture",
        &pcap,
        "--metadata",
        &meta,
        "--fast",
        "--name",
        "lidar",
        "--prefix",
        &prefix,
        "--json",
    ];
    let (ok, json, stderr) = drive(&args);
    assert!(ok, "{stderr}");
    assert_eq!(json["topic"], Value::String(format!("{prefix}.lidar")));
    assert_eq!(json["kind"], "range");
    assert_eq!(json["sync"], "unsynced_clock");
    assert_eq!(json["entries"], 1);
    assert_eq!(json["rejected"], 0);
    assert_eq!(json["listening"], Value::Null);
}

#[test]
fn dtrack_live_counts_poses_and_rejected_datagrams() {
    // A free port: bound, noted, released.
    let port = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let bind = format!("127.0.0.1:{port}");
    let prefix = format!("test-drive-live-{}", std::process::id());
    let child = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args([
            "drive",
            "dtrack",
            "--bind",
            &bind,
            "--seconds",
            "3",
            "--prefix",
            &prefix,
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let text = std::fs::read_to_string(data("dtrack/samples.txt")).unwrap();
    let start = text.find("#BEGIN-WIRE\n").unwrap() + "#BEGIN-WIRE\n".len();
    let frame = &text[start..text.find("#END-WIRE").unwrap()];
    let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
    // Until the driver is bound, datagrams are lost; keep sending for two seconds.
    let t = Instant::now();
    let mut k = 0;
    while t.elapsed() < Duration::from_secs(2) {
        let f = frame.replace("fr 46565", &format!("fr {}", 46565 + k));
        sender.send_to(f.as_bytes(), &bind).unwrap();
        sender.send_to(b"not dtrack", &bind).unwrap();
        k += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["listening"], Value::String(bind.clone()));
    assert_eq!(json["kind"], "pose");
    let (entries, rejected) = (json["entries"].as_u64().unwrap(), json["rejected"].as_u64().unwrap());
    assert!(entries > 10 && entries <= k, "{entries} of {k}");
    // Each good frame was followed by one garbage datagram.
    assert!(
        rejected + 1 >= entries && rejected <= k,
        "{rejected} rejected, {entries} entries"
    );
    // The rejections were logged (rate-limited), naming the driver.
    assert!(stderr.contains("dtrack"), "{stderr}");
}

#[test]
fn bad_arguments_fail_with_a_message() {
    let (ok, _, stderr) = drive(&["sim_lsp", "--bind", "127.0.0.1:0"]);
    assert!(!ok && stderr.contains("sim sensors"), "{stderr}");
    let (ok, _, stderr) = drive(&["ouster", "--bind", "127.0.0.1:0"]);
    assert!(!ok && stderr.contains("metadata"), "{stderr}");
    let (ok, _, stderr) = drive(&["natnet"]);
    assert!(!ok && stderr.contains("--bind"), "{stderr}");
    let (ok, _, stderr) = drive(&["dtrack", "--bind", "127.0.0.1:0", "--set", "body"]);
    assert!(!ok && stderr.contains("KEY=VALUE"), "{stderr}");
    let (ok, _, stderr) = drive(&["dtrack", "--bind", "127.0.0.1:0", "--seconds=-1"]);
    assert!(!ok && stderr.contains("--seconds"), "{stderr}");
}
