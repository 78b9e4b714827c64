//! `bridge ros in`: ROS 2 topics as Multi-Buffer streams, with the mapping of `rosbag play`
//! (`syncscan_sensors::ros::map`).
//!
//! Each topic's type is discovered from the publishers' liveliness tokens (the node's
//! [`Graph`]); then a subscription is declared (with its `MS` token) on the exact data key (the
//! definition's type hash, as rmw_zenoh subscribes), and a second subscriber without a token on
//! the key with a wildcard type hash, so samples of a publisher whose hash differs from the
//! definition's are seen and rejected (counted as `type_hash_mismatch`) instead of silently
//! missed (it ignores the exact key's samples, which the first one takes). Mapped
//! types: `geometry_msgs/PoseStamped` (pose stream), `sensor_msgs/PointCloud2` (point batches
//! in the cloud's frame), `sensor_msgs/LaserScan` (a `1 x N` polar range image), colour and grey
//! `sensor_msgs/Image` (images), `sensor_msgs/Imu` and `sensor_msgs/NavSatFix` (IMU and GNSS
//! entries, every field kept). The stream's `SensorInfo` goes to `<topic>.info` before the
//! first entry (built from the first message).
//!
//! A Multi-Buffer's slots have a fixed size, made when the stream opens: a point cloud stream's
//! slots hold the larger of [`RosInOptions::max_points`] and twice the first cloud's points
//! (with intensities). A later cloud that does not fit is rejected whole and counted as
//! `too_large`, its warning naming the points it had, the points the slots hold and the option
//! that raises it: a cloud is never truncated. Stamps are `header.stamp` through a
//! [`ClockStamper`] against the arrival on the global clock (the Unix clock less
//! [`RosInOptions::epoch_ns`]; a standalone bridge's global clock is the Unix clock), so a
//! publisher with a skewed clock is corrected.
//!
//! `/tf_static` is subscribed transient local (zenoh-ext's advanced subscriber, as rmw_zenoh's
//! transient-local subscriptions: it queries the caches of the static broadcasters, also of
//! those that appear later, so a bridge started after them still gets their transforms). A
//! stream's `SensorInfo.local_t_sensor` is its frame (the messages' `frame_id`) relative to the
//! top of that frame's static chain (`base_link` for `base_link -> lidar_link`), reported as
//! `mount_parent`; a mounting that arrives or changes after the stream opened is written to
//! `<topic>.info` and into the stream before its next entry. A topic whose publisher is
//! transient local is subscribed the same way, so its cached messages reach a late joiner.
//!
//! Rejected, counted per reason and warned about at a rate-limited pace (the 1st, 2nd, 4th,
//! 8th, ... of each reason): a sample whose key's type hash is not the definition's, a CDR
//! payload that does not decode (truncated, wrong encapsulation), a missing or malformed
//! attachment, a message that does not fit the stream (image size changed: `unmappable`; a cloud
//! larger than the slots: `too_large`). Gaps in the
//! publishers' sequence numbers are counted (`gaps`), e.g. across a router restart.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use syncscan_core::wire::{encode, encode_image_with, encode_range_image_with, Message, Meta, PoseMsg, HEADER_LEN};
use syncscan_core::{CameraModel, PixelFormat, PointBatchView, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_rosmsg::{normalize_type, AnyMessage, Encoding};
use syncscan_sensors::ros::map::{self as rmap, TfTree};
use syncscan_shm::{Writer, WriterOptions};
use syncscan_sync::{ClockStamper, HullEstimator};
use zenoh::{Session, Wait};

use crate::attachment::Attachment;
use crate::map::TF_STATIC;
use crate::names::{self, Durability, QosProfile};
use crate::node::{type_hash, unix_now_ns, Graph, NodeOptions, RosError, RosNode, RosSubscription};
use crate::workers::{lock, Workers};

/// One ROS topic to read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InTopic {
    /// The ROS topic (fully qualified, or relative to the node's namespace).
    pub ros_topic: String,
    /// The Multi-Buffer topic to write.
    pub stream: String,
}

impl InTopic {
    /// Parses `ROS_TOPIC=STREAM`.
    pub fn parse(spec: &str) -> Result<InTopic, String> {
        match spec.split_once('=') {
            Some((r, s)) if !r.is_empty() && !s.is_empty() => Ok(InTopic {
                ros_topic: r.into(),
                stream: s.into(),
            }),
            _ => Err(format!("{spec:?}: ROS_TOPIC=STREAM expected")),
        }
    }
}

