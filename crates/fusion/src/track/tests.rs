//! Unit tests of [`PoseTrack`]: a data-driven table through one `check` helper, and properties.

use super::*;
use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;

const MS: i64 = 1_000_000;

fn sample(ms: i64, x: f64, yaw: f64) -> PoseSample {
    PoseSample {
        sensor_id: 1,
        stamp: Stamp(ms * MS),
        quality: 1.0,
        world_t_local: Pose::new(
            Vector3::new(x, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        ),
    }
}

fn track(samples: &[PoseSample], interpolation: Interpolation) -> PoseTrack {
    let config = TrackConfig {
        max_gap_ns: 50 * MS,
        interpolation,
        ..TrackConfig::default()
    };
    let mut t = PoseTrack::new(1, config).unwrap();
    for s in samples {
        t.push(*s);
    }
    t
}

/// What a lookup should give: a translation x and yaw, or the name of the error.
#[derive(Debug, PartialEq)]
enum Expect {
    Pose { x: f64, yaw: f64, method: LookupMethod },
    Err(&'static str),
}

fn kind(e: &LookupError) -> &'static str {
    match e {
        LookupError::Empty { .. } => "empty",
        LookupError::TooOld { .. } => "too_old",
        LookupError::NotYetAvailable { .. } => "not_yet",
        LookupError::GapTooLarge { .. } => "gap",
        LookupError::ExtrapolationTooFar { .. } => "too_far",
    }
}

fn check(samples: &[PoseSample], at_ms: f64, extrapolate_ms: Option<i64>, expected: Expect) {
    let t = track(samples, Interpolation::Linear);
    let stamp = Stamp((at_ms * MS as f64).round() as i64);
    let got = match extrapolate_ms {
        None => t.lookup(stamp),
        Some(m) => t.lookup_extrapolated(stamp, m * MS),
    };
    match (got, expected) {
        (Ok(l), Expect::Pose { x, yaw, method }) => {
            assert!(
                (l.pose.translation().x - x).abs() < 1e-9,
                "at {at_ms}: x {} vs {x}",
                l.pose.translation().x
            );
            let (_, dyaw) = l.pose.distance(&sample(0, l.pose.translation().x, yaw).world_t_local);
            assert!(dyaw < 1e-9, "at {at_ms}: yaw off by {dyaw}");
            assert_eq!(l.method, method, "at {at_ms}");
        }
        (Err(e), Expect::Err(name)) => assert_eq!(kind(&e), name, "at {at_ms}: {e}"),
        (got, want) => panic!("at {at_ms}: got {got:?}, expected {want:?}"),
    }
}

#[test]
fn lookup_table() {
    let s = [
        sample(0, 0.0, 0.0),
        sample(10, 1.0, 0.2),
        sample(20, 3.0, 0.4),
        sample(100, 4.0, 0.6),
    ];
    use Expect::{Err as E, Pose as P};
    use LookupMethod::*;
    check(&[], 5.0, None, E("empty"));
    check(&s, -1.0, None, E("too_old"));
    check(
        &s,
        0.0,
        None,
        P {
            x: 0.0,
            yaw: 0.0,
            method: Exact,
        },
    );
    check(
        &s,
        2.5,
        None,
        P {
            x: 0.25,
            yaw: 0.05,
            method: Linear,
        },
    );
    check(
        &s,
        10.0,
        None,
        P {
            x: 1.0,
            yaw: 0.2,
            method: Exact,
        },
    );
    check(
        &s,
        15.0,
        None,
        P {
            x: 2.0,
            yaw: 0.3,
            method: Linear,
        },
    );
    // 20 ms to 100 ms is longer than the 50 ms maximum gap.
    check(&s, 21.0, None, E("gap"));
    check(
        &s,
        100.0,
        None,
        P {
            x: 4.0,
            yaw: 0.6,
            method: Exact,
        },
    );
    check(&s, 101.0, None, E("not_yet"));
    // Extrapolation only through its own method, only within its bound and the maximum gap.
    let near = [sample(0, 0.0, 0.0), sample(10, 1.0, 0.1)];
    check(&near, 15.0, None, E("not_yet"));
    check(
        &near,
        15.0,
        Some(5),
        P {
            x: 1.5,
            yaw: 0.15,
            method: Extrapolated { by_ns: 5 * MS },
        },
    );
    check(&near, 16.0, Some(5), E("too_far"));
    check(
        &near,
        -4.0,
        Some(5),
        P {
            x: -0.4,
            yaw: -0.04,
            method: Extrapolated { by_ns: 4 * MS },
        },
    );
    check(&near[..1], 1.0, Some(5), E("too_far"));
    check(&s, 110.0, Some(20), E("gap"));
}

#[test]
fn push_orders_replaces_and_bounds() {
    let config = TrackConfig {
        max_age_ns: 100 * MS,
        max_samples: 5,
        ..TrackConfig::default()
    };
    let mut t = PoseTrack::new(1, config).unwrap();
    assert_eq!(t.push(sample(20, 2.0, 0.0)), PushOutcome::Stored);
    assert_eq!(t.push(sample(10, 1.0, 0.0)), PushOutcome::Stored);
    assert_eq!(t.push(sample(10, 1.5, 0.0)), PushOutcome::Replaced);
    let stamps: Vec<i64> = t.samples().map(|s| s.stamp.0 / MS).collect();
    assert_eq!(stamps, [10, 20]);
    assert_eq!(t.lookup(Stamp(10 * MS)).unwrap().pose.translation().x, 1.5);
    let mut bad = sample(30, 3.0, 0.0);
    bad.quality = 0.0;
    assert_eq!(t.push(bad), PushOutcome::LowQuality);
    let mut other = sample(30, 3.0, 0.0);
    other.sensor_id = 2;
    assert_eq!(t.push(other), PushOutcome::OtherSensor);
    // Age bound: 150 ms evicts everything before 50 ms.
    t.push(sample(150, 0.0, 0.0));
    assert_eq!(t.oldest(), Some(Stamp(150 * MS)));
    assert_eq!(t.push(sample(40, 0.0, 0.0)), PushOutcome::TooOld);
    // Count bound.
    for k in 0..10 {
        t.push(sample(151 + k, 0.0, 0.0));
    }
    assert_eq!(t.len(), 5);
    assert_eq!(t.newest(), Some(Stamp(160 * MS)));
    t.forget_before(Stamp(158 * MS + 1));
    assert_eq!(t.oldest(), Some(Stamp(158 * MS)));
    assert!(PoseTrack::new(
        1,
        TrackConfig {
            max_gap_ns: 0,
            ..TrackConfig::default()
        }
    )
    .is_err());
}

#[test]
fn hermite_follows_a_circle_better_than_linear() {
    // A point on a circle of radius 1 m at 2 rad/s, sampled at 20 Hz, heading along the tangent.
    let samples: Vec<PoseSample> = (0..20)
        .map(|k| {
            let t = k as f64 * 0.05;
            let a = 2.0 * t;
            PoseSample {
                sensor_id: 1,
                stamp: Stamp(k * 50 * MS),
                quality: 1.0,
                world_t_local: Pose::new(
                    Vector3::new(a.cos(), a.sin(), 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a + 0.3 * (3.0 * t).sin()),
                ),
            }
        })
        .collect();
    let config = |interpolation| TrackConfig {
        interpolation,
        ..TrackConfig::default()
    };
    let mut lin = PoseTrack::new(1, config(Interpolation::Linear)).unwrap();
    let mut her = PoseTrack::new(1, config(Interpolation::CubicHermite)).unwrap();
    for s in &samples {
        lin.push(*s);
        her.push(*s);
    }
    let (mut el, mut eh, mut rl, mut rh) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..380 {
        let ns = 50 * MS + k * 2 * MS + MS / 3;
        let t = ns as f64 * 1e-9;
        let a = 2.0 * t;
        let truth = Pose::new(
            Vector3::new(a.cos(), a.sin(), 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a + 0.3 * (3.0 * t).sin()),
        );
        if ns > 900 * MS {
            break;
        }
        let (dl, al) = lin.lookup(Stamp(ns)).unwrap().pose.distance(&truth);
        let l = her.lookup(Stamp(ns)).unwrap();
        assert_eq!(l.method, LookupMethod::CubicHermite);
        let (dh, ah) = l.pose.distance(&truth);
        el = el.max(dl);
        eh = eh.max(dh);
        rl = rl.max(al);
        rh = rh.max(ah);
    }
    // Linear cuts the chord: sagitta r (1 - cos(0.05)) = 1.25 mm.
    assert!(el > 1e-3, "linear error {el}");
    assert!(eh < el / 5.0, "hermite {eh} vs linear {el}");
    assert!(rh < rl / 3.0, "hermite rotation {rh} vs linear {rl}");
}

fn quat() -> impl Strategy<Value = UnitQuaternion<f64>> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_filter("non-zero", |(a, b, c, d)| a * a + b * b + c * c + d * d > 1e-3)
        .prop_map(|(w, x, y, z)| UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z)))
}

