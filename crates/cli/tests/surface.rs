//! End-to-end tests of `syncscan eval surface`: the JSON contract, and clear errors (never a
//! panic) for a wrong scene name, a corrupt PLY and a mesh without a voxel size.

use std::path::PathBuf;
use std::process::Command;

fn syncscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_syncscan"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("syncscan-cli-surface-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A binary PLY of a 20 cm square on the `object` scene's table top (z = 0.74 m), 2 mm above it.
fn square_ply(comment: Option<&str>) -> Vec<u8> {
    let mut out = b"ply\nformat binary_little_endian 1.0\n".to_vec();
    if let Some(c) = comment {
        out.extend_from_slice(format!("comment {c}\n").as_bytes());
    }
    out.extend_from_slice(b"element vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n");
    for p in [
        [0.3f32, 0.1, 0.742],
        [0.5, 0.1, 0.742],
        [0.5, 0.3, 0.742],
        [0.3, 0.3, 0.742],
    ] {
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    for t in [[0i32, 1, 2], [0, 2, 3]] {
        out.push(3);
        for i in t {
            out.extend_from_slice(&i.to_le_bytes());
        }
    }
    out
}

#[test]
fn eval_surface_json_contract() {
    let mesh = tmp("square.ply");
    std::fs::write(&mesh, square_ply(Some("syncscan voxel_size 0.01"))).unwrap();
    let out = syncscan()
        .args(["eval", "surface", "--mesh"])
        .arg(&mesh)
        .args([
            "--scene",
            "object",
            "--json",
            "--truth-draws",
            "200000",
            "--mesh-samples",
            "20000",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // 2 mm above the table everywhere.
    let acc = v["accuracy_mm"].as_f64().unwrap();
    assert!((acc - 2.0).abs() < 0.05, "{v}");
    assert!(v["accuracy_p95_mm"].as_f64().unwrap() >= acc);
    // A 4 dm² patch of a scene of about 17.6 m²: a small but non-zero share.
    let c = v["completeness"].as_f64().unwrap();
    assert!(c > 0.0005 && c < 0.01, "{v}");
    assert_eq!(v["voxel_m"].as_f64().unwrap() as f32, 0.01);
    assert_eq!(v["threshold_mm"].as_f64().unwrap().round(), 20.0);
    assert_eq!(v["coverage"], "all");
    assert_eq!(v["triangles"], 2);
}

#[test]
fn eval_surface_errors_are_clear() {
    let mesh = tmp("square2.ply");
    std::fs::write(&mesh, square_ply(Some("syncscan voxel_size 0.01"))).unwrap();
    let run = |args: &[&str], mesh: &PathBuf| {
        let out = syncscan()
            .args(["eval", "surface", "--mesh"])
            .arg(mesh)
            .args(args)
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, err) = run(&["--scene", "no_such_scene"], &mesh);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("no_such_scene") && !err.contains("panicked"), "{err}");

    let corrupt = tmp("corrupt.ply");
    let mut bytes = square_ply(Some("syncscan voxel_size 0.01"));
    bytes.truncate(bytes.len() - 7);
    std::fs::write(&corrupt, &bytes).unwrap();
    let (code, err) = run(&["--scene", "object"], &corrupt);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("PLY") && !err.contains("panicked"), "{err}");

    std::fs::write(&corrupt, b"this is not a mesh").unwrap();
    let (code, err) = run(&["--scene", "object"], &corrupt);
    assert_eq!(code, Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    let bare = tmp("bare.ply");
    std::fs::write(&bare, square_ply(None)).unwrap();
    let (code, err) = run(&["--scene", "object"], &bare);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("--voxel"), "{err}");
}