/// Configuration of a [`RosBridgeIn`].
#[derive(Debug, Clone)]
pub struct RosInOptions {
    /// The node.
    pub node: NodeOptions,
    /// The topics.
    pub topics: Vec<InTopic>,
    /// Slots of each stream's buffer.
    pub slots: u32,
    /// First sensor id; streams are numbered from it.
    pub first_id: u32,
    /// Unix ns of global time 0 (0: the global clock is the Unix clock).
    pub epoch_ns: i64,
    /// Points a cloud stream's slots hold at least (they hold twice the first cloud's points
    /// when that is more); a larger cloud is rejected as `too_large`. 0: from the first cloud.
    pub max_points: u32,
}

impl Default for RosInOptions {
    fn default() -> RosInOptions {
        RosInOptions {
            node: NodeOptions::default(),
            topics: Vec::new(),
            slots: 16,
            first_id: 1,
            epoch_ns: 0,
            max_points: 0,
        }
    }
}

/// One topic's counters (`bridge ros in --json`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct InReport {
    /// The fully qualified ROS topic.
    pub ros_topic: String,
    /// The Multi-Buffer topic.
    pub stream: String,
    /// The discovered ROS 2 type (empty until a publisher is seen).
    #[serde(rename = "type")]
    pub msg_type: String,
    /// The key expression watched, with a wildcard type hash (empty until subscribed); the
    /// data arrive on its exact key.
    pub key: String,
    /// Samples received.
    pub received: u64,
    /// Entries written.
    pub published: u64,
    /// Samples rejected, per reason.
    pub rejected: BTreeMap<String, u64>,
    /// Messages missing from the publishers' sequence numbers.
    pub gaps: u64,
    /// The last rejection's message.
    pub last_error: Option<String>,
    /// The frame the stream's `SensorInfo` mounting (`local_t_sensor`) is relative to, when
    /// `/tf_static` gave one for the messages' frame: the top of its static chain.
    pub mount_parent: Option<String>,
}

#[derive(Default)]
struct TopicLive {
    mount_parent: Mutex<Option<String>>,
    msg_type: Mutex<String>,
    key: Mutex<String>,
    received: AtomicU64,
    published: AtomicU64,
    gaps: AtomicU64,
    rejected: Mutex<BTreeMap<String, u64>>,
    last_error: Mutex<Option<String>>,
}

impl TopicLive {
    fn reject(&self, topic: &str, reason: &'static str, detail: String) {
        let n = {
            let mut r = lock(&self.rejected);
            let n = r.entry(reason.to_string()).or_insert(0);
            *n += 1;
            *n
        };
        if n.is_power_of_two() {
            tracing::warn!(topic, reason, count = n, "bridge ros in rejected a sample: {detail}");
        }
        *lock(&self.last_error) = Some(format!("{reason}: {detail}"));
    }
}

/// How a type becomes entries.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Conv {
    Pose,
    /// Point clouds; the slots hold `max_points` points with intensities.
    Cloud {
        max_points: usize,
    },
    Imu,
    Gnss,
    Scan {
        n: u32,
    },
    Color {
        format: PixelFormat,
        w: u32,
        h: u32,
    },
}

/// The stream of one topic, made from its first message.
struct Stream {
    conv: Conv,
    info: SensorInfo,
    writer: Writer,
    info_writer: Writer,
    seq: u64,
    stamper: ClockStamper<HullEstimator>,
    /// The `/tf_static` generation the mounting was last looked up at.
    tf_gen: u64,
    /// The frame `info.local_t_sensor` is relative to (the top of the frame's `/tf_static`
    /// chain), once `/tf_static` has one.
    mount_parent: Option<String>,
}

struct Sub {
    expected_hash: String,
    admission: Admission,
    stream: Option<Stream>,
    scratch_f: Vec<f32>,
    scratch_b: Vec<u8>,
    scratch_p: Vec<[f32; 3]>,
    scratch_i: Vec<f32>,
}

struct Shared {
    node: RosNode,
    graph: Graph,
    epoch_ns: i64,
    max_points: u32,
    tf: Arc<TfStatic>,
    stop: AtomicBool,
}

/// What `/tf_static` gave: the static transforms known so far.
#[derive(Default)]
struct TfStatic {
    tree: Mutex<TfTree>,
    /// Bumped at every message: a topic sees cheaply that its mounting may have changed.
    generation: AtomicU64,
    live: TopicLive,
}

/// What a subscription checks on every sample before it decodes the payload.
#[derive(Default)]
struct Admission {
    /// The last data key that passed the type hash check (empty: none yet).
    key_ok: String,
    /// Each publisher's last sequence number (by GID).
    last_seq: HashMap<[u8; 16], i64>,
}

