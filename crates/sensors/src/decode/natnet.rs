//! OptiTrack NatNet: the messages of Motive's data and command streams.
//!
//! Every NatNet packet is `u16 message id, u16 payload size, payload`, little-endian, positions
//! in metres and quaternions as `(qx, qy, qz, qw)`. The layout of a frame of data depends on the
//! NatNet version the server speaks, which the client learns from the server-info reply:
//! [`NatNetDecoder`] remembers it (default 3.0) and applies it to the frames that follow.
//!
//! Supported: frames of data for NatNet 3.0 and later (4.1 and later add per-section byte counts,
//! asset data and a precision timestamp; sections this decoder does not model are skipped by
//! their byte count), server info, model definitions (marker sets and rigid bodies; other model
//! types end the list with a diagnostic), connect/discovery, echo request/response and the
//! request for model definitions. Any other id decodes to [`Message::Other`].
//!
//! Times are the server's: `timestamp_s` (software time since Motive started) and three
//! high-resolution clock tick counts (camera mid-exposure, data received, transmit), at the
//! frequency the server info reports. Mapping them to a global `Stamp` is the sync layer's job.

use std::net::Ipv4Addr;

use serde::Serialize;
use syncscan_core::{Pose, PoseSample, Stamp};
use thiserror::Error;

use super::bytes::{Reader, Truncated};

/// NatNet message ids.
pub mod id {
    /// Client connect request.
    pub const CONNECT: u16 = 0;
    /// Server info (reply to connect).
    pub const SERVER_INFO: u16 = 1;
    /// Request model definitions.
    pub const REQUEST_MODEL_DEF: u16 = 4;
    /// Model definitions.
    pub const MODEL_DEF: u16 = 5;
    /// Frame of mocap data.
    pub const FRAME_OF_DATA: u16 = 7;
    /// Echo (clock sync) request.
    pub const ECHO_REQUEST: u16 = 12;
    /// Echo (clock sync) response.
    pub const ECHO_RESPONSE: u16 = 13;
    /// Discovery broadcast.
    pub const DISCOVERY: u16 = 14;
}

/// A NatNet protocol version `major.minor.build.revision`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct Version(pub [u8; 4]);

impl Version {
    /// NatNet 3.0.0.0, the default until a server info says otherwise.
    pub const V3: Version = Version([3, 0, 0, 0]);

    fn at_least(self, major: u8, minor: u8) -> bool {
        (self.0[0], self.0[1]) >= (major, minor)
    }
}

impl Default for Version {
    fn default() -> Self {
        Version::V3
    }
}

/// A NatNet packet could not be decoded.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum NatNetError {
    /// The packet is shorter than the 4-byte message header.
    #[error("packet of {len} bytes is shorter than the 4-byte NatNet header")]
    NoHeader {
        /// Packet length.
        len: usize,
    },
    /// The header's payload size disagrees with the bytes that follow it.
    #[error("message {message_id}: header says {declared} payload bytes, packet has {actual}")]
    SizeMismatch {
        /// Message id from the header.
        message_id: u16,
        /// Payload size from the header.
        declared: usize,
        /// Bytes after the header.
        actual: usize,
    },
    /// A field ran past the end of the payload.
    #[error("message {message_id}: {source}")]
    Truncated {
        /// Message id from the header.
        message_id: u16,
        /// Which field did not fit.
        #[source]
        source: Truncated,
    },
    /// A count field is negative or larger than the payload could hold.
    #[error("message {message_id}: implausible {field} count {count}")]
    BadCount {
        /// Message id from the header.
        message_id: u16,
        /// The count field.
        field: &'static str,
        /// Its value.
        count: i64,
    },
    /// The server speaks a NatNet version older than 3.0, which this decoder does not support.
    #[error("NatNet version {0:?} is older than 3.0 and not supported")]
    UnsupportedVersion(Version),
}

/// One rigid body of a frame of data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigidBody {
    /// Streaming id.
    pub id: i32,
    /// Position, metres.
    pub position: [f32; 3],
    /// Orientation quaternion `(qx, qy, qz, qw)`.
    pub orientation: [f32; 4],
    /// Mean marker error, metres.
    pub mean_error: f32,
    /// Raw parameter bits (bit 0: tracking valid).
    pub params: i16,
    /// Whether Motive tracked the body in this frame.
    pub valid: bool,
}

