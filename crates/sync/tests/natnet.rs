//! Device logs read in real units: the NatNet frame in the repository's `tests/data/natnet/` and the synthetic
//! tracker log in `testdata/`.

use std::path::{Path, PathBuf};
use syncscan_sync::log::{estimate_log, read_log_file, LogOptions, TimeUnit, TimeValue};
use syncscan_sync::{ErrorStats, LatencyCompensation, Method, Stamp};

fn shared() -> PathBuf {
    syncscan_testdata::locate("natnet").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn natnet_frame_timestamps_convert_and_give_the_trackers_own_latency() {
    let path = shared().join("expected_decodings.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let hz = json["serverinfo_packet_v3.bin"]["high_resolution_clock_frequency"]
        .as_u64()
        .unwrap();
    let timing = &json["mocapframe_packet_v3.bin"]["timing_info"];
    let unit: TimeUnit = format!("ticks:{hz}").parse().unwrap();
    let ns = |field: &str| unit.to_ns(TimeValue::Ticks(timing[field].as_u64().unwrap())).unwrap();
    let mid = ns("camera_mid_exposure_timestamp");
    let transmit = ns("transmit_timestamp");
    // Motive reports 5.5 ms from mid-exposure to transmission: a latency the protocol bridge
    // can compensate per frame.
    assert_eq!(transmit - mid, 5_495_071);
    let mut lat = LatencyCompensation::new();
    lat.set("natnet", transmit - mid);
    assert_eq!(lat.compensate("natnet", Stamp(transmit)), Ok(Stamp(mid)));
}

#[test]
fn synthetic_tracker_log_is_corrected_by_every_method() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata");
    let truth: Vec<i64> = std::fs::read_to_string(dir.join("natnet_like.truth"))
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    for method in Method::ALL {
        let opts = LogOptions {
            device_unit: "ticks:3312787".parse().unwrap(),
            arrival_unit: TimeUnit::Seconds,
            method,
            latency_ns: 400_000,
            device_wrap_bits: None,
        };
        let rows = read_log_file(&dir.join("natnet_like.csv"), &opts).unwrap();
        assert_eq!(rows.len(), truth.len());
        let stamps = estimate_log(&rows, &opts).unwrap().stamps;
        // After the first second (120 frames).
        let errs = ErrorStats::of(stamps.iter().zip(&truth).skip(120).map(|(s, t)| s.0 - t));
        let naive = ErrorStats::of(rows.iter().zip(&truth).skip(120).map(|(r, t)| r.arrival.0 - t));
        assert!(
            errs.p99_ns * 10 <= naive.p99_ns,
            "{method}: {errs:?} vs naive {naive:?}"
        );
        assert!(errs.p99_ns <= 150_000, "{method}: {errs:?}");
    }
}
