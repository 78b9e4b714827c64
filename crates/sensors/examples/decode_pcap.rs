//! Decodes an Ouster capture into scans, range images and sensor-frame points.
//!
//! ```text
//! cargo run -p syncscan-sensors --example decode_pcap -- \
//!     tests/data/lidar/OS-1-32-G_v2.1.1_1024x10.pcap \
//!     tests/data/lidar/OS-1-32-G_v2.1.1_1024x10.json
//! ```
//! (the repository's sample capture; any other Ouster capture and its metadata work the same).

use syncscan_core::{range, Pose};
use syncscan_sensors::decode::capture::read_capture;
use syncscan_sensors::decode::ouster::{OusterMeta, ScanBatcher};
use syncscan_sensors::decode::DatagramDecoder;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(pcap), Some(meta)) = (args.next(), args.next()) else {
        eprintln!("usage: decode_pcap CAPTURE.pcap META.json");
        std::process::exit(2);
    };
    let meta = OusterMeta::from_json(&std::fs::read_to_string(meta)?)?;
    let model = meta.range_model();
    let (datagrams, stats) = read_capture(&std::fs::read(pcap)?)?;
    println!(
        "{} UDP datagrams ({} frames in the capture)",
        datagrams.len(),
        stats.frames
    );

    let mut batcher = ScanBatcher::new(meta);
    let mut scans = Vec::new();
    for d in &datagrams {
        if let Err(e) = batcher.decode(d, &mut scans) {
            eprintln!("skipping a packet: {e}");
        }
    }
    DatagramDecoder::finish(&mut batcher, &mut scans);

    for scan in &scans {
        let image = scan.range_image();
        let mut points = vec![[0.0f32; 3]; scan.beams * scan.columns];
        let n = range::map_to_world(&model, image.view(), &Pose::identity(), &mut points)?;
        let far = points[..n]
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt());
        println!(
            "frame {}: {}x{} cells, {} with a return, farthest point {:.1} m",
            scan.frame_id,
            scan.beams,
            scan.columns,
            n,
            far.fold(0.0f32, f32::max)
        );
    }
    Ok(())
}
