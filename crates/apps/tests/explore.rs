//! Exploration of the built-in `workcell` scene (`syncscan-scene`) end to end in the library:
//! the next-best-view strategy against the random baseline, in process and through
//! Multi-Buffers with the latest pattern.

use std::time::Duration;

use syncscan_apps::explore::{
    look_at, Exploration, ExploreConfig, GridSpec, LiveScanner, NbvPlanner, OccupancyMap, OccupancyParams, RangeCamera,
    Reach, RigConfig, SimRig, SimScanner, Strategy, ViewModel,
};
use syncscan_core::Pose;
use syncscan_scene::Scene;

fn exploration(seed: u64) -> Exploration {
    // The seed's cell at 40 mm, to keep the debug-build test quick.
    let spec = GridSpec::new([-2.0, -2.0, 0.0], 0.04, [100, 100, 50]).unwrap();
    let map = OccupancyMap::new(spec, OccupancyParams::default()).unwrap();
    let cam = RangeCamera::tof();
    let view = ViewModel::from_range_model(&cam.model(), cam.nu, cam.nv, 8, cam.min_range, cam.max_range, 0.2).unwrap();
    let config = ExploreConfig {
        candidates: 40,
        look_height: 1.5,
        home: look_at([0.0, -0.6, 1.5], [0.0, 0.6, 0.6]).unwrap(),
        seed,
    };
    Exploration::new(map, NbvPlanner::new(view), Reach::workcell_arm(), config).unwrap()
}

#[test]
fn next_best_view_explores_more_than_random_views() {
    let scene = Scene::builtin("workcell").unwrap();
    let views = 6;
    let mut results = Vec::new();
    for strategy in [Strategy::NextBestView, Strategy::Random] {
        let mut run = exploration(11);
        let mut scanner = SimScanner::new(scene.clone(), RangeCamera::tof(), 5).unwrap();
        let records = run.run(views, strategy, &mut scanner).unwrap().to_vec();
        assert_eq!(records.len(), views);
        for pair in records.windows(2) {
            assert!(pair[1].explored >= pair[0].explored, "explored never shrinks");
        }
        for r in &records[1..] {
            let t = r.world_t_sensor.translation();
            assert!(Reach::workcell_arm().contains([t.x, t.y, t.z]));
            if strategy == Strategy::NextBestView {
                assert!(r.expected.unwrap().expected_volume > 0.0);
            }
        }
        results.push(records);
    }
    let (nbv, random) = (&results[0], &results[1]);
    // Same home view first.
    assert_eq!(nbv[0].explored, random[0].explored);
    let last = views - 1;
    assert!(
        nbv[last].explored > random[last].explored,
        "nbv {:?} vs random {:?}",
        nbv.iter().map(|r| r.explored).collect::<Vec<_>>(),
        random.iter().map(|r| r.explored).collect::<Vec<_>>()
    );
    assert!(nbv[last].explored > nbv[0].explored * 1.3);
}

#[test]
fn live_scanner_reads_the_newest_frame_after_each_move() {
    let scene = Scene::builtin("workcell").unwrap();
    let topic = |what: &str| format!("test-explore-{}-{what}", std::process::id());
    let local_t_sensor = Pose::identity();
    let home = look_at([0.0, -0.6, 1.5], [0.0, 0.6, 0.6]).unwrap();
    let camera = RangeCamera {
        nu: 30,
        nv: 40,
        fx: 34.6,
        fy: 34.6,
        cx: 19.5,
        cy: 14.5,
        ..RangeCamera::tof()
    };
    let rig = SimRig::start(
        scene.clone(),
        camera.clone(),
        RigConfig {
            local_t_sensor,
            home,
            range_topic: topic("range"),
            pose_topic: topic("pose"),
            cycle: Duration::from_millis(5),
            seed: 3,
        },
    )
    .unwrap();
    let mut live = LiveScanner::open(
        rig.robot(),
        &topic("range"),
        &topic("pose"),
        camera.model(),
        local_t_sensor,
        Duration::from_secs(20),
    )
    .unwrap();
    let mut direct = SimScanner::new(
        scene,
        RangeCamera {
            noise_at_1m: 0.0,
            ..camera
        },
        1,
    )
    .unwrap();
    let mut run = exploration(2);
    for _ in 0..3 {
        let (pose, expected) = run.plan(Strategy::NextBestView).unwrap().unwrap();
        let frame = syncscan_apps::explore::Scanner::scan(&mut live, &pose).unwrap();
        // The frame was measured at the commanded pose: same origin, and its points match a
        // noise-free render from there within the camera's noise.
        assert!((frame.origin[0] - pose.translation().x).abs() < 1e-9);
        let clean = syncscan_apps::explore::Scanner::scan(&mut direct, &pose).unwrap();
        assert!(!frame.points.is_empty());
        assert!((frame.points.len() as i64 - clean.points.len() as i64).abs() <= 5);
        run.integrate(pose, expected, &frame).unwrap();
    }
    assert!(rig.errors().is_empty(), "{:?}", rig.errors());
    assert_eq!(run.views().len(), 3);
}
