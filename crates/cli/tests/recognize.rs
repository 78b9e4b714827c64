//! End to end: `syncscan recognize`, run as the built binary (the `--json` contract and the
//! issue's target: every object found within 5 mm at 1 m range with the default noise).

use std::process::{Command, Output};

fn syncscan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args(args)
        .output()
        .expect("runs the binary")
}

#[test]
fn recognize_tabletop_finds_every_object_within_5_mm() {
    let o = syncscan(&["recognize", "--scene", "tabletop", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out: serde_json::Value = serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).expect("one JSON document");
    assert_eq!(out["objects"], 5);
    assert_eq!(out["found"], 5);
    assert_eq!(out["false_positives"], 0);
    let err = out["max_position_error_mm"].as_f64().unwrap();
    assert!(err < 5.0, "{err} mm");
    let dets = out["detections"].as_array().unwrap();
    assert_eq!(dets.len(), 5);
    for d in dets {
        assert!(d["matched"].is_string(), "{d}");
        assert_eq!(d["position"].as_array().unwrap().len(), 3);
        assert!(d["radius_error_mm"].as_f64().unwrap().abs() < 3.0, "{d}");
        assert!(["bottle", "glass"].contains(&d["class"].as_str().unwrap()));
    }
    assert_eq!(out["frame"], "robot");
    // Recognition ran in its own `syncscan node recognize` process on the newest frames.
    assert_eq!(out["transport"], "separate process, latest pattern");
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("syncscan.recognize-"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn recognize_in_process_gives_the_same_objects() {
    let o = syncscan(&["recognize", "--scene", "tabletop", "--in-process", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out: serde_json::Value = serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).expect("one JSON document");
    assert_eq!(out["found"], 5);
    assert_eq!(out["transport"], "in process");
    assert!(out["max_position_error_mm"].as_f64().unwrap() < 5.0);
}

#[test]
fn recognize_rejects_bad_arguments_with_a_message() {
    for args in [
        &["recognize", "--scene", "nope"][..],
        &["recognize", "--frames", "0"][..],
        &["recognize", "--noise-mm", "-1"][..],
    ] {
        let o = syncscan(args);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("error"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
