//! The `syncscan-ros` rows of `syncscan bench remote`: the syncscan rows' path with rmw_zenoh's
//! protocol on the wire (issue 19).
//!
//! This process writes `Image` entries (mono8, `payload_bytes` of pixels; the first pixels
//! carry the send stamp and the phase) into the Multi-Buffer `bench-rsrc-<pid>-<size>`; a child
//! process runs `bridge ros out` on it (`RosBridgeOut`: each entry becomes a
//! `sensor_msgs/msg/Image` in CDR with rmw_zenoh's attachment, on a reliable keep-last-10
//! topic, congestion control `Block`), another runs `bridge ros in` (`RosBridgeIn`: discovers
//! the topic from the liveliness tokens, decodes the CDR and writes image entries into
//! `bench-rdst-<pid>-<size>`), and a fifo reader thread in this process reads them. Path, as
//! for the syncscan rows: shared memory -> Zenoh TCP loopback -> shared memory, three
//! processes; pacing, windows, probes and deadlines are the syncscan rows' (`remote::Plan`).
//!
//! The send stamp travels in the pixels, not in the wire header: `bridge ros in` stamps entries
//! from `header.stamp` through the sync layer's clock estimator, which is right for sensors but
//! not the send instant this benchmark needs.

use super::*;

use syncscan_core::{ImageView, PixelFormat};
use syncscan_roszenoh::{InTopic, OutStream, RosBridgeIn, RosBridgeOut, RosInOptions, RosOutOptions};

/// The `impl` of the rows.
pub(super) const IMPL: &str = "syncscan-ros";

/// The ROS name the source stream is published under (its images are `<name>/image`).
const ROS_NAME: &str = "/bench";

/// Width and height of a mono8 image of `size` bytes (rows of 640 when they divide it).
fn dims(size: usize) -> Res<(u32, u32)> {
    if size < 12 {
        return Err(format!("syncscan-ros rows need at least 12 B of payload (stamp and phase), not {size}").into());
    }
    let (w, h) = if size.is_multiple_of(640) {
        (640, size / 640)
    } else {
        (size, 1)
    };
    Ok((u32::try_from(w)?, u32::try_from(h)?))
}

fn image_len(size: usize) -> Res<usize> {
    let (w, h) = dims(size)?;
    let zeros = vec![0u8; size];
    Ok(Message::Image(ImageView::new(w, h, w, PixelFormat::Mono8, &zeros)?).encoded_len())
}

/// Writes one image entry whose first 12 pixels are the send stamp and the phase.
fn publish_image(writer: &mut Writer, size: usize, phase: u32, seq: u64) -> Res<()> {
    let (w, h) = dims(size)?;
    let mut loan = writer.loan()?;
    let m = meta(phase, seq);
    let stamp = m.stamp.nanos();
    let n = wire::encode_image_with(&m, w, h, w, PixelFormat::Mono8, loan.buf_mut(), |d| {
        d[..8].copy_from_slice(&stamp.to_le_bytes());
        d[8..12].copy_from_slice(&phase.to_le_bytes());
    })?;
    loan.publish(n, Stamp::from_nanos(0))?;
    Ok(())
}

/// The phase and send stamp an image entry carries.
fn stamp_of(bytes: &[u8]) -> Res<(u32, i64)> {
    let (_, msg) = wire::decode(bytes)?;
    let Message::Image(img) = msg else {
        return Err(format!("a {} entry on the bridged stream", msg.msg_type().name()).into());
    };
    let (s, p) = (img.data.get(..8), img.data.get(8..12));
    match (s, p) {
        (Some(s), Some(p)) => Ok((
            u32::from_le_bytes(p.try_into().map_err(|_| "phase")?),
            i64::from_le_bytes(s.try_into().map_err(|_| "stamp")?),
        )),
        _ => Err(format!("an image of {} bytes carries no stamp", img.data.len()).into()),
    }
}

/// The child `bridge ros out`: publishes `topic` as `/bench/image`, listening on `endpoint`.
pub(super) fn role_out(endpoint: &str, topic: &str) -> Res<()> {
    let stdin = stdin_lines();
    let session = zenoh::open(NetConfig::new().listen(endpoint).to_zenoh()?).wait()?;
    let out = RosBridgeOut::start(
        session.clone(),
        RosOutOptions {
            streams: vec![OutStream {
                topic: topic.into(),
                ros_name: ROS_NAME.into(),
                latest: false,
            }],
            epoch_ns: Some(0),
            ..RosOutOptions::default()
        },
    )?;
    say("ready")?;
    serve_until_eof(&stdin, || Ok(serde_json::to_string(&(out.topics(), out.streams()))?))?;
    out.shutdown();
    let _ = session.close().wait();
    Ok(())
}

/// The child `bridge ros in`: writes `/bench/image` into `stream`, connecting to `endpoint`.
pub(super) fn role_in(endpoint: &str, stream: &str, slots: u32) -> Res<()> {
    let stdin = stdin_lines();
    let session = zenoh::open(NetConfig::new().connect(endpoint).to_zenoh()?).wait()?;
    let b = RosBridgeIn::start(
        session.clone(),
        RosInOptions {
            topics: vec![InTopic {
                ros_topic: format!("{ROS_NAME}/image"),
                stream: stream.into(),
            }],
            slots,
            ..RosInOptions::default()
        },
    )?;
    say("ready")?;
    serve_until_eof(&stdin, || Ok(serde_json::to_string(&b.topics())?))?;
    b.shutdown();
    let _ = session.close().wait();
    Ok(())
}

