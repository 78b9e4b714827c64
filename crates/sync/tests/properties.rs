//! Property tests over many seeds: stamps are never worse than arrival stamping, h-synced stamps
//! are the pulse times, and wraps, missed pulses and resets are handled.

use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use syncscan_sync::sim::SyncScenario;
use syncscan_sync::StampMethod;
use syncscan_sync::{HSyncConfig, HSyncStamper, Method, PulseTrain, Stamp, Transport};

/// An h-synced device on a pulse train's output 0.
struct HDevice {
    /// Counter width and value before the first trigger.
    bits: u32,
    start: u64,
    /// Readings to make.
    n: usize,
    /// Its link to the host.
    link: Transport,
    /// Reading indices at which it misses a pulse or restarts its counter.
    missed: Option<usize>,
    reset: Option<usize>,
}

/// Runs `dev` and returns, per delivered reading in arrival order, (stamp, true pulse time,
/// reading index).
fn hsync_run(seed: u64, train: &PulseTrain, dev: HDevice) -> Vec<(Stamp, Stamp, usize)> {
    let HDevice {
        bits,
        start,
        n,
        link,
        missed,
        reset,
    } = dev;
    let mut rng = StdRng::seed_from_u64(seed);
    let d = train.dividers()[0] as u64;
    let sync_link = Transport {
        floor_ns: 50_000,
        jitter_mean_ns: 20_000.0,
        long_delay_prob: 0.0,
        long_delay_ns: 0,
        loss_prob: 0.01,
    };
    let cfg = HSyncConfig::for_output(train, 0, link.floor_ns)
        .unwrap()
        .with_counter_bits(bits);
    let mut st = HSyncStamper::new(cfg).unwrap();
    // Events: (time, kind): kind 0 = sync message j, 1 = reading (counter, pulse j, index).
    let mut events: Vec<(Stamp, u8, u64, u64, usize)> = Vec::new();
    let mask = (1u64 << bits) - 1;
    let mut counter = start & mask;
    let mut j = d; // the first triggering pulse
    for i in 0..n {
        if missed == Some(i) {
            j += d; // the pulse that triggers reading i goes unseen: one more pulse
        }
        counter = if reset == Some(i) { 0 } else { (counter + 1) & mask };
        if let Some(a) = link.deliver(train.time_of(j), &mut rng) {
            events.push((a, 1, counter, j, i));
        }
        j += d;
    }
    for p in 0..=j + 100 {
        if let Some(a) = sync_link.deliver(train.time_of(p), &mut rng) {
            events.push((a, 0, 0, p, 0));
        }
    }
    events.sort_by_key(|e| (e.0, e.1));
    let mut out = Vec::new();
    for (at, kind, c, p, i) in events {
        if kind == 0 {
            st.on_sync(&train.message(p));
        } else if let Some(s) = st.stamp(c, at) {
            out.push((s.stamp, train.time_of(p), i));
        }
    }
    out
}

fn mismatches(run: &[(Stamp, Stamp, usize)], from_index: usize) -> usize {
    run.iter().filter(|(s, t, i)| *i >= from_index && s != t).count()
}

