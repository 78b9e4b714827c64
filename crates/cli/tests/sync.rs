//! End to end: `syncscan sim sync` and `syncscan sync estimate`, run as the built binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn syncscan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args(args)
        .output()
        .expect("runs the binary")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn testdata(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../sync/testdata")
        .join(name)
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("syncscan-cli-sync-{}-{name}", std::process::id()))
}

#[test]
fn sim_sync_json_has_one_row_per_kind_and_beats_arrival_stamping() {
    let o = syncscan(&["sim", "sync", "--seconds", "20", "--seed", "3", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("one JSON document");
    let rows = rows.as_array().expect("a list of rows");
    let kinds: Vec<&str> = rows.iter().map(|r| r["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["h_synced", "s_synced", "unsynced_clock", "unsynced_arrival"]);
    for r in rows {
        let obj = r.as_object().unwrap();
        let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "count",
                "device",
                "err_p99_ns",
                "err_rms_ns",
                "kind",
                "naive_err_p99_ns",
                "naive_err_rms_ns"
            ]
        );
        assert!(r["count"].as_u64().unwrap() > 250, "{r}");
        let (e, n) = (
            r["err_p99_ns"].as_i64().unwrap(),
            r["naive_err_p99_ns"].as_i64().unwrap(),
        );
        assert!(e * 10 <= n, "{r}");
        assert!(
            r["err_rms_ns"].as_f64().unwrap() < r["naive_err_rms_ns"].as_f64().unwrap(),
            "{r}"
        );
    }
    let clock = &rows[2];
    assert!(clock["err_p99_ns"].as_i64().unwrap() <= 100_000, "{clock}");
}

#[test]
fn sim_sync_is_reproducible_and_has_a_table() {
    let a = syncscan(&["sim", "sync", "--seconds", "12", "--seed", "9", "--json"]);
    let b = syncscan(&["sim", "sync", "--seconds", "12", "--seed", "9", "--json"]);
    assert_eq!(stdout(&a), stdout(&b));
    let t = syncscan(&["sim", "sync", "--seconds", "12", "--method", "kalman"]);
    assert!(t.status.success(), "{}", stderr(&t));
    let text = stdout(&t);
    for word in [
        "profiler",
        "tracker",
        "tof",
        "webcam",
        "clock estimator (kalman)",
        "naive p99",
    ] {
        assert!(text.contains(word), "{word} missing in\n{text}");
    }
}

#[test]
fn sim_sync_rejects_a_run_shorter_than_the_warmup() {
    let o = syncscan(&["sim", "sync", "--seconds", "5"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("--warmup 10 must be at least 0 and shorter than --seconds 5"),
        "{}",
        stderr(&o)
    );
    let o = syncscan(&["sim", "sync", "--method", "olson"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("unknown estimation method `olson`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn sync_estimate_corrects_a_tracker_log() {
    let input = testdata("natnet_like.csv");
    let out = temp("stamped.csv");
    let o = syncscan(&[
        "sync",
        "estimate",
        "--input",
        input.to_str().unwrap(),
        "--device-unit",
        "ticks:3312787",
        "--arrival-unit",
        "s",
        "--latency-ns",
        "400000",
        "--method",
        "hull",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("stamped 590 rows with hull"), "{}", stderr(&o));
    // The log's clock is 37 ppm fast; 5 s of 120 Hz data pin it down to a few ppm.
    let err = stderr(&o);
    let drift: f64 = err
        .split("drift ")
        .nth(1)
        .and_then(|s| s.split(" ppm").next())
        .and_then(|s| s.parse().ok())
        .expect("a drift");
    assert!((drift - 37.0).abs() < 4.0, "{err}");
    let csv = std::fs::read_to_string(&out).unwrap();
    std::fs::remove_file(&out).unwrap();
    let truth: Vec<i64> = std::fs::read_to_string(testdata("natnet_like.truth"))
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("device_time,arrival_time,global_stamp_ns"));
    let mut errs: Vec<i64> = lines
        .zip(&truth)
        .skip(120)
        .map(|(l, t)| l.rsplit(',').next().unwrap().parse::<i64>().unwrap() - t)
        .map(i64::abs)
        .collect();
    assert_eq!(errs.len(), 590 - 120);
    errs.sort_unstable();
    let p99 = errs[errs.len() * 99 / 100];
    assert!(p99 < 150_000, "p99 {p99} ns");
}

#[test]
fn sync_estimate_writes_to_stdout_and_reads_stdin() {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args([
            "sync",
            "estimate",
            "--input",
            "-",
            "--device-unit",
            "ms",
            "--arrival-unit",
            "ms",
            "--method",
            "passive",
        ])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"0,1000.5\n10,1010.2\n20,1020.9\n")
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // Olson: the offset bound is the lowest arrival - device so far (loosened by 100 ppm of 10 ms).
    assert_eq!(
        stdout(&o),
        "device_time,arrival_time,global_stamp_ns\n0,1000.5,1000500000\n10,1010.2,1010200000\n20,1020.9,1020201000\n"
    );
}

#[test]
fn sync_estimate_reports_bad_input_with_file_and_line() {
    let bad = temp("bad.csv");
    std::fs::write(&bad, "device_time,arrival_time\n1.0,2.0\n1.5,two\n").unwrap();
    let o = syncscan(&["sync", "estimate", "--input", bad.to_str().unwrap()]);
    std::fs::remove_file(&bad).unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains(&format!(
            "{}:3: arrival_time `two` is not a number in unit `s`",
            bad.display()
        )),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    let o = syncscan(&["sync", "estimate", "--input", "/nonexistent/x.csv"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("/nonexistent/x.csv"), "{}", stderr(&o));

    let o = syncscan(&["sync", "estimate", "--input", "x.csv", "--device-unit", "minutes"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unknown time unit `minutes`"), "{}", stderr(&o));

    let o = syncscan(&["sync", "estimate", "--input", "x.csv", "--device-wrap-bits", "16"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("only with a ticks:HZ device unit"),
        "{}",
        stderr(&o)
    );
}