impl RigidBody {
    /// The body's pose as a `PoseSample` stamped with `stamp` (which the sync layer derives from
    /// the frame's device times). Quality is 1 for a tracked body, 0 for an untracked one or
    /// one whose quaternion is not a rotation.
    pub fn to_pose_sample(&self, stamp: Stamp) -> PoseSample {
        let t = self.position.map(f64::from);
        let q = self.orientation.map(f64::from);
        let (pose, ok) = match Pose::from_translation_quaternion(t, q) {
            Ok(p) => (p, true),
            Err(_) => (Pose::identity(), false),
        };
        PoseSample {
            sensor_id: self.id as u32,
            stamp,
            quality: if self.valid && ok { 1.0 } else { 0.0 },
            world_t_local: pose,
        }
    }
}

/// A named marker set of a frame of data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerSet {
    /// Name of the set.
    pub name: String,
    /// Marker positions, metres.
    pub markers: Vec<[f32; 3]>,
}

/// A skeleton: a set of rigid bodies (bones).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skeleton {
    /// Skeleton id.
    pub id: i32,
    /// Its bones.
    pub bones: Vec<RigidBody>,
}

/// A labelled marker of a frame of data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelledMarker {
    /// Id of the model (rigid body) the marker belongs to, 0 for none.
    pub model_id: u16,
    /// Marker id within the model (or a large number for unlabelled markers).
    pub marker_id: u16,
    /// Position, metres.
    pub position: [f32; 3],
    /// Estimated marker size, metres.
    pub size: f32,
    /// Raw parameter bits: 0x01 occluded, 0x02 point-cloud solved, 0x04 model solved,
    /// 0x08 has model, 0x10 unlabelled, 0x20 active.
    pub params: i16,
    /// Residual, metres per ray.
    pub residual: f32,
}

impl LabelledMarker {
    /// Whether the marker is occluded.
    pub fn occluded(&self) -> bool {
        self.params & 0x01 != 0
    }
}

/// An analog device (force plate or peripheral): channels of samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnalogDevice {
    /// Device id.
    pub id: i32,
    /// Per channel, the samples of this frame.
    pub channels: Vec<Vec<f32>>,
}

/// The timing block of a frame of data (server times).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timing {
    /// SMPTE timecode.
    pub timecode: u32,
    /// SMPTE timecode subframe.
    pub timecode_subframe: u32,
    /// Software timestamp, seconds since Motive started.
    pub timestamp_s: f64,
    /// Camera mid-exposure, high-resolution clock ticks.
    pub camera_mid_exposure: u64,
    /// Camera data received by Motive, ticks.
    pub camera_data_received: u64,
    /// Frame transmitted, ticks.
    pub transmit: u64,
    /// NatNet 4.1+: precision (PTP) timestamp, seconds part.
    pub precision_timestamp_secs: Option<u32>,
    /// NatNet 4.1+: precision timestamp, fractional part.
    pub precision_timestamp_frac: Option<u32>,
}

/// A frame of mocap data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameOfData {
    /// Frame number.
    pub frame: u32,
    /// Marker sets (NatNet < 4.1; skipped by byte count in later versions).
    pub marker_sets: Vec<MarkerSet>,
    /// Unlabelled ("other") markers (deprecated, still sent by NatNet 3).
    pub other_markers: Vec<[f32; 3]>,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBody>,
    /// Skeletons.
    pub skeletons: Vec<Skeleton>,
    /// Labelled markers.
    pub labelled_markers: Vec<LabelledMarker>,
    /// Force plates.
    pub force_plates: Vec<AnalogDevice>,
    /// Other analog devices.
    pub devices: Vec<AnalogDevice>,
    /// Server times of the frame.
    pub timing: Timing,
    /// Raw frame parameter bits (0x01 recording, 0x02 tracked models changed).
    pub params: i16,
}

impl FrameOfData {
    /// Whether Motive is recording.
    pub fn is_recording(&self) -> bool {
        self.params & 0x01 != 0
    }

    /// Whether the tracked models changed (the client should request model definitions).
    pub fn tracked_models_changed(&self) -> bool {
        self.params & 0x02 != 0
    }

    /// Every rigid body as a `PoseSample` with the given stamp.
    pub fn pose_samples(&self, stamp: Stamp) -> Vec<PoseSample> {
        self.rigid_bodies.iter().map(|b| b.to_pose_sample(stamp)).collect()
    }
}

