//! ROS 2 bags written here (sqlite3 through rusqlite, MCAP through the mcap crate, zstd through
//! the zstd crate): read back exactly, by directory and as bare files; a `metadata.yaml` that
//! names a missing file gives the messages of the files before it, then an error naming both.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use syncscan_rosbag::msg::{AnyMessage, Encoding, Header, LaserScan, RosMessage, Time};
use syncscan_rosbag::{Bag, BagError, Format};

struct TmpDir(PathBuf);
impl Drop for TmpDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tmpdir(name: &str) -> TmpDir {
    let p = std::env::temp_dir().join(format!("test-rosbag2-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p).unwrap();
    TmpDir(p)
}

const T0: i64 = 1_714_741_164_111_822_142;

fn scan(i: i64) -> Vec<u8> {
    LaserScan {
        header: Header {
            seq: 0,
            stamp: Time::from_nanos(T0 + i * 100_000_000),
            frame_id: Cow::Borrowed("laser"),
        },
        angle_min: -1.0,
        angle_max: 1.0,
        angle_increment: 0.5,
        range_min: 0.1,
        range_max: 10.0,
        ranges: vec![1.0 + i as f32, 2.0, 3.0, 4.0, 5.0],
        ..Default::default()
    }
    .encode(Encoding::Cdr)
}

fn write_db3(path: &Path, msgs: &[(i64, Vec<u8>)]) {
    let db = rusqlite::Connection::open(path).unwrap();
    db.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         INSERT INTO schema VALUES (3, 'jazzy');
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
           serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, type_description_hash TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);
         INSERT INTO topics VALUES (1, '/scan', 'sensor_msgs/msg/LaserScan', 'cdr', '', '');",
    )
    .unwrap();
    // Inserted out of time order: the reader orders by timestamp.
    for (t, d) in msgs.iter().rev() {
        db.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            rusqlite::params![t, d],
        )
        .unwrap();
    }
}

fn metadata(dir: &Path, storage: &str, files: &[&str], count: u64, compression: (&str, &str)) {
    let files: String = files.iter().map(|f| format!("  - {f}\n")).collect();
    let text = format!(
        "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: {storage}\n  duration:\n    nanoseconds: 900000000\n  starting_time:\n    nanoseconds_since_epoch: {T0}\n  message_count: {count}\n  topics_with_message_count:\n  - message_count: {count}\n    topic_metadata:\n      name: /scan\n      offered_qos_profiles: ''\n      serialization_format: cdr\n      type: sensor_msgs/msg/LaserScan\n      type_description_hash: RIHS01_x\n  compression_format: '{}'\n  compression_mode: '{}'\n  relative_file_paths:\n{files}  files: []\n  custom_data: {{}}\n  ros_distro: jazzy\n",
        compression.0, compression.1
    );
    std::fs::write(dir.join("metadata.yaml"), text).unwrap();
}

fn scans(bag: &Bag) -> (Vec<(i64, f32)>, Option<BagError>) {
    let mut out = Vec::new();
    for m in bag.messages() {
        match m {
            Ok(m) => {
                let d = bag.decode(&m);
                let Ok(Some(AnyMessage::LaserScan(s))) = d else {
                    panic!("{:?} {:?}", d, bag.connections())
                };
                assert_eq!(s.header.frame_id, "laser");
                assert_eq!(s.ranges.len(), 5);
                out.push((s.header.stamp.as_nanos(), s.ranges[0]));
            }
            Err(e) => return (out, Some(e)),
        }
    }
    (out, None)
}

fn want(range: std::ops::Range<i64>) -> Vec<(i64, f32)> {
    range.map(|i| (T0 + i * 100_000_000, 1.0 + i as f32)).collect()
}

