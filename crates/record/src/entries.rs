//! [`Entries`]: the wire entries of a recording, whole, also where the recorder stored an
//! entry once (its first bytes on the raw channel, the rest in the Foxglove message beside
//! it; see [`PAYLOAD_KEY`]).
//!
//! Feed it every message of a recording in file order (an `mcap::MessageStream`); it returns
//! each wire entry when it is complete, byte for byte as the recorder received it. Replay and
//! `rosbag export` read recordings through it.
//!
//! A rebuilt entry is checked: its header's CRC, and that the Foxglove message gives exactly
//! the payload length the header declares. Anything else is an [`EntryError`] naming the
//! entry and what is wrong. An entry whose Foxglove message is missing (a recorder killed
//! between the two, which [`crate::Recorder::flush`] avoids) stays [`Entries::pending`].

use std::borrow::Cow;
use std::collections::{HashMap, VecDeque};
use std::sync::Arc;

use foxglove::messages::{RawImage, SceneUpdate};
use foxglove::Decode;
use syncscan_core::wire::{self, MsgType, HEADER_LEN};

use crate::convert::{
    main_name, pixel_format_of, range_name, MESH_FIXED, PAYLOAD_FOXGLOVE, PAYLOAD_KEY, WIRE_CHANNEL_PREFIX,
    WIRE_ENCODING,
};

/// One wire entry of a recording.
#[derive(Clone, Debug)]
pub struct WireEntry<'a> {
    /// The Multi-Buffer topic (the raw channel's `syncscan.topic`).
    pub topic: Arc<str>,
    /// The raw channel it was recorded on (its metadata has the buffer's shape).
    pub channel: Arc<mcap::Channel<'a>>,
    /// Its log time (arrival at the recorder, Unix-epoch ns).
    pub log_time: u64,
    /// The whole entry in the wire format.
    pub data: Cow<'a, [u8]>,
}

/// An entry stored once that cannot be rebuilt from its Foxglove message.
#[derive(Debug, thiserror::Error)]
#[error("entry {sequence} of {topic} (stored once, the rest on {payload_channel}): {detail}")]
pub struct EntryError {
    /// The Multi-Buffer topic.
    pub topic: String,
    /// The entry's wire sequence number.
    pub sequence: u64,
    /// The Foxglove channel that carries the rest of it.
    pub payload_channel: String,
    /// What is wrong.
    pub detail: String,
}

/// The Multi-Buffer topic of a raw wire channel (`None` for any other channel).
pub fn wire_topic(ch: &mcap::Channel<'_>) -> Option<String> {
    if ch.message_encoding != WIRE_ENCODING {
        return None;
    }
    ch.metadata
        .get("syncscan.topic")
        .cloned()
        .or_else(|| ch.topic.strip_prefix(WIRE_CHANNEL_PREFIX).map(str::to_owned))
}

/// The first bytes of an entry stored once, waiting for its Foxglove message.
struct Stub<'a> {
    topic: Arc<str>,
    channel: Arc<mcap::Channel<'a>>,
    log_time: u64,
    head: Cow<'a, [u8]>,
    msg_type: MsgType,
    sequence: u64,
    payload_len: usize,
}

/// Rebuilds the wire entries of a recording from its messages (see the [module docs](self)).
#[derive(Default)]
pub struct Entries<'a> {
    /// Per channel id: the topic of a raw channel and whether it may hold entries stored once.
    wire: HashMap<u16, Option<(Arc<str>, bool)>>,
    /// Entries stored once, by the Foxglove channel that carries their rest.
    pending: HashMap<String, VecDeque<Stub<'a>>>,
}

impl std::fmt::Debug for Entries<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Entries").field("pending", &self.pending()).finish()
    }
}

