//! A ROS 2 node on a Zenoh session, as rmw_zenoh makes one: a `NN` liveliness token for the
//! node, an `MP` token and a Zenoh publisher per topic (an advanced publisher with a cache of
//! `depth` samples for transient-local topics, so late joiners get them), each sample carrying
//! the CDR payload and the rmw_zenoh attachment; an `MS` token and a subscriber per subscribed
//! topic (an advanced subscriber that queries the publishers' caches for transient-local
//! subscriptions, so a late joiner gets latched topics such as `/tf_static`); and a graph of the
//! tokens others declare.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};

use zenoh::liveliness::LivelinessToken;
use zenoh::qos::{CongestionControl, Reliability as ZReliability};
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};
use zenoh_ext::{
    AdvancedPublisher, AdvancedPublisherBuilderExt, AdvancedSubscriber, AdvancedSubscriberBuilderExt, CacheConfig,
    HistoryConfig, MissDetectionConfig, RecoveryConfig,
};

/// The sample-miss heartbeat period of reliable transient-local publishers (rmw_zenoh's
/// `SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD`).
const MISS_HEARTBEAT: std::time::Duration = std::time::Duration::from_millis(500);

/// How long a transient-local subscription waits for the replies of a publisher's cache
/// (rmw_zenoh waits without a limit; an hour is as good, and keeps timer arithmetic finite).
const HISTORY_QUERY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(3600);

use crate::attachment::Attachment;
use crate::names::{self, Durability, Entity, EntityKind, NameError, NodeName, QosProfile, Reliability, TopicName};

/// Why a node or an endpoint could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RosError {
    /// A Zenoh call failed.
    #[error("zenoh: {what}: {detail}")]
    Zenoh {
        /// What was being done.
        what: String,
        /// Zenoh's message.
        detail: String,
    },
    /// A name was not valid.
    #[error(transparent)]
    Name(#[from] NameError),
    /// The type has no built-in definition (no type hash).
    #[error("no type hash for {type_name}: {detail}")]
    TypeHash {
        /// The ROS 2 type.
        type_name: String,
        /// Why.
        detail: String,
    },
}

fn zerr(what: impl Into<String>, e: impl std::fmt::Display) -> RosError {
    RosError::Zenoh {
        what: what.into(),
        detail: e.to_string(),
    }
}

/// The identity of a node.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    /// `ROS_DOMAIN_ID` (default 0).
    pub domain: u32,
    /// Namespace (default `/`).
    pub namespace: String,
    /// Node name (default `syncscan`).
    pub name: String,
}

impl Default for NodeOptions {
    fn default() -> NodeOptions {
        NodeOptions {
            domain: 0,
            namespace: "/".into(),
            name: "syncscan".into(),
        }
    }
}

/// The RIHS01 hash of a built-in type.
pub fn type_hash(ros_type: &str) -> Result<String, RosError> {
    syncscan_rosmsg::defs::rihs01(ros_type).map_err(|e| RosError::TypeHash {
        type_name: ros_type.into(),
        detail: e.to_string(),
    })
}

/// A ROS 2 node: its session and its liveliness token.
pub struct RosNode {
    session: Session,
    name: NodeName,
    next_entity: AtomicU64,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode").field("name", &self.name).finish()
    }
}

impl RosNode {
    /// Declares the node on `session` (its `NN` token).
    pub fn new(session: Session, opts: &NodeOptions) -> Result<RosNode, RosError> {
        if opts.name.is_empty() || !opts.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(NameError::BadRosName {
                name: opts.name.clone(),
                detail: "a node name is one token of A-Z a-z 0-9 _",
            }
            .into());
        }
        if opts.namespace != "/" {
            names::check_ros_name(&opts.namespace)?;
        }
        let name = NodeName {
            domain: opts.domain,
            session_id: session.zid().to_string(),
            node_id: 0,
            enclave: String::new(),
            namespace: opts.namespace.clone(),
            name: opts.name.clone(),
        };
        let token = Entity::node(name.clone()).token();
        let t = session
            .liveliness()
            .declare_token(token.clone())
            .wait()
            .map_err(|e| zerr(format!("declare node token {token}"), e))?;
        Ok(RosNode {
            session,
            name,
            next_entity: AtomicU64::new(1),
            _token: t,
        })
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The node's names.
    pub fn name(&self) -> &NodeName {
        &self.name
    }

