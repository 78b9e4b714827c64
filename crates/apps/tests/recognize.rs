//! The table-top task end to end in the library: the stereo scanner on the pan-tilt head over
//! the built-in `tabletop` scene (`syncscan-scene`), fused with the head's soft-synced poses
//! (`syncscan-fusion`), recognized and scored against the ground truth in the robot frame.

use syncscan_apps::recognize::{tabletop, ObjectClass, Recognizer, RecognizerConfig, TabletopRig};
use syncscan_scene::Scene;

#[test]
fn every_object_found_within_5_mm_at_1_m() {
    let scene = Scene::builtin("tabletop").unwrap();
    let rig = TabletopRig::default();
    let frames = rig.acquire(&scene).unwrap();
    assert_eq!(frames.len(), rig.frames);
    // The objects are about 1 m from the scanner.
    let truth = tabletop::ground_truth(&scene, &rig.world_t_robot);
    assert_eq!(truth.len(), 5);
    let sensor = frames[0].world_t_sensor.translation();
    for t in &truth {
        let d = ((t.position[0] - sensor.x).powi(2)
            + (t.position[1] - sensor.y).powi(2)
            + (t.position[2] - sensor.z).powi(2))
        .sqrt();
        assert!((0.8..1.25).contains(&d), "{} at {d} m", t.instance);
    }
    let points: Vec<[f32; 3]> = frames.iter().flat_map(|f| f.points.points.iter().copied()).collect();
    let found = Recognizer::new(RecognizerConfig::default())
        .unwrap()
        .recognize(&points)
        .unwrap();
    let score = tabletop::evaluate(&found.detections, &truth, 0.03);
    assert_eq!(score.found, 5, "{:#?}", found.detections);
    assert_eq!(score.false_positives, 0, "{:#?}", found.detections);
    assert!(score.max_position_error < 0.005, "{:#?}", score.matches);
    for m in &score.matches {
        assert!(m.radius_error.abs() < 0.003, "{m:?}");
        assert!(m.class_correct, "{m:?}");
    }
    let bottles = found
        .detections
        .iter()
        .filter(|d| d.class == ObjectClass::Bottle)
        .count();
    assert_eq!(bottles, 3);
}
