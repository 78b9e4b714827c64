//! ROS 1 bags written here record by record (chunks `none`, `bz2`, `lz4`; with and without an
//! index; overlapping chunks), read back exactly; truncated bags, unknown compressions and
//! bad chunk sizes give errors naming the file and record offset after the good messages; random
//! damage never panics.

use std::io::Write;
use std::path::PathBuf;

use proptest::prelude::*;
use syncscan_rosbag::msg::{Encoding, Header, PoseStamped, RosMessage, Time};
use syncscan_rosbag::{Bag, BagError};

fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
    out.extend_from_slice(&((name.len() + 1 + value.len()) as u32).to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
}

fn record(out: &mut Vec<u8>, fields: &[(&str, Vec<u8>)], data: &[u8]) {
    let mut h = Vec::new();
    for (n, v) in fields {
        field(&mut h, n, v);
    }
    out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

fn time(ns: i64) -> Vec<u8> {
    let mut v = ((ns / 1_000_000_000) as u32).to_le_bytes().to_vec();
    v.extend_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    v
}

fn connection_data() -> Vec<u8> {
    let mut d = Vec::new();
    field(&mut d, "topic", b"/pose");
    field(&mut d, "type", b"geometry_msgs/PoseStamped");
    field(&mut d, "md5sum", b"d3812c3cbc69362b77dc0b19b345f8f5");
    field(
        &mut d,
        "message_definition",
        b"Header header\ngeometry_msgs/Pose pose\n",
    );
    d
}

fn pose(ns: i64) -> Vec<u8> {
    PoseStamped {
        header: Header {
            seq: 1,
            stamp: Time::from_nanos(ns - 1000),
            frame_id: "map".into(),
        },
        pose: Default::default(),
    }
    .encode(Encoding::Ros1)
}

fn compress(kind: &str, raw: &[u8]) -> Vec<u8> {
    match kind {
        "none" => raw.to_vec(),
        "bz2" => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
            e.write_all(raw).unwrap();
            e.finish().unwrap()
        }
        "lz4" => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
            e.write_all(raw).unwrap();
            e.finish().unwrap()
        }
        other => other.as_bytes().to_vec(),
    }
}

/// A bag of one connection and `chunks` chunks of message times; returns the bytes and the
/// offset of every chunk record.
fn bag(chunks: &[(&str, Vec<i64>)], indexed: bool) -> (Vec<u8>, Vec<usize>) {
    let mut out = b"#ROSBAG V2.0\n".to_vec();
    let header_at = out.len();
    // Bag header, padded to 4096 like rosbag does (patched below).
    let mut bh = Vec::new();
    record(
        &mut bh,
        &[
            ("op", vec![3]),
            ("index_pos", 0u64.to_le_bytes().to_vec()),
            ("conn_count", 1u32.to_le_bytes().to_vec()),
            ("chunk_count", (chunks.len() as u32).to_le_bytes().to_vec()),
        ],
        &[b' '; 64],
    );
    out.extend_from_slice(&bh);
    let mut infos = Vec::new();
    let mut positions = Vec::new();
    for (kind, times) in chunks {
        let mut raw = Vec::new();
        record(
            &mut raw,
            &[
                ("op", vec![7]),
                ("conn", 0u32.to_le_bytes().to_vec()),
                ("topic", b"/pose".to_vec()),
            ],
            &connection_data(),
        );
        for &t in times {
            record(
                &mut raw,
                &[
                    ("op", vec![2]),
                    ("conn", 0u32.to_le_bytes().to_vec()),
                    ("time", time(t)),
                ],
                &pose(t),
            );
        }
        let pos = out.len();
        positions.push(pos);
        let data = compress(kind, &raw);
        record(
            &mut out,
            &[
                ("op", vec![5]),
                ("compression", kind.as_bytes().to_vec()),
                ("size", (raw.len() as u32).to_le_bytes().to_vec()),
            ],
            &data,
        );
        let mut idx = Vec::new();
        for &t in times {
            idx.extend_from_slice(&time(t));
            idx.extend_from_slice(&0u32.to_le_bytes());
        }
        record(
            &mut out,
            &[
                ("op", vec![4]),
                ("ver", 1u32.to_le_bytes().to_vec()),
                ("conn", 0u32.to_le_bytes().to_vec()),
                ("count", (times.len() as u32).to_le_bytes().to_vec()),
            ],
            &idx,
        );
        infos.push((
            pos,
            *times.iter().min().unwrap(),
            *times.iter().max().unwrap(),
            times.len(),
        ));
    }
    if indexed {
        let index_pos = out.len() as u64;
        record(
            &mut out,
            &[
                ("op", vec![7]),
                ("conn", 0u32.to_le_bytes().to_vec()),
                ("topic", b"/pose".to_vec()),
            ],
            &connection_data(),
        );
        for (pos, s, e, n) in infos {
            let mut d = 0u32.to_le_bytes().to_vec();
            d.extend_from_slice(&(n as u32).to_le_bytes());
            record(
                &mut out,
                &[
                    ("op", vec![6]),
                    ("ver", 1u32.to_le_bytes().to_vec()),
                    ("chunk_pos", (pos as u64).to_le_bytes().to_vec()),
                    ("start_time", time(s)),
                    ("end_time", time(e)),
                    ("count", 1u32.to_le_bytes().to_vec()),
                ],
                &d,
            );
        }
        // Patch index_pos in the bag header: the first field after the op field.
        let needle = b"index_pos=";
        let at = header_at
            + out[header_at..]
                .windows(needle.len())
                .position(|w| w == needle)
                .unwrap()
            + needle.len();
        out[at..at + 8].copy_from_slice(&index_pos.to_le_bytes());
    }
    (out, positions)
}