    /// The fully qualified name of `topic` (relative names are put in the node's namespace).
    pub fn qualify(&self, topic: &str) -> String {
        if topic.starts_with('/') || self.name.namespace == "/" {
            format!("/{}", topic.trim_start_matches('/'))
        } else {
            format!("{}/{topic}", self.name.namespace)
        }
    }

    fn endpoint(&self, kind: EntityKind, topic: &str, ros_type: &str, qos: QosProfile) -> Result<Entity, RosError> {
        let fq = self.qualify(topic);
        names::check_ros_name(&fq)?;
        Ok(Entity {
            node: self.name.clone(),
            entity_id: self.next_entity.fetch_add(1, Relaxed),
            kind,
            topic: Some(TopicName {
                name: fq,
                dds_type: names::dds_type_name(ros_type)?,
                type_hash: type_hash(ros_type)?,
                qos,
            }),
        })
    }

    /// Declares a publisher of `ros_type` (a built-in type) on `topic`.
    pub fn publisher(&self, topic: &str, ros_type: &str, qos: QosProfile) -> Result<RosPublisher, RosError> {
        let entity = self.endpoint(EntityKind::Publisher, topic, ros_type, qos)?;
        let t = entity
            .topic
            .as_ref()
            .map(|t| (t.name.clone(), t.dds_type.clone(), t.type_hash.clone()));
        let Some((fq, dds, hash)) = t else {
            unreachable!("an endpoint has a topic")
        };
        let key = names::topic_key(self.name.domain, &fq, &dds, &hash);
        let (cc, rel) = match qos.reliability {
            Reliability::Reliable => (CongestionControl::Block, ZReliability::Reliable),
            Reliability::BestEffort => (CongestionControl::Drop, ZReliability::BestEffort),
        };
        // Declared once, so every sample carries the key's numeric id instead of its ~100-byte
        // string, and the receivers route it through a resource whose routes they cache instead
        // of matching the string against every subscription per sample (a subscriber with a
        // wildcard type hash, as `bridge ros in`'s, has no resource of its own for the key).
        let ke = self
            .session
            .declare_keyexpr(key.clone())
            .wait()
            .map_err(|e| zerr(format!("declare key expression {key}"), e))?;
        let inner = if qos.durability == Durability::TransientLocal {
            // As rmw_zenoh: a cache of `depth` samples, detectable through liveliness, and for
            // a reliable topic sample-miss detection with a sporadic heartbeat every 500 ms (a
            // subscriber that missed samples gets them from the cache).
            let b = self
                .session
                .declare_publisher(ke)
                .congestion_control(cc)
                .reliability(rel)
                .cache(CacheConfig::default().max_samples(qos.depth().max(1) as usize))
                .publisher_detection();
            let b = if qos.reliability == Reliability::Reliable {
                b.sample_miss_detection(MissDetectionConfig::default().sporadic_heartbeat(MISS_HEARTBEAT))
            } else {
                b
            };
            let p = b
                .wait()
                .map_err(|e| zerr(format!("declare advanced publisher on {key}"), e))?;
            PubKind::Advanced(p)
        } else {
            let p = self
                .session
                .declare_publisher(ke)
                .congestion_control(cc)
                .reliability(rel)
                .express(qos.reliability == Reliability::BestEffort)
                .wait()
                .map_err(|e| zerr(format!("declare publisher on {key}"), e))?;
            PubKind::Plain(p)
        };
        let token_key = entity.token();
        let token = self
            .session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(|e| zerr(format!("declare publisher token {token_key}"), e))?;
        Ok(RosPublisher {
            topic: fq,
            ros_type: ros_type.into(),
            gid: entity.gid(),
            token: token_key,
            key,
            qos,
            seq: AtomicI64::new(0),
            inner,
            _token: token,
        })
    }