impl Admission {
    /// Whether a sample on `key` with attachment `att` is of the expected type hash and
    /// carries rmw_zenoh's attachment (else it is rejected and counted); counts the gaps in
    /// its publisher's sequence numbers.
    fn admit(
        &mut self,
        live: &TopicLive,
        topic: &str,
        ros_type: &str,
        hash: &str,
        key: &str,
        att: Option<&[u8]>,
    ) -> bool {
        // A publisher's samples all carry the same key: parsed once, then compared.
        if key != self.key_ok {
            match names::parse_data_key(key) {
                Ok(k) if k.type_hash == hash => key.clone_into(&mut self.key_ok),
                Ok(k) => {
                    live.reject(
                        topic,
                        "type_hash_mismatch",
                        format!("key {key}: hash {} is not {ros_type}'s {hash}", k.type_hash),
                    );
                    return false;
                }
                Err(e) => {
                    live.reject(topic, "bad_key", e.to_string());
                    return false;
                }
            }
        }
        match att.map(Attachment::decode) {
            Some(Ok(a)) => {
                if let Some(last) = self.last_seq.insert(a.source_gid, a.sequence_number) {
                    // Foreign numbers: any i64, so the difference is taken in i128.
                    let missing = i128::from(a.sequence_number) - i128::from(last) - 1;
                    if missing > 0 {
                        live.gaps.fetch_add(u64::try_from(missing).unwrap_or(u64::MAX), Relaxed);
                    }
                }
                true
            }
            Some(Err(e)) => {
                live.reject(topic, "bad_attachment", e.to_string());
                false
            }
            None => {
                live.reject(topic, "no_attachment", "a sample without rmw_zenoh's attachment".into());
                false
            }
        }
    }
}

/// A running `bridge ros in`.
pub struct RosBridgeIn {
    shared: Arc<Shared>,
    topics: Vec<(InTopic, String, Arc<TopicLive>)>,
    workers: Workers,
    _tf_sub: RosSubscription,
}

impl std::fmt::Debug for RosBridgeIn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosBridgeIn").field("node", &self.shared.node).finish()
    }
}

impl RosBridgeIn {
    /// Declares the node on `session`, follows the graph and starts one thread per topic that
    /// waits for the topic's publishers, then subscribes.
    pub fn start(session: Session, opts: RosInOptions) -> Result<RosBridgeIn, RosError> {
        let node = RosNode::new(session, &opts.node)?;
        let graph = node.graph()?;
        let tf = Arc::new(TfStatic::default());
        let tf_sub = subscribe_tf_static(&node, &tf)?;
        let shared = Arc::new(Shared {
            node,
            graph,
            epoch_ns: opts.epoch_ns,
            max_points: opts.max_points,
            tf,
            stop: AtomicBool::new(false),
        });
        let mut topics = Vec::new();
        let mut workers = Workers::default();
        for (i, t) in opts.topics.into_iter().enumerate() {
            let fq = shared.node.qualify(&t.ros_topic);
            names::check_ros_name(&fq)?;
            let live = Arc::new(TopicLive::default());
            let (sh, lv, fq2, stream) = (Arc::clone(&shared), Arc::clone(&live), fq.clone(), t.stream.clone());
            let (slots, id) = (opts.slots, opts.first_id + i as u32);
            workers.spawn(format!("ros-in-{}", t.stream), &fq, move || {
                run_topic(&sh, &lv, &fq2, &stream, slots, id)
            })?;
            topics.push((t, fq, live));
        }
        Ok(RosBridgeIn {
            shared,
            topics,
            workers,
            _tf_sub: tf_sub,
        })
    }

    /// The node.
    pub fn node(&self) -> &RosNode {
        &self.shared.node
    }

    /// Liveliness tokens of the domain that did not parse.
    pub fn malformed_tokens(&self) -> u64 {
        self.shared.graph.malformed()
    }

    /// Per-topic counters.
    pub fn topics(&self) -> Vec<InReport> {
        self.topics
            .iter()
            .map(|(t, fq, l)| InReport {
                ros_topic: fq.clone(),
                stream: t.stream.clone(),
                msg_type: lock(&l.msg_type).clone(),
                key: lock(&l.key).clone(),
                received: l.received.load(Relaxed),
                published: l.published.load(Relaxed),
                rejected: lock(&l.rejected).clone(),
                gaps: l.gaps.load(Relaxed),
                last_error: lock(&l.last_error).clone(),
                mount_parent: lock(&l.mount_parent).clone(),
            })
            .collect()
    }

