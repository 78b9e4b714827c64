//! The augmented live image of a view node (issue #17; the seed's live view): every new image
//! of the colour camera (read with the **fifo** pattern, so none is skipped while a frame is
//! drawn) with the current model drawn into
//! it ([`syncscan_apps::surface::Augmenter`]), from the camera's model and its pose at that
//! image's stamp. The pose comes from the pose stream, read with the **fifo** pattern into a
//! pose track (every sample, so the image's stamp is bracketed and interpolated), composed with
//! the camera's mounting (`local_T_sensor` of its description). The model is the one the view
//! node rebuilds from the mesh deltas.
//!
//! The result is published as an RGB8 wire `Image` on `<prefix>.augmented` (same stamp and
//! sequence as the camera image), which the recorder and the live view turn into a
//! `foxglove.RawImage` channel, and the newest frame is written as a PNG about every 5 s and
//! at exit (the report shows it). An image whose pose is not known within
//! [`POSE_WAIT_NS`] of its stamp is counted (`without_pose`) and skipped; when drawing falls
//! behind the camera, the oldest of more than 8 waiting images is given up (`skipped_busy`);
//! one that cannot be drawn (wrong size, not finite) is counted with its message (`errors`).
//! Chunks whose bounding box is out of the camera's view are not drawn (`culled_chunks`), so
//! the cost follows the part of the model in view, not the whole model.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::json;
use syncscan_apps::surface::{Augmenter, ChunkModel, Histogram};
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{ImageView, PixelFormat, Pose, PoseSample, SensorModel, Stamp};
use syncscan_fusion::{PoseTrack, TrackConfig};
use syncscan_shm::{FifoOptions, FifoReader, Writer, WriterOptions};

use super::{aligned, is_closed, write_atomic, NodeCtx, NodeError};

/// The stream the augmented images go to (`<prefix>.augmented`).
pub const AUGMENTED_STREAM: &str = "augmented";
/// How long past an image's stamp the pose stream may still bring the samples that bracket it
/// (global time, ns); older images without a pose are skipped.
pub const POSE_WAIT_NS: i64 = 1_000_000_000;
/// Images waiting for their pose, at most.
const MAX_PENDING: usize = 8;
/// The PNG of the newest frame is rewritten at most this often.
const PNG_EVERY: Duration = Duration::from_secs(5);

