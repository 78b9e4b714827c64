//! Round trips in both serializations, hand-made CDR payloads (alignment, byte order), truncated
//! payloads as errors with offsets, and never-panic properties.

use std::borrow::Cow;

use proptest::prelude::*;
use syncscan_rosmsg::*;

fn header(frame: &str) -> Header<'_> {
    Header {
        seq: 0,
        stamp: Time {
            sec: 1_700_000_000,
            nanosec: 123_456_789,
        },
        frame_id: Cow::Borrowed(frame),
    }
}

fn samples() -> Vec<(String, Vec<u8>, Vec<u8>)> {
    let scan = LaserScan {
        header: header("laser"),
        angle_min: -1.5,
        angle_max: 1.5,
        angle_increment: 0.01,
        time_increment: 1e-5,
        scan_time: 0.1,
        range_min: 0.1,
        range_max: 30.0,
        ranges: vec![1.0, 2.5, f32::INFINITY, 0.05],
        intensities: vec![],
    };
    let cloud = PointCloud2 {
        header: header("velodyne"),
        height: 1,
        width: 2,
        fields: vec![
            PointField {
                name: "x".into(),
                offset: 0,
                datatype: 7,
                count: 1,
            },
            PointField {
                name: "y".into(),
                offset: 4,
                datatype: 7,
                count: 1,
            },
        ],
        is_bigendian: false,
        point_step: 8,
        row_step: 16,
        data: Cow::Owned((0u8..16).collect()),
        is_dense: true,
    };
    let tf = TfMessage {
        transforms: vec![TransformStamped {
            header: header("odom"),
            child_frame_id: "base_link".into(),
            transform: Transform {
                translation: Vector3 { x: 1.0, y: 2.0, z: 3.0 },
                rotation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        }],
    };
    let cam = CameraInfo {
        header: header("cam"),
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        d: vec![0.1, 0.2, 0.0, 0.0, 0.0],
        k: [525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0],
        ..Default::default()
    };
    let fix = NavSatFix {
        header: header("gps"),
        status: NavSatStatus { status: 1, service: 1 },
        latitude: 42.0,
        longitude: -71.0,
        altitude: 7.3,
        position_covariance_type: 2,
        ..Default::default()
    };
    let vel = VelodyneScan {
        header: header("velodyne"),
        packets: vec![VelodynePacket {
            stamp: Time { sec: 5, nanosec: 6 },
            data: Cow::Owned(vec![7u8; VELODYNE_PACKET_BYTES]),
        }],
    };
    let mut out = Vec::new();
    macro_rules! add {
        ($m:expr) => {
            out.push((
                $m.type_name_of().to_string(),
                $m.encode(Encoding::Cdr),
                $m.encode(Encoding::Ros1),
            ));
        };
    }
    trait Name {
        fn type_name_of(&self) -> &'static str;
    }
    impl<'a, T: RosMessage<'a>> Name for T {
        fn type_name_of(&self) -> &'static str {
            T::TYPE
        }
    }
    add!(scan);
    add!(cloud);
    add!(tf);
    add!(cam);
    add!(fix);
    add!(vel);
    add!(Imu {
        header: header("imu"),
        ..Default::default()
    });
    add!(Odometry {
        header: header("odom"),
        child_frame_id: "base".into(),
        ..Default::default()
    });
    add!(PoseStamped {
        header: header("map"),
        ..Default::default()
    });
    add!(Image {
        header: header("cam"),
        height: 2,
        width: 3,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: 3,
        data: Cow::Owned(vec![1, 2, 3, 4, 5, 6]),
    });
    out
}

#[test]
fn every_type_round_trips_in_both_encodings_and_every_truncation_fails_cleanly() {
    for (t, cdr, ros1) in samples() {
        for (bytes, enc) in [(&cdr, Encoding::Cdr), (&ros1, Encoding::Ros1)] {
            let m = AnyMessage::decode(&t, bytes, enc).unwrap().unwrap();
            assert_eq!(m.type_name(), t);
            // Re-encoding the decoded message gives the same bytes.
            let again = match &m {
                AnyMessage::LaserScan(x) => x.encode(enc),
                AnyMessage::PointCloud2(x) => x.encode(enc),
                AnyMessage::TfMessage(x) => x.encode(enc),
                AnyMessage::CameraInfo(x) => x.encode(enc),
                AnyMessage::NavSatFix(x) => x.encode(enc),
                AnyMessage::VelodyneScan(x) => x.encode(enc),
                AnyMessage::Imu(x) => x.encode(enc),
                AnyMessage::Odometry(x) => x.encode(enc),
                AnyMessage::PoseStamped(x) => x.encode(enc),
                AnyMessage::Image(x) => x.encode(enc),
                other => panic!("{other:?}"),
            };
            assert_eq!(&again, bytes, "{t} {enc:?}");
            // Every strict prefix is an error (never a panic), naming an offset inside it.
            for n in 0..bytes.len() {
                // CDR may end in alignment padding that no field needs: only check prefixes
                // that cut into a value.
                match AnyMessage::decode(&t, &bytes[..n], enc) {
                    Err(DecodeError::Short { offset, .. }) => assert!(offset <= n, "{t} {n}"),
                    Err(e) => panic!("{t} {enc:?} prefix {n}: {e}"),
                    Ok(_) => panic!("{t} {enc:?} prefix {n} of {} decoded", bytes.len()),
                }
            }
        }
    }
}

