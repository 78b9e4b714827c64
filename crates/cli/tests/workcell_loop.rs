//! End to end: closed-loop exploration of the work cell (issue #17). The explore node and the
//! robot (in the bridge process) are separate processes under the supervisor, talking through
//! the `goal` stream, its status answers and the robot's pose stream.

use std::process::Command;

#[test]
fn the_robot_executes_the_planned_views_and_refuses_what_it_cannot_reach() {
    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("syncscan-cli-workcell-{pid}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let workcell =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/workcell.toml")).unwrap();
    // The robot reaches less far than the planner's candidates (1.2 m from the shoulder), so
    // some goals are refused and the planner must go on with the next; no recording needed.
    let text = workcell
        .replace(
            "params = { goal = \"goal\" }",
            "params = { goal = \"goal\", workspace = { max_reach = 0.95 } }",
        )
        .replace("[record]\nout = \"recording.mcap\"\n", "");
    assert_ne!(text, workcell);
    let pipeline = dir.join("workcell.toml");
    std::fs::write(&pipeline, text).unwrap();
    let run_dir = dir.join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args([
            "run",
            pipeline.to_str().unwrap(),
            "--out",
            run_dir.to_str().unwrap(),
            "--seconds",
            "40",
            "--json",
        ])
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let e = &summary["apps"]["explore"];
    let n = |k: &str| e[k].as_u64().unwrap_or_else(|| panic!("{k} in {e}"));
    let f = |k: &str| e[k].as_f64().unwrap_or_else(|| panic!("{k} in {e}"));
    // Views were executed: the robot reached each goal within the stated bound.
    let views = n("views_executed");
    assert!(views >= 2, "{e}");
    assert!(n("arrivals_within_bound") >= views, "{e}");
    assert!(f("arrival_error_mm_max") <= f("arrival_bound_mm"), "{e}");
    assert!(f("arrival_error_deg_max") <= f("arrival_bound_deg"), "{e}");
    // Some goals were out of reach: refused with a clear message, and planning went on.
    assert!(n("goals_refused") >= 1, "{e}");
    let messages = e["goal_messages"].as_array().unwrap();
    assert!(
        messages
            .iter()
            .any(|m| m.as_str().unwrap().contains("outside the reach")),
        "{e}"
    );
    // Every goal sent was refused, executed, or is the one in flight at the end.
    let ended = n("goals_refused") + n("goal_errors") + n("goal_timeouts") + views + n("views_without_frame");
    assert!(n("goals_sent") >= ended && n("goals_sent") <= ended + 1, "{e}");
    assert_eq!(n("goal_errors"), 0, "{e}");
    // The map grew over the run; the curve and the view times are there for the report.
    let curve = e["explored_over_time"].as_array().unwrap();
    assert!(curve.len() >= 2);
    let first = curve[0][1].as_f64().unwrap();
    assert!(f("explored") > first, "{e}");
    assert_eq!(e["view_times_s"].as_array().unwrap().len() as u64, views);
}
