//! DTrack ASCII decoder on the shared sample frame, both as printed (wrapped records) and in
//! the one-record-per-line wire form, plus damaged records.

mod common;

use syncscan_core::Stamp;
use syncscan_sensors::decode::dtrack::{decode_frame, decode_stream, DtrackError, Frame};

fn section(text: &str, begin: &str, end: &str) -> String {
    let a = text.find(begin).unwrap() + begin.len();
    let b = text.find(end).unwrap();
    text[a..b].to_string()
}

struct Expected {
    frame: u64,
    timestamp_s: f64,
    calibrated: u32,
    bodies: Vec<(u32, f64, [f64; 3], [f64; 9])>,
    skipped: Vec<&'static str>,
}

fn check(input: &str, expected: &Expected) {
    let fr: Frame = decode_frame(input.as_bytes()).unwrap();
    assert_eq!(fr.frame, Some(expected.frame));
    assert_eq!(fr.timestamp_s, Some(expected.timestamp_s));
    assert_eq!(fr.calibrated_bodies, Some(expected.calibrated));
    assert_eq!(fr.skipped, expected.skipped);
    assert_eq!(fr.bodies.len(), expected.bodies.len());
    for (b, (id, q, p, r)) in fr.bodies.iter().zip(&expected.bodies) {
        assert_eq!((b.id, b.quality, b.position_mm), (*id, *q, *p));
        // DTrack's b0..b8 are column-wise: row i, column j is b[3j + i].
        for i in 0..3 {
            for j in 0..3 {
                assert_eq!(b.rotation[i][j], r[3 * j + i]);
            }
        }
    }
}

fn sample() -> Expected {
    Expected {
        frame: 46565,
        timestamp_s: 9800.056909,
        calibrated: 3,
        bodies: vec![(
            0,
            1.0,
            [2588.621, -280.866, 886.056],
            [
                0.518842, -0.849428, 0.096310, 0.651151, 0.465681, 0.599286, -0.553900, -0.248222, 0.794720,
            ],
        )],
        skipped: vec!["6dmt2", "6dmtr"],
    }
}

#[test]
fn wire_and_literal_forms_decode_to_the_sample_values() {
    let text = String::from_utf8(common::data("dtrack/samples.txt")).unwrap();
    check(&section(&text, "#BEGIN-WIRE", "#END-WIRE"), &sample());
    check(&section(&text, "#BEGIN-LITERAL", "#END-LITERAL"), &sample());
    // The whole file holds the frame twice.
    assert_eq!(decode_stream(&text).unwrap().len(), 2);
}

#[test]
fn poses_are_metres_and_proper_rotations() {
    let text = String::from_utf8(common::data("dtrack/samples.txt")).unwrap();
    let fr = decode_frame(section(&text, "#BEGIN-WIRE", "#END-WIRE").as_bytes()).unwrap();
    let s = fr.bodies[0].to_pose_sample(Stamp(7));
    assert_eq!((s.sensor_id, s.stamp, s.quality), (0, Stamp(7), 1.0));
    let t = s.world_t_local.translation();
    assert!((t.x - 2.588621).abs() < 1e-9 && (t.z - 0.886056).abs() < 1e-9);
    // The rotation maps the x axis onto the matrix's first column (b0 b1 b2).
    let x = s.world_t_local.rotation() * nalgebra::Vector3::x();
    assert!((x - nalgebra::Vector3::new(0.518842, -0.849428, 0.096310)).norm() < 1e-4);
}

#[test]
fn untracked_body_has_zero_quality() {
    let fr = decode_frame(b"fr 1\n6d 1 [3 -1.000][0 0 0 0 0 0][1 0 0 0 1 0 0 0 1]\n").unwrap();
    assert!(!fr.bodies[0].tracked());
    assert_eq!(fr.bodies[0].to_pose_sample(Stamp(0)).quality, 0.0);
}

#[test]
fn damaged_records_give_typed_errors_and_the_next_frame_decodes() {
    let text = String::from_utf8(common::data("dtrack/samples.txt")).unwrap();
    let wire = section(&text, "#BEGIN-WIRE", "#END-WIRE");
    // Every truncation either decodes (a shorter but well-formed frame) or fails with a
    // typed error; none panics.
    for len in 0..wire.len() {
        match decode_frame(&wire.as_bytes()[..len]) {
            Ok(_) | Err(DtrackError::BadNumber { .. }) | Err(DtrackError::Malformed { .. }) => {}
            Err(e) => panic!("{len}: {e}"),
        }
    }
    let bad = [
        ("fr x1\n", "frame counter"),
        ("fr 1\nts nan\n", "timestamp"),
        ("fr 1\n6d 2 [0 1.0][1 2 3 4 5 6][1 0 0 0 1 0 0 0 1]\n", "bracket groups"),
        ("fr 1\n6d 1 [0 1.0][1 2 3 4 5][1 0 0 0 1 0 0 0 1]\n", "[2, 5, 9]"),
        ("fr 1\n6d 1 [0 1.0][1 2 3 4 5 6][1 0 0 0 1 0 0 0 1\n", "unclosed"),
        ("fr 1\n6d 1 [0 1.0][1 2 3 4 5 6][1 0 0 0 1 0 0 0 zz]\n", "`zz`"),
    ];
    for (input, needle) in bad {
        let e = decode_frame(input.as_bytes()).unwrap_err().to_string();
        assert!(e.contains(needle), "{input:?}: {e}");
        assert!(decode_frame(wire.as_bytes()).is_ok());
    }
    assert!(matches!(
        decode_frame(&[0x66, 0x72, 0xff]),
        Err(DtrackError::NotText(2))
    ));
    // Flipped bytes anywhere never panic.
    for i in 0..wire.len() {
        let mut b = wire.as_bytes().to_vec();
        b[i] ^= 0x5a;
        let _ = decode_frame(&b);
    }
}

#[test]
fn a_matrix_that_is_not_a_rotation_gives_quality_zero() {
    for m in [
        "0 0 0 0 0 0 0 0 0",
        "-1 0 0 0 1 0 0 0 1",
        "2 0 0 0 2 0 0 0 2",
        "1e300 1 1 1 1e300 1 1 1 -1e300",
    ] {
        let text = format!("fr 1\n6d 1 [0 1.0][1 2 3 0 0 0][{m}]\n");
        let fr = decode_frame(text.as_bytes()).unwrap();
        let s = fr.bodies[0].to_pose_sample(Stamp(0));
        assert_eq!(s.quality, 0.0, "{m}");
    }
}
