//! The targets, with the scenario of `syncscan sim sync` at its defaults.

use syncscan_sync::sim::SyncScenario;
use syncscan_sync::StampMethod;
use syncscan_sync::{Method, Stamp};

const S: i64 = 1_000_000_000;

/// The default estimator (hull) meets both targets; the others (passive: no drift tracking;
/// Kalman: noisier on 30 Hz data after only 10 s) meet the ratio.
#[test]
fn unsynced_clock_after_10_s_is_within_a_tenth_of_naive_and_100_us() {
    for method in Method::ALL {
        let mut s = SyncScenario::default();
        s.tof.method = method;
        for seed in 0..6 {
            // Stamps of the 10 s after a 10 s warm-up.
            let r = s.run(20 * S, seed).unwrap();
            let d = r.device(StampMethod::UnsyncedClock).unwrap();
            let (e, n) = (d.errors(), d.naive_errors());
            assert!(e.count > 250, "{e:?}");
            assert!(
                e.p99_ns * 10 <= n.p99_ns,
                "{method} seed {seed}: p99 {} ns vs naive {} ns",
                e.p99_ns,
                n.p99_ns
            );
            if method == Method::Hull {
                assert!(e.p99_ns <= 100_000, "{method} seed {seed}: p99 {} ns", e.p99_ns);
            }
        }
    }
}

#[test]
fn drift_is_tracked_over_ten_minutes() {
    let r = SyncScenario::default().run(600 * S, 11).unwrap();
    let d = r.device(StampMethod::UnsyncedClock).unwrap();
    // Error per minute after the warm-up must not grow: the last minutes are no worse than the
    // first ones (with 10 µs of slack for sampling noise) and all stay under 100 µs.
    let minute = |m: i64| d.errors_between(Stamp(m * 60 * S), Stamp((m + 1) * 60 * S));
    let first = minute(1).p99_ns.max(minute(2).p99_ns);
    for m in 1..10 {
        let e = minute(m);
        assert!(e.count > 1_500, "minute {m}: {e:?}");
        assert!(e.p99_ns <= 100_000, "minute {m}: {e:?}");
        assert!(
            e.p99_ns <= 2 * first + 10_000,
            "minute {m}: p99 {} ns, first minutes {first} ns",
            e.p99_ns
        );
        assert!(e.mean_ns.abs() <= 50_000.0, "minute {m}: {e:?}");
    }
}

#[test]
fn every_device_beats_arrival_stamping_with_the_defaults() {
    let r = SyncScenario::default().run(30 * S, 5).unwrap();
    assert_eq!(r.devices.len(), 4);
    let h = r.device(StampMethod::HSynced).unwrap().errors();
    assert!(h.max_ns <= 200, "h-synced: only the pulse jitter remains: {h:?}");
    let s = r.device(StampMethod::SSynced).unwrap().errors();
    assert!(s.p99_ns <= 20_000, "s-synced: {s:?}");
    for d in &r.devices {
        assert!(
            d.errors().p99_ns * 10 <= d.naive_errors().p99_ns,
            "{}: {:?} vs {:?}",
            d.name,
            d.errors(),
            d.naive_errors()
        );
    }
}