/// Server info: the reply to a connect request.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServerInfo {
    /// Application name ("Motive").
    pub app_name: String,
    /// Application version.
    pub app_version: Version,
    /// NatNet version the server speaks.
    pub natnet_version: Version,
    /// High-resolution clock frequency, ticks per second.
    pub clock_frequency_hz: u64,
    /// Data port.
    pub data_port: u16,
    /// Whether data is multicast.
    pub multicast: bool,
    /// Multicast group.
    pub multicast_address: Ipv4Addr,
}

/// One model definition.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
#[non_exhaustive]
pub enum ModelDef {
    /// A marker set: names of its markers.
    Markerset {
        /// Set name.
        name: String,
        /// Marker names.
        marker_names: Vec<String>,
    },
    /// A rigid body.
    RigidBody {
        /// Body name.
        name: String,
        /// Streaming id.
        id: i32,
        /// Parent body id, -1 for none.
        parent_id: i32,
        /// Offset from the parent, metres.
        offset_from_parent: [f32; 3],
        /// Marker positions in the body frame, metres.
        marker_positions: Vec<[f32; 3]>,
        /// Required active labels per marker.
        required_active_labels: Vec<u32>,
    },
}

/// A decoded NatNet message.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[non_exhaustive]
pub enum Message {
    /// `NAT_FRAMEOFDATA`.
    FrameOfData(FrameOfData),
    /// `NAT_SERVERINFO`.
    ServerInfo(ServerInfo),
    /// `NAT_MODELDEF`: the models decoded; `declared` is the count in the header, larger than
    /// `models.len()` when a model type this decoder does not model stopped the list.
    ModelDef {
        /// Declared number of models.
        declared: u32,
        /// Decoded models.
        models: Vec<ModelDef>,
    },
    /// `NAT_CONNECT` (id 0) or `NAT_DISCOVERY` (id 14): client name and versions.
    Connect {
        /// 0 for connect, 14 for discovery.
        message_id: u16,
        /// Client application name.
        app_name: String,
        /// First version field.
        version1: Version,
        /// Second version field.
        version2: Version,
    },
    /// `NAT_REQUEST_MODELDEF`.
    RequestModelDef,
    /// `NAT_ECHOREQUEST`: the client's timestamp.
    EchoRequest {
        /// Client timestamp.
        timestamp: u64,
    },
    /// `NAT_ECHORESPONSE`: the echoed client timestamp and the server's receive time (ticks).
    EchoResponse {
        /// Echoed request timestamp.
        request_timestamp: u64,
        /// Server high-resolution clock at reception.
        received_timestamp: u64,
    },
    /// Any other message, not decoded.
    Other {
        /// Message id.
        message_id: u16,
        /// Payload length.
        payload_len: usize,
    },
}

impl Message {
    /// A short name of the message type, as used in `syncscan decode natnet --json`.
    pub fn type_name(&self) -> &'static str {
        match self {
            Message::FrameOfData(_) => "frame_of_data",
            Message::ServerInfo(_) => "server_info",
            Message::ModelDef { .. } => "model_def",
            Message::Connect {
                message_id: id::DISCOVERY,
                ..
            } => "discovery",
            Message::Connect { .. } => "connect",
            Message::RequestModelDef => "request_model_def",
            Message::EchoRequest { .. } => "echo_request",
            Message::EchoResponse { .. } => "echo_response",
            Message::Other { .. } => "other",
        }
    }
}

/// A stateful NatNet decoder: remembers the protocol version announced by server info.
#[derive(Debug, Clone, Default)]
pub struct NatNetDecoder {
    version: Version,
}

impl NatNetDecoder {
    /// A decoder that assumes `version` until a server info says otherwise.
    pub fn new(version: Version) -> Self {
        NatNetDecoder { version }
    }

    /// The version frames are decoded with.
    pub fn version(&self) -> Version {
        self.version
    }

    /// Decodes one packet; a server info updates the version for later frames.
    pub fn decode(&mut self, packet: &[u8]) -> Result<Message, NatNetError> {
        let msg = decode_packet(packet, self.version)?;
        if let Message::ServerInfo(info) = &msg {
            if info.natnet_version.0[0] >= 3 {
                self.version = info.natnet_version;
            }
        }
        Ok(msg)
    }
}