proptest! {
    // 64 cases by default; PROPTEST_CASES=N for a longer hunt.
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(64)
    ))]

    #[test]
    fn h_synced_stamps_are_the_pulse_times(seed in any::<u64>(), rate in prop::sample::select(vec![200u32, 500, 1000]), div in 1u32..4, bits in 8u32..33, start in any::<u64>()) {
        let train = PulseTrain::new(rate, &[div]).unwrap().with_epoch(Stamp(1_000_000_007));
        let period = 1e9 * div as f64 / rate as f64;
        // Jitter well inside a period, 1% of readings 20 ms late (reordered), 1% lost.
        let link = Transport { floor_ns: 100_000, jitter_mean_ns: period / 10.0, long_delay_prob: 0.01, long_delay_ns: 20_000_000, loss_prob: 0.01 };
        let run = hsync_run(seed, &train, HDevice { bits, start, n: 600, link, missed: None, reset: None });
        prop_assert!(run.len() > 500);
        // The very first reading may be matched wrongly if it was late; every later one is exact.
        prop_assert_eq!(mismatches(&run, 1), 0);
    }

    #[test]
    fn missed_pulses_wraps_and_resets_are_handled(seed in any::<u64>(), bits in 6u32..12, start in any::<u64>(), miss in 50usize..250, reset in 300usize..550) {
        let train = PulseTrain::new(1000, &[2]).unwrap();
        let link = Transport { floor_ns: 100_000, jitter_mean_ns: 100_000.0, long_delay_prob: 0.0, long_delay_ns: 0, loss_prob: 0.0 };
        let run = hsync_run(seed, &train, HDevice { bits, start, n: 600, link, missed: Some(miss), reset: Some(reset) });
        // Counters of 6..12 bits wrap several times in 600 readings. A missed pulse costs at most
        // `confirm - 1` = 2 stamps one pulse early. A reset costs nothing, unless the counter
        // fell by less than a quarter of its range: that looks like late readings (or, when it
        // falls to the value it had, like a missed pulse) until `confirm` = 3 readings agree, so
        // it costs at most 2 stamps too.
        let wrong: Vec<usize> = run.iter().filter(|(s, t, i)| *i >= 1 && s != t).map(|r| r.2).collect();
        prop_assert!(wrong.len() <= 4, "wrong at {:?}", wrong);
        prop_assert!(
            wrong.iter().all(|&i| (miss..miss + 2).contains(&i) || (reset..reset + 2).contains(&i)),
            "wrong at {:?}",
            wrong
        );
    }

    #[test]
    fn stamps_are_never_worse_than_arrival_stamping(seed in any::<u64>(), drift in -100.0f64..100.0, offset_s in -100.0f64..100.0, method in prop::sample::select(Method::ALL.to_vec())) {
        let mut s = SyncScenario::default();
        s.tof.clock.drift_ppm = drift;
        s.tof.clock.offset_ns = (offset_s * 1e9) as i64;
        s.tracker.clock.drift_ppm = -drift;
        s.webcam.clock.drift_ppm = drift / 2.0;
        s.tof.method = method;
        s.warmup_ns = 5_000_000_000;
        let r = s.run(20_000_000_000, seed).unwrap();
        for d in &r.devices {
            let (e, n) = (d.errors(), d.naive_errors());
            prop_assert!(e.count > 50, "{}: {} stamps", d.name, e.count);
            prop_assert!(e.p99_ns <= n.p99_ns, "{} ({}): p99 {} ns vs naive {} ns", d.name, d.stamper, e.p99_ns, n.p99_ns);
        }
    }
}

#[test]
fn simulated_wraps_and_resets_are_handled() {
    let mut s = SyncScenario::default();
    s.profiler.counter_bits = 8; // wraps every 2.56 s at 100 Hz
    s.profiler.reset_at_ns = Some(17_000_000_000);
    s.tof.tick_hz = 1_000_000_000; // a 32-bit ns counter wraps every 4.3 s
    s.tof.clock_step = Some((23_000_000_000, -1_500_000_000));
    s.warmup_ns = 10_000_000_000;
    for seed in 0..4 {
        let r = s.run(40_000_000_000, seed).unwrap();
        let p = r.device(StampMethod::HSynced).unwrap().errors();
        assert!(p.max_ns < 1_000, "seed {seed}: profiler {p:?}");
        let tof = r.device(StampMethod::UnsyncedClock).unwrap();
        // Through four wraps, and after the clock step once the estimator has re-converged.
        let before = tof.errors_between(Stamp(10_000_000_000), Stamp(23_000_000_000));
        let after = tof.errors_between(Stamp(33_000_000_000), Stamp(40_000_000_000));
        assert!(
            before.p99_ns < 100_000 && after.p99_ns < 100_000,
            "seed {seed}: tof {before:?} {after:?}"
        );
    }
}

#[test]
fn missed_triggers_in_the_simulation_cost_little() {
    let mut s = SyncScenario::default();
    s.profiler.miss_prob = 0.001;
    let mut rng = StdRng::seed_from_u64(9);
    let r = s.run(60_000_000_000, rng.random()).unwrap();
    let d = r.device(StampMethod::HSynced).unwrap();
    let wrong = d.records.iter().filter(|r| r.err_ns.abs() > 1_000).count();
    // About 50 misses in 5000 readings, each costing at most two stamps.
    assert!(wrong <= 2 * 100, "{wrong} wrong stamps");
    assert!(d.errors().p99_ns < 1_000);
}

