//! One behaviour suite for every [`ClockEstimator`]: each test is instantiated for the passive,
//! hull and Kalman estimators (and the run-time [`AnyEstimator`]).

use rand::rngs::StdRng;
use rand::SeedableRng;
use syncscan_sync::{
    AnyEstimator, ClockEstimator, ClockStamper, DeviceClock, ErrorStats, HullEstimator, KalmanEstimator, Method,
    PassiveEstimator, Stamp, Transport,
};

/// One reading: device time, true acquisition time, arrival (`None`: lost).
struct Reading {
    device_ns: i64,
    truth: Stamp,
    arrival: Option<Stamp>,
}

fn readings(seed: u64, n: usize, rate_hz: f64, clock: DeviceClock, link: Transport, start: Stamp) -> Vec<Reading> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let truth = start + (k as f64 * 1e9 / rate_hz).round() as i64;
            Reading {
                device_ns: clock.read_ns(truth, &mut rng),
                truth,
                arrival: link.deliver(truth, &mut rng),
            }
        })
        .collect()
}

/// Stamps every delivered reading through a [`ClockStamper`]; returns (stamp error, naive error)
/// for readings from index `skip` on.
fn run<E: ClockEstimator>(est: E, rs: &[Reading], latency: i64, skip: usize) -> (Vec<i64>, Vec<i64>) {
    let mut st = ClockStamper::new(est, latency);
    let (mut errs, mut naive) = (Vec::new(), Vec::new());
    for (k, r) in rs.iter().enumerate() {
        let Some(a) = r.arrival else { continue };
        let s = st.stamp_ns(r.device_ns, a);
        if k >= skip {
            errs.push(s - r.truth);
            naive.push(a - r.truth);
        }
    }
    (errs, naive)
}

fn empty_has_no_estimate<E: ClockEstimator>(mut e: E) {
    assert_eq!(e.estimate(0), None);
    e.observe(10, Stamp(20));
    assert!(e.estimate(10).is_some());
    e.reset();
    assert_eq!(e.estimate(10), None);
}

fn exact_on_noise_free_data<E: ClockEstimator>(e: E) {
    let rs = readings(
        1,
        2_000,
        100.0,
        DeviceClock::new(5_000_000_000, 0.0),
        Transport::fixed(0),
        Stamp(1_000),
    );
    let (errs, _) = run(e, &rs, 0, 0);
    assert!(
        errs.iter().all(|&x| x.abs() <= 1),
        "max {:?}",
        errs.iter().map(|x| x.abs()).max()
    );
}

fn tracks_drift_on_noise_free_data<E: ClockEstimator>(e: E) {
    let rs = readings(
        2,
        6_000,
        100.0,
        DeviceClock::new(-3_000_000_000, 50.0),
        Transport::fixed(0),
        Stamp(0),
    );
    let (errs, _) = run(e, &rs, 0, 1_000);
    let s = ErrorStats::of(errs);
    assert!(s.max_ns <= 2_000, "{s:?}");
}

fn converges_under_one_sided_delays<E: ClockEstimator>(e: E) {
    let clock = DeviceClock::new(3_000_000_000, -50.0).with_jitter(1_000.0);
    let link = Transport::default();
    let rs = readings(3, 1_800, 30.0, clock, link, Stamp(0));
    let (errs, naive) = run(e, &rs, link.floor_ns, 300);
    let (s, n) = (ErrorStats::of(errs), ErrorStats::of(naive));
    assert!(s.p99_ns * 10 <= n.p99_ns, "{s:?} vs naive {n:?}");
}

fn reset_forgets_the_old_clock<E: ClockEstimator>(mut e: E) {
    for k in 0..200 {
        e.observe(k * 10_000_000, Stamp(k * 10_000_000 + 1_000_000_000));
    }
    e.reset();
    for k in 0..200 {
        e.observe(k * 10_000_000, Stamp(k * 10_000_000 - 7_000_000_000));
    }
    let got = e.estimate(2_000_000_000).unwrap();
    assert!((got.0 - (2_000_000_000 - 7_000_000_000)).abs() <= 1_000, "{got:?}");
}

fn huge_magnitudes_do_not_overflow<E: ClockEstimator>(e: E) {
    // A device epoch of ~30 years in ns against a global epoch of ~56 years.
    let rs = readings(
        4,
        3_000,
        100.0,
        DeviceClock::new(-800_000_000_000_000_000, 20.0),
        Transport::fixed(0),
        Stamp(1_765_584_000_000_000_000),
    );
    let (errs, _) = run(e, &rs, 0, 1_000);
    assert!(ErrorStats::of(errs).max_ns <= 2_000);
}

