//! Round trips of every message type, and decoding of arbitrary and truncated bytes.

use super::*;
use crate::image::ImageFrame;
use crate::points::PointBatch;
use crate::range::{RangeImage, RangeModel, RayTable};
use crate::sensor::{CameraModel, SensorKind, SensorModel};
use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;

fn meta(sync: SyncKind) -> Meta {
    Meta {
        sensor_id: 7,
        sequence: 42,
        stamp: Stamp(1_305_031_102_160_407_000),
        sync,
    }
}

fn arb_sync() -> impl Strategy<Value = SyncKind> {
    prop_oneof![
        Just(SyncKind::HSynced),
        Just(SyncKind::SSynced),
        Just(SyncKind::Unsynced)
    ]
}

fn arb_meta() -> impl Strategy<Value = Meta> {
    (any::<u32>(), any::<u64>(), any::<i64>(), arb_sync()).prop_map(|(sensor_id, sequence, s, sync)| Meta {
        sensor_id,
        sequence,
        stamp: Stamp(s),
        sync,
    })
}

fn arb_pose() -> impl Strategy<Value = Pose> {
    (
        prop::array::uniform3(-10.0f64..10.0),
        prop::array::uniform3(-3.1f64..3.1),
    )
        .prop_map(|(t, e)| Pose::new(Vector3::from(t), UnitQuaternion::from_euler_angles(e[0], e[1], e[2])))
}

fn arb_model() -> impl Strategy<Value = (u32, u32, RangeModel)> {
    prop_oneof![
        (1u32..8, 1u32..8, 1.0f64..900.0, 1.0f64..900.0, any::<bool>()).prop_map(|(nu, nv, fx, fy, z)| (
            nu,
            nv,
            RangeModel::Pinhole {
                fx,
                fy,
                cx: nv as f64 / 2.0,
                cy: nu as f64 / 2.0,
                z_depth: z
            }
        )),
        (1u32..40, -3.0f64..3.0, -0.1f64..0.1).prop_map(|(n, a, s)| (1, n, RangeModel::Polar { angle0: a, step: s })),
        (1u32..40, 100.0f64..900.0).prop_map(|(n, fx)| (
            1,
            n,
            RangeModel::LightPlane {
                fx,
                cx: n as f64 / 2.0,
                normal: [0.0, 1.0, 0.4],
                offset: 0.05
            }
        )),
        (1u32..5, 1u32..5, any::<bool>()).prop_map(|(nu, nv, z)| {
            let c = (nu * nv) as usize;
            (
                nu,
                nv,
                RangeModel::RayTable(RayTable {
                    origins: (0..c).map(|k| [k as f32, 0.5, -1.0]).collect(),
                    dirs: vec![[0.0, 0.6, 0.8]; c],
                    z_depth: z,
                }),
            )
        }),
    ]
}

fn arb_info() -> impl Strategy<Value = SensorInfo> {
    let model = prop_oneof![
        Just(SensorModel::None),
        arb_model().prop_map(|(nu, nv, model)| SensorModel::Range { nu, nv, model }),
        (1u32..2000, 1u32..2000).prop_map(|(width, height)| SensorModel::Camera(CameraModel {
            width,
            height,
            fx: 500.0,
            fy: 501.0,
            cx: 320.0,
            cy: 240.0
        })),
    ];
    (
        "[a-z0-9_]{0,40}",
        prop_oneof![
            Just(SensorKind::Range),
            Just(SensorKind::Pose),
            Just(SensorKind::Image),
            Just(SensorKind::Imu),
            Just(SensorKind::Gnss)
        ],
        -1_000_000i64..1_000_000_000,
        arb_pose(),
        model,
    )
        .prop_map(|(name, kind, latency_ns, local_t_sensor, model)| SensorInfo {
            id: 0,
            name,
            kind,
            sync: SyncKind::HSynced,
            latency_ns,
            local_t_sensor,
            model,
        })
}

/// An owned message, so strategies can produce them; `as_message` borrows it.
#[derive(Debug, Clone)]
enum Owned {
    Info(SensorInfo),
    Range(RangeImage),
    Pose(PoseMsg),
    Image(ImageFrame),
    Points(PointBatch),
    Pulse(SyncPulse),
    Bytes(Vec<u8>),
    Chunk(OwnedChunk),
    Imu(ImuMsg),
    Gnss(GnssFixMsg),
}

