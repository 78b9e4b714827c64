//! Load check of the recorder: a 1.35 MB camera (704 x 640 rgb8, 1,351,680 B of pixels) at
//! 30 Hz into a Multi-Buffer, captured by a [`Recorder`] (zstd chunks, flushed every 250 ms as
//! `syncscan record` does) for a few seconds. Prints entries, the reader's drops and the file size.
//!
//! `cargo run --release -p syncscan-record --example camera_load -- [SECONDS] [zstd|none]`
//!
//! The pixels are a moving gradient with noise (a real camera's content compresses less than
//! zeros and more than random bytes), eight frames made up front and cycled, so that the
//! publisher keeps 30 Hz even in a debug build. This is a measurement, not a test: nothing is
//! asserted. The elapsed time printed shows whether the publisher kept the rate; the CPU
//! printed is this process's (user + system, from `/proc/self/stat`): the recorder's capture,
//! conversion, compression and writing, plus one copy per frame for the publisher.

use std::borrow::Cow;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{PixelFormat, Pose, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_record::{CaptureOptions, Compression, Recorder, RecorderOptions};
use syncscan_shm::WriterOptions;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seconds: f64 = args.get(1).map_or(Ok(10.0), |s| s.parse())?;
    let compression = match args.get(2).map(String::as_str) {
        None => Compression::Zstd,
        Some(n) => Compression::from_name(n).ok_or("compression: zstd or none")?,
    };
    let (w, h) = (704u32, 640u32);
    let topic = format!("test-camload-{}", std::process::id());
    let info = SensorInfo {
        id: 9,
        name: "camera".into(),
        kind: SensorKind::Image,
        sync: SyncKind::HSynced,
        latency_ns: 0,
        local_t_sensor: Pose::identity(),
        model: SensorModel::None,
    };
    let meta0 = Meta {
        sensor_id: 9,
        sequence: 0,
        stamp: Stamp(0),
        sync: SyncKind::HSynced,
    };
    let info_bytes = wire::encode_to_buf(&Message::SensorInfo(Cow::Borrowed(&info)), &meta0)?;
    let mut info_w = WriterOptions::new(format!("{topic}.info"))
        .slots(2)
        .capacity(4096)
        .create()?;
    info_w.publish_bytes(info_bytes.as_slice(), Stamp(0))?;
    let capacity = (48 + 16 + (w * h * 3) as usize).next_multiple_of(64);
    let mut cam = WriterOptions::new(&topic).slots(16).capacity(capacity).create()?;
    let dir = std::env::temp_dir().join(format!("syncscan-camload-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("camera.mcap");
    let mut rec = Recorder::create_with(
        &path,
        &RecorderOptions {
            compression,
            ..Default::default()
        },
    )?;
    rec.capture(std::slice::from_ref(&topic), &CaptureOptions::default())?;
    let noise: Vec<u8> = {
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        (0..(w * h * 3) as usize)
            .map(|_| {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                (rng & 7) as u8
            })
            .collect()
    };
    // Eight distinct frames made up front, so that publishing is one copy per frame and the
    // publisher (in a debug build too) keeps 30 Hz: what is measured is the recorder.
    let frames: Vec<Vec<u8>> = (0..8u32)
        .map(|i| {
            let shift = (i as usize * 977) % noise.len();
            (0..noise.len())
                .map(|k| {
                    let x = (k / 3) as u32 % w;
                    ((x + i * 3) as u8).wrapping_add(noise[(k + shift) % noise.len()])
                })
                .collect()
        })
        .collect();
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / 30.0);
    let n = (seconds * 30.0) as u64;
    let mut flushed = Instant::now();
    for i in 0..n {
        let due = start + period * i as u32;
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let meta = Meta {
            sequence: i,
            stamp: Stamp((i as f64 / 30.0 * 1e9) as i64),
            ..meta0
        };
        let mut loan = cam.loan()?;
        let frame = &frames[i as usize % frames.len()];
        let len = wire::encode_image_with(&meta, w, h, w * 3, PixelFormat::Rgb8, loan.buf_mut(), |px| {
            px.copy_from_slice(frame)
        })?;
        loan.publish(len, meta.stamp)?;
        if flushed.elapsed() >= Duration::from_millis(250) {
            flushed = Instant::now();
            rec.flush()?;
        }
    }
    let summary = rec.finish()?;
    let elapsed = start.elapsed().as_secs_f64();
    let cpu = cpu_seconds();
    let t = summary
        .topics
        .iter()
        .find(|t| t.topic == topic)
        .ok_or("camera topic missing")?;
    println!(
        "camera {w}x{h} rgb8 ({} B) at 30 Hz for {elapsed:.1} s, {}: published {n}, recorded {}, dropped {}, file {:.1} MB, process CPU {:.2} s ({:.0}% of one core)",
        w * h * 3,
        compression.name(),
        t.stats.entries,
        t.dropped,
        summary.file_bytes as f64 / 1e6,
        cpu.unwrap_or(f64::NAN),
        cpu.map_or(f64::NAN, |c| 100.0 * c / elapsed),
    );
    drop(cam);
    drop(info_w);
    for seg in [topic.clone(), format!("{topic}.info")] {
        let _ = std::fs::remove_file(format!("/dev/shm/syncscan.{seg}"));
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

/// User + system CPU seconds of this process so far (Linux `/proc/self/stat`, 100 ticks/s).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may contain spaces).
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (utime, stime): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((utime + stime) / 100.0)
}
