//! Runs the `syncscan sim sync` scenario for a minute of simulated time and prints each device's
//! stamp error next to naive arrival stamping, then the same for the other clock estimators.
//!
//! `cargo run -p syncscan-sync --example simulate [SECONDS] [SEED]`

use syncscan_sync::sim::SyncScenario;
use syncscan_sync::Method;

fn main() {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut scenario = SyncScenario::default();
    let duration = (seconds * 1e9) as i64;
    scenario.warmup_ns = scenario.warmup_ns.min(duration / 2);
    for method in Method::ALL {
        scenario.tof.method = method;
        let report = scenario.run(duration, seed).expect("the default scenario is valid");
        println!(
            "-- {seconds} s simulated, seed {seed}, tof estimator {method}, {} events",
            report.events
        );
        for d in &report.devices {
            let (e, n) = (d.errors(), d.naive_errors());
            println!(
                "{:9} {:17} n={:6}  rms {:>10.0} ns  p99 {:>9} ns   naive rms {:>9.0} ns  p99 {:>9} ns",
                d.name,
                d.kind.name(),
                e.count,
                e.rms_ns,
                e.p99_ns,
                n.rms_ns,
                n.p99_ns
            );
        }
    }
}