#[derive(Clone, Debug)]
struct OwnedChunk {
    key: [i32; 3],
    refresh: bool,
    weld_keys: Vec<u64>,
    positions: Vec<[f32; 3]>,
    colors: Vec<[u8; 3]>,
    triangles: Vec<[u32; 3]>,
}

impl OwnedChunk {
    fn view(&self) -> MeshChunkView<'_> {
        MeshChunkView {
            key: self.key,
            refresh: self.refresh,
            weld_keys: &self.weld_keys,
            positions: &self.positions,
            colors: &self.colors,
            triangles: &self.triangles,
        }
    }
}

fn arb_chunk() -> impl Strategy<Value = OwnedChunk> {
    (
        prop::array::uniform3(-mesh_chunk::MAX_CHUNK_COORD..=mesh_chunk::MAX_CHUNK_COORD),
        any::<bool>(),
        0usize..7,
    )
        .prop_flat_map(|(key, refresh, v)| {
            let t = if v == 0 { 0..1 } else { 1..9 };
            (
                prop::collection::vec(any::<u64>(), v),
                prop::collection::vec(prop::array::uniform3(-5.0f32..5.0), v),
                prop::collection::vec(prop::array::uniform3(any::<u8>()), v),
                prop::collection::vec(prop::array::uniform3(0..v.max(1) as u32), t),
            )
                .prop_map(move |(weld_keys, positions, colors, triangles)| OwnedChunk {
                    key,
                    refresh,
                    weld_keys,
                    positions,
                    colors,
                    triangles,
                })
        })
}

impl Owned {
    fn as_message(&self) -> Message<'_> {
        match self {
            Owned::Info(i) => Message::SensorInfo(Cow::Borrowed(i)),
            Owned::Range(r) => Message::RangeImage(r.view()),
            Owned::Pose(p) => Message::Pose(*p),
            Owned::Image(i) => Message::Image(i.view().unwrap()),
            Owned::Points(p) => Message::PointBatch(p.view()),
            Owned::Pulse(p) => Message::SyncPulse(*p),
            Owned::Bytes(b) => Message::Bytes(b),
            Owned::Chunk(c) => Message::MeshChunk(c.view()),
            Owned::Imu(m) => Message::Imu(*m),
            Owned::Gnss(g) => Message::GnssFix(*g),
        }
    }
}

fn arb_owned() -> impl Strategy<Value = Owned> {
    prop_oneof![
        arb_info().prop_map(Owned::Info),
        (0u32..6, 0u32..6).prop_flat_map(|(nu, nv)| prop::collection::vec(
            prop_oneof![Just(f32::NAN), -1.0f32..100.0],
            (nu * nv) as usize
        )
        .prop_map(move |d| Owned::Range(RangeImage::from_vec(nu, nv, d).unwrap()))),
        (0.0f32..1.0, arb_pose()).prop_map(|(quality, world_t_local)| Owned::Pose(PoseMsg { quality, world_t_local })),
        (
            0u32..9,
            0u32..9,
            0u32..3,
            prop_oneof![
                Just(PixelFormat::Mono8),
                Just(PixelFormat::Mono16),
                Just(PixelFormat::Rgb8),
                Just(PixelFormat::Bgr8)
            ]
        )
            .prop_flat_map(|(w, h, pad, f)| {
                let stride = w * f.bytes_per_pixel() as u32 + pad;
                prop::collection::vec(any::<u8>(), (stride * h) as usize).prop_map(move |data| {
                    Owned::Image(ImageFrame {
                        width: w,
                        height: h,
                        stride,
                        format: f,
                        data,
                    })
                })
            }),
        (
            prop::array::uniform3(-5.0f64..5.0),
            prop::collection::vec((prop::array::uniform3(-5.0f32..5.0), 0.0f32..255.0), 0..20),
            any::<bool>()
        )
            .prop_map(|(origin, points, with_intensity)| Owned::Points(PointBatch {
                origin,
                intensity: if with_intensity {
                    points.iter().map(|p| p.1).collect()
                } else {
                    Vec::new()
                },
                points: points.into_iter().map(|p| p.0).collect(),
            })),
        prop::collection::vec(-100.0f64..100.0, 37).prop_map(|v| Owned::Imu(ImuMsg {
            orientation_xyzw: v[0..4].try_into().unwrap(),
            orientation_covariance: v[4..13].try_into().unwrap(),
            angular_velocity: v[13..16].try_into().unwrap(),
            angular_velocity_covariance: v[16..25].try_into().unwrap(),
            linear_acceleration: v[25..28].try_into().unwrap(),
            linear_acceleration_covariance: v[28..37].try_into().unwrap(),
        })),
        (
            -1i8..3,
            any::<u16>(),
            0u8..4,
            prop::array::uniform3(-180.0f64..180.0),
            prop::collection::vec(0.0f64..10.0, 9)
        )
            .prop_map(|(status, service, covariance_type, p, c)| Owned::Gnss(GnssFixMsg {
                status,
                service,
                latitude_deg: p[0] / 2.0,
                longitude_deg: p[1],
                altitude_m: p[2] * 10.0,
                position_covariance: c.try_into().unwrap(),
                covariance_type,
            })),
        (any::<u64>(), any::<i64>()).prop_map(|(index, t)| Owned::Pulse(SyncPulse {
            index,
            global_time: Stamp(t)
        })),
        prop::collection::vec(any::<u8>(), 0..64).prop_map(Owned::Bytes),
        arb_chunk().prop_map(Owned::Chunk),
    ]
}