#[test]
fn sqlite_bags_plain_and_message_compressed_and_a_missing_file() {
    let d = tmpdir("sqlite");
    let msgs: Vec<_> = (0..10).map(|i| (T0 + i * 100_000_000, scan(i))).collect();
    write_db3(&d.0.join("a_0.db3"), &msgs[..5]);
    write_db3(&d.0.join("a_1.db3"), &msgs[5..]);
    metadata(&d.0, "sqlite3", &["a_0.db3", "a_1.db3"], 10, ("", ""));
    let bag = Bag::open(&d.0).unwrap();
    assert_eq!(bag.format(), Format::Ros2Sqlite);
    let info = bag.info();
    assert_eq!((info.messages, info.topics[0].messages), (10, 10));
    assert_eq!(info.topics[0].msgtype, "sensor_msgs/msg/LaserScan");
    assert!((info.duration_s - 0.9).abs() < 1e-9);
    let (got, err) = scans(&bag);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(got, want(0..10));
    // A bare .db3 reads too, its counts from the file.
    let bare = Bag::open(d.0.join("a_1.db3")).unwrap();
    assert_eq!(bare.format(), Format::Sqlite);
    assert_eq!(bare.info().messages, 5);
    assert_eq!(scans(&bare).0, want(5..10));

    // metadata.yaml naming a file that is not there: the first file's messages, then the error.
    metadata(&d.0, "sqlite3", &["a_0.db3", "gone.db3"], 10, ("", ""));
    let bag = Bag::open(&d.0).unwrap();
    let (got, err) = scans(&bag);
    assert_eq!(got, want(0..5));
    match err {
        Some(e @ BagError::MissingFile { .. }) => {
            let s = e.to_string();
            assert!(s.contains("metadata.yaml") && s.contains("gone.db3"), "{s}");
        }
        other => panic!("{other:?}"),
    }

    // zstd message compression.
    let z = tmpdir("sqlite-zstd");
    let zm: Vec<_> = msgs
        .iter()
        .map(|(t, d)| (*t, zstd::encode_all(&d[..], 3).unwrap()))
        .collect();
    write_db3(&z.0.join("z_0.db3"), &zm);
    metadata(&z.0, "sqlite3", &["z_0.db3"], 10, ("zstd", "message"));
    assert_eq!(scans(&Bag::open(&z.0).unwrap()).0, want(0..10));
    // zstd file compression.
    let f = tmpdir("sqlite-zstd-file");
    let raw = std::fs::read(d.0.join("a_0.db3")).unwrap();
    std::fs::write(f.0.join("a_0.db3.zstd"), zstd::encode_all(&raw[..], 3).unwrap()).unwrap();
    metadata(&f.0, "sqlite3", &["a_0.db3.zstd"], 5, ("zstd", "file"));
    assert_eq!(scans(&Bag::open(&f.0).unwrap()).0, want(0..5));
    // A corrupt zstd message is an error naming the message.
    let mut bad = zm.clone();
    bad[3].1.truncate(5);
    let c = tmpdir("sqlite-zstd-bad");
    write_db3(&c.0.join("c_0.db3"), &bad);
    metadata(&c.0, "sqlite3", &["c_0.db3"], 10, ("zstd", "message"));
    let (got, err) = scans(&Bag::open(&c.0).unwrap());
    assert_eq!(got, want(0..3));
    assert!(matches!(err, Some(BagError::Message { index: 3, .. })), "{err:?}");
    // An unknown compression is refused at open.
    metadata(&c.0, "sqlite3", &["c_0.db3"], 10, ("lz77", "message"));
    assert!(matches!(Bag::open(&c.0), Err(BagError::Metadata { .. })));
}

fn write_mcap(path: &Path, msgs: &[(i64, Vec<u8>)]) {
    write_mcap_with(path, msgs, mcap::WriteOptions::new().compression(None));
}

fn write_mcap_with(path: &Path, msgs: &[(i64, Vec<u8>)], options: mcap::WriteOptions) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = options.profile("ros2").create(f).unwrap();
    let def = syncscan_rosbag::msg::defs::full_definition("sensor_msgs/msg/LaserScan").unwrap();
    let schema = w
        .add_schema("sensor_msgs/msg/LaserScan", "ros2msg", def.as_bytes())
        .unwrap();
    let ch = w.add_channel(schema, "/scan", "cdr", &Default::default()).unwrap();
    for (i, (t, d)) in msgs.iter().enumerate() {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: *t as u64,
                publish_time: *t as u64,
            },
            d,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn mcap_bags_and_bare_mcap_files() {
    let d = tmpdir("mcap");
    let msgs: Vec<_> = (0..10).map(|i| (T0 + i * 100_000_000, scan(i))).collect();
    write_mcap(&d.0.join("m_0.mcap"), &msgs);
    metadata(&d.0, "mcap", &["m_0.mcap"], 10, ("", ""));
    let bag = Bag::open(&d.0).unwrap();
    assert_eq!(bag.format(), Format::Ros2Mcap);
    assert_eq!(scans(&bag).0, want(0..10));
    let bare = Bag::open(d.0.join("m_0.mcap")).unwrap();
    assert_eq!(bare.format(), Format::Mcap);
    let info = bare.info();
    assert_eq!(info.messages, 10);
    assert_eq!((info.start_ns, info.end_ns), (T0, T0 + 900_000_000));
    assert!(bare.connections()[0].definition.contains("MSG: std_msgs/Header"));
    assert_eq!(scans(&bare).0, want(0..10));
    // Small zstd chunks whose time ranges overlap (messages written out of order): streamed
    // chunk by chunk, still in log-time order; the same without a summary (read whole).
    let mut shuffled = msgs.clone();
    shuffled.swap(1, 7);
    shuffled.swap(2, 5);
    shuffled.reverse();
    for (name, summary) in [("zstd.mcap", true), ("nosummary.mcap", false)] {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(600))
            .emit_summary_records(summary)
            .emit_summary_offsets(summary)
            .emit_statistics(summary)
            .emit_chunk_indexes(summary);
        write_mcap_with(&d.0.join(name), &shuffled, options);
        let b = Bag::open(d.0.join(name)).unwrap();
        assert_eq!(b.info().messages, 10, "{name}");
        assert_eq!(b.time_range(), Some((T0, T0 + 900_000_000)), "{name}");
        let (got, err) = scans(&b);
        assert!(err.is_none(), "{name}: {err:?}");
        assert_eq!(got, want(0..10), "{name}");
    }
    // A cut MCAP file: an error naming it, never a panic.
    let raw = std::fs::read(d.0.join("m_0.mcap")).unwrap();
    std::fs::write(d.0.join("cut.mcap"), &raw[..raw.len() / 2]).unwrap();
    match Bag::open(d.0.join("cut.mcap")) {
        Err(e) => assert!(e.to_string().contains("cut.mcap"), "{e}"),
        Ok(b) => {
            let (_, err) = scans(&b);
            assert!(err.is_some());
        }
    }
}