/// Decodes one NatNet packet (header and payload) with the given protocol version.
pub fn decode_packet(packet: &[u8], version: Version) -> Result<Message, NatNetError> {
    if packet.len() < 4 {
        return Err(NatNetError::NoHeader { len: packet.len() });
    }
    let message_id = u16::from_le_bytes([packet[0], packet[1]]);
    let declared = usize::from(u16::from_le_bytes([packet[2], packet[3]]));
    let payload = &packet[4..];
    // Frames larger than 64 KiB do not fit the u16 size; Motive then sends a wrapped size, so
    // only a payload shorter than declared is an error.
    if payload.len() < declared || (payload.len() > declared && payload.len() < 0x1_0000) {
        return Err(NatNetError::SizeMismatch {
            message_id,
            declared,
            actual: payload.len(),
        });
    }
    let mut p = Parser {
        r: Reader::new(payload),
        message_id,
        version,
    };
    p.message()
}

struct Parser<'a> {
    r: Reader<'a>,
    message_id: u16,
    version: Version,
}

type Res<T> = Result<T, NatNetError>;

impl<'a> Parser<'a> {
    fn t<T>(&self, r: Result<T, Truncated>) -> Res<T> {
        r.map_err(|source| NatNetError::Truncated {
            message_id: self.message_id,
            source,
        })
    }

    fn count(&mut self, field: &'static str, min_item: usize) -> Res<usize> {
        let c = self.r.i32(field);
        let c = self.t(c)?;
        let n = usize::try_from(c).map_err(|_| NatNetError::BadCount {
            message_id: self.message_id,
            field,
            count: i64::from(c),
        })?;
        if n.saturating_mul(min_item) > self.r.remaining() {
            return Err(NatNetError::BadCount {
                message_id: self.message_id,
                field,
                count: i64::from(c),
            });
        }
        Ok(n)
    }

    fn message(&mut self) -> Res<Message> {
        match self.message_id {
            id::FRAME_OF_DATA => {
                if !self.version.at_least(3, 0) {
                    return Err(NatNetError::UnsupportedVersion(self.version));
                }
                Ok(Message::FrameOfData(self.frame()?))
            }
            id::SERVER_INFO => Ok(Message::ServerInfo(self.server_info()?)),
            id::MODEL_DEF => self.model_defs(),
            id::CONNECT | id::DISCOVERY => {
                let app_name = self.r.fixed_str(256, "app name");
                let app_name = self.t(app_name)?;
                let version1 = self.version_field("version1")?;
                let version2 = self.version_field("version2")?;
                Ok(Message::Connect {
                    message_id: self.message_id,
                    app_name,
                    version1,
                    version2,
                })
            }
            id::REQUEST_MODEL_DEF => Ok(Message::RequestModelDef),
            id::ECHO_REQUEST => {
                let timestamp = self.r.u64("echo timestamp");
                Ok(Message::EchoRequest {
                    timestamp: self.t(timestamp)?,
                })
            }
            id::ECHO_RESPONSE => {
                let a = self.r.u64("request timestamp");
                let a = self.t(a)?;
                let b = self.r.u64("received timestamp");
                Ok(Message::EchoResponse {
                    request_timestamp: a,
                    received_timestamp: self.t(b)?,
                })
            }
            message_id => Ok(Message::Other {
                message_id,
                payload_len: self.r.remaining(),
            }),
        }
    }

    fn version_field(&mut self, field: &'static str) -> Res<Version> {
        let b = self.r.take(4, field);
        let b = self.t(b)?;
        Ok(Version([b[0], b[1], b[2], b[3]]))
    }

    fn server_info(&mut self) -> Res<ServerInfo> {
        let app_name = self.r.fixed_str(256, "app name");
        let app_name = self.t(app_name)?;
        let app_version = self.version_field("app version")?;
        let natnet_version = self.version_field("natnet version")?;
        let f = self.r.u64("clock frequency");
        let clock_frequency_hz = self.t(f)?;
        let port = self.r.u16("data port");
        let data_port = self.t(port)?;
        let m = self.r.u8("multicast flag");
        let multicast = self.t(m)? != 0;
        let a = self.r.take(4, "multicast address");
        let a = self.t(a)?;
        Ok(ServerInfo {
            app_name,
            app_version,
            natnet_version,
            clock_frequency_hz,
            data_port,
            multicast,
            multicast_address: Ipv4Addr::new(a[0], a[1], a[2], a[3]),
        })
    }