/// Bitwise equality (NaN cells compare equal to NaN).
fn same(a: &Message<'_>, b: &Message<'_>) -> bool {
    match (a, b) {
        (Message::RangeImage(x), Message::RangeImage(y)) => {
            x.nu() == y.nu()
                && x.nv() == y.nv()
                && x.data().iter().zip(y.data()).all(|(p, q)| p.to_bits() == q.to_bits())
        }
        (Message::Pose(x), Message::Pose(y)) => {
            x.quality == y.quality
                && x.world_t_local.distance(&y.world_t_local).0 < 1e-12
                && x.world_t_local.distance(&y.world_t_local).1 < 1e-7
        }
        (Message::SensorInfo(x), Message::SensorInfo(y)) => {
            x.name == y.name
                && x.kind == y.kind
                && x.latency_ns == y.latency_ns
                && x.model == y.model
                && x.local_t_sensor.distance(&y.local_t_sensor).0 < 1e-12
        }
        _ => a == b,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn every_message_round_trips(owned in arb_owned(), mut m in arb_meta()) {
        if let Owned::Info(i) = &owned { m.sensor_id = i.id; m.sync = i.sync; }
        let msg = owned.as_message();
        let buf = encode_to_buf(&msg, &m).unwrap();
        prop_assert_eq!(buf.as_slice().len(), msg.encoded_len());
        prop_assert_eq!(buf.as_slice().len() % 8, 0);
        let (h, back) = decode(buf.as_slice()).unwrap();
        prop_assert_eq!(h.meta, m);
        prop_assert_eq!(h.msg_type, msg.msg_type());
        prop_assert!(same(&msg, &back), "{:?} != {:?}", msg, back);
    }

    #[test]
    fn every_truncation_is_an_error(owned in arb_owned()) {
        let mut m = meta(SyncKind::HSynced);
        if let Owned::Info(i) = &owned { m.sensor_id = i.id; m.sync = i.sync; }
        let msg = owned.as_message();
        let buf = encode_to_buf(&msg, &m).unwrap();
        let full = HEADER_LEN + msg.payload_len();
        for cut in 0..full {
            let b = AlignedBuf::from_bytes(&buf.as_slice()[..cut]);
            prop_assert!(decode(b.as_slice()).is_err(), "decoded a message cut to {} of {} bytes", cut, full);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let b = AlignedBuf::from_bytes(&bytes);
        let _ = decode(b.as_slice());
    }

    #[test]
    fn corrupted_messages_never_panic(owned in arb_owned(), flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8), fix_crc in any::<bool>()) {
        let m = if let Owned::Info(i) = &owned { Meta { sensor_id: i.id, sync: i.sync, ..meta(SyncKind::HSynced) } } else { meta(SyncKind::SSynced) };
        let mut buf = encode_to_buf(&owned.as_message(), &m).unwrap();
        let len = buf.as_slice().len();
        for (at, v) in flips {
            buf.as_mut_slice()[at.index(len)] ^= v;
        }
        if fix_crc {
            // Make the header checksum match so the payload validation is exercised too.
            let crc = crc32fast::hash(&buf.as_slice()[..44]);
            buf.as_mut_slice()[44..48].copy_from_slice(&crc.to_le_bytes());
        }
        let _ = decode(buf.as_slice());
    }
}

#[test]
fn header_errors_say_what_is_wrong() {
    let buf = encode_to_buf(&Message::Bytes(b"hello"), &meta(SyncKind::Unsynced)).unwrap();
    let mut b = buf.clone();
    b.as_mut_slice()[0] = b'X';
    assert!(matches!(decode(b.as_slice()), Err(DecodeError::BadMagic { .. })));
    let mut b = buf.clone();
    b.as_mut_slice()[4] = 9;
    assert!(matches!(
        decode(b.as_slice()),
        Err(DecodeError::UnsupportedVersion { found: 9 })
    ));
    let mut b = buf.clone();
    b.as_mut_slice()[20] ^= 1;
    assert!(matches!(decode(b.as_slice()), Err(DecodeError::HeaderChecksum { .. })));
    assert!(matches!(
        decode(&buf.as_slice()[..10]),
        Err(DecodeError::Truncated { what: "header", .. })
    ));
    let e = decode(&buf.as_slice()[..50]).unwrap_err();
    assert_eq!(e.to_string(), "truncated: payload needs 5 bytes, 2 available");
}

#[test]
fn misaligned_input_is_reported_not_ub() {
    let img = RangeImage::from_vec(2, 2, vec![1.0, 2.0, 3.0, 4.0]).unwrap();
    let buf = encode_to_buf(&Message::RangeImage(img.view()), &meta(SyncKind::HSynced)).unwrap();
    let mut shifted = AlignedBuf::zeroed(buf.as_slice().len() + 1);
    shifted.as_mut_slice()[1..].copy_from_slice(buf.as_slice());
    assert!(matches!(
        decode(&shifted.as_slice()[1..]),
        Err(DecodeError::Misaligned { .. })
    ));
}

#[test]
fn in_place_encoders_match_encode() {
    let m = meta(SyncKind::HSynced);
    let img = RangeImage::from_vec(2, 3, vec![1.0, f32::NAN, 3.0, 4.0, 5.0, 6.0]).unwrap();
    let a = encode_to_buf(&Message::RangeImage(img.view()), &m).unwrap();
    let mut b = AlignedBuf::zeroed(a.as_slice().len() + 64);
    let n = encode_range_image_with(&m, 2, 3, b.as_mut_slice(), |cells| {
        for (k, c) in cells.iter_mut().enumerate() {
            if k != 1 {
                *c = (k + 1) as f32;
            }
        }
    })
    .unwrap();
    assert_eq!(&b.as_slice()[..n], a.as_slice());

    let frame = ImageFrame {
        width: 2,
        height: 2,
        stride: 7,
        format: PixelFormat::Rgb8,
        data: (0..14).collect(),
    };
    let a = encode_to_buf(&Message::Image(frame.view().unwrap()), &m).unwrap();
    let mut b = AlignedBuf::zeroed(a.as_slice().len());
    let n = encode_image_with(&m, 2, 2, 7, PixelFormat::Rgb8, b.as_mut_slice(), |px| {
        for (k, p) in px.iter_mut().enumerate() {
            *p = k as u8;
        }
    })
    .unwrap();
    assert_eq!(&b.as_slice()[..n], a.as_slice());
    let mut small = AlignedBuf::zeroed(40);
    assert!(matches!(
        encode_range_image_with(&m, 2, 3, small.as_mut_slice(), |_| {}),
        Err(EncodeError::BufferTooSmall { .. })
    ));
}

#[test]
fn bad_pose_on_the_wire_is_rejected() {
    let p = PoseMsg {
        quality: 1.0,
        world_t_local: Pose::identity(),
    };
    let mut buf = encode_to_buf(&Message::Pose(p), &meta(SyncKind::SSynced)).unwrap();
    // Scale R[0][0] (payload offset 8, the first matrix entry) to 2.
    buf.as_mut_slice()[HEADER_LEN + 8..HEADER_LEN + 16].copy_from_slice(&2.0f64.to_le_bytes());
    assert!(matches!(
        decode(buf.as_slice()),
        Err(DecodeError::BadPose(PoseError::NotOrthonormal { .. }))
    ));
}

fn chunk_bytes() -> AlignedBuf {
    let c = OwnedChunk {
        key: [3, -4, 5],
        refresh: false,
        weld_keys: vec![10, 11, 12],
        positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        colors: vec![[1, 2, 3]; 3],
        triangles: vec![[0, 1, 2]],
    };
    encode_to_buf(&Message::MeshChunk(c.view()), &meta(SyncKind::Unsynced)).unwrap()
}

/// Rewrites a payload word of an encoded message and fixes nothing else (the header CRC
/// covers the header only).
fn poke(buf: &mut AlignedBuf, payload_offset: usize, v: u32) {
    buf.as_mut_slice()[HEADER_LEN + payload_offset..HEADER_LEN + payload_offset + 4].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn mesh_chunk_validation_names_what_is_wrong() {
    let good = chunk_bytes();
    let (_, m) = decode(good.as_slice()).unwrap();
    let Message::MeshChunk(c) = m else { panic!("{m:?}") };
    assert_eq!(
        (c.key, c.triangles, c.is_removal()),
        ([3, -4, 5], &[[0, 1, 2]][..], false)
    );

    // A chunk at absurd coordinates.
    let mut b = good.clone();
    poke(&mut b, 4, 1 << 30);
    let e = decode(b.as_slice()).unwrap_err();
    assert!(e.to_string().contains("mesh chunk key"), "{e}");

    // A vertex count past the end of the payload.
    let mut b = good.clone();
    poke(&mut b, 16, 1000);
    assert!(matches!(
        decode(b.as_slice()),
        Err(DecodeError::PayloadLength { msg: "mesh_chunk", .. })
    ));
    let mut b = good.clone();
    poke(&mut b, 20, u32::MAX);
    assert!(matches!(decode(b.as_slice()), Err(DecodeError::BadField { .. })));

    // A vertex index out of range (the first triangle index, after 3 keys and 3 positions).
    let mut b = good.clone();
    poke(&mut b, 24 + 3 * 8 + 3 * 12, 3);
    let e = decode(b.as_slice()).unwrap_err();
    assert!(e.to_string().contains("vertex index"), "{e}");

    // Unknown flags, a non-finite position.
    let mut b = good.clone();
    poke(&mut b, 12, 2);
    assert!(matches!(
        decode(b.as_slice()),
        Err(DecodeError::BadField {
            what: "mesh chunk flags",
            ..
        })
    ));
    let mut b = good.clone();
    poke(&mut b, 24 + 3 * 8, f32::NAN.to_bits());
    assert!(decode(b.as_slice()).unwrap_err().to_string().contains("not finite"));

    // Truncated: every cut is an error.
    for cut in 0..HEADER_LEN + mesh_chunk::payload_len(3, 1) {
        let b = AlignedBuf::from_bytes(&good.as_slice()[..cut]);
        assert!(decode(b.as_slice()).is_err(), "cut at {cut}");
    }

    // The encoder refuses what the decoder would.
    let tri = [[0u32, 1, 5]];
    let bad = MeshChunkView {
        triangles: &tri,
        positions: &[[0.0; 3]; 3],
        weld_keys: &[1, 2, 3],
        colors: &[[0; 3]; 3],
        ..MeshChunkView::removal([0; 3])
    };
    assert!(encode_to_buf(&Message::MeshChunk(bad), &meta(SyncKind::Unsynced)).is_err());
    let far = MeshChunkView::removal([0, i32::MIN, 0]);
    assert!(encode_to_buf(&Message::MeshChunk(far), &meta(SyncKind::Unsynced)).is_err());
    let gone = encode_to_buf(
        &Message::MeshChunk(MeshChunkView::removal([1, 2, 3])),
        &meta(SyncKind::Unsynced),
    )
    .unwrap();
    assert_eq!(gone.as_slice().len(), HEADER_LEN + 24);
    assert!(matches!(decode(gone.as_slice()), Ok((_, Message::MeshChunk(c))) if c.is_removal() && c.key == [1, 2, 3]));
}

#[test]
fn point_batch_intensities_round_trip_and_must_match_the_points() {
    let points = [[1.0f32, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]];
    let intensity = [10.0f32, 20.0, 30.0];
    let msg = Message::PointBatch(PointBatchView {
        origin: [0.5, 0.0, 0.0],
        points: &points,
        intensity: &intensity,
    });
    let buf = encode_to_buf(&msg, &meta(SyncKind::HSynced)).unwrap();
    assert_eq!(msg.payload_len(), 32 + 16 * 3);
    match decode(buf.as_slice()).unwrap().1 {
        Message::PointBatch(b) => {
            assert_eq!(b.points, &points);
            assert_eq!(b.intensity, &intensity);
        }
        other => panic!("decoded {other:?}"),
    }
    // One intensity short of the points: not encodable.
    let bad = Message::PointBatch(PointBatchView {
        origin: [0.0; 3],
        points: &points,
        intensity: &intensity[..2],
    });
    let mut out = AlignedBuf::zeroed(bad.encoded_len());
    assert!(matches!(
        encode(&bad, &meta(SyncKind::HSynced), out.as_mut_slice()),
        Err(EncodeError::Unrepresentable {
            what: "point intensities",
            ..
        })
    ));
    // An unknown flag bit is rejected (payload offset 4 = header + 4).
    let mut b = buf.clone();
    b.as_mut_slice()[HEADER_LEN + 4] |= 2;
    assert!(matches!(
        decode(b.as_slice()),
        Err(DecodeError::BadField {
            what: "point batch flags",
            ..
        })
    ));
}

#[test]
fn imu_and_gnss_fix_payloads_are_laid_out_as_documented() {
    let imu = ImuMsg {
        orientation_xyzw: [0.1, 0.2, 0.3, 0.9],
        orientation_covariance: [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        angular_velocity: [1.0, 2.0, 3.0],
        angular_velocity_covariance: [0.5; 9],
        linear_acceleration: [0.0, 0.0, 9.81],
        linear_acceleration_covariance: [0.25; 9],
    };
    let buf = encode_to_buf(&Message::Imu(imu), &meta(SyncKind::SSynced)).unwrap();
    let p = &buf.as_slice()[HEADER_LEN..];
    let f = |i: usize| f64::from_le_bytes(p[8 * i..8 * i + 8].try_into().unwrap());
    assert_eq!((f(3), f(4), f(13), f(27)), (0.9, -1.0, 1.0, 9.81));
    assert_eq!(decode(buf.as_slice()).unwrap().1, Message::Imu(imu));
    let fix = GnssFixMsg {
        status: -1,
        service: 1,
        latitude_deg: 40.5,
        longitude_deg: -74.25,
        altitude_m: 12.0,
        position_covariance: [2.0; 9],
        covariance_type: 2,
    };
    let buf = encode_to_buf(&Message::GnssFix(fix), &meta(SyncKind::SSynced)).unwrap();
    let p = &buf.as_slice()[HEADER_LEN..];
    assert_eq!(&p[..4], &[0xff, 2, 1, 0]);
    assert_eq!(f64::from_le_bytes(p[8..16].try_into().unwrap()), 40.5);
    assert_eq!(decode(buf.as_slice()).unwrap().1, Message::GnssFix(fix));
    // The payload length is checked.
    let mut b = buf.clone();
    b.as_mut_slice()[32] -= 8;
    let crc = crc32fast::hash(&b.as_slice()[..44]);
    b.as_mut_slice()[44..48].copy_from_slice(&crc.to_le_bytes());
    assert!(matches!(decode(b.as_slice()), Err(DecodeError::PayloadLength { .. })));
}

/// A point batch written in place is, byte for byte, the one `encode` gives for the points
/// written (all of the room, part of it, none; with and without intensities), in a slot
/// holding an earlier entry's bytes; writing more than the room is an error.
#[test]
fn a_point_batch_written_in_place_is_the_encoded_batch() {
    let all: Vec<[f32; 3]> = (0..7).map(|i| [i as f32, 2.0 * i as f32, -1.5]).collect();
    let inten: Vec<f32> = (0..7).map(|i| 100.0 + i as f32).collect();
    let m = meta(SyncKind::HSynced);
    for intensity in [false, true] {
        for k in [0usize, 1, 4, 7] {
            let view = PointBatchView {
                origin: [0.25, -1.0, 2.0],
                points: &all[..k],
                intensity: if intensity { &inten[..k] } else { &[] },
            };
            let want = encode_to_buf(&Message::PointBatch(view), &m).unwrap();
            let mut slot = AlignedBuf::zeroed(4096);
            slot.as_mut_slice().fill(0xAB);
            let n = encode_point_batch_with(&m, [0.25, -1.0, 2.0], 7, intensity, slot.as_mut_slice(), |p, i| {
                p[..k].copy_from_slice(&all[..k]);
                if intensity {
                    i[..k].copy_from_slice(&inten[..k]);
                }
                k
            })
            .unwrap();
            assert_eq!(&slot.as_slice()[..n], want.as_slice(), "intensity {intensity} k {k}");
        }
    }
    let mut slot = AlignedBuf::zeroed(4096);
    let e = encode_point_batch_with(&m, [0.0; 3], 2, false, slot.as_mut_slice(), |_, _| 3).unwrap_err();
    assert!(matches!(e, EncodeError::Unrepresentable { .. }), "{e}");
    let mut small = AlignedBuf::zeroed(64);
    let e = encode_point_batch_with(&m, [0.0; 3], 100, true, small.as_mut_slice(), |_, _| 0).unwrap_err();
    assert!(matches!(e, EncodeError::BufferTooSmall { .. }), "{e}");
}