/// Why one camera image could not be augmented (counted in `errors`, the newest kept as
/// `last_error`).
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    /// The camera entry holds another message type.
    #[error("camera entry is a {0} message")]
    NotAnImage(&'static str),
    /// The camera entry does not decode.
    #[error("camera entry does not decode: {0}")]
    Decode(#[from] wire::DecodeError),
    /// The entry comes from another sensor than the camera's description.
    #[error("camera entry from sensor {got}, expected {expected}")]
    WrongSensor {
        /// The entry's sensor id.
        got: u32,
        /// The camera's sensor id.
        expected: u32,
    },
    /// The model could not be drawn into the image (wrong size, pose not finite, ...).
    #[error(transparent)]
    Render(#[from] syncscan_apps::surface::SurfaceError),
    /// The augmented image could not be written to its stream.
    #[error("{topic}: {detail}")]
    Publish {
        /// The output topic.
        topic: String,
        /// What failed.
        detail: String,
    },
}

/// What to augment: the camera stream, the pose stream, where to write the PNG frame.
#[derive(Clone, Debug, PartialEq)]
pub struct AugmentArgs {
    /// The colour camera stream (fifo).
    pub camera: String,
    /// The pose stream the camera is mounted on (fifo).
    pub pose: String,
    /// The newest augmented frame as PNG, rewritten every few seconds and at exit.
    pub png: Option<PathBuf>,
}

/// The augmentation state of a running view node.
pub(crate) struct Augment {
    args: AugmentArgs,
    camera_id: u32,
    local_t_camera: Pose,
    image: FifoReader,
    image_closed: bool,
    pose: FifoReader,
    pose_topic: String,
    pose_closed: bool,
    track: PoseTrack,
    augmenter: Augmenter,
    writer: Writer,
    topic: String,
    /// Camera entries (copied) waiting for their pose: stamp, bytes.
    pending: VecDeque<(Stamp, Vec<u8>)>,
    out: Vec<u8>,
    /// The newest frame drawn: stamp and RGB8 bytes.
    newest: Option<(Stamp, Vec<u8>)>,
    png_written: Option<Instant>,
    images: u64,
    published: u64,
    without_pose: u64,
    skipped_busy: u64,
    culled_chunks: u64,
    errors: u64,
    last_error: Option<String>,
    render_ns: Histogram,
    pixels_last: usize,
}

impl Augment {
    /// Opens the camera and pose streams and creates `<prefix>.augmented`.
    pub(crate) fn open(ctx: &NodeCtx, args: &AugmentArgs) -> Result<Augment, NodeError> {
        let info = ctx.sensor_info(&args.camera)?;
        let SensorModel::Camera(model) = info.model.clone() else {
            return Err(NodeError::Stream {
                topic: ctx.topic(&args.camera),
                detail: "is not a camera stream (the augmented image needs one)".into(),
            });
        };
        let pose_info = ctx.sensor_info(&args.pose)?;
        let augmenter = Augmenter::new(model).map_err(|e| NodeError::Config(e.to_string()))?;
        let cam_topic = ctx.topic(&args.camera);
        ctx.wait_for(&cam_topic)?;
        let image = FifoReader::open(&cam_topic, FifoOptions::default()).map_err(|e| NodeError::Buffer {
            topic: cam_topic.clone(),
            detail: e.to_string(),
        })?;
        let pose_topic = ctx.topic(&args.pose);
        ctx.wait_for(&pose_topic)?;
        let pose = FifoReader::open(&pose_topic, FifoOptions::default()).map_err(|e| NodeError::Buffer {
            topic: pose_topic.clone(),
            detail: e.to_string(),
        })?;
        let track =
            PoseTrack::new(pose_info.id, TrackConfig::default()).map_err(|e| NodeError::Config(e.to_string()))?;
        let topic = ctx.topic(AUGMENTED_STREAM);
        let (w, h) = (model.width, model.height);
        let probe = vec![0u8; w as usize * h as usize * 3];
        let len = Message::Image(ImageView {
            width: w,
            height: h,
            stride: w * 3,
            format: PixelFormat::Rgb8,
            data: &probe,
        })
        .encoded_len();
        let writer = WriterOptions::new(topic.as_str())
            .slots(8)
            .capacity(len.next_multiple_of(64))
            .create()
            .map_err(|e| NodeError::Buffer {
                topic: topic.clone(),
                detail: e.to_string(),
            })?;
        Ok(Augment {
            args: args.clone(),
            camera_id: info.id,
            local_t_camera: info.local_t_sensor,
            image,
            image_closed: false,
            pose,
            pose_topic,
            pose_closed: false,
            track,
            augmenter,
            writer,
            topic,
            pending: VecDeque::new(),
            out: Vec::new(),
            newest: None,
            png_written: None,
            images: 0,
            published: 0,
            without_pose: 0,
            skipped_busy: 0,
            culled_chunks: 0,
            errors: 0,
            last_error: None,
            render_ns: Histogram::default(),
            pixels_last: 0,
        })
    }

    /// Takes the new pose samples and the newest camera image, and draws and publishes every
    /// image whose pose is known.
    pub(crate) fn turn(&mut self, ctx: &NodeCtx, model: &ChunkModel) -> Result<(), NodeError> {
        while !self.pose_closed {
            match self.pose.try_next() {
                Ok(Some(e)) => {
                    let b = aligned(e.bytes());
                    if let Ok((h, Message::Pose(p))) = wire::decode(b.bytes()) {
                        self.track.push(PoseSample::from_message(&h, &p));
                    }
                }
                Ok(None) | Err(syncscan_shm::RecvError::WriterDead { .. }) => break,
                Err(e) if is_closed(&e) => self.pose_closed = true,
                Err(e) => {
                    return Err(NodeError::Buffer {
                        topic: self.pose_topic.clone(),
                        detail: e.to_string(),
                    })
                }
            }
        }
        while !self.image_closed {
            match self.image.try_next() {
                Ok(Some(l)) => {
                    self.images += 1;
                    if self.pending.len() == MAX_PENDING {
                        // The node is behind (drawing is slower than the camera): the oldest
                        // waiting image is given up, counted apart from those without a pose.
                        self.pending.pop_front();
                        self.skipped_busy += 1;
                    }
                    self.pending.push_back((l.stamp(), l.bytes().to_vec()));
                }
                Ok(None) | Err(syncscan_shm::RecvError::WriterDead { .. }) => break,
                Err(e) if is_closed(&e) => self.image_closed = true,
                Err(e) => {
                    return Err(NodeError::Buffer {
                        topic: ctx.topic(&self.args.camera),
                        detail: e.to_string(),
                    })
                }
            }
        }
        while let Some((stamp, _)) = self.pending.front() {
            let stamp = *stamp;
            let pose = match self.track.lookup(stamp) {
                Ok(l) => l.pose,
                Err(_) => {
                    let stale = self.track.newest().is_some_and(|n| n.0 - stamp.0 > POSE_WAIT_NS)
                        || ctx.clock.now().0 - stamp.0 > 2 * POSE_WAIT_NS;
                    if stale {
                        self.pending.pop_front();
                        self.without_pose += 1;
                        continue;
                    }
                    break;
                }
            };
            let Some((_, bytes)) = self.pending.pop_front() else {
                break;
            };
            if let Err(m) = self.draw(&bytes, &pose.compose(&self.local_t_camera), model) {
                self.errors += 1;
                if self.errors <= 3 {
                    tracing::warn!("augmented image: {m}");
                }
                self.last_error = Some(m.to_string());
            }
        }
        if self.png_written.is_none_or(|t| t.elapsed() >= PNG_EVERY) {
            self.write_png()?;
        }
        Ok(())
    }

    fn draw(&mut self, entry: &[u8], world_t_camera: &Pose, model: &ChunkModel) -> Result<(), DrawError> {
        let b = aligned(entry);
        let (h, img) = match wire::decode(b.bytes()) {
            Ok((h, Message::Image(img))) => (h, img),
            Ok((h, _)) => return Err(DrawError::NotAnImage(h.msg_type.name())),
            Err(e) => return Err(DrawError::Decode(e)),
        };
        if h.meta.sensor_id != self.camera_id {
            return Err(DrawError::WrongSensor {
                got: h.meta.sensor_id,
                expected: self.camera_id,
            });
        }
        let t0 = Instant::now();
        let st = self.augmenter.render(&img, world_t_camera, model, &mut self.out)?;
        self.render_ns.record(t0.elapsed().as_nanos() as u64);
        self.pixels_last = st.pixels;
        self.culled_chunks += st.culled_chunks as u64;
        let cam = self.augmenter.camera();
        let view = ImageView {
            width: cam.width,
            height: cam.height,
            stride: cam.width * 3,
            format: PixelFormat::Rgb8,
            data: &self.out,
        };
        let meta = Meta { ..h.meta };
        let publish = |detail: String| DrawError::Publish {
            topic: self.topic.clone(),
            detail,
        };
        let mut loan = self.writer.loan().map_err(|e| publish(e.to_string()))?;
        let n = wire::encode(&Message::Image(view), &meta, loan.buf_mut()).map_err(|e| publish(e.to_string()))?;
        loan.publish(n, meta.stamp).map_err(|e| publish(e.to_string()))?;
        self.published += 1;
        match &mut self.newest {
            Some((s, buf)) => {
                *s = meta.stamp;
                buf.clear();
                buf.extend_from_slice(&self.out);
            }
            None => self.newest = Some((meta.stamp, self.out.clone())),
        }
        Ok(())
    }

    /// Writes the newest frame as PNG (if there is one and a path was given).
    pub(crate) fn write_png(&mut self) -> Result<(), NodeError> {
        let (Some(path), Some((_, rgb))) = (&self.args.png, &self.newest) else {
            return Ok(());
        };
        self.png_written = Some(Instant::now());
        let cam = self.augmenter.camera();
        let bytes =
            encode_png(cam.width, cam.height, rgb).map_err(|e| NodeError::App(format!("augmented PNG: {e}")))?;
        write_atomic(path, &bytes)
    }

    /// The `augmented` object of the view node's stats.
    pub(crate) fn stats(&self) -> serde_json::Value {
        let ms = |x: Option<u64>| x.map(|x| x as f64 * 1e-6);
        json!({
            "stream": AUGMENTED_STREAM,
            "camera": self.args.camera,
            "images": self.images,
            "published": self.published,
            "without_pose": self.without_pose,
            "skipped_busy": self.skipped_busy,
            "culled_chunks": self.culled_chunks,
            "errors": self.errors,
            "last_error": self.last_error,
            "render_p50_ms": ms(self.render_ns.quantile(0.5)),
            "render_p99_ms": ms(self.render_ns.quantile(0.99)),
            "model_pixels_last": self.pixels_last,
            "newest_stamp_s": self.newest.as_ref().map(|(s, _)| s.as_secs_f64()),
            "png": self.args.png,
        })
    }
}

/// Tightly packed RGB8 as a PNG file.
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header()?;
        w.write_image_data(rgb)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn png_frames_decode_to_the_same_pixels() {
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|k| (k * 7) as u8).collect();
        let bytes = super::encode_png(4, 3, &rgb).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (4, 3));
        assert_eq!(&buf[..info.buffer_size()], &rgb[..]);
        // A short buffer is an error, not a panic.
        assert!(super::encode_png(4, 3, &rgb[..10]).is_err());
    }
}
