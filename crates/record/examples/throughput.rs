//! Recording throughput: 1.35 MB camera images (1280 x 1056 mono8) through a Multi-Buffer into
//! an MCAP file, and the same images logged in-process.
//!
//! Run: `cargo run --release -p syncscan-record --example throughput -- [N] [DIR]`

use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{ImageView, PixelFormat, Stamp, SyncKind};
use syncscan_record::{unix_nanos_now, CaptureOptions, Recorder};
use syncscan_shm::WriterOptions;

const W: u32 = 1280;
const H: u32 = 1056;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: u64 = args.next().map_or(Ok(200), |s| s.parse())?;
    let dir = args.next().map_or_else(std::env::temp_dir, Into::into);
    let pixels: Vec<u8> = (0..(W * H) as usize).map(|k| (k % 251) as u8).collect();
    let view = ImageView::new(W, H, W, PixelFormat::Mono8, &pixels)?;
    let entry = |i: u64| {
        let meta = Meta {
            sensor_id: 1,
            sequence: i,
            stamp: Stamp(i as i64 * 33_000_000),
            sync: SyncKind::HSynced,
        };
        wire::encode_to_buf(&Message::Image(view), &meta)
    };
    let one = entry(0)?;
    let mb = one.as_slice().len() as f64 / 1e6;
    println!("entry: {:.3} MB, {n} entries", mb);

    // In-process: the recorder's own cost (convert + MCAP write), no Multi-Buffer.
    let path = dir.join("throughput-inproc.mcap");
    let rec = Recorder::create(&path)?;
    let t = Instant::now();
    for i in 0..n {
        rec.log("cam", entry(i)?.as_slice(), unix_nanos_now())?;
    }
    let s = rec.finish()?;
    let dt = t.elapsed().as_secs_f64();
    println!(
        "in-process: {:.0} MB/s of entries, {:.0} entries/s, file {:.0} MB",
        n as f64 * mb / dt,
        n as f64 / dt,
        s.file_bytes as f64 / 1e6
    );

    // Through a Multi-Buffer, published as fast as the writer can (the recorder's fifo reader
    // spills when it falls behind and counts what it loses).
    let topic = format!("throughput{}.cam", std::process::id());
    let mut w = WriterOptions::new(&topic)
        .slots(16)
        .capacity(one.as_slice().len())
        .create()?;
    let path = dir.join("throughput-shm.mcap");
    let rec = Recorder::record_topics(&path, std::slice::from_ref(&topic), &CaptureOptions::default())?;
    let t = Instant::now();
    for i in 0..n {
        let e = entry(i)?;
        w.publish_bytes(e.as_slice(), Stamp(i as i64))?;
    }
    let published = t.elapsed().as_secs_f64();
    // Wait until every entry is logged, or until the count stops moving (entries were lost).
    let (mut last, mut still) = (0, Instant::now());
    loop {
        let got = rec.logger().stats(&topic).map_or(0, |s| s.entries);
        if got >= n || still.elapsed() > Duration::from_secs(2) {
            break;
        }
        if got != last {
            (last, still) = (got, Instant::now());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let s = rec.finish()?;
    let dt = t.elapsed().as_secs_f64();
    let st = &s.topics.iter().find(|x| x.topic == topic).ok_or("topic missing")?;
    println!(
        "via Multi-Buffer: {:.0} MB/s recorded ({} of {n} entries, {} dropped; writer done in {:.2} s, recorder in {:.2} s)",
        st.stats.entries as f64 * mb / dt,
        st.stats.entries,
        st.dropped,
        published,
        dt
    );
    Ok(())
}