fn two_sample_track(q0: UnitQuaternion<f64>, q1: UnitQuaternion<f64>, interpolation: Interpolation) -> PoseTrack {
    let mut t = PoseTrack::new(
        1,
        TrackConfig {
            interpolation,
            ..TrackConfig::default()
        },
    )
    .unwrap();
    for (ms, q, x) in [(0, q0, 0.0), (10, q1, 1.0)] {
        t.push(PoseSample {
            sensor_id: 1,
            stamp: Stamp(ms * MS),
            quality: 1.0,
            world_t_local: Pose::new(Vector3::new(x, -x, 2.0 * x), q),
        });
    }
    t
}

proptest! {
    /// SLERP takes the shortest arc: the angle from q0 grows linearly to the (<= pi) angle
    /// between q0 and q1, whichever sign the stored quaternions have.
    #[test]
    fn slerp_is_on_the_shortest_arc(q0 in quat(), q1 in quat(), alpha in 0.0f64..1.0, flip in any::<bool>()) {
        let q1s = if flip { UnitQuaternion::new_unchecked(-q1.into_inner()) } else { q1 };
        let t = two_sample_track(q0, q1s, Interpolation::Linear);
        let ns = (alpha * 10.0 * MS as f64).round() as i64;
        let a = ns as f64 / (10 * MS) as f64;
        let q = t.lookup(Stamp(ns)).unwrap().pose.rotation();
        let total = q0.angle_to(&q1);
        prop_assert!(total <= std::f64::consts::PI + 1e-9);
        prop_assert!((q0.angle_to(&q) - a * total).abs() < 1e-6, "{} vs {}", q0.angle_to(&q), a * total);
        prop_assert!((q.angle_to(&q1) - (1.0 - a) * total).abs() < 1e-6);
    }

    /// Both methods return every stored sample exactly at its stamp.
    #[test]
    fn lookup_at_sample_stamps_is_exact(steps in proptest::collection::vec((1i64..20, -1.0f64..1.0, quat()), 1..30), hermite in any::<bool>()) {
        let interpolation = if hermite { Interpolation::CubicHermite } else { Interpolation::Linear };
        let mut t = PoseTrack::new(1, TrackConfig { interpolation, ..TrackConfig::default() }).unwrap();
        let mut ns = 0;
        let mut stored = Vec::new();
        for (dt, x, q) in steps {
            ns += dt * MS;
            let s = PoseSample { sensor_id: 1, stamp: Stamp(ns), quality: 1.0, world_t_local: Pose::new(Vector3::new(x, 2.0 * x, 0.5), q) };
            t.push(s);
            stored.push(s);
        }
        for s in stored {
            let l = t.lookup(s.stamp).unwrap();
            prop_assert_eq!(l.method, LookupMethod::Exact);
            prop_assert_eq!(l.pose, s.world_t_local);
        }
    }

    /// Monotonic motion interpolates monotonically: a translation growing along x and a yaw
    /// growing by less than pi per interval give non-decreasing x and yaw at increasing stamps.
    #[test]
    fn linear_interpolation_is_monotonic(steps in proptest::collection::vec((1i64..30, 0.0f64..0.5, 0.0f64..3.0), 2..20), probes in proptest::collection::vec(0.0f64..1.0, 2..40)) {
        let mut samples = Vec::new();
        let (mut ns, mut x, mut yaw) = (0i64, 0.0, 0.0);
        for (dt, dx, dyaw) in steps {
            samples.push(PoseSample { sensor_id: 1, stamp: Stamp(ns), quality: 1.0, world_t_local: Pose::new(Vector3::new(x, 0.0, 0.0), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)) });
            ns += dt * MS;
            x += dx;
            yaw += dyaw;
        }
        let t = track(&samples, Interpolation::Linear);
        let end = samples.last().unwrap().stamp.0;
        let mut stamps: Vec<i64> = probes.iter().map(|p| (p * end as f64) as i64).collect();
        stamps.sort();
        let mut last = (f64::MIN, f64::MIN);
        for s in stamps {
            let p = t.lookup(Stamp(s)).unwrap().pose;
            // Unwrap the yaw against the samples: the yaw of the bracketing sample plus the
            // (< pi) increment to the interpolated rotation.
            let k = samples.partition_point(|q| q.stamp.0 <= s) - 1;
            let base = &samples[k];
            let base_yaw: f64 = samples[..=k].windows(2).map(|w| w[0].world_t_local.rotation().angle_to(&w[1].world_t_local.rotation())).sum();
            let yaw = base_yaw + base.world_t_local.rotation().angle_to(&p.rotation());
            let now = (p.translation().x, yaw);
            prop_assert!(now.0 >= last.0 - 1e-12 && now.1 >= last.1 - 1e-9, "{now:?} after {last:?}");
            last = now;
        }
    }
}