proptest! {
    /// Garbage in (any 64-bit values, in any order) never panics, in any stamper or estimator.
    #[test]
    fn no_input_panics(pairs in proptest::collection::vec((any::<i64>(), any::<i64>(), any::<u64>()), 1..60)) {
        use syncscan_sync::{ArrivalStamper, ClockEstimator, ClockStamper, SSyncStamper, SyncMessage, TickRate, Unwrapper};
        let train = PulseTrain::new(300, &[3]).unwrap();
        let mut h = HSyncStamper::new(HSyncConfig::for_output(&train, 0, 500_000).unwrap()).unwrap();
        let mut s = SSyncStamper::new(20_000);
        let mut a = ArrivalStamper::new(500_000).with_nominal_rate(30.0, Method::Hull);
        let mut stampers: Vec<ClockStamper<_>> = Method::ALL.iter().map(|m| ClockStamper::new(m.build(), 500_000)).collect();
        let mut ticks = ClockStamper::new(Method::Kalman.build(), 0).with_ticks(TickRate::parse("3312787").unwrap(), Some(Unwrapper::new(32).unwrap()));
        for (d, t, c) in pairs {
            let msg = SyncMessage { pulse_index: c, global: Stamp(t), divider_mask: c as u32 };
            h.on_sync(&msg);
            let _ = h.stamp(c, Stamp(t));
            s.on_sync(d, &msg);
            let _ = s.stamp(d);
            let _ = a.stamp(Stamp(t));
            for st in &mut stampers {
                let _ = st.stamp_ns(d, Stamp(t));
                let _ = st.estimator().estimate(d);
            }
            let _ = ticks.stamp_ticks(c, Stamp(t));
        }
    }
}

/// A counter-example the property above found in CI (proptest's minimal failing input): the
/// webcam's arrival stamps smoothed at the nominal rate (hull) reached a p99 error of 28.0 ms
/// against 12.2 ms for naive arrival stamping: the first arrival was 9 ms late, the estimate
/// started from it stayed too high (early arrivals were not learnt from), and 16 frames slipped
/// by one period before the smoothing restarted. Fixed in `ArrivalStamper` (robust acquisition,
/// and a restart after two early arrivals in a row).
#[test]
fn smoothed_arrival_counterexample_from_ci() {
    assert_never_worse_than_arrival_stamping(17965534939484457614, -14.788971062935927, 0.0, Method::Passive);
}

/// A counter-example the property found with `PROPTEST_RNG_SEED=2` while the fix above was
/// under way (a first version of robust acquisition): p99 11.6 ms against 9.8 ms naive. The
/// 64th arrival was 23 ms late, and choosing the frame phase as the start of the half period
/// holding the most arrival phases took that late one (its half period wraps around onto the
/// cluster of on-time phases), so every on-time frame was labelled one frame late and the line
/// ended up 500 ppm steep. The phase is now the one implying the least summed delay.
#[test]
fn smoothed_arrival_counterexample_late_64th_arrival() {
    assert_never_worse_than_arrival_stamping(3561896520812661864, -42.35532246643407, 0.0, Method::Passive);
}

/// The body of `stamps_are_never_worse_than_arrival_stamping` for one input, panicking.
fn assert_never_worse_than_arrival_stamping(seed: u64, drift: f64, offset_s: f64, method: Method) {
    let mut s = SyncScenario::default();
    s.tof.clock.drift_ppm = drift;
    s.tof.clock.offset_ns = (offset_s * 1e9) as i64;
    s.tracker.clock.drift_ppm = -drift;
    s.webcam.clock.drift_ppm = drift / 2.0;
    s.tof.method = method;
    s.warmup_ns = 5_000_000_000;
    let r = s.run(20_000_000_000, seed).unwrap();
    for d in &r.devices {
        let (e, n) = (d.errors(), d.naive_errors());
        assert!(e.count > 50, "{}: {} stamps", d.name, e.count);
        assert!(
            e.p99_ns <= n.p99_ns,
            "{} ({}): p99 {} ns vs naive {} ns",
            d.name,
            d.stamper,
            e.p99_ns,
            n.p99_ns
        );
    }
}

/// A counter-example of `h_synced_stamps_are_the_pulse_times` (proptest's minimal failing
/// input with `PROPTEST_RNG_SEED=2`): an 8-bit trigger counter at 1000 Hz starting at 0 got one
/// stamp matched 20 pulses late. Readings 580, 591 and 592 were 20 ms late and arrived after the
/// last on-time one, so nothing broke the streak of late readings: they were taken for a counter
/// reset, and (with that fixed) for a missed pulse. Fixed in `HSyncStamper`: a late reading that
/// fills a gap in the counts is evidence of neither.
#[test]
fn h_synced_counterexample_from_ci() {
    let (seed, rate, div, bits, start) = (5465988812610761437u64, 1000u32, 1u32, 8u32, 0u64);
    let train = PulseTrain::new(rate, &[div]).unwrap().with_epoch(Stamp(1_000_000_007));
    let period = 1e9 * div as f64 / rate as f64;
    let link = Transport {
        floor_ns: 100_000,
        jitter_mean_ns: period / 10.0,
        long_delay_prob: 0.01,
        long_delay_ns: 20_000_000,
        loss_prob: 0.01,
    };
    let run = hsync_run(
        seed,
        &train,
        HDevice {
            bits,
            start,
            n: 600,
            link,
            missed: None,
            reset: None,
        },
    );
    assert!(run.len() > 500);
    assert_eq!(mismatches(&run, 1), 0);
}
