//! SICK CoLa-A / CoLa-B: every scan of a real LMS111 session against its index, CoLa-A
//! telegrams made from those scans by this crate's encoder and one hand-written from the
//! telegram listing's layout, TCP reassembly from a pcap, and bad input (every truncation,
//! random corruption, wrong checksums, counts beyond the telegram). The session is in the
//! repository (`tests/data/sick/`, see its SOURCES.md).

use std::path::PathBuf;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use serde_json::Value;
use syncscan_sensors::decode::capture::read_tcp_streams;
use syncscan_sensors::decode::sick_cola::{
    checksum, decode_stream, encode_scan, encode_scan_args, frame, ColaDecoder, ColaError, Encoding, Event, FrameError,
    Framer, ScanData, ScanError, Telegram,
};

const STEM: &str = "20210302_lms111.pcapng.json";

fn repo_data(name: &str) -> Vec<u8> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/sick")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

fn session() -> Vec<u8> {
    repo_data(&format!("{STEM}.device_to_host.cola_b.bin"))
}

fn index() -> Value {
    serde_json::from_slice(&repo_data(&format!("{STEM}.index.json"))).unwrap()
}

/// The framed telegrams of the session (CoLa-B: 8-byte header, payload, checksum).
fn telegrams(bytes: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let len = u32::from_be_bytes(bytes[i + 4..i + 8].try_into().unwrap()) as usize;
        out.push(&bytes[i..i + 9 + len]);
        i += 9 + len;
    }
    out
}

fn scan_telegrams(bytes: &[u8]) -> Vec<&[u8]> {
    telegrams(bytes)
        .into_iter()
        .filter(|t| t[8..].starts_with(b"sSN LMDscandata "))
        .collect()
}

fn reframe(payload: &[u8]) -> Vec<u8> {
    frame(Encoding::ColaB, payload)
}