    fn model_defs(&mut self) -> Res<Message> {
        let n = self.count("model", 4)?;
        let mut models = Vec::with_capacity(n);
        for _ in 0..n {
            let ty = self.r.i32("model type");
            match self.t(ty)? {
                0 => {
                    let name = self.r.cstr("markerset name");
                    let name = self.t(name)?;
                    let k = self.count("marker name", 1)?;
                    let mut marker_names = Vec::with_capacity(k);
                    for _ in 0..k {
                        let s = self.r.cstr("marker name");
                        marker_names.push(self.t(s)?);
                    }
                    models.push(ModelDef::Markerset { name, marker_names });
                }
                1 => {
                    let name = self.r.cstr("rigid body name");
                    let name = self.t(name)?;
                    let id = self.r.i32("rigid body id");
                    let id = self.t(id)?;
                    let parent = self.r.i32("parent id");
                    let parent_id = self.t(parent)?;
                    let off = self.r.vec3("offset from parent");
                    let offset_from_parent = self.t(off)?;
                    let k = self.count("rigid body marker", 16)?;
                    let mut marker_positions = Vec::with_capacity(k);
                    for _ in 0..k {
                        let v = self.r.vec3("marker position");
                        marker_positions.push(self.t(v)?);
                    }
                    let mut required_active_labels = Vec::with_capacity(k);
                    for _ in 0..k {
                        let v = self.r.u32("active label");
                        required_active_labels.push(self.t(v)?);
                    }
                    if self.version.at_least(4, 0) {
                        // NatNet 4 adds a NUL-terminated name per marker.
                        for _ in 0..k {
                            let s = self.r.cstr("marker name");
                            self.t(s)?;
                        }
                    }
                    models.push(ModelDef::RigidBody {
                        name,
                        id,
                        parent_id,
                        offset_from_parent,
                        marker_positions,
                        required_active_labels,
                    });
                }
                // Skeletons, force plates, devices and cameras are not modelled: their layout
                // varies by version and nothing downstream needs them. Stop the list here.
                _ => break,
            }
        }
        Ok(Message::ModelDef {
            declared: n as u32,
            models,
        })
    }

    fn rigid_body(&mut self) -> Res<RigidBody> {
        let id = self.r.i32("rigid body id");
        let id = self.t(id)?;
        let p = self.r.vec3("rigid body position");
        let position = self.t(p)?;
        let q = self.r.take(16, "rigid body orientation");
        let q = self.t(q)?;
        let f = |i: usize| f32::from_le_bytes([q[i], q[i + 1], q[i + 2], q[i + 3]]);
        let orientation = [f(0), f(4), f(8), f(12)];
        let e = self.r.f32("rigid body mean error");
        let mean_error = self.t(e)?;
        let pr = self.r.i16("rigid body params");
        let params = self.t(pr)?;
        Ok(RigidBody {
            id,
            position,
            orientation,
            mean_error,
            params,
            valid: params & 1 != 0,
        })
    }

    fn labelled_marker(&mut self) -> Res<LabelledMarker> {
        let m = self.r.u16("marker id");
        let marker_id = self.t(m)?;
        let m = self.r.u16("model id");
        let model_id = self.t(m)?;
        let p = self.r.vec3("marker position");
        let position = self.t(p)?;
        let s = self.r.f32("marker size");
        let size = self.t(s)?;
        let pr = self.r.i16("marker params");
        let params = self.t(pr)?;
        let res = self.r.f32("marker residual");
        let residual = self.t(res)?;
        Ok(LabelledMarker {
            model_id,
            marker_id,
            position,
            size,
            params,
            residual,
        })
    }