    /// The `/tf_static` subscription's counters (`published`: the messages taken into the tree
    /// of static transforms).
    pub fn tf_static(&self) -> InReport {
        let l = &self.shared.tf.live;
        InReport {
            ros_topic: TF_STATIC.into(),
            stream: String::new(),
            msg_type: lock(&l.msg_type).clone(),
            key: lock(&l.key).clone(),
            received: l.received.load(Relaxed),
            published: l.published.load(Relaxed),
            rejected: lock(&l.rejected).clone(),
            gaps: l.gaps.load(Relaxed),
            last_error: lock(&l.last_error).clone(),
            mount_parent: None,
        }
    }

    /// Stops and undeclares everything (the streams' writers close their buffers).
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.workers.stop(&self.shared.stop);
    }
}

impl Drop for RosBridgeIn {
    fn drop(&mut self) {
        self.stop();
    }
}

const MAPPED: &[&str] = &[
    "geometry_msgs/msg/PoseStamped",
    "sensor_msgs/msg/PointCloud2",
    "sensor_msgs/msg/LaserScan",
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/Imu",
    "sensor_msgs/msg/NavSatFix",
];

/// The depth of the `/tf_static` subscription (tf2's static listener QoS: reliable,
/// transient local, keep last 100).
const TF_STATIC_DEPTH: u32 = 100;

/// Subscribes to `/tf_static` as a transient-local subscription (an advanced subscriber that
/// queries the publishers' caches, so a bridge started after the static broadcasters still
/// gets their transforms), feeding `tf`'s tree. Samples of another type hash, without the
/// attachment or that do not decode are rejected and counted like a topic's.
fn subscribe_tf_static(node: &RosNode, tf: &Arc<TfStatic>) -> Result<RosSubscription, RosError> {
    let ros_type = <syncscan_rosmsg::TfMessage<'_> as syncscan_rosmsg::RosMessage<'_>>::TYPE;
    let hash = type_hash(ros_type)?;
    *lock(&tf.live.msg_type) = ros_type.to_string();
    let t = Arc::clone(tf);
    let admission = Mutex::new(Admission::default());
    let domain = node.name().domain;
    let sub = node.subscribe_key(
        TF_STATIC,
        ros_type,
        QosProfile::transient_local(TF_STATIC_DEPTH),
        |tn| names::topic_key(domain, &tn.name, &tn.dds_type, "*"),
        move |key, payload, att| {
            let live = &t.live;
            live.received.fetch_add(1, Relaxed);
            if !lock(&admission).admit(live, TF_STATIC, ros_type, &hash, key, att) {
                return;
            }
            match AnyMessage::decode(ros_type, payload, Encoding::Cdr) {
                Ok(Some(AnyMessage::TfMessage(m))) => {
                    lock(&t.tree).update(&m);
                    t.generation.fetch_add(1, Relaxed);
                    live.published.fetch_add(1, Relaxed);
                }
                Ok(_) => live.reject(TF_STATIC, "undecodable", format!("{ros_type}: not decoded as one")),
                Err(e) => live.reject(TF_STATIC, "undecodable", format!("{ros_type}: {e}")),
            }
        },
    )?;
    *lock(&tf.live.key) = sub.key().to_string();
    Ok(sub)
}

