//! Cost per sample of the clock estimators (target: at most 1 µs each) and of the stampers.
//!
//! `cargo bench -p syncscan-sync --bench estimators`; criterion prints the time per sample
//! (throughput in elements/s: one element is one observation plus one estimate).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::hint::black_box;
use syncscan_sync::{
    ArrivalStamper, ClockEstimator, ClockStamper, DeviceClock, HSyncConfig, HSyncStamper, Method, PulseTrain, Stamp,
    Transport,
};

const N: usize = 10_000;

/// `N` readings of a 100 Hz device: (device time, compensated arrival).
fn data() -> Vec<(i64, Stamp)> {
    let mut rng = StdRng::seed_from_u64(1);
    let clock = DeviceClock::new(3_000_000_000, 50.0).with_jitter(1_000.0);
    let link = Transport::default();
    (0..N as i64)
        .filter_map(|k| {
            let t = Stamp(k * 10_000_000);
            let d = clock.read_ns(t, &mut rng);
            link.deliver(t, &mut rng).map(|a| (d, a - link.floor_ns))
        })
        .collect()
}

fn estimators(c: &mut Criterion) {
    let data = data();
    let mut g = c.benchmark_group("estimator observe+estimate");
    g.throughput(Throughput::Elements(data.len() as u64));
    for m in Method::ALL {
        g.bench_with_input(BenchmarkId::from_parameter(m.name()), &data, |b, data| {
            b.iter(|| {
                let mut e = m.build();
                let mut acc = 0i64;
                for &(d, a) in data {
                    e.observe(d, a);
                    acc = acc.wrapping_add(e.estimate(d).map_or(0, |s| s.0));
                }
                black_box(acc)
            })
        });
    }
    g.bench_with_input(BenchmarkId::from_parameter("clock_stamper(hull)"), &data, |b, data| {
        b.iter(|| {
            let mut st = ClockStamper::new(Method::Hull.build(), 0);
            let mut acc = 0i64;
            for &(d, a) in data {
                acc = acc.wrapping_add(st.stamp_ns(d, a).0);
            }
            black_box(acc)
        })
    });
    g.finish();
}

fn hsync(c: &mut Criterion) {
    let train = PulseTrain::new(1000, &[1]).unwrap();
    let mut g = c.benchmark_group("hsync stamp");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("on_sync+stamp", |b| {
        b.iter(|| {
            let mut st = HSyncStamper::new(HSyncConfig::for_output(&train, 0, 100_000).unwrap()).unwrap();
            let mut acc = 0i64;
            for j in 0..N as u64 {
                st.on_sync(&train.message(j));
                let s = st.stamp(j, train.time_of(j) + 300_000).map_or(0, |s| s.stamp.0);
                acc = acc.wrapping_add(s);
            }
            black_box(acc)
        })
    });
    g.finish();
}

/// Smoothed arrival stamping at the nominal 100 Hz: a whole run (one acquisition of 64 arrivals,
/// then tracking), and the acquisition alone (its per-arrival cost grows with the arrivals).
fn arrival(c: &mut Criterion) {
    let arrivals: Vec<Stamp> = data().into_iter().map(|(_, a)| a).collect();
    let mut g = c.benchmark_group("arrival stamp");
    for (name, n) in [("smoothed (hull)", arrivals.len()), ("acquisition, 64 arrivals", 64)] {
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut st = ArrivalStamper::new(0).with_nominal_rate(100.0, Method::Hull);
                let mut acc = 0i64;
                for &a in &arrivals[..n] {
                    acc = acc.wrapping_add(st.stamp(black_box(a)).0);
                }
                black_box(acc)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, estimators, hsync, arrival);
criterion_main!(benches);