#[test]
fn every_scan_of_the_real_session_matches_the_index() {
    let bytes = session();
    let idx = index();
    let s = decode_stream(&bytes);
    assert!(s.errors.is_empty(), "{:?}", s.errors);
    assert_eq!(s.skipped, 0);
    let expected: Vec<&Value> = idx["telegrams_detail"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t.get("scan").is_some())
        .map(|t| &t["scan"])
        .collect();
    assert_eq!(expected.len(), 175);
    assert_eq!(idx["lmdscandata_count"], 175);
    assert_eq!(s.scans.len(), 175);
    for (i, (got, want)) in s.scans.iter().zip(&expected).enumerate() {
        let ctx = format!("scan {i} (scan counter {})", got.scan_counter);
        let u = |k: &str| want[k].as_u64().unwrap_or_else(|| panic!("{ctx}: index field {k}"));
        assert_eq!(got.encoding, Some(Encoding::ColaB), "{ctx}");
        assert!(!got.polled, "{ctx}");
        assert_eq!(u64::from(got.version), u("version"), "{ctx}");
        assert_eq!(u64::from(got.device_number), u("device_number"), "{ctx}");
        assert_eq!(u64::from(got.serial_number), u("serial_number"), "{ctx}");
        assert_eq!(u64::from(got.telegram_counter), u("telegram_counter"), "{ctx}");
        assert_eq!(u64::from(got.scan_counter), u("scan_counter"), "{ctx}");
        assert_eq!(
            u64::from(got.time_since_startup_us),
            u("time_since_startup_us"),
            "{ctx}"
        );
        assert_eq!(
            u64::from(got.time_of_transmission_us),
            u("time_of_transmission_us"),
            "{ctx}"
        );
        assert_eq!(u64::from(got.reserved), u("reserved"), "{ctx}");
        assert_eq!(u64::from(got.scan_frequency), u("scan_frequency_centiHz"), "{ctx}");
        assert_eq!(
            u64::from(got.measurement_frequency),
            u("measurement_frequency_100Hz"),
            "{ctx}"
        );
        let pair = |k: &str| -> [u8; 2] {
            let a = want[k].as_array().unwrap();
            [a[0].as_u64().unwrap() as u8, a[1].as_u64().unwrap() as u8]
        };
        assert_eq!(got.device_status, pair("device_status"), "{ctx}");
        assert_eq!(got.input_status, pair("input_status"), "{ctx}");
        assert_eq!(got.output_status, pair("output_status"), "{ctx}");
        assert_eq!(got.encoders.len(), want["encoders"].as_array().unwrap().len(), "{ctx}");
        let chans = want["channels"].as_array().unwrap();
        assert_eq!(got.channels.len(), chans.len(), "{ctx}");
        for (c, w) in got.channels.iter().zip(chans) {
            assert_eq!(c.name, w["name"].as_str().unwrap(), "{ctx}");
            assert_eq!(u64::from(c.bits), w["bits"].as_u64().unwrap(), "{ctx}");
            assert_eq!(f64::from(c.scale()), w["scale"].as_f64().unwrap(), "{ctx}");
            assert_eq!(f64::from(c.offset()), w["offset"].as_f64().unwrap(), "{ctx}");
            assert_eq!(
                i64::from(c.start_angle),
                w["start_angle_1e-4deg"].as_i64().unwrap(),
                "{ctx}"
            );
            assert_eq!(u64::from(c.step), w["angular_step_1e-4deg"].as_u64().unwrap(), "{ctx}");
            assert_eq!(c.values.len() as u64, w["num_data"].as_u64().unwrap(), "{ctx}");
            assert_eq!(c.sum(), w["sum_data"].as_u64().unwrap(), "{ctx}");
            let first: Vec<u64> = c.values[..5].iter().map(|&v| u64::from(v)).collect();
            let last: Vec<u64> = c.values[c.values.len() - 5..].iter().map(|&v| u64::from(v)).collect();
            let list = |k: &str| -> Vec<u64> { w[k].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect() };
            assert_eq!(first, list("first5"), "{ctx}");
            assert_eq!(last, list("last5"), "{ctx}");
            assert_eq!(
                c.values.iter().filter(|&&v| v == 0).count() as u64,
                w["num_zero"].as_u64().unwrap(),
                "{ctx}"
            );
            assert_eq!((c.start_angle_deg(), c.step_deg()), (-45.0, 0.5), "{ctx}");
        }
        // This LMS111 was configured to send the time block and nothing else.
        assert!(got.position.is_none() && got.name.is_none() && got.comment.is_none() && got.event.is_none());
        let t = got.time.expect("time block");
        assert_eq!(
            (t.year, t.month, t.day),
            (1970, 1, 1),
            "{ctx}: the scanner's clock was never set"
        );
        assert_eq!(got.scan_frequency_hz(), 50.0);
    }
    // The first scan's time block, from the index's undecoded trailer bytes (which start
    // after the 8-bit channel count).
    let t = s.scans[0].time.unwrap();
    assert_eq!(
        (t.hour, t.minute, t.second, t.microsecond),
        (2, 0x37, 0x22, 0x000d_90a8),
        "{}",
        expected[0]["bytes_after_channels"]
    );
    // Re-encoding every scan gives the telegram's bytes back, so no field was skipped.
    for (t, scan) in scan_telegrams(&bytes).iter().zip(&s.scans) {
        assert_eq!(&encode_scan(scan, Encoding::ColaB, "sSN")[..], *t);
    }
}