    fn analog_devices(&mut self, what: &'static str) -> Res<Vec<AnalogDevice>> {
        let n = self.count(what, 8)?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let i = self.r.i32("device id");
            let id = self.t(i)?;
            let nch = self.count("analog channel", 4)?;
            let mut channels = Vec::with_capacity(nch);
            for _ in 0..nch {
                let nf = self.count("analog frame", 4)?;
                let mut v = Vec::with_capacity(nf);
                for _ in 0..nf {
                    let x = self.r.f32("analog value");
                    v.push(self.t(x)?);
                }
                channels.push(v);
            }
            out.push(AnalogDevice { id, channels });
        }
        Ok(out)
    }

    /// NatNet 4.1+: each section's count is followed by its byte size.
    fn section_bytes(&mut self, field: &'static str) -> Res<Option<usize>> {
        if !self.version.at_least(4, 1) {
            return Ok(None);
        }
        let n = self.count(field, 1)?;
        Ok(Some(n))
    }

    fn skip(&mut self, n: usize, field: &'static str) -> Res<()> {
        let s = self.r.take(n, field);
        self.t(s).map(|_| ())
    }

    fn frame(&mut self) -> Res<FrameOfData> {
        let f = self.r.u32("frame number");
        let frame = self.t(f)?;

        let n = self.count("marker set", 5)?;
        let mut marker_sets = Vec::new();
        if let Some(bytes) = self.section_bytes("marker set bytes")? {
            self.skip(bytes, "marker set section")?;
        } else {
            marker_sets.reserve(n);
            for _ in 0..n {
                let name = self.r.cstr("marker set name");
                let name = self.t(name)?;
                let k = self.count("marker set marker", 12)?;
                let mut markers = Vec::with_capacity(k);
                for _ in 0..k {
                    let v = self.r.vec3("marker set marker");
                    markers.push(self.t(v)?);
                }
                marker_sets.push(MarkerSet { name, markers });
            }
        }

        let n = self.count("other marker", 12)?;
        let mut other_markers = Vec::with_capacity(n);
        let bytes = self.section_bytes("other marker bytes")?;
        for _ in 0..n {
            let v = self.r.vec3("other marker");
            other_markers.push(self.t(v)?);
        }
        let _ = bytes;

        let n = self.count("rigid body", 38)?;
        let _ = self.section_bytes("rigid body bytes")?;
        let mut rigid_bodies = Vec::with_capacity(n);
        for _ in 0..n {
            rigid_bodies.push(self.rigid_body()?);
        }

        let n = self.count("skeleton", 8)?;
        let mut skeletons = Vec::new();
        if let Some(bytes) = self.section_bytes("skeleton bytes")? {
            self.skip(bytes, "skeleton section")?;
        } else {
            for _ in 0..n {
                let i = self.r.i32("skeleton id");
                let id = self.t(i)?;
                let k = self.count("skeleton bone", 38)?;
                let mut bones = Vec::with_capacity(k);
                for _ in 0..k {
                    bones.push(self.rigid_body()?);
                }
                skeletons.push(Skeleton { id, bones });
            }
        }

        if self.version.at_least(4, 1) {
            let _assets = self.count("asset", 0)?;
            if let Some(bytes) = self.section_bytes("asset bytes")? {
                self.skip(bytes, "asset section")?;
            }
        }

        let n = self.count("labelled marker", 26)?;
        let _ = self.section_bytes("labelled marker bytes")?;
        let mut labelled_markers = Vec::with_capacity(n);
        for _ in 0..n {
            labelled_markers.push(self.labelled_marker()?);
        }

        let mut force_plates = Vec::new();
        let mut devices = Vec::new();
        if self.version.at_least(4, 1) {
            let _ = self.count("force plate", 0)?;
            if let Some(bytes) = self.section_bytes("force plate bytes")? {
                self.skip(bytes, "force plate section")?;
            }
            let _ = self.count("device", 0)?;
            if let Some(bytes) = self.section_bytes("device bytes")? {
                self.skip(bytes, "device section")?;
            }
        } else {
            force_plates = self.analog_devices("force plate")?;
            devices = self.analog_devices("device")?;
        }

        let tc = self.r.u32("timecode");
        let timecode = self.t(tc)?;
        let tcs = self.r.u32("timecode subframe");
        let timecode_subframe = self.t(tcs)?;
        let ts = self.r.f64("timestamp");
        let timestamp_s = self.t(ts)?;
        let a = self.r.u64("camera mid-exposure timestamp");
        let camera_mid_exposure = self.t(a)?;
        let b = self.r.u64("camera data received timestamp");
        let camera_data_received = self.t(b)?;
        let c = self.r.u64("transmit timestamp");
        let transmit = self.t(c)?;
        let (mut precision_timestamp_secs, mut precision_timestamp_frac) = (None, None);
        if self.version.at_least(4, 1) {
            let s = self.r.u32("precision timestamp seconds");
            precision_timestamp_secs = Some(self.t(s)?);
            let f = self.r.u32("precision timestamp fraction");
            precision_timestamp_frac = Some(self.t(f)?);
        }
        let pr = self.r.i16("frame params");
        let params = self.t(pr)?;
        Ok(FrameOfData {
            frame,
            marker_sets,
            other_markers,
            rigid_bodies,
            skeletons,
            labelled_markers,
            force_plates,
            devices,
            timing: Timing {
                timecode,
                timecode_subframe,
                timestamp_s,
                camera_mid_exposure,
                camera_data_received,
                transmit,
                precision_timestamp_secs,
                precision_timestamp_frac,
            },
            params,
        })
    }
}