fn survives_a_gap_in_the_data<E: ClockEstimator>(e: E) {
    let clock = DeviceClock::new(1_000_000_000, 50.0);
    let link = Transport {
        long_delay_prob: 0.0,
        loss_prob: 0.0,
        ..Transport::default()
    };
    let mut rs = readings(5, 900, 30.0, clock, link, Stamp(0));
    rs.extend(readings(6, 300, 30.0, clock, link, Stamp(90_000_000_000)));
    let (errs, naive) = run(e, &rs, link.floor_ns, 900);
    let (s, n) = (ErrorStats::of(errs), ErrorStats::of(naive));
    assert!(s.p99_ns <= n.p99_ns, "{s:?} vs naive {n:?}");
}

fn late_out_of_order_readings_are_harmless<E: ClockEstimator + Clone>(e: E) {
    // The same readings twice: once in order, once with every 50th one delivered 40 ms late,
    // after readings that came after it. The late ones must not make the others worse.
    let clean = readings(
        7,
        3_000,
        100.0,
        DeviceClock::new(0, 30.0),
        Transport::fixed(0),
        Stamp(0),
    );
    let mut late = readings(
        7,
        3_000,
        100.0,
        DeviceClock::new(0, 30.0),
        Transport::fixed(0),
        Stamp(0),
    );
    for r in late.iter_mut().step_by(50) {
        r.arrival = r.arrival.map(|a| a + 40_000_000);
    }
    late.sort_by_key(|r| r.arrival);
    let worst = |rs: &[Reading]| {
        let mut st = ClockStamper::new(e.clone(), 0);
        let mut worst = 0;
        for r in rs {
            let s = st.stamp_ns(r.device_ns, r.arrival.unwrap());
            if r.truth > Stamp(10_000_000_000) && r.arrival.unwrap() - r.truth < 1_000_000 {
                worst = worst.max((s - r.truth).abs());
            }
        }
        worst
    };
    let (w_clean, w_late) = (worst(&clean), worst(&late));
    assert!(
        w_late <= w_clean + 500,
        "with late readings {w_late} ns, without {w_clean} ns"
    );
}

fn device_clock_step_restarts_the_estimate<E: ClockEstimator>(e: E) {
    let link = Transport::default();
    let mut rs = readings(8, 900, 30.0, DeviceClock::new(0, 50.0), link, Stamp(0));
    rs.extend(readings(
        9,
        900,
        30.0,
        DeviceClock::new(-42_000_000_000, 50.0),
        link,
        Stamp(30_000_000_000),
    ));
    let (errs, naive) = run(e, &rs, link.floor_ns, 900 + 300);
    let (s, n) = (ErrorStats::of(errs), ErrorStats::of(naive));
    assert!(s.p99_ns * 10 <= n.p99_ns, "{s:?} vs naive {n:?}");
}

macro_rules! conformance {
    ($name:ident, $make:expr) => {
        mod $name {
            use super::*;
            #[test]
            fn empty_has_no_estimate() {
                super::empty_has_no_estimate($make);
            }
            #[test]
            fn exact_on_noise_free_data() {
                super::exact_on_noise_free_data($make);
            }
            #[test]
            fn tracks_drift_on_noise_free_data() {
                super::tracks_drift_on_noise_free_data($make);
            }
            #[test]
            fn converges_under_one_sided_delays() {
                super::converges_under_one_sided_delays($make);
            }
            #[test]
            fn reset_forgets_the_old_clock() {
                super::reset_forgets_the_old_clock($make);
            }
            #[test]
            fn huge_magnitudes_do_not_overflow() {
                super::huge_magnitudes_do_not_overflow($make);
            }
            #[test]
            fn survives_a_gap_in_the_data() {
                super::survives_a_gap_in_the_data($make);
            }
            #[test]
            fn late_out_of_order_readings_are_harmless() {
                super::late_out_of_order_readings_are_harmless($make);
            }
            #[test]
            fn device_clock_step_restarts_the_estimate() {
                super::device_clock_step_restarts_the_estimate($make);
            }
        }
    };
}

conformance!(passive, PassiveEstimator::default());
conformance!(hull, HullEstimator::default());
conformance!(kalman, KalmanEstimator::default());
conformance!(any_kalman, Method::Kalman.build());

#[test]
fn method_names_round_trip() {
    for m in Method::ALL {
        assert_eq!(m.name().parse::<Method>(), Ok(m));
        let e: AnyEstimator = m.build();
        assert_eq!(e.name(), m.name());
    }
    assert!("olson".parse::<Method>().is_err());
}

#[test]
fn drift_estimators_report_the_drift() {
    let rs = readings(
        10,
        6_000,
        100.0,
        DeviceClock::new(0, 50.0),
        Transport::default(),
        Stamp(0),
    );
    for m in [Method::Hull, Method::Kalman] {
        let mut e = m.build();
        for r in &rs {
            if let Some(a) = r.arrival {
                e.observe(r.device_ns, a - 500_000);
            }
        }
        let d = e.drift_ppm().unwrap();
        assert!((d - 50.0).abs() < 2.0, "{m}: {d} ppm");
    }
    assert_eq!(PassiveEstimator::default().drift_ppm(), None);
}
