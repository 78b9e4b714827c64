//! Explores the built-in `workcell` scene in process: next-best views against random views
//! from the same candidates, printing the explored fraction of the seed's work cell (4 x 4 x
//! 2 m at 20 mm) after each view. `syncscan explore` runs the same through Multi-Buffers.
//!
//! ```text
//! cargo run --release -p syncscan-apps --example explore_workcell [VIEWS]
//! ```

use syncscan_apps::explore::{
    look_at, Exploration, ExploreConfig, NbvPlanner, OccupancyMap, RangeCamera, Reach, SimScanner, Strategy, ViewModel,
};
use syncscan_scene::Scene;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let views: usize = match std::env::args().nth(1) {
        Some(v) => v.parse().map_err(|_| "VIEWS must be a positive integer")?,
        None => 10,
    };
    let scene = Scene::builtin("workcell")?;
    let cam = RangeCamera::tof();
    let mut table = Vec::new();
    for strategy in [Strategy::NextBestView, Strategy::Random] {
        let view = ViewModel::from_range_model(&cam.model(), cam.nu, cam.nv, 4, cam.min_range, cam.max_range, 0.2)?;
        let config = ExploreConfig {
            candidates: 100,
            look_height: 1.5,
            home: look_at([0.0, -0.6, 1.5], [0.0, 0.6, 0.6]).ok_or("bad home")?,
            seed: 1,
        };
        let mut run = Exploration::new(
            OccupancyMap::work_cell(),
            NbvPlanner::new(view),
            Reach::workcell_arm(),
            config,
        )?;
        let mut scanner = SimScanner::new(scene.clone(), cam.clone(), 1)?;
        let fractions: Vec<f64> = run
            .run(views, strategy, &mut scanner)?
            .iter()
            .map(|r| r.explored)
            .collect();
        let (points, seconds) = run.insert_totals();
        println!("{strategy:?}: {:.0} points/s inserted", points as f64 / seconds);
        table.push(fractions);
    }
    println!("view  next-best-view  random");
    for k in 0..table[0].len().max(table[1].len()) {
        let f = |v: Option<&f64>| v.map(|x| format!("{:.2} %", 100.0 * x)).unwrap_or_else(|| "-".into());
        println!("{:>4}  {:>14}  {:>8}", k + 1, f(table[0].get(k)), f(table[1].get(k)));
    }
    Ok(())
}
