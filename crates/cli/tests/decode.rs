//! End-to-end tests of `syncscan decode` on the real captures: the `--json` contract of
//! issue #6, checked against the library and the reference decodings.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

/// A file of the data set: the repository's `tests/data/<rel>`, else `$SYNCSCAN_TEST_DATA/<rel>`
/// (see `syncscan-testdata`); a test on a file outside the repository checks [`have`] first.
fn data(rel: &str) -> PathBuf {
    syncscan_testdata::locate(rel).unwrap_or_else(|e| panic!("{e}"))
}

/// True if `rel` is found (see [`data`]); otherwise announces the skip.
fn have(rel: &str) -> bool {
    syncscan_testdata::path(rel).is_some()
}

fn run(args: &[&str]) -> (bool, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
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

fn check(args: &[&str], expected: &[(&str, Value)]) -> Value {
    let (ok, json, stderr) = run(args);
    assert!(ok, "{args:?} failed: {stderr}");
    let first = &json.as_array().unwrap_or_else(|| panic!("{args:?}: not a list"))[0];
    for (pointer, v) in expected {
        assert_eq!(first.pointer(pointer), Some(v), "{args:?}: {pointer}");
    }
    json
}

#[test]
fn natnet_frame_json() {
    let f = data("natnet/mocapframe_packet_v3.bin");
    let j = check(
        &["decode", "natnet", f.to_str().unwrap(), "--json"],
        &[
            ("/type", "frame_of_data".into()),
            ("/frame", 162734.into()),
            ("/rigid_bodies/0/id", 2.into()),
            ("/rigid_bodies/0/valid", true.into()),
            ("/camera_mid_exposure", 1416497730518u64.into()),
            ("/transmit", 1416497748722u64.into()),
            ("/capture_time_ns", Value::Null),
        ],
    );
    let b = &j[0]["rigid_bodies"][0];
    let expect_p = [0.1744466, 1.4471314, -0.7343040];
    let expect_q = [-0.05459423, 0.5099482, 0.04370357, -0.8573577];
    for (k, e) in expect_p.iter().enumerate() {
        assert!((b["position"][k].as_f64().unwrap() - e).abs() < 1e-6);
    }
    for (k, e) in expect_q.iter().enumerate() {
        assert!((b["orientation"][k].as_f64().unwrap() - e).abs() < 1e-6);
    }
    assert!((j[0]["timestamp_s"].as_f64().unwrap() - 1356.1166666666666).abs() < 1e-9);
}

#[test]
fn natnet_other_message_types() {
    for (file, ty) in [
        ("serverinfo_packet_v3.bin", "server_info"),
        ("modeldef_packet_v3.bin", "model_def"),
        ("connect_packet_v3.bin", "connect"),
        ("discovery_packet_v3.bin", "discovery"),
        ("echorequest_packet_v3.bin", "echo_request"),
        ("echoresponse_packet_v3.bin", "echo_response"),
        ("requestmodeldef_packet_v3.bin", "request_model_def"),
    ] {
        let f = data(&format!("natnet/{file}"));
        check(
            &["decode", "natnet", f.to_str().unwrap(), "--json"],
            &[("/type", ty.into())],
        );
    }
}

#[test]
fn ouster_scans_json_for_both_profiles() {
    for (stem, frame_id) in [("OS-1-32-G_v2.1.1_1024x10", 638), ("OS-0-32-U1_v2.2.0_1024x10", 1453)] {
        if !have(&format!("lidar/{stem}.pcap")) {
            continue;
        }
        let pcap = data(&format!("lidar/{stem}.pcap"));
        let meta = data(&format!("lidar/{stem}.json"));
        let j = check(
            &[
                "decode",
                "ouster",
                pcap.to_str().unwrap(),
                "--meta",
                meta.to_str().unwrap(),
                "--json",
            ],
            &[
                ("/frame_id", frame_id.into()),
                ("/beams", 32.into()),
                ("/columns", 1024.into()),
                ("/complete", true.into()),
            ],
        );
        assert_eq!(j.as_array().unwrap().len(), 1);
        // `valid` and `range_sum_mm` agree with the library's scan (itself digest-checked).
        let m =
            syncscan_sensors::decode::ouster::OusterMeta::from_json(&std::fs::read_to_string(&meta).unwrap()).unwrap();
        let (d, _) = syncscan_sensors::decode::capture::read_capture(&std::fs::read(&pcap).unwrap()).unwrap();
        let mut b = syncscan_sensors::decode::ouster::ScanBatcher::new(m.clone());
        for p in d.iter().filter(|d| d.dst_port() == Some(m.udp_port_lidar)) {
            let _ = b.push(&p.payload, None).unwrap();
        }
        let s = b.finish().unwrap();
        assert_eq!(j[0]["valid"], s.range.iter().filter(|&&r| r != 0).count());
        assert_eq!(j[0]["range_sum_mm"], s.range.iter().map(|&r| u64::from(r)).sum::<u64>());
        assert!(j[0]["capture_time_ns"].as_i64().unwrap() > 1_600_000_000_000_000_000);
    }
}

#[test]
fn ouster_without_meta_fails_with_a_message() {
    let pcap = data("lidar/OS-1-32-G_v2.1.1_1024x10.pcap");
    let (ok, _, stderr) = run(&["decode", "ouster", pcap.to_str().unwrap(), "--json"]);
    assert!(!ok);
    assert!(stderr.contains("--meta"), "{stderr}");
}

#[test]
fn vlp16_dtrack_and_sick_json() {
    // `vlp16` is the former name of `velodyne`: one document, not a list.
    let p = data("lidar/VLI-16-one-packet.pcap");
    // Its product byte (0x1e) names no model: without --model it is refused by name.
    let (ok, _, stderr) = run(&["decode", "vlp16", p.to_str().unwrap(), "--json"]);
    assert!(!ok && stderr.contains("product id 0x1e"), "{stderr}");
    let (ok, j, stderr) = run(&["decode", "vlp16", p.to_str().unwrap(), "--model", "VLP16", "--json"]);
    assert!(ok, "{stderr}");
    assert_eq!(
        (j["data_packets"].as_u64(), j["model"].as_str()),
        (Some(1), Some("VLP16"))
    );
    assert_eq!(j["scans"][0]["packets"], 1);
    let ring_sum: u64 = j["scans"][0]["count_per_ring"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(j["scans"][0]["points"].as_u64(), Some(ring_sum));
    let p = data("dtrack/samples.txt");
    let j = check(
        &["decode", "dtrack", p.to_str().unwrap(), "--json"],
        &[
            ("/frame", 46565.into()),
            ("/timestamp_s", 9800.056909.into()),
            ("/bodies/0/id", 0.into()),
            ("/bodies/0/quality", 1.0.into()),
            (
                "/bodies/0/position_mm",
                serde_json::json!([2588.621, -280.866, 886.056]),
            ),
            (
                "/bodies/0/rotation/0",
                serde_json::json!([0.518842, 0.651151, -0.553900]),
            ),
        ],
    );
    assert_eq!(j.as_array().unwrap().len(), 2, "the file holds the frame twice");
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sensors/testdata/sick/measured_values_cm.bin");
    check(
        &["decode", "sick-lms", p.to_str().unwrap(), "--json"],
        &[
            ("/telegram", 0.into()),
            ("/ranges_mm", serde_json::json!([1000, 2500, 81910, 0, 81830])),
        ],
    );
}

#[test]
fn a_file_of_the_wrong_protocol_fails_cleanly() {
    let f = data("natnet/serverinfo_packet_v3.bin");
    let (ok, _, stderr) = run(&["decode", "vlp16", f.to_str().unwrap(), "--json"]);
    assert!(!ok);
    assert!(stderr.contains("shorter than a 1206-byte"), "{stderr}");
}

#[test]
fn truncated_capture_still_decodes_its_good_packets() {
    let pcap = std::fs::read(data("lidar/OS-1-32-G_v2.1.1_1024x10.pcap")).unwrap();
    let dir = std::env::temp_dir().join(format!("syncscan-decode-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cut = dir.join("cut.pcap");
    std::fs::write(&cut, &pcap[..pcap.len() * 3 / 4]).unwrap();
    let meta = data("lidar/OS-1-32-G_v2.1.1_1024x10.json");
    let j = check(
        &[
            "decode",
            "ouster",
            cut.to_str().unwrap(),
            "--meta",
            meta.to_str().unwrap(),
            "--json",
        ],
        &[("/frame_id", 638.into()), ("/complete", false.into())],
    );
    let received = j[0]["columns_received"].as_u64().unwrap();
    assert!(received > 600 && received < 1024, "{received}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `decode sick-cola` on the real LMS111 session (in the repository) and on a pcap of it:
/// the `--json` contract of issue #20, every scan against the session's index.
#[test]
fn sick_cola_json_matches_the_index() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/sick");
    let bin = dir.join("20210302_lms111.pcapng.json.device_to_host.cola_b.bin");
    let index: Value =
        serde_json::from_slice(&std::fs::read(dir.join("20210302_lms111.pcapng.json.index.json")).unwrap()).unwrap();
    let (ok, json, stderr) = run(&["decode", "sick-cola", bin.to_str().unwrap(), "--json"]);
    assert!(ok, "{stderr}");
    let scans = json["scans"].as_array().expect("an object with `scans`");
    let want: Vec<&Value> = index["telegrams_detail"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t.get("scan"))
        .collect();
    assert_eq!(scans.len(), 175);
    assert_eq!(want.len(), 175);
    for (s, w) in scans.iter().zip(&want) {
        for k in ["scan_counter", "telegram_counter", "time_since_startup_us"] {
            assert_eq!(s[k], w[k], "{k}");
        }
        assert_eq!(
            s["scan_frequency_hz"].as_f64().unwrap() * 100.0,
            w["scan_frequency_centiHz"].as_f64().unwrap()
        );
        let c = &s["channels"][0];
        let wc = &w["channels"][0];
        assert_eq!(c["name"], wc["name"]);
        assert_eq!(c["bits"], wc["bits"]);
        assert_eq!(c["scale"].as_f64(), wc["scale"].as_f64());
        assert_eq!(c["offset"].as_f64(), wc["offset"].as_f64());
        assert_eq!(
            c["start_angle_deg"].as_f64().unwrap() * 1e4,
            wc["start_angle_1e-4deg"].as_f64().unwrap()
        );
        assert_eq!(
            c["step_deg"].as_f64().unwrap() * 1e4,
            wc["angular_step_1e-4deg"].as_f64().unwrap()
        );
        assert_eq!(c["n"], wc["num_data"]);
        assert_eq!(c["sum"], wc["sum_data"]);
    }
    // The human-readable form names the other telegrams too.
    let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args(["decode", "sick-cola", bin.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("sAN SetAccessMode"), "{text}");
    assert!(text.contains("sSN LMDscandata scan 4 telegram 63336"), "{text}");
    // Garbage only: nothing decoded is an error.
    let junk = std::env::temp_dir().join(format!("syncscan-sick-cola-junk-{}.bin", std::process::id()));
    std::fs::write(&junk, b"\x02\x02\x02\x02\x00\x00\x00\x05sSN Lxx").unwrap();
    let (ok, _, stderr) = run(&["decode", "sick-cola", junk.to_str().unwrap(), "--json"]);
    std::fs::remove_file(&junk).unwrap();
    assert!(!ok && stderr.contains("nothing decoded"), "{stderr}");
}
