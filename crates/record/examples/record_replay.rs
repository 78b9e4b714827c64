//! A writer, a recording and a replay in one program.
//!
//! Publishes 50 range images on a Multi-Buffer (with the stream's SensorInfo on `<topic>.info`),
//! records them to `record_replay.mcap` in the temp folder, and replays the file twice as fast
//! into `replay.<topic>`, reading the replayed entries back.
//!
//! Run: `cargo run -p syncscan-record --example record_replay`

use std::borrow::Cow;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{Pose, RangeImage, RangeModel, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_record::{CaptureOptions, Recorder, ReplayOptions, Replayer};
use syncscan_shm::{FifoOptions, FifoReader, WriterOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let topic = format!("example{}.tof", std::process::id());
    let info = SensorInfo {
        id: 1,
        name: "tof".into(),
        kind: SensorKind::Range,
        sync: SyncKind::HSynced,
        latency_ns: 0,
        local_t_sensor: Pose::identity(),
        model: SensorModel::Range {
            nu: 48,
            nv: 64,
            model: RangeModel::Pinhole {
                fx: 60.0,
                fy: 60.0,
                cx: 32.0,
                cy: 24.0,
                z_depth: true,
            },
        },
    };
    let mut info_w = WriterOptions::new(syncscan_core::info_topic(&topic))
        .slots(2)
        .capacity(4096)
        .create()?;
    let meta = Meta {
        sensor_id: 1,
        sequence: 0,
        stamp: Stamp(0),
        sync: SyncKind::HSynced,
    };
    info_w.publish_bytes(
        wire::encode_to_buf(&Message::SensorInfo(Cow::Borrowed(&info)), &meta)?.as_slice(),
        Stamp(0),
    )?;
    let mut w = WriterOptions::new(&topic).slots(8).capacity(64 * 1024).create()?;

    let path = std::env::temp_dir().join("record_replay.mcap");
    let rec = Recorder::record_topics(&path, std::slice::from_ref(&topic), &CaptureOptions::default())?;
    for i in 0..50u64 {
        let d: Vec<f32> = (0..48 * 64)
            .map(|k| 1.0 + 0.001 * ((k as u64 + i) % 100) as f32)
            .collect();
        let img = RangeImage::from_vec(48, 64, d)?;
        let meta = Meta {
            sensor_id: 1,
            sequence: i,
            stamp: Stamp(i as i64 * 20_000_000),
            sync: SyncKind::HSynced,
        };
        w.publish_bytes(
            wire::encode_to_buf(&Message::RangeImage(img.view()), &meta)?.as_slice(),
            meta.stamp,
        )?;
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let summary = rec.finish()?;
    println!("recorded {} ({} bytes)", summary.path.display(), summary.file_bytes);
    for t in &summary.topics {
        println!("  {:<30} {:>5} entries", t.topic, t.stats.entries);
    }

    let options = ReplayOptions {
        rate: 2.0,
        topic_prefix: "replay.".into(),
        ..Default::default()
    };
    let mut replayer = Replayer::open(&path, &options)?;
    let mut reader = FifoReader::open(&format!("replay.{topic}"), FifoOptions::default())?;
    let run = replayer.run(&AtomicBool::new(false))?;
    let mut n = 0;
    while reader.try_next()?.is_some() {
        n += 1;
    }
    println!(
        "replayed {:.2} s of recording in {:.2} s; read back {n} entries",
        run.recorded_span.as_secs_f64(),
        run.elapsed.as_secs_f64()
    );
    Ok(())
}
