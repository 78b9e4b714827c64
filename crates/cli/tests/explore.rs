//! End to end: `syncscan explore`, run as the built binary (the `--json` contract).

use std::process::{Command, Output};

fn syncscan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args(args)
        .output()
        .expect("runs the binary")
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).expect("one JSON document")
}

fn fractions(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("a list")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

#[test]
fn explore_json_reports_both_strategies_through_shared_memory() {
    // A coarse grid and few candidates keep the debug build quick; the contract is the same.
    let out = json(&syncscan(&[
        "explore",
        "--views",
        "4",
        "--candidates",
        "20",
        "--resolution-mm",
        "50",
        "--json",
    ]));
    let nbv = fractions(&out["explored"]);
    let random = fractions(&out["random_explored"]);
    assert_eq!((nbv.len(), random.len()), (4, 4));
    // Both start with the same home view (the noise of the two frames differs).
    assert!(
        (nbv[0] - random[0]).abs() < 0.01 * nbv[0],
        "{} vs {}",
        nbv[0],
        random[0]
    );
    for f in nbv.iter().chain(random.iter()) {
        assert!(*f > 0.0 && *f <= 1.0);
    }
    for pair in nbv.windows(2).chain(random.windows(2)) {
        assert!(pair[1] >= pair[0]);
    }
    assert!(nbv[3] > nbv[0]);
    assert!(out["insert_points_per_s"].as_f64().unwrap() > 0.0);
    assert_eq!(out["transport"], "shm-latest");
    assert_eq!(out["voxels"], 80 * 80 * 40);
}

#[test]
fn explore_rejects_bad_arguments_with_a_message() {
    for args in [
        &["explore", "--views", "0"][..],
        &["explore", "--resolution-mm", "0"][..],
        &["explore", "--scene", "nope"][..],
    ] {
        let o = syncscan(args);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.starts_with("error:"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
