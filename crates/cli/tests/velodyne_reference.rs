//! `syncscan decode velodyne --json` on real VLP-16 and HDL-32E captures, against the decodings
//! of an independent decoder (`velodyne-decoder` 3.1.0, `tests/data/velodyne/SOURCES.md`):
//! scan count, and per scan the points and range sum exactly, `count_per_ring` exactly, the
//! device times, and `sum_xyz_mm` within 1 mm per 1,000 points; the position packets' count,
//! PPS status and first NMEA sentence.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn repo_data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/velodyne")
        .join(name)
}

fn decode(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args(["decode", "velodyne"])
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?}: {stderr}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

/// Compares our document with a reference file; returns the scans compared.
fn compare(ours: &Value, reference: &Value, what: &str) -> usize {
    let r = reference["scans"].as_array().unwrap();
    let o = ours["scans"].as_array().unwrap();
    assert_eq!(o.len(), r.len(), "{what}: scan count");
    assert_eq!(reference["num_scans"].as_u64(), Some(r.len() as u64));
    for (i, (o, r)) in o.iter().zip(r).enumerate() {
        let ctx = format!("{what} scan {i}");
        assert_eq!(o["packets"], r["num_packets"], "{ctx}: packets");
        assert_eq!(o["points"], r["num_points"], "{ctx}: points");
        assert_eq!(o["range_sum_mm"], r["sum_range_mm"], "{ctx}: range sum");
        assert_eq!(o["count_per_ring"], r["count_per_ring"], "{ctx}: count per ring");
        assert_eq!(o["first_device_time_us"], r["first_packet_device_usec_toh"], "{ctx}");
        assert_eq!(o["last_device_time_us"], r["last_packet_device_usec_toh"], "{ctx}");
        let n = r["num_points"].as_f64().unwrap();
        for k in 0..3 {
            let (a, b) = (
                o["sum_xyz_mm"][k].as_f64().unwrap(),
                r["sum_xyz_mm_zero_vert_offset"][k].as_f64().unwrap(),
            );
            assert!(
                (a - b).abs() <= (n / 1000.0).max(1.0),
                "{ctx}: sum_xyz_mm[{k}] {a} vs {b} ({n} points)"
            );
        }
    }
    r.len()
}

fn reference(name: &str) -> Value {
    serde_json::from_slice(&std::fs::read(repo_data(name)).unwrap()).unwrap()
}

#[test]
fn vlp16_with_gps_matches_velodyne_decoder() {
    let pcap = repo_data("mrpt_sample_velodyne_vlp16_gps.pcap");
    let r = reference("mrpt_sample_velodyne_vlp16_gps.reference.json");
    let o = decode(&[pcap.to_str().unwrap()]);
    assert_eq!(o["model"], "VLP16");
    assert_eq!(o["return_mode"], "strongest");
    assert_eq!(o["data_packets"], r["num_data_packets_1206B"]);
    // MRPT's own test expects 4 scans from this file.
    assert_eq!(compare(&o, &r, "vlp16"), 4);
    let pos = &o["position_packets"];
    let t = &r["telemetry_512B_packets"];
    assert_eq!(pos["count"], t["count"]);
    assert_eq!(
        pos["pps_locked"], t["count"],
        "every position packet of the file is locked"
    );
    let nmea = t["first_3"][0]["nmea_sentence"].as_str().unwrap();
    assert_eq!(pos["first_nmea"].as_str(), Some(nmea.trim_end()));
    assert_eq!(pos["first_usec_toh"], t["first_3"][0]["usec_since_toh"]);
    let lonlat = &t["first_3"][0]["gps_position_lon_lat_alt"];
    let fix = &pos["first_fix"];
    assert!((fix["longitude_deg"].as_f64().unwrap() - lonlat[0].as_f64().unwrap()).abs() < 1e-9);
    assert!((fix["latitude_deg"].as_f64().unwrap() - lonlat[1].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(fix["valid"], true);
}

#[test]
fn vlp16_cut_at_zero_matches_velodyne_decoder() {
    let pcap = repo_data("mrpt_sample_velodyne_vlp16_gps.pcap");
    let r = reference("mrpt_sample_velodyne_vlp16_gps.reference_cut0.json");
    let o = decode(&[pcap.to_str().unwrap(), "--cut-angle", "0"]);
    assert_eq!(compare(&o, &r, "vlp16 cut 0"), 5);
}

#[test]
fn hdl32e_matches_velodyne_decoder() {
    let pcap = repo_data("mrpt_sample_velodyne_hdl32.pcap");
    let r = reference("mrpt_sample_velodyne_hdl32.reference.json");
    let o = decode(&[pcap.to_str().unwrap()]);
    assert_eq!(o["model"], "HDL32E");
    assert_eq!(o["position_packets"]["count"], 0);
    // MRPT's own test expects 3 scans from this file.
    assert_eq!(compare(&o, &r, "hdl32e"), 3);
}

#[test]
fn the_shared_copies_are_the_repository_copies() {
    // CI has the team's shared data beside the repository: the copies must not drift.
    let Some(dir) = std::env::var_os("SYNCSCAN_TEST_DATA").map(PathBuf::from) else {
        eprintln!("skipped: SYNCSCAN_TEST_DATA is not set");
        return;
    };
    for name in [
        "mrpt_sample_velodyne_vlp16_gps.pcap",
        "mrpt_sample_velodyne_hdl32.pcap",
        "mrpt_sample_velodyne_vlp16_gps.reference.json",
    ] {
        let Ok(shared) = std::fs::read(dir.join("velodyne").join(name)) else {
            eprintln!("skipped: {name} not in {}", dir.display());
            continue;
        };
        assert_eq!(shared, std::fs::read(repo_data(name)).unwrap(), "{name}");
    }
}

#[test]
fn bad_models_and_cut_angles_are_refused() {
    let pcap = repo_data("mrpt_sample_velodyne_hdl32.pcap");
    for args in [["--model", "VLP99"], ["--cut-angle", "400"]] {
        let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
            .args(["decode", "velodyne", pcap.to_str().unwrap()])
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success());
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(e.contains(args[0]), "{e}");
    }
}