/// One `syncscan-ros` row.
pub(super) fn bench(size: usize, p: Plan) -> Res<Row> {
    let pid = std::process::id();
    let src = format!("bench-rsrc-{pid}-{size}");
    let dst = format!("bench-rdst-{pid}-{size}");
    let dst_info = syncscan_core::info_topic(&dst);
    let _segments = Segments::new(&[&src, &dst, &dst_info]);
    let mut writer = WriterOptions::new(&src)
        .slots(p.slots)
        .capacity(image_len(size)?)
        .create()?;
    let endpoint = loopback_endpoint()?;
    let mut out = ChildProc::spawn(
        "bridge ros out",
        &["--role", "ros-out", "--endpoint", &endpoint, "--topic", &src],
    )?;
    out.expect_ready()?;
    let slots = p.slots.to_string();
    let mut inn = ChildProc::spawn(
        "bridge ros in",
        &[
            "--role",
            "ros-in",
            "--endpoint",
            &endpoint,
            "--topic",
            &dst,
            "--slots",
            &slots,
        ],
    )?;
    inn.expect_ready()?;
    // `bridge ros in` creates its stream on the first message: probe until it exists.
    let deadline = Instant::now() + START;
    let reader = loop {
        match FifoReader::open(&dst, FifoOptions::default()) {
            Ok(r) => break r,
            Err(e) if Instant::now() > deadline => {
                let e = format!("bridge ros in made no stream within {START:?} ({e})");
                return Err(format!("{e}\n  {}\n  {}", out.stats(), inn.stats()).into());
            }
            Err(_) => {
                out.alive()?;
                inn.alive()?;
                publish_image(&mut writer, size, PROBE, 0)?;
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    };
    let progress = Arc::new(Progress::default());
    let consumer = consume_with(reader, Arc::clone(&progress), p.window, stamp_of)?;
    let mut send = |w: &mut Writer, phase, seq| publish_image(w, size, phase, seq);
    let result = drive_with(
        &mut writer,
        size,
        p,
        &progress,
        &consumer,
        &mut out,
        &mut inn,
        &mut send,
    );
    finish(result, consumer, &progress, &mut out, &mut inn, p, IMPL, size)
}

/// The ratios of the `syncscan-ros` rows against the `syncscan` rows of the same payload
/// (issue 19: latency at most 1.1x, throughput at least 0.9x).
pub(super) fn report(rows: &[Row]) -> String {
    let mut s = String::new();
    for r in rows.iter().filter(|r| r.imp == IMPL) {
        let Some(sy) = rows
            .iter()
            .find(|x| x.imp == "syncscan" && x.payload_bytes == r.payload_bytes)
        else {
            continue;
        };
        let verdict = |ok: bool| if ok { "met" } else { "MISSED" };
        let p50 = r.p50_ns as f64 / sy.p50_ns.max(1) as f64;
        let p99 = r.p99_ns as f64 / sy.p99_ns.max(1) as f64;
        let thr = r.throughput_bytes_s / sy.throughput_bytes_s.max(1.0);
        s += &format!(
            "{} B: {IMPL} p50 {p50:.2}x syncscan, p99 {p99:.2}x (target 1.1x: {}); throughput {thr:.2}x syncscan \
             (target 0.9x: {})\n",
            r.payload_bytes,
            verdict(p50 <= 1.1 && p99 <= 1.1),
            verdict(thr >= 0.9),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_entries_carry_stamp_and_phase() {
        assert_eq!(dims(16).unwrap(), (16, 1));
        assert_eq!(dims(1_351_680).unwrap(), (640, 2112));
        assert!(dims(8).is_err());
        let mut buf = AlignedBuf::zeroed(image_len(16).unwrap());
        let n = wire::encode_image_with(
            &meta(THROUGHPUT, 3),
            16,
            1,
            16,
            PixelFormat::Mono8,
            buf.as_mut_slice(),
            |d| {
                d[..8].copy_from_slice(&77i64.to_le_bytes());
                d[8..12].copy_from_slice(&THROUGHPUT.to_le_bytes());
            },
        )
        .unwrap();
        assert_eq!(n, buf.as_slice().len());
        assert_eq!(stamp_of(buf.as_slice()).unwrap(), (THROUGHPUT, 77));
        let bytes = wire::encode_to_buf(&Message::Bytes(&[1, 2, 3]), &meta(LATENCY, 1)).unwrap();
        assert!(stamp_of(bytes.as_slice()).is_err());
    }

    #[test]
    fn report_compares_with_the_syncscan_rows() {
        let row = |imp: &str, p50: u64, thr: f64| Row {
            imp: imp.into(),
            payload_bytes: 16,
            p50_ns: p50,
            p99_ns: p50 * 2,
            throughput_bytes_s: thr,
            shm_hop_p50_ns: None,
            shm_hop_p99_ns: None,
        };
        let text = report(&[row("syncscan", 100_000, 10e6), row(IMPL, 105_000, 9.5e6)]);
        assert!(
            text.contains("p50 1.05x syncscan, p99 1.05x (target 1.1x: met)"),
            "{text}"
        );
        assert!(text.contains("throughput 0.95x syncscan (target 0.9x: met)"), "{text}");
        let text = report(&[row("syncscan", 100_000, 10e6), row(IMPL, 120_000, 8e6)]);
        assert!(
            text.contains("(target 1.1x: MISSED)") && text.contains("(target 0.9x: MISSED)"),
            "{text}"
        );
        assert!(report(&[row(IMPL, 1, 1.0)]).is_empty());
    }
}