    /// Declares a subscription of `ros_type` on `topic` (its `MS` token and a subscriber on the
    /// data key); `on_sample` gets each sample's payload and attachment bytes. With a
    /// transient-local `qos` the subscriber is zenoh-ext's advanced subscriber configured as
    /// rmw_zenoh configures it: it gets the last `depth` samples of every publisher with a cache
    /// (a transient-local publisher), also of those that join later, before or between the live
    /// samples.
    pub fn subscribe<F>(
        &self,
        topic: &str,
        ros_type: &str,
        qos: QosProfile,
        on_sample: F,
    ) -> Result<RosSubscription, RosError>
    where
        F: Fn(&[u8], Option<&[u8]>) + Send + Sync + 'static,
    {
        let domain = self.name.domain;
        self.subscribe_key(
            topic,
            ros_type,
            qos,
            |t| names::topic_key(domain, &t.name, &t.dds_type, &t.type_hash),
            move |_, p, a| on_sample(p, a),
        )
    }

    /// Like [`RosNode::subscribe`], with the key expression made by `key(topic)`
    /// (e.g. with a wildcard type hash); `on_sample` gets each sample's key too.
    pub fn subscribe_key<K, F>(
        &self,
        topic: &str,
        ros_type: &str,
        qos: QosProfile,
        key: K,
        on_sample: F,
    ) -> Result<RosSubscription, RosError>
    where
        K: FnOnce(&TopicName) -> String,
        F: Fn(&str, &[u8], Option<&[u8]>) + Send + Sync + 'static,
    {
        let entity = self.endpoint(EntityKind::Subscription, topic, ros_type, qos)?;
        let Some(t) = entity.topic.as_ref() else {
            unreachable!("an endpoint has a topic")
        };
        let key = key(t);
        let builder = self.session.declare_subscriber(key.clone()).callback(move |s| {
            let payload = s.payload().to_bytes();
            let att = s.attachment().map(|a| a.to_bytes());
            on_sample(s.key_expr().as_str(), &payload, att.as_deref());
        });
        let sub = if qos.durability == Durability::TransientLocal {
            // As rmw_zenoh's transient-local subscriptions: an advanced subscriber, detectable
            // through liveliness, that queries the caches of the publishers it finds (also of
            // those that appear later) for their last `depth` samples, and for a reliable topic
            // recovers missed samples on the publishers' heartbeats.
            let b = builder
                .subscriber_detection()
                .query_timeout(HISTORY_QUERY_TIMEOUT)
                .history(
                    HistoryConfig::default()
                        .detect_late_publishers()
                        .max_samples(qos.depth().max(1) as usize),
                );
            let b = if qos.reliability == Reliability::Reliable {
                b.recovery(RecoveryConfig::default().heartbeat())
            } else {
                b
            };
            SubKind::Advanced(
                b.wait()
                    .map_err(|e| zerr(format!("declare advanced subscriber on {key}"), e))?,
            )
        } else {
            SubKind::Plain(
                builder
                    .wait()
                    .map_err(|e| zerr(format!("declare subscriber on {key}"), e))?,
            )
        };
        let token_key = entity.token();
        let token = self
            .session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(|e| zerr(format!("declare subscription token {token_key}"), e))?;
        Ok(RosSubscription {
            key,
            _sub: sub,
            _token: token,
        })
    }

    /// Follows the graph of `domain` (this node's): every liveliness token declared or
    /// undeclared there, parsed; malformed tokens are counted in [`Graph::malformed`].
    pub fn graph(&self) -> Result<Graph, RosError> {
        let inner = Arc::new(GraphInner::default());
        let i2 = Arc::clone(&inner);
        let key = format!("{}/{}/**", names::ADMIN_SPACE, self.name.domain);
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(key.clone())
            .history(true)
            .callback(move |s| {
                let k = s.key_expr().as_str().to_string();
                match names::parse_token(&k) {
                    Ok(e) => {
                        let mut m = i2.entities.lock().unwrap_or_else(|p| p.into_inner());
                        if s.kind() == SampleKind::Put {
                            m.insert(k, e);
                        } else {
                            m.remove(&k);
                        }
                    }
                    Err(err) => {
                        // Counted; warned about at the 1st, 2nd, 4th, 8th, ... (a foreign
                        // process declaring many bad tokens does not flood the log).
                        let n = i2.malformed.fetch_add(1, Relaxed) + 1;
                        if n.is_power_of_two() {
                            tracing::warn!(token = %k, count = n, "ignored a malformed ROS 2 liveliness token: {err}");
                        }
                        *i2.last_error.lock().unwrap_or_else(|p| p.into_inner()) = Some(err.to_string());
                    }
                }
            })
            .wait()
            .map_err(|e| zerr(format!("declare liveliness subscriber on {key}"), e))?;
        Ok(Graph { inner, _sub: sub })
    }
}

