//! End to end: `syncscan sim sensors` in real time, run as the built binary. While it runs, this
//! test attaches to two of its Multi-Buffers as an independent process would (fifo on the
//! stripe profiler, latest on the tracker, and each stream's `<topic>.info` companion) and checks
//! what arrives against the `--json` summary printed at the end.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use syncscan_core::wire::{decode, AlignedBuf, Message};
use syncscan_core::SensorKind;
use syncscan_shm::{wait_for_segment, FifoOptions, FifoReader, LatestReader, ReaderOptions};

/// Reads the `SensorInfo` a stream's companion buffer holds.
fn sensor_info(topic: &str) -> syncscan_core::SensorInfo {
    let info_topic = format!("{topic}.info");
    wait_for_segment(&info_topic, Duration::from_secs(20)).expect("info buffer appears");
    let mut r = LatestReader::open(&info_topic, ReaderOptions::default()).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(l) = r.latest().unwrap() {
            let buf = AlignedBuf::from_bytes(l.bytes());
            match decode(buf.as_slice()).expect("info decodes") {
                (_, Message::SensorInfo(info)) => return info.into_owned(),
                (h, other) => panic!("{info_topic} holds {:?}, not a SensorInfo", (h, other.msg_type())),
            }
        }
        assert!(Instant::now() < deadline, "no SensorInfo on {info_topic}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn sim_sensors_publishes_every_stream_at_its_rate_with_its_sensor_info() {
    let prefix = format!("test-simsensors-{}", std::process::id());
    let child = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args([
            "sim",
            "sensors",
            "--seconds",
            "5",
            "--warmup",
            "2",
            "--json",
            "--prefix",
            &prefix,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("runs the binary");

    // An independent consumer: every stripe profile in order, the newest tracker pose.
    let lsp = format!("{prefix}.lsp");
    let tracker = format!("{prefix}.tracker");
    wait_for_segment(&lsp, Duration::from_secs(20)).expect("lsp buffer appears");
    wait_for_segment(&tracker, Duration::from_secs(20)).expect("tracker buffer appears");
    let lsp_info = sensor_info(&lsp);
    let tracker_info = sensor_info(&tracker);
    assert_eq!(lsp_info.kind, SensorKind::Range);
    assert_eq!(tracker_info.kind, SensorKind::Pose);
    let mut fifo = FifoReader::open(&lsp, FifoOptions::default()).unwrap();
    let mut latest = LatestReader::open(&tracker, ReaderOptions::default()).unwrap();
    let (mut profiles, mut last_seq, mut poses_seen) = (0u64, None::<u64>, 0u64);
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline {
        if let Some(e) = fifo.next_timeout(Duration::from_millis(50)).unwrap() {
            let buf = AlignedBuf::from_bytes(e.bytes());
            let (h, m) = decode(buf.as_slice()).expect("profile decodes");
            let Message::RangeImage(img) = m else {
                panic!("lsp carries {:?}", m.msg_type())
            };
            assert_eq!(h.meta.sensor_id, lsp_info.id);
            assert_eq!(img.nu(), 1, "a stripe profile is 1 x N");
            if let Some(s) = last_seq {
                assert_eq!(h.meta.sequence, s + 1, "fifo delivers every profile in order");
            }
            last_seq = Some(h.meta.sequence);
            profiles += 1;
        }
        if let Some(l) = latest.latest().unwrap() {
            let buf = AlignedBuf::from_bytes(l.bytes());
            let (h, m) = decode(buf.as_slice()).expect("pose decodes");
            assert!(matches!(m, Message::Pose(_)));
            assert_eq!(h.meta.sensor_id, tracker_info.id);
            poses_seen += 1;
        }
    }
    assert_eq!(fifo.dropped(), 0);
    assert!(profiles > 20, "only {profiles} profiles in 2 s");
    assert!(poses_seen > 0);

    // Detach before the writer closes, so that it removes its segments.
    drop((fifo, latest));
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    let rows = rows.as_array().expect("a list of rows");
    for s in ["lsp", "tracker", "lsp.info", "tracker.info"] {
        let path = format!("/dev/shm/syncscan.{prefix}.{s}");
        assert!(!std::path::Path::new(&path).exists(), "{path} left behind");
    }
    let mut streams: Vec<&str> = rows.iter().map(|r| r["stream"].as_str().unwrap()).collect();
    streams.sort();
    assert_eq!(streams, ["lrs", "lsp", "rgb", "robot", "stereo", "tof", "tracker"]);
    for r in rows {
        let name = r["stream"].as_str().unwrap();
        let (nominal, rate) = (r["nominal_hz"].as_f64().unwrap(), r["rate_hz"].as_f64().unwrap());
        // Real time on a shared CI machine: only a loose rate check here (no timing
        // assertions); the 2% target is checked on the virtual-time run below.
        assert!(
            (rate - nominal).abs() <= 0.2 * nominal + 0.5,
            "{name}: {rate} Hz against nominal {nominal} Hz"
        );
        let kind = r["kind"].as_str().unwrap();
        assert!(["range", "pose", "image"].contains(&kind), "{name}: kind {kind}");
        assert!(r["entries"].as_u64().unwrap() > 0);
        assert!(r["cpu_percent"].as_f64().unwrap() >= 0.0);
    }
    let lsp_row = rows.iter().find(|r| r["stream"] == "lsp").unwrap();
    assert!(lsp_row["entries"].as_u64().unwrap() >= profiles);
}

#[test]
fn sim_sensors_in_virtual_time_meets_the_rate_and_stamp_targets() {
    // Virtual time: the simulated transports (latency, jitter, long delays) decide arrival
    // times, not this machine's scheduler, so the targets can be asserted.
    let prefix = format!("test-simvirtual-{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args([
            "sim",
            "sensors",
            "--virtual",
            "--seconds",
            "14",
            "--warmup",
            "10",
            "--json",
            "--prefix",
            &prefix,
        ])
        .output()
        .expect("runs the binary");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    for r in rows.as_array().expect("a list of rows") {
        let name = r["stream"].as_str().unwrap();
        let (nominal, rate) = (r["nominal_hz"].as_f64().unwrap(), r["rate_hz"].as_f64().unwrap());
        assert!(
            (rate - nominal).abs() <= 0.02 * nominal,
            "{name}: {rate} Hz against nominal {nominal} Hz"
        );
        let sync = r["sync"].as_str().unwrap();
        let err = r["stamp_err_p99_ns"].as_i64().unwrap();
        // The synchronization issue's targets after 10 s: h-synced stamps are pulse times,
        // an unsynced device with a clock within 100 us; s-synced ones are interpolated between
        // sync messages; arrival-only devices are smoothed at their nominal rate.
        let bound = match sync {
            "h_synced" => 1_000,
            "s_synced" => 50_000,
            "unsynced_clock" => 100_000,
            "unsynced_arrival" => 1_000_000,
            other => panic!("{name}: sync {other}"),
        };
        assert!(
            err.abs() <= bound,
            "{name} ({sync}): stamp error p99 {err} ns > {bound} ns"
        );
    }
}

#[test]
fn sim_sensors_stops_on_sigterm_and_removes_its_buffers() {
    let prefix = format!("test-simterm-{}", std::process::id());
    let mut child = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args([
            "sim",
            "sensors",
            "--seconds",
            "120",
            "--warmup",
            "1",
            "--json",
            "--prefix",
            &prefix,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("runs the binary");
    let lsp = format!("{prefix}.lsp");
    wait_for_segment(&lsp, Duration::from_secs(20)).expect("lsp buffer appears");
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: kill(2) on our own child's pid with a valid signal number.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) }, 0);
    let deadline = Instant::now() + Duration::from_secs(15);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "SIGTERM did not end `sim sensors`");
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().unwrap();
    assert!(status.success(), "{status}: {}", String::from_utf8_lossy(&out.stderr));
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).expect("a report of what ran");
    assert_eq!(rows.as_array().map(Vec::len), Some(7));
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with(&format!("syncscan.{prefix}.")))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