impl<'a> Entries<'a> {
    /// A rebuilder with nothing seen yet.
    pub fn new() -> Entries<'a> {
        Entries::default()
    }

    /// Takes the next message of the recording (file order). Returns the wire entry it
    /// completes: a whole raw message, or an entry stored once whose Foxglove message this is.
    pub fn push(&mut self, m: mcap::Message<'a>) -> Result<Option<WireEntry<'a>>, EntryError> {
        let role = self
            .wire
            .entry(m.channel.id)
            .or_insert_with(|| {
                wire_topic(&m.channel).map(|t| {
                    let once = m.channel.metadata.get(PAYLOAD_KEY).map(String::as_str) == Some(PAYLOAD_FOXGLOVE);
                    (Arc::from(t), once)
                })
            })
            .clone();
        if let Some((topic, once)) = role {
            if once {
                if let Some((msg_type, sequence, payload_len)) = stub_header(&m.data) {
                    let payload_channel = match msg_type {
                        MsgType::Image | MsgType::MeshChunk => main_name(&topic),
                        MsgType::RangeImage => range_name(&topic),
                        other => {
                            return Err(EntryError {
                                topic: topic.to_string(),
                                sequence,
                                payload_channel: "-".into(),
                                detail: format!("a {} entry is never stored once", other.name()),
                            })
                        }
                    };
                    self.pending.entry(payload_channel).or_default().push_back(Stub {
                        topic,
                        channel: m.channel,
                        log_time: m.log_time,
                        head: m.data,
                        msg_type,
                        sequence,
                        payload_len,
                    });
                    return Ok(None);
                }
            }
            return Ok(Some(WireEntry {
                topic,
                channel: m.channel,
                log_time: m.log_time,
                data: m.data,
            }));
        }
        if self.pending.is_empty() {
            return Ok(None);
        }
        let Some(queue) = self.pending.get_mut(m.channel.topic.as_str()) else {
            return Ok(None);
        };
        let Some(stub) = queue.pop_front() else {
            return Ok(None);
        };
        if queue.is_empty() {
            self.pending.remove(m.channel.topic.as_str());
        }
        let data = rebuild(&stub, &m.channel.topic, &m.data)?;
        Ok(Some(WireEntry {
            topic: stub.topic,
            channel: stub.channel,
            log_time: stub.log_time,
            data: Cow::Owned(data),
        }))
    }

    /// Entries stored once whose Foxglove message has not come (yet).
    pub fn pending(&self) -> usize {
        self.pending.values().map(VecDeque::len).sum()
    }
}

/// `(type, sequence, payload length)` of a message that is an entry's first bytes only: a
/// syncscan header whose payload is longer than what follows it.
fn stub_header(data: &[u8]) -> Option<(MsgType, u64, usize)> {
    let head = data.get(..HEADER_LEN)?;
    if head[..4] != wire::MAGIC.to_le_bytes() {
        return None;
    }
    let code = u16::from_le_bytes([head[6], head[7]]);
    let sequence = u64::from_le_bytes(head[16..24].try_into().ok()?);
    let payload_len = u64::from_le_bytes(head[32..40].try_into().ok()?);
    let available = (data.len() - HEADER_LEN) as u64;
    if payload_len <= available {
        return None;
    }
    Some((MsgType::from_code(code)?, sequence, usize::try_from(payload_len).ok()?))
}