enum PubKind {
    Plain(zenoh::pubsub::Publisher<'static>),
    Advanced(AdvancedPublisher<'static>),
}

/// A ROS 2 publisher.
pub struct RosPublisher {
    topic: String,
    ros_type: String,
    gid: [u8; 16],
    token: String,
    key: String,
    qos: QosProfile,
    seq: AtomicI64,
    inner: PubKind,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosPublisher").field("key", &self.key).finish()
    }
}

/// Nanoseconds since the Unix epoch now.
pub fn unix_now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

impl RosPublisher {
    /// Publishes one CDR payload (with its encapsulation header) with the attachment (the next
    /// sequence number, now, the GID).
    pub fn put(&self, cdr: Vec<u8>) -> Result<(), RosError> {
        let att = Attachment {
            sequence_number: self.seq.fetch_add(1, Relaxed) + 1,
            source_timestamp: unix_now_ns(),
            source_gid: self.gid,
        }
        .encode();
        let r = match &self.inner {
            PubKind::Plain(p) => p.put(cdr).attachment(att.to_vec()).wait(),
            PubKind::Advanced(p) => p.put(cdr).attachment(att.to_vec()).wait(),
        };
        r.map_err(|e| zerr(format!("put on {}", self.key), e))
    }

    /// Messages published.
    pub fn published(&self) -> u64 {
        self.seq.load(Relaxed).max(0) as u64
    }

    /// The fully qualified topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The ROS 2 type.
    pub fn ros_type(&self) -> &str {
        &self.ros_type
    }

    /// The data key expression.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The liveliness token.
    pub fn token(&self) -> &str {
        &self.token
    }

    /// The GID.
    pub fn gid(&self) -> [u8; 16] {
        self.gid
    }

    /// The QoS.
    pub fn qos(&self) -> QosProfile {
        self.qos
    }
}

/// The Zenoh side of a subscription (held until dropped).
enum SubKind {
    Plain(#[allow(dead_code)] zenoh::pubsub::Subscriber<()>),
    Advanced(#[allow(dead_code)] AdvancedSubscriber<()>),
}

/// A ROS 2 subscription (undeclared when dropped).
pub struct RosSubscription {
    key: String,
    _sub: SubKind,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosSubscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosSubscription").field("key", &self.key).finish()
    }
}

impl RosSubscription {
    /// The data key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

#[derive(Default)]
struct GraphInner {
    entities: Mutex<BTreeMap<String, Entity>>,
    malformed: AtomicU64,
    last_error: Mutex<Option<String>>,
}

/// The entities of a domain, from their liveliness tokens.
pub struct Graph {
    inner: Arc<GraphInner>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl std::fmt::Debug for Graph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Graph").field("malformed", &self.malformed()).finish()
    }
}

impl Graph {
    /// Every live entity.
    pub fn entities(&self) -> Vec<Entity> {
        self.inner
            .entities
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .values()
            .cloned()
            .collect()
    }

    /// The publishers of `topic` (fully qualified).
    pub fn publishers_of(&self, topic: &str) -> Vec<Entity> {
        self.entities()
            .into_iter()
            .filter(|e| e.kind == EntityKind::Publisher && e.topic.as_ref().is_some_and(|t| t.name == topic))
            .collect()
    }

    /// Tokens that did not parse.
    pub fn malformed(&self) -> u64 {
        self.inner.malformed.load(Relaxed)
    }

    /// The error of the last token that did not parse.
    pub fn last_error(&self) -> Option<String> {
        self.inner.last_error.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}
