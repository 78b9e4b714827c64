//! Both ends of a remote channel in one process, over a unix socket: a producer writes range
//! images into the Multi-Buffer `pair-scan`, `bridge out` publishes it on Zenoh, `bridge in`
//! writes it into `remote-pair-scan`, and a fifo reader there checks every entry.
//!
//! Run with `cargo run --release -p syncscan-net --example bridge_pair`.

use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{RangeImage, Stamp, SyncKind};
use syncscan_net::{BridgeInOptions, BridgeOutOptions, NetConfig, Qos, TopicSpec};
use syncscan_shm::{FifoOptions, FifoReader, WriterOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let pid = std::process::id();
    let topic = format!("pair-scan-{pid}");
    let socket = std::env::temp_dir().join(format!("syncscan-pair-{pid}.sock"));
    let endpoint = format!("unixsock-stream/{}", socket.display());

    let mut writer = WriterOptions::new(&topic).slots(16).capacity(64 * 1024).create()?;
    let spec = TopicSpec::new(&topic, Qos::Fifo)?;
    let out = BridgeOutOptions::new(NetConfig::new().listen(&endpoint), vec![spec.clone()]).start()?;
    let bridge = BridgeInOptions::new(NetConfig::new().connect(&endpoint), vec![spec])
        .local_prefix("remote-")
        .start()?;
    if !bridge.wait_ready(Duration::from_secs(10)) {
        return Err("bridge in did not become ready".into());
    }
    let mut reader = FifoReader::open(&format!("remote-{topic}"), FifoOptions::default())?;

    let image = RangeImage::from_vec(4, 8, (0..32).map(|i| i as f32 * 0.1).collect())?;
    let n = 100u64;
    for seq in 0..n {
        let meta = Meta {
            sensor_id: 7,
            sequence: seq,
            stamp: Stamp::from_nanos(seq as i64 * 1_000_000),
            sync: SyncKind::HSynced,
        };
        let mut loan = writer.loan()?;
        let len = wire::encode(&Message::RangeImage(image.view()), &meta, loan.buf_mut())?;
        loan.publish(len, meta.stamp)?;
        // A sensor has a rate. (A burst far larger than the ring can outrun the fifo readers'
        // spill threads: the writer never waits, and such losses are counted, not hidden.)
        std::thread::sleep(Duration::from_millis(1));
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut got = 0;
    while got < n && Instant::now() < deadline {
        if let Some(entry) = reader.next_timeout(Duration::from_millis(200))? {
            let (header, msg) = wire::decode(entry.bytes())?;
            assert_eq!(header.meta.sequence, got);
            assert!(matches!(msg, Message::RangeImage(v) if v.data() == image.view().data()));
            got += 1;
        }
    }
    println!("received {got}/{n} range images through Zenoh");
    println!("out: {:?}", out.stats());
    println!("in:  {:?}", bridge.stats());
    drop(reader);
    bridge.shutdown();
    out.shutdown();
    let _ = std::fs::remove_file(&socket);
    if got == n {
        Ok(())
    } else {
        Err(format!("only {got} of {n} entries arrived").into())
    }
}