fn run_topic(sh: &Shared, live: &Arc<TopicLive>, fq: &str, stream: &str, slots: u32, id: u32) {
    // Discover the type.
    let mut noted: Option<Instant> = None;
    let (ros_type, pub_qos) = loop {
        if sh.stop.load(Relaxed) {
            return;
        }
        let pubs = sh.graph.publishers_of(fq);
        let found = pubs.iter().find_map(|e| {
            let t = e.topic.as_ref()?;
            let ty = names::ros_type_name(&t.dds_type).ok()?;
            MAPPED.contains(&ty.as_str()).then_some((ty, t.qos))
        });
        if let Some(t) = found {
            break t;
        }
        if !pubs.is_empty() && noted.is_none_or(|t| t.elapsed() > Duration::from_secs(10)) {
            noted = Some(Instant::now());
            let types: Vec<String> = pubs
                .iter()
                .filter_map(|e| e.topic.as_ref().map(|t| t.dds_type.clone()))
                .collect();
            *lock(&live.last_error) = Some(format!("publishers of {fq} have no mapped type: {types:?}"));
            tracing::warn!(topic = fq, ?types, "bridge ros in: no mapped type among the publishers");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let hash = match type_hash(&ros_type) {
        Ok(h) => h,
        Err(e) => {
            *lock(&live.last_error) = Some(e.to_string());
            return;
        }
    };
    *lock(&live.msg_type) = ros_type.clone();
    let state = Arc::new(Mutex::new(Sub {
        expected_hash: hash,
        admission: Admission::default(),
        stream: None,
        scratch_f: Vec::new(),
        scratch_b: Vec::new(),
        scratch_p: Vec::new(),
        scratch_i: Vec::new(),
    }));
    let epoch = sh.epoch_ns;
    let max_points = sh.max_points;
    let tf = Arc::clone(&sh.tf);
    let (st, lv, topic, stream_name, ty) = (
        Arc::clone(&state),
        Arc::clone(live),
        fq.to_string(),
        stream.to_string(),
        ros_type.clone(),
    );
    // A transient-local publisher (a latched topic) is subscribed transient local, so that its
    // cached messages reach this late joiner; else reliable, keep last 10.
    let qos = if pub_qos.durability == Durability::TransientLocal {
        QosProfile::transient_local(pub_qos.depth().max(1))
    } else {
        QosProfile::reliable(10)
    };
    let handler = Arc::new(move |key: &str, payload: &[u8], att: Option<&[u8]>| {
        let mut s = lock(&st);
        let arrival = Stamp(unix_now_ns().saturating_sub(epoch));
        on_sample(
            &mut s,
            &lv,
            &topic,
            &stream_name,
            &ty,
            (slots, id, max_points),
            &tf,
            arrival,
            key,
            payload,
            att,
        );
    });
    // The data arrive on the exact key (the definition's type hash), as rmw_zenoh subscribes:
    // Zenoh then routes each sample through the key's resource and its cached subscriber list.
    // A second subscriber, with a wildcard hash and without a token, sees the samples of
    // publishers whose hash differs (they are rejected and counted, not silently missed) and
    // ignores those of the exact key. (The wildcard alone made Zenoh match every sample's key
    // string against every subscription: ~40% of the receive thread at 16 B.)
    let domain = sh.node.name().domain;
    let mut exact_key = String::new();
    let h = Arc::clone(&handler);
    let sub = sh.node.subscribe_key(
        fq,
        &ros_type,
        qos,
        |t| {
            exact_key = names::topic_key(domain, &t.name, &t.dds_type, &t.type_hash);
            exact_key.clone()
        },
        move |key, payload, att| h(key, payload, att),
    );
    let wild_key = names::dds_type_name(&ros_type)
        .map(|dds| names::topic_key(domain, fq, &dds, "*"))
        .map_err(RosError::from);
    let detector = wild_key.and_then(|wild| {
        let exact = exact_key.clone();
        sh.node
            .session()
            .declare_subscriber(wild.clone())
            .callback(move |s| {
                if s.key_expr().as_str() == exact {
                    return;
                }
                let payload = s.payload().to_bytes();
                let att = s.attachment().map(|a| a.to_bytes());
                handler(s.key_expr().as_str(), &payload, att.as_deref());
            })
            .wait()
            .map(|d| (wild, d))
            .map_err(|e| RosError::Zenoh {
                what: format!("declare subscriber on {fq}"),
                detail: e.to_string(),
            })
    });
    match (sub, detector) {
        (Ok(sub), Ok((wild, detector))) => {
            *lock(&live.key) = wild;
            while !sh.stop.load(Relaxed) {
                std::thread::sleep(Duration::from_millis(50));
            }
            drop(detector);
            drop(sub);
        }
        (Err(e), _) | (_, Err(e)) => *lock(&live.last_error) = Some(e.to_string()),
    }
}

#[allow(clippy::too_many_arguments)]
fn on_sample(
    s: &mut Sub,
    live: &TopicLive,
    topic: &str,
    stream_name: &str,
    ros_type: &str,
    (slots, id, max_points): (u32, u32, u32),
    tf: &TfStatic,
    arrival: Stamp,
    key: &str,
    payload: &[u8],
    att: Option<&[u8]>,
) {
    live.received.fetch_add(1, Relaxed);
    if !s.admission.admit(live, topic, ros_type, &s.expected_hash, key, att) {
        return;
    }
    let msg = match AnyMessage::decode(ros_type, payload, Encoding::Cdr) {
        Ok(Some(m)) => m,
        Ok(None) => return live.reject(topic, "unmapped_type", format!("{ros_type} is not decoded")),
        Err(e) => return live.reject(topic, "undecodable", format!("{ros_type}: {e}")),
    };
    if let Err(e) = check_sizes(&msg) {
        return live.reject(topic, "unmappable", e);
    }
    if s.stream.is_none() {
        match open_stream(&msg, stream_name, slots, id, max_points) {
            Ok(st) => s.stream = Some(st),
            Err(e) => return live.reject(topic, "unmappable", e),
        }
    }
    if let Some(st) = s.stream.as_mut() {
        if let Err(e) = refresh_mount(st, tf) {
            *lock(&live.last_error) = Some(format!("sensor info with the /tf_static mounting: {e}"));
        }
        if let Some(p) = &st.mount_parent {
            if lock(&live.mount_parent).as_deref() != Some(p.as_str()) {
                *lock(&live.mount_parent) = Some(p.clone());
            }
        }
    }
    match write_entry(s, &msg, arrival) {
        Ok(()) => {
            live.published.fetch_add(1, Relaxed);
        }
        Err(WriteError::TooLarge(e)) => live.reject(topic, "too_large", e),
        Err(WriteError::Unmappable(e)) => live.reject(topic, "unmappable", e),
    }
}

/// Why an entry was not written.
enum WriteError {
    /// A cloud with more points than the stream's slots hold.
    TooLarge(String),
    /// Anything else that does not fit the stream.
    Unmappable(String),
}

impl From<String> for WriteError {
    fn from(e: String) -> WriteError {
        WriteError::Unmappable(e)
    }
}

/// The bytes a message's sizes claim are there, before anything is allocated or opened for it
/// (a small foreign message must not make a large buffer).
fn check_sizes(msg: &AnyMessage<'_>) -> Result<(), String> {
    match msg {
        AnyMessage::PointCloud2(c) => {
            let need = u64::from(c.row_step) * u64::from(c.height);
            let row = u64::from(c.width) * u64::from(c.point_step);
            if c.point_step == 0 || row > u64::from(c.row_step) || (c.data.len() as u64) < need {
                return Err(format!(
                    "cloud {} x {} (point_step {}, row_step {}) claims more than its {} data bytes",
                    c.width,
                    c.height,
                    c.point_step,
                    c.row_step,
                    c.data.len()
                ));
            }
        }
        AnyMessage::Image(img) => {
            let need = u64::from(img.step) * u64::from(img.height);
            let row =
                rmap::pixel_format(&img.encoding).map_or(0, |f| u64::from(img.width) * f.bytes_per_pixel() as u64);
            if (img.data.len() as u64) < need || u64::from(img.step) < row {
                return Err(format!(
                    "image {} x {} (step {}) claims more than its {} data bytes",
                    img.width,
                    img.height,
                    img.step,
                    img.data.len()
                ));
            }
        }
        _ => {}
    }
    Ok(())
}

/// The slot size of a cloud stream holding `points` points with intensities.
fn cloud_capacity(points: usize) -> usize {
    points.saturating_mul(16).saturating_add(HEADER_LEN + 32 + 8)
}

fn open_stream(msg: &AnyMessage<'_>, topic: &str, slots: u32, id: u32, max_points: u32) -> Result<Stream, String> {
    let frame = msg.header().map(|h| h.frame_id.to_string()).unwrap_or_default();
    let name = if frame.is_empty() { topic.to_string() } else { frame };
    let (conv, kind, model, capacity) = match msg {
        AnyMessage::PoseStamped(_) => (Conv::Pose, SensorKind::Pose, SensorModel::None, 256),
        AnyMessage::PointCloud2(c) => {
            // check_sizes bounded width x height by the data bytes.
            let n = (c.width as usize * c.height as usize)
                .saturating_mul(2)
                .max(max_points as usize)
                .max(1);
            (
                Conv::Cloud { max_points: n },
                SensorKind::Range,
                SensorModel::None,
                cloud_capacity(n),
            )
        }
        AnyMessage::Imu(_) => (
            Conv::Imu,
            SensorKind::Imu,
            SensorModel::None,
            Message::Imu(Default::default()).encoded_len(),
        ),
        AnyMessage::NavSatFix(_) => (
            Conv::Gnss,
            SensorKind::Gnss,
            SensorModel::None,
            Message::GnssFix(Default::default()).encoded_len(),
        ),
        AnyMessage::LaserScan(sc) => {
            let (nu, nv, model) = rmap::laser_scan_model(sc);
            (
                Conv::Scan { n: nv },
                SensorKind::Range,
                SensorModel::Range { nu, nv, model },
                64 + 8 + 4 * nv as usize,
            )
        }
        AnyMessage::Image(img) => {
            let format = rmap::pixel_format(&img.encoding).ok_or_else(|| {
                format!(
                    "image encoding {:?} is not mapped (rgb8, bgr8, mono8, mono16)",
                    img.encoding
                )
            })?;
            let (w, h) = (img.width, img.height);
            (
                Conv::Color { format, w, h },
                SensorKind::Image,
                SensorModel::Camera(CameraModel {
                    width: w,
                    height: h,
                    fx: 0.0,
                    fy: 0.0,
                    cx: 0.0,
                    cy: 0.0,
                }),
                64 + 16 + w as usize * h as usize * format.bytes_per_pixel(),
            )
        }
        other => return Err(format!("{} has no mapping", other.type_name())),
    };
    let info = SensorInfo {
        id,
        name,
        kind,
        sync: SyncKind::SSynced,
        latency_ns: 0,
        local_t_sensor: syncscan_core::Pose::identity(),
        model,
    };
    let err = |t: &str, e: String| format!("Multi-Buffer {t}: {e}");
    let info_topic = syncscan_core::info_topic(topic);
    let mut info_writer = WriterOptions::new(&info_topic)
        .slots(2)
        .capacity(m_len(&info))
        .create()
        .map_err(|e| err(&info_topic, e.to_string()))?;
    publish_info(&mut info_writer, &info, 0).map_err(|e| err(&info_topic, e))?;
    let writer = WriterOptions::new(topic)
        .slots(slots)
        .capacity(capacity.max(256))
        .create()
        .map_err(|e| err(topic, e.to_string()))?;
    Ok(Stream {
        conv,
        info,
        writer,
        info_writer,
        seq: 0,
        stamper: ClockStamper::new(HullEstimator::default(), 0),
        tf_gen: u64::MAX,
        mount_parent: None,
    })
}

/// Writes `info` as entry `sequence` of `writer` (stamped 0, as a description is).
fn publish_info(writer: &mut Writer, info: &SensorInfo, sequence: u64) -> Result<(), String> {
    let meta = Meta {
        sensor_id: info.id,
        sequence,
        stamp: Stamp(0),
        sync: info.sync,
    };
    let m = Message::SensorInfo(std::borrow::Cow::Borrowed(info));
    let mut loan = writer.loan().map_err(|e| e.to_string())?;
    let n = encode(&m, &meta, loan.buf_mut()).map_err(|e| e.to_string())?;
    loan.publish(n, Stamp(0)).map_err(|e| e.to_string())?;
    Ok(())
}

/// Takes the stream's mounting from `/tf_static` when it changed since the last look: the
/// sensor's frame (`info.name`, the messages' `frame_id`) relative to the top of its static
/// chain (`base_link` for a `base_link -> lidar` broadcaster). A new mounting goes to
/// `<topic>.info` and, before the next entry, into the stream itself (where a reader already
/// attached, such as `bridge ros out`, sees it).
fn refresh_mount(st: &mut Stream, tf: &TfStatic) -> Result<(), String> {
    let generation = tf.generation.load(Relaxed);
    if generation == st.tf_gen {
        return Ok(());
    }
    st.tf_gen = generation;
    let found = {
        let tree = lock(&tf.tree);
        tree.root(&st.info.name)
            .and_then(|root| tree.lookup(&root, &st.info.name).map(|(pose, _)| (root, pose)))
    };
    let Some((root, pose)) = found else {
        return Ok(());
    };
    if st.mount_parent.as_deref() == Some(root.as_str()) && st.info.local_t_sensor == pose {
        return Ok(());
    }
    st.info.local_t_sensor = pose;
    st.mount_parent = Some(root);
    publish_info(&mut st.info_writer, &st.info, 0)?;
    if m_len(&st.info) <= st.writer.capacity() {
        publish_info(&mut st.writer, &st.info, st.seq)?;
        st.seq += 1;
    }
    Ok(())
}

fn m_len(info: &SensorInfo) -> usize {
    Message::SensorInfo(std::borrow::Cow::Borrowed(info))
        .encoded_len()
        .max(64)
}

fn write_entry(s: &mut Sub, msg: &AnyMessage<'_>, arrival: Stamp) -> Result<(), WriteError> {
    let Some(st) = s.stream.as_mut() else {
        return Err("no stream".to_string().into());
    };
    // header.stamp is Unix time; the stamper maps it onto the global clock of `arrival`.
    let device_ns = msg.header().map_or(arrival.0, |h| h.stamp.as_nanos());
    let stamp = st.stamper.stamp_ns(device_ns, arrival);
    let meta = Meta {
        sensor_id: st.info.id,
        sequence: st.seq,
        stamp,
        sync: st.info.sync,
    };
    let (sf, sb, sp, si) = (&mut s.scratch_f, &mut s.scratch_b, &mut s.scratch_p, &mut s.scratch_i);
    // A cloud is decoded before a slot is loaned, to check that it fits.
    let mut has_intensity = false;
    if let (Conv::Cloud { max_points }, AnyMessage::PointCloud2(c)) = (st.conv, msg) {
        sp.clear();
        si.clear();
        has_intensity = rmap::cloud_points(c, sp, si)?;
        // The limit is the documented one (the slots may be a little larger).
        if sp.len() > max_points {
            return Err(WriteError::TooLarge(format!(
                "a cloud of {} points does not fit the stream's slots of {max_points} points (the larger of \
                 twice the first cloud's and max_points / --max-points): dropped whole",
                sp.len()
            )));
        }
    }
    let mut loan = st.writer.loan().map_err(|e| e.to_string())?;
    let buf = loan.buf_mut();
    let n = match (st.conv, msg) {
        (Conv::Pose, AnyMessage::PoseStamped(p)) => {
            let pose = rmap::pose(&p.pose)?;
            encode(
                &Message::Pose(PoseMsg {
                    quality: 1.0,
                    world_t_local: pose,
                }),
                &meta,
                buf,
            )
        }
        (Conv::Cloud { .. }, AnyMessage::PointCloud2(_)) => encode(
            &Message::PointBatch(PointBatchView {
                origin: [0.0; 3],
                points: sp,
                intensity: if has_intensity { si } else { &[] },
            }),
            &meta,
            buf,
        ),
        (Conv::Imu, AnyMessage::Imu(m)) => encode(&Message::Imu(rmap::imu(m)), &meta, buf),
        (Conv::Gnss, AnyMessage::NavSatFix(g)) => encode(&Message::GnssFix(rmap::gnss_fix(g)), &meta, buf),
        (Conv::Scan { n }, AnyMessage::LaserScan(x)) => {
            if x.ranges.len() != n as usize {
                return Err(format!("scan has {} ranges, the stream {n}", x.ranges.len()).into());
            }
            sf.resize(n as usize, 0.0);
            rmap::laser_scan_cells(x, sf);
            encode_range_image_with(&meta, 1, n, buf, |c| c.copy_from_slice(sf))
        }
        (Conv::Color { format, w, h }, AnyMessage::Image(img)) => {
            if img.width != w || img.height != h || rmap::pixel_format(&img.encoding) != Some(format) {
                return Err(format!(
                    "image {} x {} {} differs from the stream's first",
                    img.width, img.height, img.encoding
                )
                .into());
            }
            sb.resize(w as usize * h as usize * format.bytes_per_pixel(), 0);
            rmap::image_pixels(img, format, sb)?;
            encode_image_with(&meta, w, h, w * format.bytes_per_pixel() as u32, format, buf, |d| {
                d.copy_from_slice(sb)
            })
        }
        (_, other) => return Err(format!("unexpected {} on the stream", other.type_name()).into()),
    }
    .map_err(|e| e.to_string())?;
    loan.publish(n, stamp).map_err(|e| e.to_string())?;
    st.seq += 1;
    Ok(())
}

/// Whether `ros_type` (either spelling) is a type `bridge ros in` maps.
pub fn is_mapped(ros_type: &str) -> bool {
    MAPPED.contains(&normalize_type(ros_type).as_str())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::borrow::Cow;
    use syncscan_rosmsg::{Header, Image, PointCloud2, Time};

    fn header() -> Header<'static> {
        Header {
            seq: 0,
            stamp: Time::from_nanos(0),
            frame_id: Cow::Borrowed("f"),
        }
    }

    fn cloud(width: u32, height: u32, point_step: u32, row_step: u32, data: usize) -> AnyMessage<'static> {
        AnyMessage::PointCloud2(PointCloud2 {
            header: header(),
            height,
            width,
            fields: Vec::new(),
            is_bigendian: false,
            point_step,
            row_step,
            data: Cow::Owned(vec![0; data]),
            is_dense: true,
        })
    }

    fn image(width: u32, height: u32, step: u32, data: usize) -> AnyMessage<'static> {
        AnyMessage::Image(Image {
            header: header(),
            height,
            width,
            encoding: Cow::Borrowed("rgb8"),
            is_bigendian: 0,
            step,
            data: Cow::Owned(vec![0; data]),
        })
    }

    #[test]
    fn sizes_a_foreign_message_claims_are_checked_against_its_bytes() {
        assert!(check_sizes(&cloud(2, 1, 12, 24, 24)).is_ok());
        // A cloud of 4 billion x 4 billion points in 0 bytes: no buffer is made for it.
        let e = check_sizes(&cloud(u32::MAX, u32::MAX, 0, 0, 0)).unwrap_err();
        assert!(e.contains("claims more than its 0 data bytes"), "{e}");
        assert!(check_sizes(&cloud(u32::MAX, 1, 16, u32::MAX, 64)).is_err());
        assert!(check_sizes(&cloud(10, 1, 16, 100, 1000)).is_err()); // width x point_step > row_step
        assert!(check_sizes(&image(2, 2, 6, 12)).is_ok());
        assert!(check_sizes(&image(u32::MAX, u32::MAX, 3, 12)).is_err());
        assert!(check_sizes(&image(1 << 30, 1, 4, 4)).is_err()); // step < width x 3
        assert_eq!(cloud_capacity(usize::MAX), usize::MAX);
    }
}