fn rebuild(stub: &Stub<'_>, payload_channel: &str, data: &[u8]) -> Result<Vec<u8>, EntryError> {
    let err = |detail: String| EntryError {
        topic: stub.topic.to_string(),
        sequence: stub.sequence,
        payload_channel: payload_channel.to_owned(),
        detail,
    };
    let total = HEADER_LEN
        .checked_add(stub.payload_len)
        .filter(|&n| n <= isize::MAX as usize / 2)
        .ok_or_else(|| err(format!("payload length {} is not possible", stub.payload_len)))?;
    let mut out = Vec::with_capacity(total.div_ceil(8) * 8);
    out.extend_from_slice(&stub.head[..HEADER_LEN]);
    match stub.msg_type {
        MsgType::Image => {
            let img = RawImage::decode(data).map_err(|e| err(format!("not a foxglove.RawImage: {e}")))?;
            let format =
                pixel_format_of(&img.encoding).ok_or_else(|| err(format!("pixel encoding {:?}", img.encoding)))?;
            if stub.head.len() != HEADER_LEN {
                return Err(err(format!("{} stored bytes, expected {HEADER_LEN}", stub.head.len())));
            }
            if Some(img.data.len()) != (img.step as usize).checked_mul(img.height as usize) {
                return Err(err(format!(
                    "{} pixel bytes for {} rows of {} bytes",
                    img.data.len(),
                    img.height,
                    img.step
                )));
            }
            for v in [img.width, img.height, img.step, format as u32] {
                out.extend_from_slice(&v.to_le_bytes());
            }
            out.extend_from_slice(&img.data);
        }
        MsgType::RangeImage => {
            let img = RawImage::decode(data).map_err(|e| err(format!("not a foxglove.RawImage: {e}")))?;
            if img.encoding != "32FC1" {
                return Err(err(format!("range image encoding {:?}, expected 32FC1", img.encoding)));
            }
            if stub.head.len() != HEADER_LEN {
                return Err(err(format!("{} stored bytes, expected {HEADER_LEN}", stub.head.len())));
            }
            let cells = (img.width as usize).checked_mul(img.height as usize);
            if Some(img.data.len()) != cells.and_then(|c| c.checked_mul(4)) || img.step != img.width.wrapping_mul(4) {
                return Err(err(format!(
                    "{} distance bytes for {} x {} cells (step {})",
                    img.data.len(),
                    img.height,
                    img.width,
                    img.step
                )));
            }
            // nu = rows = height, nv = columns = width (see `convert`).
            for v in [img.height, img.width] {
                out.extend_from_slice(&v.to_le_bytes());
            }
            out.extend_from_slice(&img.data);
        }
        MsgType::MeshChunk => {
            let rest = &stub.head[HEADER_LEN..];
            if rest.len() < MESH_FIXED {
                return Err(err(format!(
                    "{} stored payload bytes, expected at least {MESH_FIXED}",
                    rest.len()
                )));
            }
            let u32_at = |o: usize| u32::from_le_bytes([rest[o], rest[o + 1], rest[o + 2], rest[o + 3]]) as usize;
            let (v, t) = (u32_at(16), u32_at(20));
            if Some(rest.len()) != v.checked_mul(8).and_then(|n| n.checked_add(MESH_FIXED)) {
                return Err(err(format!(
                    "{} stored payload bytes for {v} vertices, expected {MESH_FIXED} + 8 per vertex",
                    rest.len()
                )));
            }
            let update = SceneUpdate::decode(data).map_err(|e| err(format!("not a foxglove.SceneUpdate: {e}")))?;
            let tri = update
                .entities
                .first()
                .and_then(|e| e.triangles.first())
                .ok_or_else(|| err("the scene update has no triangle list".into()))?;
            if tri.points.len() != v || tri.colors.len() != v || Some(tri.indices.len()) != t.checked_mul(3) {
                return Err(err(format!(
                    "{} points, {} colours, {} indices for {v} vertices and {t} triangles",
                    tri.points.len(),
                    tri.colors.len(),
                    tri.indices.len()
                )));
            }
            out.extend_from_slice(rest);
            for p in &tri.points {
                for c in [p.x, p.y, p.z] {
                    out.extend_from_slice(&(c as f32).to_le_bytes());
                }
            }
            for i in &tri.indices {
                out.extend_from_slice(&i.to_le_bytes());
            }
            for c in &tri.colors {
                out.extend([c.r, c.g, c.b].map(|x| (x * 255.0).round().clamp(0.0, 255.0) as u8));
            }
        }
        other => return Err(err(format!("a {} entry is never stored once", other.name()))),
    }
    if out.len() != total {
        return Err(err(format!(
            "the Foxglove message gives {} payload bytes, the header declares {}",
            out.len() - HEADER_LEN,
            stub.payload_len
        )));
    }
    out.resize(total.div_ceil(8) * 8, 0);
    wire::decode_header(&out).map_err(|e| err(e.to_string()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Encode;
    use syncscan_core::wire::{Message, Meta};
    use syncscan_core::{ImageView, PixelFormat, Stamp, SyncKind};

    fn channel(id: u16, topic: &str, wire: bool) -> Arc<mcap::Channel<'static>> {
        let mut metadata = std::collections::BTreeMap::new();
        if wire {
            metadata.insert(PAYLOAD_KEY.to_owned(), PAYLOAD_FOXGLOVE.to_owned());
        }
        Arc::new(mcap::Channel {
            id,
            topic: topic.into(),
            schema: None,
            message_encoding: if wire { WIRE_ENCODING } else { "protobuf" }.into(),
            metadata,
        })
    }

    fn message(ch: &Arc<mcap::Channel<'static>>, data: Vec<u8>) -> mcap::Message<'static> {
        mcap::Message {
            channel: ch.clone(),
            sequence: 0,
            log_time: 5,
            publish_time: 5,
            data: Cow::Owned(data),
        }
    }

    fn image_entry() -> Vec<u8> {
        let px: Vec<u8> = (0..4 * 2 * 3).map(|i| i as u8).collect();
        let view = ImageView {
            width: 4,
            height: 2,
            stride: 12,
            format: PixelFormat::Rgb8,
            data: &px,
        };
        let meta = Meta {
            sensor_id: 3,
            sequence: 9,
            stamp: Stamp(1_000),
            sync: SyncKind::HSynced,
        };
        wire::encode_to_buf(&Message::Image(view), &meta)
            .unwrap()
            .as_slice()
            .to_vec()
    }

    fn raw_image(entry: &[u8]) -> RawImage {
        RawImage {
            timestamp: None,
            frame_id: "rgb".into(),
            width: 4,
            height: 2,
            encoding: "rgb8".into(),
            step: 12,
            data: foxglove::bytes::Bytes::copy_from_slice(&entry[64..64 + 24]),
        }
    }

    fn encoded(img: &RawImage) -> Vec<u8> {
        let mut b = Vec::new();
        img.encode(&mut b).unwrap();
        b
    }

    #[test]
    fn an_image_stored_once_is_rebuilt_byte_for_byte() {
        let (raw, fox) = (channel(1, "syncscan/t.rgb", true), channel(2, "/t.rgb", false));
        let entry = image_entry();
        let mut e = Entries::new();
        assert!(e.push(message(&raw, entry[..HEADER_LEN].to_vec())).unwrap().is_none());
        assert_eq!(e.pending(), 1);
        let got = e.push(message(&fox, encoded(&raw_image(&entry)))).unwrap().unwrap();
        assert_eq!((&*got.topic, got.data.as_ref()), ("t.rgb", entry.as_slice()));
        assert_eq!(e.pending(), 0);
        // A whole entry passes through; a Foxglove message with nothing pending is skipped.
        assert_eq!(
            e.push(message(&raw, entry.clone())).unwrap().unwrap().data.as_ref(),
            &entry[..]
        );
        assert!(e.push(message(&fox, encoded(&raw_image(&entry)))).unwrap().is_none());
    }

    #[test]
    fn a_foxglove_message_that_does_not_fit_the_header_is_a_clear_error() {
        let (raw, fox) = (channel(1, "syncscan/t.rgb", true), channel(2, "/t.rgb", false));
        let entry = image_entry();
        let cases: [(RawImage, &str); 3] = [
            (
                RawImage {
                    height: 3,
                    ..raw_image(&entry)
                },
                "pixel bytes for 3 rows",
            ),
            (
                RawImage {
                    encoding: "yuv422".into(),
                    ..raw_image(&entry)
                },
                "pixel encoding",
            ),
            (
                RawImage {
                    data: foxglove::bytes::Bytes::from_static(b"short"),
                    ..raw_image(&entry)
                },
                "5 pixel bytes",
            ),
        ];
        for (img, what) in cases {
            let mut e = Entries::new();
            e.push(message(&raw, entry[..HEADER_LEN].to_vec())).unwrap();
            let err = e.push(message(&fox, encoded(&img))).unwrap_err().to_string();
            assert!(err.contains(what) && err.contains("entry 9 of t.rgb"), "{err}");
        }
        // Not protobuf at all.
        let mut e = Entries::new();
        e.push(message(&raw, entry[..HEADER_LEN].to_vec())).unwrap();
        let err = e.push(message(&fox, vec![0xff; 7])).unwrap_err().to_string();
        assert!(err.contains("not a foxglove.RawImage"), "{err}");
        // A corrupted stored header fails its CRC once rebuilt.
        let mut bad = entry[..HEADER_LEN].to_vec();
        bad[8] ^= 1;
        let mut e = Entries::new();
        e.push(message(&raw, bad)).unwrap();
        let err = e
            .push(message(&fox, encoded(&raw_image(&entry))))
            .unwrap_err()
            .to_string();
        assert!(err.contains("CRC") || err.contains("checksum"), "{err}");
    }

    #[test]
    fn short_messages_of_a_channel_without_the_marker_are_passed_through() {
        let raw = channel(1, "syncscan/t.rgb", false);
        let raw = Arc::new(mcap::Channel {
            message_encoding: WIRE_ENCODING.into(),
            ..(*raw).clone()
        });
        let entry = image_entry();
        let mut e = Entries::new();
        let got = e.push(message(&raw, entry[..HEADER_LEN].to_vec())).unwrap().unwrap();
        assert_eq!(got.data.len(), HEADER_LEN);
        assert_eq!(e.pending(), 0);
    }
}