#[test]
fn other_telegrams_are_reported_by_name() {
    let bytes = session();
    let idx = index();
    let mut d = ColaDecoder::new();
    d.push(&bytes);
    let mut names = Vec::new();
    while let Some(r) = d.next_event() {
        match r.unwrap() {
            Event::Scan { telegram, .. } => names.push(telegram.command()),
            Event::Telegram(t) => {
                assert_eq!(t.encoding, Encoding::ColaB);
                names.push(t.command())
            }
        }
    }
    let want: Vec<String> = idx["telegrams_detail"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["from_host"] == false)
        .map(|t| t["cmd"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(names, want);
    for c in [
        "sAN SetAccessMode",
        "sWA LMDscandatacfg",
        "sAN LMCstartmeas",
        "sAN Run",
        "sEA LMDscandata",
    ] {
        assert!(names.iter().any(|n| n == c), "{c}");
    }
    d.end_of_stream();
    assert!(d.next_event().is_none());
}

#[test]
fn cola_a_telegrams_from_the_decoded_scans_decode_to_the_same_scans() {
    let bytes = session();
    let scans = decode_stream(&bytes).scans;
    let mut stream = Vec::new();
    for (i, s) in scans.iter().enumerate() {
        stream.extend_from_slice(&encode_scan(s, Encoding::ColaA, if i % 2 == 0 { "sSN" } else { "sRA" }));
        // A CoLa-A answer between scans.
        stream.extend_from_slice(b"\x02sAN LMCstartmeas 0\x03");
    }
    let text = &encode_scan(&scans[0], Encoding::ColaA, "sSN");
    let text = std::str::from_utf8(&text[1..text.len() - 1]).unwrap();
    assert!(
        text.starts_with("sSN LMDscandata 1 1 114097A 1 0 F768 4 74287D59 74288993 0 0 1 0 0 1388 168 0 1 DIST1 3F800000 0 FFF92230 1388 21D 5D 50 56"),
        "{}",
        &text[..120]
    );
    let got = decode_stream(&stream);
    assert!(got.errors.is_empty(), "{:?}", got.errors);
    assert_eq!(got.other.len(), scans.len());
    assert_eq!(got.scans.len(), scans.len());
    for (i, (a, b)) in got.scans.iter().zip(&scans).enumerate() {
        assert_eq!(a.encoding, Some(Encoding::ColaA));
        assert_eq!(a.polled, i % 2 == 1);
        let mut a = a.clone();
        a.encoding = b.encoding;
        a.polled = b.polled;
        assert_eq!(&a, b, "scan {i}");
    }
}

/// A CoLa-A scan typed by hand in the layout of SICK's telegram listing: two 16-bit channels
/// (DIST1 with a scale of 2 and RSSI1), an 8-bit channel, an encoder, every optional block
/// (a device name with a space in it, a comment, the time, an event), signed decimal
/// numbers where the listing allows them.
#[test]
fn a_hand_written_cola_a_telegram_in_the_listings_layout() {
    let text = "sRA LMDscandata 1 +7 89A27F 0 0 343 347 27477BA9 2747813B 0 0 7 0 0 +2500 168 \
                1 3E8 +10 \
                2 DIST1 40000000 00000000 FFF92230 1388 3 2A4 2B5 FFFF RSSI1 3F800000 00000000 -450000 +5000 3 0 80 FE \
                1 RSSI2 3F800000 3F000000 FFF92230 1388 2 7F FF \
                1 3F800000 40000000 40400000 0 0 3F800000 1 0 \
                1 9 front lms \
                1 3 abc \
                1 7E4 C 1F 17 3B 3B F423F \
                1 FDIN 10 20 -5";
    let t = frame(Encoding::ColaA, text.as_bytes());
    let s = decode_stream(&t);
    assert!(s.errors.is_empty(), "{:?}", s.errors);
    let s = &s.scans[0];
    assert!(s.polled);
    assert_eq!((s.version, s.device_number, s.serial_number), (1, 7, 0x89A27F));
    assert_eq!((s.telegram_counter, s.scan_counter), (0x343, 0x347));
    assert_eq!(
        (s.time_since_startup_us, s.time_of_transmission_us),
        (0x27477BA9, 0x2747813B)
    );
    assert_eq!(s.output_status, [7, 0]);
    assert_eq!((s.scan_frequency, s.measurement_frequency), (2500, 0x168));
    assert_eq!((s.encoders[0].position, s.encoders[0].speed), (0x3E8, 10));
    let d = s.channel("DIST1").unwrap();
    assert_eq!(
        (d.bits, d.scale(), d.start_angle, d.step, &d.values[..]),
        (16, 2.0, -450000, 5000, &[0x2A4, 0x2B5, 0xFFFF][..])
    );
    let r = s.channel("RSSI1").unwrap();
    assert_eq!((r.start_angle, r.step, r.sum()), (-450000, 5000, 0x80 + 0xFE));
    let r2 = s.channel("RSSI2").unwrap();
    assert_eq!((r2.bits, r2.offset(), &r2.values[..]), (8, 0.5, &[0x7F, 0xFF][..]));
    let p = s.position.unwrap();
    assert_eq!(
        (p.xyz, p.rotation, p.rotation_type),
        ([1.0, 2.0, 3.0], [0.0, 0.0, 1.0], 1)
    );
    assert_eq!(s.name.as_deref(), Some("front lms"));
    assert_eq!(s.comment.as_deref(), Some("abc"));
    let tm = s.time.unwrap();
    assert_eq!(
        (tm.year, tm.month, tm.day, tm.hour, tm.minute, tm.second, tm.microsecond),
        (2020, 12, 31, 23, 59, 59, 999_999)
    );
    let e = s.event.as_ref().unwrap();
    assert_eq!(
        (e.kind.as_str(), e.encoder_position, e.time_us, e.angle),
        ("FDIN", 0x10, 0x20, -5)
    );
    // The same scan through the binary encoder and back.
    let b = decode_stream(&encode_scan(s, Encoding::ColaB, "sRA")).scans.remove(0);
    let mut b2 = b.clone();
    b2.encoding = s.encoding;
    assert_eq!(&b2, s);
}

#[test]
fn every_truncation_of_a_scan_is_an_error_and_the_next_scan_decodes() {
    let bytes = session();
    let scans = scan_telegrams(&bytes);
    let (a, b) = (scans[0], scans[1]);
    let payload = &a[8..a.len() - 1];
    let args_start = b"sSN LMDscandata ".len();
    for cut in args_start..payload.len() {
        // A well-framed telegram whose arguments end early: a scan error, never a scan.
        let short = reframe(&payload[..cut]);
        let mut stream = short.clone();
        stream.extend_from_slice(b);
        let s = decode_stream(&stream);
        assert_eq!(s.scans.len(), 1, "cut {cut}: {:?}", s.errors);
        assert_eq!(s.scans[0].scan_counter, 5, "cut {cut}");
        assert!(
            s.errors[1..].iter().all(|e| matches!(e, ColaError::Frame(_))),
            "cut {cut}: {:?}",
            s.errors
        );
        assert!(
            matches!(s.errors[0], ColaError::Scan { offset: 0, .. }),
            "cut {cut}: {}",
            s.errors[0]
        );
    }
    for cut in 1..a.len() {
        // The frame itself cut: the framer resynchronises on the next telegram.
        let mut stream = a[..cut].to_vec();
        stream.extend_from_slice(b);
        let s = decode_stream(&stream);
        assert_eq!(s.scans.len(), 1, "frame cut {cut}: {:?}", s.errors);
        assert_eq!(s.scans[0].scan_counter, 5, "frame cut {cut}");
        // And at the end of a stream, a cut telegram is reported as incomplete.
        let mut f = Framer::new();
        f.push(&a[..cut]);
        assert!(f.next_frame().is_none(), "frame cut {cut}");
        f.end_of_stream();
        assert!(
            matches!(f.next_frame(), Some(Err(FrameError::Incomplete { offset: 0, .. }))),
            "frame cut {cut}"
        );
    }
}

#[test]
fn wrong_checksum_and_counts_beyond_the_telegram_are_named() {
    let bytes = session();
    let scans = scan_telegrams(&bytes);
    let (a, b) = (scans[0], scans[1]);
    // Wrong checksum.
    let mut bad = a.to_vec();
    *bad.last_mut().unwrap() ^= 0x5a;
    bad.extend_from_slice(b);
    let s = decode_stream(&bad);
    assert_eq!(s.scans.len(), 1);
    assert_eq!(s.scans[0].scan_counter, 5);
    match &s.errors[0] {
        ColaError::Frame(FrameError::Checksum {
            offset: 0,
            command,
            found,
            computed,
        }) => {
            assert_eq!(command, "sSN LMDscandata");
            assert_eq!(*found ^ 0x5a, *computed);
        }
        e => panic!("{e}"),
    }
    let payload = &a[8..a.len() - 1];
    let args = b"sSN LMDscandata ".len();
    // The 16-bit channel count is the u16 after the 36-byte header and the encoder count.
    let count_at = args + 36 + 2;
    assert_eq!(&payload[count_at..count_at + 2], &[0, 1]);
    for declared in [2u16, 3, 0xffff] {
        let mut p = payload.to_vec();
        p[count_at..count_at + 2].copy_from_slice(&declared.to_be_bytes());
        let mut stream = reframe(&p);
        stream.extend_from_slice(b);
        let s = decode_stream(&stream);
        assert_eq!(s.scans.len(), 1);
        match &s.errors[0] {
            ColaError::Scan {
                command,
                source:
                    ScanError::ChannelCount {
                        bits: 16,
                        declared: d,
                        index: 1,
                        ..
                    },
                ..
            } => {
                assert_eq!(command, "sSN LMDscandata");
                assert_eq!(*d, declared);
            }
            e => panic!("{declared}: {e}"),
        }
        assert!(
            s.errors[0].to_string().contains("beyond the telegram"),
            "{}",
            s.errors[0]
        );
    }
    // A channel announcing more values than it holds.
    let n_at = count_at + 2 + 19;
    assert_eq!(u16::from_be_bytes([payload[n_at], payload[n_at + 1]]), 541);
    let mut p = payload.to_vec();
    p[n_at..n_at + 2].copy_from_slice(&600u16.to_be_bytes());
    let s = decode_stream(&reframe(&p));
    assert!(
        matches!(
            &s.errors[0],
            ColaError::Scan {
                source: ScanError::ChannelValues {
                    n: 600,
                    needed: 1200,
                    ..
                },
                ..
            }
        ),
        "{}",
        s.errors[0]
    );
    assert!(s.errors[0].to_string().contains("DIST1"));
    // A length field past the end: within the stream it costs one checksum error; at the
    // end it is an incomplete telegram; an impossible length is a length error.
    for extra in [1u32, 5, 100] {
        let mut t = a.to_vec();
        let len = u32::from_be_bytes(t[4..8].try_into().unwrap()) + extra;
        t[4..8].copy_from_slice(&len.to_be_bytes());
        let mut stream = t.clone();
        for _ in 0..3 {
            stream.extend_from_slice(b);
        }
        let s = decode_stream(&stream);
        assert_eq!(s.scans.len(), 3, "extra {extra}: {:?}", s.errors);
        assert!(
            matches!(
                s.errors[0],
                ColaError::Frame(FrameError::Checksum { offset: 0, .. } | FrameError::Overlap { offset: 0, .. })
                    | ColaError::Scan { offset: 0, .. }
            ),
            "{}",
            s.errors[0]
        );
        let s = decode_stream(&t);
        assert!(
            matches!(
                s.errors.first(),
                Some(ColaError::Frame(FrameError::Incomplete { offset: 0, .. }))
            ),
            "{:?}",
            s.errors
        );
    }
    let mut t = a.to_vec();
    t[4..8].copy_from_slice(&0x0100_0000u32.to_be_bytes());
    t.extend_from_slice(b);
    let s = decode_stream(&t);
    assert!(matches!(
        s.errors[0],
        ColaError::Frame(FrameError::BadLength {
            offset: 0,
            length: 0x0100_0000
        })
    ));
    assert_eq!(s.scans.len(), 1);
    // A bad CoLa-A token names its field.
    let text = String::from_utf8(encode_scan(&decode_stream(a).scans[0], Encoding::ColaA, "sSN")).unwrap();
    let bad = text.replacen(" 74287D59 ", " 7428ZD59 ", 1);
    let s = decode_stream(bad.as_bytes());
    match &s.errors[0] {
        ColaError::Scan {
            encoding: Encoding::ColaA,
            source: ScanError::BadToken { field, token, .. },
            ..
        } => {
            assert_eq!((*field, token.as_str()), ("time since startup", "7428ZD59"));
        }
        e => panic!("{e}"),
    }
}

#[test]
fn garbage_and_random_corruption_never_hide_intact_telegrams() {
    let bytes = session();
    let all = telegrams(&bytes);
    let mut rng = rand::rngs::StdRng::seed_from_u64(20);
    for round in 0..200 {
        // Ten consecutive telegrams, one of them corrupted, garbage between some.
        let start = rng.random_range(0..all.len() - 10);
        let mut stream = Vec::new();
        let victim = rng.random_range(0..10);
        let mut intact = Vec::new();
        for (k, t) in all[start..start + 10].iter().enumerate() {
            if rng.random_bool(0.3) {
                let n = rng.random_range(0..40);
                stream.extend((0..n).map(|_| rng.random::<u8>() | 0x80));
            }
            let mut t = t.to_vec();
            if k == victim {
                for _ in 0..rng.random_range(1..4) {
                    let i = rng.random_range(0..t.len());
                    t[i] ^= rng.random_range(1..=255u8);
                }
            } else {
                intact.push(
                    Telegram::split(&syncscan_sensors::decode::sick_cola::Frame {
                        encoding: Encoding::ColaB,
                        offset: 0,
                        framed_len: t.len(),
                        payload: &t[8..t.len() - 1],
                    })
                    .command(),
                );
            }
            stream.extend_from_slice(&t);
        }
        let s = decode_stream(&stream);
        let found = s.scans.len() + s.other.len();
        assert!(
            found >= intact.len(),
            "round {round}: {found} of {} intact telegrams {intact:?}: {:?} {:?}",
            intact.len(),
            s.other,
            s.errors
        );
        assert!(found <= 10, "round {round}");
    }
}

#[test]
fn tcp_streams_are_reassembled_from_a_pcap() {
    use etherparse::PacketBuilder;
    use pcap_file::pcap::{PcapHeader, PcapPacket, PcapWriter};
    let bytes = session();
    let scanner = ([192, 168, 0, 1], 2112u16);
    let host = ([192, 168, 0, 100], 50000u16);
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let isn = 0xffff_f000u32; // wraps inside the stream
                              // Cut into segments, some swapped, some sent twice.
    let mut segs: Vec<(u32, Vec<u8>)> = Vec::new();
    let mut off = 0usize;
    while off < bytes.len() {
        let n = rng.random_range(1..1460).min(bytes.len() - off);
        segs.push((
            isn.wrapping_add(1).wrapping_add(off as u32),
            bytes[off..off + n].to_vec(),
        ));
        off += n;
    }
    for i in (1..segs.len() - 1).step_by(17) {
        segs.swap(i, i + 1);
    }
    for i in (0..segs.len()).step_by(23).collect::<Vec<_>>().into_iter().rev() {
        let dup = segs[i].clone();
        segs.insert(i + 1, dup);
    }
    let mut w = PcapWriter::with_header(
        Vec::new(),
        PcapHeader {
            datalink: pcap_file::DataLink::ETHERNET,
            ..Default::default()
        },
    )
    .unwrap();
    let mut frames = Vec::new();
    let syn = PacketBuilder::ethernet2([1; 6], [2; 6])
        .ipv4(scanner.0, host.0, 64)
        .tcp(scanner.1, host.1, isn, 1024)
        .syn()
        .ack(1);
    let mut f = Vec::new();
    syn.write(&mut f, &[]).unwrap();
    frames.push(f);
    for (k, (seq, p)) in segs.iter().enumerate() {
        let b = PacketBuilder::ethernet2([1; 6], [2; 6])
            .ipv4(scanner.0, host.0, 64)
            .tcp(scanner.1, host.1, *seq, 1024)
            .ack(1);
        let mut f = Vec::new();
        b.write(&mut f, p).unwrap();
        frames.push(f);
        if k % 10 == 0 {
            // The host's side: a command and acknowledgements.
            let b = PacketBuilder::ethernet2([2; 6], [1; 6])
                .ipv4(host.0, scanner.0, 64)
                .tcp(host.1, scanner.1, 1 + k as u32, 1024)
                .ack(*seq);
            let mut f = Vec::new();
            b.write(&mut f, b"\x02\x02\x02\x02\x00\x00\x00\x07sMN Run\x00").unwrap();
            frames.push(f);
        }
    }
    for (i, f) in frames.iter().enumerate() {
        w.write_packet(&PcapPacket::new(
            std::time::Duration::from_micros(1_000 * i as u64),
            f.len() as u32,
            f,
        ))
        .unwrap();
    }
    let pcap = w.into_writer();
    let (streams, stats) = read_tcp_streams(&pcap).unwrap();
    assert_eq!(stats.frames, frames.len());
    let from_scanner: Vec<_> = streams.iter().filter(|s| s.src.unwrap().port() == 2112).collect();
    assert_eq!(from_scanner.len(), 1);
    let s = from_scanner[0];
    assert_eq!(s.gaps, 0);
    assert!(s.data == bytes, "{} of {} bytes", s.data.len(), bytes.len());
    assert_eq!(s.time_at(0), Some(1_000_000));
    let scans = decode_stream(&s.data).scans;
    assert_eq!(scans.len(), 175);
    let to_scanner = streams.iter().find(|s| s.src.unwrap().port() == 50000).unwrap();
    assert!(to_scanner.data.starts_with(b"\x02\x02\x02\x02"));
    // A missing segment is a counted gap; the framer resynchronises after it.
    let mut cut = pcap.clone();
    let (streams, _) = read_tcp_streams(&cut).unwrap();
    assert_eq!(streams.len(), 2);
    cut.truncate(pcap.len() / 2);
    let (streams, _) = read_tcp_streams(&cut).unwrap();
    let half = decode_stream(&streams[0].data);
    assert!(half.scans.len() > 50 && half.scans.len() < 175, "{}", half.scans.len());
}

#[test]
fn the_decoder_reuses_its_scan() {
    let bytes = session();
    let mut d = ColaDecoder::new();
    d.push(&bytes);
    let mut ptr = None;
    let mut n = 0;
    while let Some(r) = d.next_event() {
        if let Ok(Event::Scan { scan, .. }) = r {
            let p = scan.channels[0].values.as_ptr();
            // After the first scan the channel's buffer is the same allocation.
            if n > 0 {
                assert_eq!(Some(p), ptr);
            }
            ptr = Some(p);
            n += 1;
        }
    }
    assert_eq!(n, 175);
    assert_eq!(checksum(b"sMN Run"), b"sMN Run".iter().fold(0, |a, b| a ^ b));
    let _ = ScanData::default();
    let _ = encode_scan_args(&ScanData::default(), Encoding::ColaA);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bytes_never_panic(data in proptest::collection::vec(any::<u8>(), 0..4096), split in 0usize..4096) {
        let mut d = ColaDecoder::new();
        let mid = split.min(data.len());
        d.push(&data[..mid]);
        let mut n = 0;
        while let Some(_r) = d.next_event() { n += 1; }
        d.push(&data[mid..]);
        while let Some(_r) = d.next_event() { n += 1; }
        d.end_of_stream();
        while let Some(_r) = d.next_event() { n += 1; }
        prop_assert!(n <= data.len());
    }

    #[test]
    fn mutated_scans_never_panic(seed in any::<u64>(), flips in 1usize..8, cola_a in any::<bool>()) {
        let bytes = session();
        let scans = scan_telegrams(&bytes);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let t = scans[rng.random_range(0..scans.len())];
        let mut t = if cola_a {
            encode_scan(&decode_stream(t).scans[0], Encoding::ColaA, "sSN")
        } else {
            t.to_vec()
        };
        for _ in 0..flips {
            let i = rng.random_range(0..t.len());
            t[i] = rng.random();
        }
        // Re-framed too, so the field decoder (not only the checksum) sees the damage.
        let mut stream = t.clone();
        if !cola_a && t.len() > 9 {
            stream.extend_from_slice(&reframe(&t[8..t.len() - 1]));
        }
        let s = decode_stream(&stream);
        prop_assert!(s.scans.len() + s.other.len() <= 2);
    }
}