struct Tmp(PathBuf);
impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn write(bytes: &[u8], name: &str) -> Tmp {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let p = std::env::temp_dir().join(format!(
        "test-rosbag-{name}-{}-{}.bag",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&p, bytes).unwrap();
    Tmp(p)
}

/// Reads every message: (log times, stamps, the error at the end if any).
fn read_all(path: &std::path::Path) -> Result<(Vec<i64>, Option<BagError>), BagError> {
    let bag = Bag::open(path)?;
    let mut times = Vec::new();
    let mut err = None;
    for m in bag.messages() {
        match m {
            Ok(m) => {
                let Some(syncscan_rosbag::msg::AnyMessage::PoseStamped(p)) = bag.decode(&m).unwrap() else {
                    panic!()
                };
                assert_eq!(p.header.stamp.as_nanos(), m.log_time - 1000);
                assert_eq!(p.header.frame_id, "map");
                times.push(m.log_time);
            }
            Err(e) => {
                assert!(err.is_none());
                err = Some(e);
            }
        }
    }
    Ok((times, err))
}

const S: i64 = 1_700_000_000_000_000_000;

#[test]
fn chunks_of_every_compression_read_back_in_time_order() {
    for indexed in [true, false] {
        let (b, _) = bag(
            &[
                ("none", vec![S + 1, S + 2, S + 3]),
                ("bz2", vec![S + 4, S + 6]),
                ("lz4", vec![S + 5, S + 7, S + 8]),
            ],
            indexed,
        );
        let t = write(&b, "all");
        let bag = Bag::open(&t.0).unwrap();
        let info = bag.info();
        assert_eq!(info.messages, 8, "indexed {indexed}");
        assert_eq!(info.topics[0].msgtype, "geometry_msgs/PoseStamped");
        assert_eq!((info.start_ns, info.end_ns), (S + 1, S + 8));
        assert_eq!(
            bag.connections()[0].definition,
            "Header header\ngeometry_msgs/Pose pose\n"
        );
        let (times, err) = read_all(&t.0).unwrap();
        assert!(err.is_none(), "{err:?}");
        // Chunks 2 and 3 overlap in time: merged (the unindexed scan knows chunk ranges too).
        assert_eq!(times, (1..=8).map(|i| S + i).collect::<Vec<_>>(), "indexed {indexed}");
    }
}

#[test]
fn a_truncated_bag_returns_the_complete_chunks_then_an_error_naming_the_offset() {
    let (b, pos) = bag(
        &[("none", vec![S + 1, S + 2]), ("lz4", vec![S + 3]), ("bz2", vec![S + 4])],
        true,
    );
    for cut in [pos[2] + 10, pos[2] + 40] {
        let t = write(&b[..cut], "cut");
        let (times, err) = read_all(&t.0).unwrap();
        // The index is gone: the scan keeps the first two chunks, then names the cut one.
        assert_eq!(times, vec![S + 1, S + 2, S + 3], "cut {cut}");
        let msg = err.expect("an error for the cut chunk").to_string();
        assert!(msg.contains(&t.0.display().to_string()), "{msg}");
        assert!(msg.contains(&format!("truncated at byte {}", pos[2])), "{msg}");
    }
    // Only the end of the index is torn: every chunk is complete and read, then the torn
    // index record is reported.
    let t = write(&b[..b.len() - 3], "cut");
    let (times, err) = read_all(&t.0).unwrap();
    assert_eq!(times, vec![S + 1, S + 2, S + 3, S + 4]);
    assert!(matches!(err, Some(BagError::Truncated { .. })), "{err:?}");
    // Cut inside the bag header: an error at open, naming the file.
    let t = write(&b[..20], "head");
    let e = Bag::open(&t.0).unwrap_err();
    assert!(matches!(e, BagError::Truncated { offset: 13, .. }), "{e}");
}

#[test]
fn unknown_compression_and_bad_chunk_sizes_are_named() {
    let (b, pos) = bag(&[("none", vec![S + 1]), ("zip", vec![S + 2])], true);
    let t = write(&b, "zip");
    let (times, err) = read_all(&t.0).unwrap();
    assert_eq!(times, vec![S + 1]);
    match err {
        Some(BagError::UnknownCompression {
            offset, compression, ..
        }) => {
            assert_eq!(offset, pos[1] as u64);
            assert_eq!(compression, "zip");
        }
        other => panic!("{other:?}"),
    }
    // A chunk whose header says another size than its data decompresses to.
    let (mut b, pos) = bag(&[("lz4", vec![S + 1]), ("bz2", vec![S + 2])], true);
    let needle = b"size=";
    let at = pos[1] + b[pos[1]..].windows(needle.len()).position(|w| w == needle).unwrap() + needle.len();
    b[at] ^= 0x40;
    let t = write(&b, "size");
    let (times, err) = read_all(&t.0).unwrap();
    assert_eq!(times, vec![S + 1]);
    assert!(
        matches!(err, Some(BagError::Decompress { offset, .. }) if offset == pos[1] as u64),
        "{err:?}"
    );
    // Corrupt compressed bytes.
    let (mut b, pos) = bag(&[("bz2", vec![S + 1])], true);
    let n = b.len();
    for x in &mut b[pos[0] + 80..(pos[0] + 90).min(n)] {
        *x ^= 0x55;
    }
    let t = write(&b, "corrupt");
    let (_, err) = read_all(&t.0).unwrap();
    assert!(
        matches!(
            err,
            Some(BagError::Decompress { .. }) | Some(BagError::BadRecord { .. })
        ),
        "{err:?}"
    );
}

#[test]
fn a_cdr_or_ros1_payload_shorter_than_its_lengths_is_a_message_error() {
    let (mut b, _) = bag(&[("none", vec![S + 1])], true);
    // Make the frame_id length of the message huge: the payload is shorter than it says.
    let needle = [3u8, 0, 0, 0, b'm', b'a', b'p'];
    let at = b.windows(needle.len()).position(|w| w == needle).unwrap();
    b[at..at + 4].copy_from_slice(&1000u32.to_le_bytes());
    let t = write(&b, "short");
    let bag = Bag::open(&t.0).unwrap();
    let m = bag.messages().next().unwrap().unwrap();
    let e = bag.decode(&m).unwrap_err();
    assert_eq!(e.index, 0);
    assert_eq!(e.topic, "/pose");
    assert!(e.to_string().contains("payload too short at byte 16"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn damaged_bags_never_panic(cut in 0usize..4000, flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..6), indexed in any::<bool>()) {
        let (mut b, _) = bag(&[("none", vec![S + 1, S + 2]), ("lz4", vec![S + 3]), ("bz2", vec![S + 4])], indexed);
        for (p, v) in flips {
            let n = b.len();
            b[p % n] ^= v;
        }
        b.truncate(cut.min(b.len()));
        let t = write(&b, "prop");
        if let Ok(bag) = Bag::open(&t.0) {
            let _ = bag.info();
            for m in bag.messages().take(100).flatten() {
                let _ = bag.decode(&m);
            }
        }
    }
}