#[test]
fn big_endian_cdr_and_alignment_after_the_header() {
    // A PoseStamped in big-endian CDR, written by hand: header (sec, nanosec, frame "m"),
    // then padding to align the first float64 to 8 relative to the first byte after the header.
    let mut p = vec![0u8, 0, 0, 0];
    p.extend_from_slice(&7i32.to_be_bytes());
    p.extend_from_slice(&9u32.to_be_bytes());
    p.extend_from_slice(&2u32.to_be_bytes());
    p.extend_from_slice(b"m\0");
    // Relative offsets: 0 sec, 4 nanosec, 8 length, 12 "m\0" ends at 14: pad to 16.
    p.extend_from_slice(&[0; 2]);
    for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
        p.extend_from_slice(&v.to_be_bytes());
    }
    let m = PoseStamped::decode(&p, Encoding::Cdr).unwrap();
    assert_eq!(m.header.stamp, Time { sec: 7, nanosec: 9 });
    assert_eq!(m.header.frame_id, "m");
    assert_eq!(m.pose.position, Point { x: 1.0, y: 2.0, z: 3.0 });
    assert_eq!(m.pose.orientation.w, 1.0);
    // XCDR2 and parameter lists are refused by name.
    let mut x = p.clone();
    x[1] = 7;
    assert_eq!(
        PoseStamped::decode(&x, Encoding::Cdr).unwrap_err(),
        DecodeError::Encapsulation([0, 7])
    );
}

#[test]
fn a_sequence_longer_than_the_payload_is_refused_before_allocating() {
    // A TFMessage announcing 4 billion transforms in a payload of 8 bytes.
    let mut tf = MsgWriter::new(Encoding::Cdr);
    tf.u32(u32::MAX);
    let e = TfMessage::decode(&tf.finish(), Encoding::Cdr).unwrap_err();
    assert!(
        matches!(
            e,
            DecodeError::Short {
                offset: 4,
                what: "sequence elements",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn zero_copy_data_borrows_from_the_payload() {
    let (_, cdr, _) = samples().into_iter().find(|s| s.0 == PointCloud2::TYPE).unwrap();
    let m = PointCloud2::decode(&cdr, Encoding::Cdr).unwrap();
    let Cow::Borrowed(d) = m.data else { panic!("copied") };
    let range = cdr.as_ptr_range();
    assert!(range.contains(&d.as_ptr()));
}

#[test]
fn type_names_in_both_spellings() {
    assert_eq!(normalize_type("sensor_msgs/LaserScan"), "sensor_msgs/msg/LaserScan");
    assert_eq!(normalize_type("sensor_msgs/msg/LaserScan"), "sensor_msgs/msg/LaserScan");
    assert_eq!(normalize_type("Header"), "std_msgs/msg/Header");
    assert_eq!(ros1_type("tf2_msgs/msg/TFMessage"), "tf2_msgs/TFMessage");
    assert!(is_supported("velodyne_msgs/VelodyneScan"));
    assert!(!is_supported("foo/Bar"));
    assert_eq!(AnyMessage::decode("foo/Bar", b"", Encoding::Cdr), Ok(None));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600), le in any::<bool>()) {
        let mut cdr = vec![0u8, le as u8, 0, 0];
        cdr.extend_from_slice(&bytes);
        for t in SUPPORTED_TYPES {
            let _ = AnyMessage::decode(t, &cdr, Encoding::Cdr);
            let _ = AnyMessage::decode(t, &bytes, Encoding::Ros1);
        }
    }

    #[test]
    fn mutated_valid_payloads_never_panic(idx in 0usize..10, pos in any::<usize>(), val in any::<u8>(), cut in any::<usize>()) {
        let s = samples();
        let (t, cdr, ros1) = &s[idx % s.len()];
        for (b, enc) in [(cdr, Encoding::Cdr), (ros1, Encoding::Ros1)] {
            let mut m = b.clone();
            let p = pos % m.len();
            m[p] = val;
            m.truncate(cut % (m.len() + 1));
            let _ = AnyMessage::decode(t, &m, enc);
        }
    }
}
