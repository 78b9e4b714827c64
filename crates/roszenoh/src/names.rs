//! rmw_zenoh's names: data key expressions, liveliness tokens, the compact QoS string and the
//! entity GID, as `docs/design.md` of ros2/rmw_zenoh specifies them (sections "Topic and Service
//! name mapping to Zenoh key expressions" and "Graph Cache").
//!
//! - Data key: `<domain_id>/<fully qualified name without leading and trailing />/<type_name>/<type_hash>`,
//!   with the DDS type name (`sensor_msgs::msg::dds_::Image_`) and the REP-2016 hash
//!   (`RIHS01_<64 hex>`).
//! - Node token: `@ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node_name>`.
//! - Endpoint token: `@ros2_lv/<domain_id>/<session_id>/<node_id>/<entity_id>/<MP|MS|SS|SC>/<enclave>/<namespace>/<node_name>/<qualified_name>/<type_name>/<type_hash>/<qos>`.
//!   Enclave, namespace and qualified name are *mangled*: every `/` becomes `%` (an empty
//!   or root name is `%`).
//! - QoS string (rmw_zenoh's `qos_to_keyexpr`): `<rel>:<dur>:<hist>,<depth>:<dl_s>,<dl_ns>:<ls_s>,<ls_ns>:<liv>,<lease_s>,<lease_ns>`,
//!   each field the number of the RMW enum (or the duration part), left empty where it equals
//!   rmw_zenoh's default profile (reliable, volatile, keep last 42, infinite durations,
//!   automatic liveliness).
//! - GID: the 128-bit XXH3 of the entity's token string, low 64 bits then high 64 bits, each
//!   little endian.
//!
//! Parsing ([`parse_token`], [`parse_qos`], [`parse_data_key`]) never panics: anything else is
//! a [`NameError`] that says which part was wrong.

use std::fmt::Write as _;

/// The admin space of liveliness tokens.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// A liveliness token or key expression part that could not be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum NameError {
    /// The token is not under `@ros2_lv`.
    #[error("not a ROS 2 liveliness token (no {ADMIN_SPACE}/ prefix): {0:?}")]
    NotRos(String),
    /// The token has fewer parts than its kind needs.
    #[error("liveliness token {token:?} has {parts} parts, {needed} needed")]
    TooFewParts {
        /// The token.
        token: String,
        /// Parts found.
        parts: usize,
        /// Parts needed.
        needed: usize,
    },
    /// A part is empty (`//`).
    #[error("liveliness token {token:?}: part {index} is empty")]
    EmptyPart {
        /// The token.
        token: String,
        /// 0-based index of the part.
        index: usize,
    },
    /// A number (domain, node id, entity id, QoS field) is not one.
    #[error("{what} {value:?} is not a number")]
    BadNumber {
        /// Which field.
        what: &'static str,
        /// What was there.
        value: String,
    },
    /// The entity kind is none of `NN`, `MP`, `MS`, `SS`, `SC`.
    #[error("unknown entity kind {0:?} (NN, MP, MS, SS or SC expected)")]
    UnknownKind(String),
    /// The QoS string does not have rmw_zenoh's six groups.
    #[error("QoS string {qos:?}: {detail}")]
    BadQos {
        /// The QoS string.
        qos: String,
        /// What is wrong.
        detail: String,
    },
    /// A ROS name is not a valid fully qualified name.
    #[error("ROS name {name:?}: {detail}")]
    BadRosName {
        /// The name.
        name: String,
        /// What is wrong.
        detail: &'static str,
    },
    /// A type name is not `pkg/msg/Type`.
    #[error("type name {0:?} is not pkg/msg/Type")]
    BadTypeName(String),
    /// A data key expression does not have the rmw_zenoh layout.
    #[error("data key {key:?}: {detail}")]
    BadDataKey {
        /// The key.
        key: String,
        /// What is wrong.
        detail: &'static str,
    },
}

/// Replaces every `/` with `%`; an empty name is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".into()
    } else {
        name.replace('/', "%")
    }
}

/// Replaces every `%` with `/` (the inverse of [`mangle`]; `%` gives `/`).
pub fn demangle(name: &str) -> String {
    name.replace('%', "/")
}

/// The DDS spelling of a ROS 2 type: `sensor_msgs/msg/Image` gives
/// `sensor_msgs::msg::dds_::Image_`.
pub fn dds_type_name(ros_type: &str) -> Result<String, NameError> {
    let mut p = ros_type.split('/');
    match (p.next(), p.next(), p.next(), p.next()) {
        (Some(pkg), Some(kind), Some(t), None) if !pkg.is_empty() && !kind.is_empty() && !t.is_empty() => {
            Ok(format!("{pkg}::{kind}::dds_::{t}_"))
        }
        _ => Err(NameError::BadTypeName(ros_type.into())),
    }
}

/// The ROS 2 spelling of a DDS type name: `sensor_msgs::msg::dds_::Image_` gives
/// `sensor_msgs/msg/Image`.
pub fn ros_type_name(dds_type: &str) -> Result<String, NameError> {
    let bad = || NameError::BadTypeName(dds_type.into());
    let mut p = dds_type.split("::");
    match (p.next(), p.next(), p.next(), p.next(), p.next()) {
        (Some(pkg), Some(kind), Some("dds_"), Some(t), None) if !pkg.is_empty() && !kind.is_empty() => {
            let t = t.strip_suffix('_').filter(|t| !t.is_empty()).ok_or_else(bad)?;
            Ok(format!("{pkg}/{kind}/{t}"))
        }
        _ => Err(bad()),
    }
}

/// Checks a fully qualified ROS topic name: `/` then tokens of `[A-Za-z0-9_]` separated by
/// single `/`, no trailing `/`, no token starting with a digit.
pub fn check_ros_name(name: &str) -> Result<(), NameError> {
    let bad = |detail| NameError::BadRosName {
        name: name.into(),
        detail,
    };
    let rest = name.strip_prefix('/').ok_or_else(|| bad("must start with /"))?;
    if rest.is_empty() {
        return Err(bad("is only /"));
    }
    for tok in rest.split('/') {
        if tok.is_empty() {
            return Err(bad("has an empty token (// or a trailing /)"));
        }
        if !tok.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("has a character other than A-Z a-z 0-9 _ /"));
        }
        if tok.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(bad("has a token starting with a digit"));
        }
    }
    Ok(())
}

/// The data key expression of a topic: `<domain>/<name without leading and trailing
/// />/<dds_type>/<type_hash>`.
pub fn topic_key(domain: u32, fq_name: &str, dds_type: &str, type_hash: &str) -> String {
    let name = fq_name.strip_prefix('/').unwrap_or(fq_name);
    let name = name.strip_suffix('/').unwrap_or(name);
    format!("{domain}/{name}/{dds_type}/{type_hash}")
}

/// A data key split into its parts (the topic name gets its leading `/` back).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DataKey {
    /// The domain.
    pub domain: u32,
    /// The fully qualified topic name.
    pub topic: String,
    /// The DDS type name.
    pub dds_type: String,
    /// The type hash.
    pub type_hash: String,
}

/// Splits a data key expression (the type name is the part containing `::dds_::`, the hash
/// the last part).
pub fn parse_data_key(key: &str) -> Result<DataKey, NameError> {
    let bad = |detail| NameError::BadDataKey {
        key: key.into(),
        detail,
    };
    let parts: Vec<&str> = key.split('/').collect();
    if parts.len() < 4 {
        return Err(bad("fewer than 4 parts"));
    }
    let domain = parts[0].parse().map_err(|_| bad("the domain is not a number"))?;
    let n = parts.len();
    if !parts[n - 2].contains("::dds_::") {
        return Err(bad("the part before the hash is not a DDS type name"));
    }
    Ok(DataKey {
        domain,
        topic: format!("/{}", parts[1..n - 2].join("/")),
        dds_type: parts[n - 2].into(),
        type_hash: parts[n - 1].into(),
    })
}

/// ROS 2 reliability (`rmw_qos_reliability_policy_e`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reliability {
    /// `RELIABLE` (1).
    Reliable,
    /// `BEST_EFFORT` (2).
    BestEffort,
}

/// ROS 2 durability (`rmw_qos_durability_policy_e`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Durability {
    /// `TRANSIENT_LOCAL` (1): late joiners get the last `depth` messages.
    TransientLocal,
    /// `VOLATILE` (2).
    Volatile,
}

/// ROS 2 history (`rmw_qos_history_policy_e`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum History {
    /// `KEEP_LAST` (1) with a depth.
    KeepLast(u32),
    /// `KEEP_ALL` (2).
    KeepAll,
}

/// A duration of a QoS profile: `sec`, `nsec`; [`QosDuration::INFINITE`] is the default.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QosDuration {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds.
    pub nsec: u64,
}

impl QosDuration {
    /// `RMW_DURATION_INFINITE`.
    pub const INFINITE: QosDuration = QosDuration {
        sec: 9_223_372_036,
        nsec: 854_775_807,
    };
}

/// The QoS profile carried in an endpoint's liveliness token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QosProfile {
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// History and depth.
    pub history: History,
    /// Deadline.
    pub deadline: QosDuration,
    /// Lifespan.
    pub lifespan: QosDuration,
    /// Liveliness kind (`rmw_qos_liveliness_policy_e`: 1 automatic, 3 manual by topic).
    pub liveliness: u8,
    /// Liveliness lease duration.
    pub liveliness_lease: QosDuration,
}

/// The depth rmw_zenoh uses for a depth of 0, and the depth of its default profile.
pub const DEFAULT_DEPTH: u32 = 42;

impl QosProfile {
    /// rmw_zenoh's default profile (the reference of [`qos_string`]): reliable, volatile,
    /// keep last [`DEFAULT_DEPTH`], infinite durations, automatic liveliness.
    pub const DEFAULT: QosProfile = QosProfile {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        history: History::KeepLast(DEFAULT_DEPTH),
        deadline: QosDuration::INFINITE,
        lifespan: QosDuration::INFINITE,
        liveliness: 1,
        liveliness_lease: QosDuration::INFINITE,
    };

    /// Reliable, volatile, keep last `depth`.
    pub fn reliable(depth: u32) -> QosProfile {
        QosProfile {
            history: History::KeepLast(depth),
            ..QosProfile::DEFAULT
        }
    }

    /// Best effort, volatile, keep last `depth` (ROS 2's sensor-data profile uses depth 5).
    pub fn sensor_data(depth: u32) -> QosProfile {
        QosProfile {
            reliability: Reliability::BestEffort,
            history: History::KeepLast(depth),
            ..QosProfile::DEFAULT
        }
    }

    /// Reliable, transient local, keep last `depth` (`/tf_static` uses depth 1).
    pub fn transient_local(depth: u32) -> QosProfile {
        QosProfile {
            durability: Durability::TransientLocal,
            history: History::KeepLast(depth),
            ..QosProfile::DEFAULT
        }
    }

    /// The keep-last depth (0 for keep all).
    pub fn depth(&self) -> u32 {
        match self.history {
            History::KeepLast(d) => d,
            History::KeepAll => 0,
        }
    }
}

fn rel_code(r: Reliability) -> u8 {
    match r {
        Reliability::Reliable => 1,
        Reliability::BestEffort => 2,
    }
}

fn dur_code(d: Durability) -> u8 {
    match d {
        Durability::TransientLocal => 1,
        Durability::Volatile => 2,
    }
}

/// The compact QoS string of a liveliness token (rmw_zenoh's `qos_to_keyexpr`).
pub fn qos_string(q: &QosProfile) -> String {
    let d = QosProfile::DEFAULT;
    let mut s = String::new();
    let field = |s: &mut String, differs: bool, v: &dyn std::fmt::Display| {
        if differs {
            let _ = write!(s, "{v}");
        }
    };
    field(&mut s, q.reliability != d.reliability, &rel_code(q.reliability));
    s.push(':');
    field(&mut s, q.durability != d.durability, &dur_code(q.durability));
    s.push(':');
    let (hist, depth) = match q.history {
        History::KeepLast(n) => (1u8, n),
        History::KeepAll => (2u8, 0),
    };
    field(&mut s, hist != 1, &hist);
    s.push(',');
    field(&mut s, depth != DEFAULT_DEPTH, &depth);
    s.push(':');
    let dur = |s: &mut String, v: QosDuration| {
        field(s, v.sec != QosDuration::INFINITE.sec, &v.sec);
        s.push(',');
        field(s, v.nsec != QosDuration::INFINITE.nsec, &v.nsec);
    };
    dur(&mut s, q.deadline);
    s.push(':');
    dur(&mut s, q.lifespan);
    s.push(':');
    field(&mut s, q.liveliness != d.liveliness, &q.liveliness);
    s.push(',');
    dur(&mut s, q.liveliness_lease);
    s
}

/// Parses a compact QoS string (empty fields take the default profile's values).
pub fn parse_qos(qos: &str) -> Result<QosProfile, NameError> {
    let bad = |detail: String| NameError::BadQos {
        qos: qos.into(),
        detail,
    };
    let groups: Vec<&str> = qos.split(':').collect();
    if groups.len() != 6 {
        return Err(bad(format!("{} groups separated by ':', 6 expected", groups.len())));
    }
    let sub = |i: usize, n: usize| -> Result<Vec<&str>, NameError> {
        let v: Vec<&str> = groups[i].split(',').collect();
        if v.len() != n {
            return Err(bad(format!("group {} has {} fields, {n} expected", i + 1, v.len())));
        }
        Ok(v)
    };
    let num = |what: &'static str, s: &str| -> Result<Option<u64>, NameError> {
        if s.is_empty() {
            Ok(None)
        } else {
            s.parse()
                .map(Some)
                .map_err(|_| NameError::BadNumber { what, value: s.into() })
        }
    };
    let d = QosProfile::DEFAULT;
    let reliability = match groups[0] {
        "" | "0" | "1" => Reliability::Reliable,
        "2" | "4" => Reliability::BestEffort,
        v => return Err(bad(format!("reliability {v:?} is not 0..4"))),
    };
    let durability = match groups[1] {
        "" | "0" | "2" => Durability::Volatile,
        "1" => Durability::TransientLocal,
        v => return Err(bad(format!("durability {v:?} is not 0..2"))),
    };
    let h = sub(2, 2)?;
    let depth = num("history depth", h[1])?.unwrap_or(u64::from(DEFAULT_DEPTH));
    let depth = u32::try_from(depth).map_err(|_| bad(format!("depth {depth} is too large")))?;
    let history = match h[0] {
        "" | "0" | "1" => History::KeepLast(depth),
        "2" => History::KeepAll,
        v => return Err(bad(format!("history {v:?} is not 0..2"))),
    };
    let duration = |i: usize, what: &'static str| -> Result<QosDuration, NameError> {
        let v = sub(i, 2)?;
        Ok(QosDuration {
            sec: num(what, v[0])?.unwrap_or(QosDuration::INFINITE.sec),
            nsec: num(what, v[1])?.unwrap_or(QosDuration::INFINITE.nsec),
        })
    };
    let deadline = duration(3, "deadline")?;
    let lifespan = duration(4, "lifespan")?;
    let l = sub(5, 3)?;
    let liveliness = match num("liveliness", l[0])? {
        None => d.liveliness,
        Some(v @ 0..=4) => v as u8,
        Some(v) => return Err(bad(format!("liveliness {v} is not 0..4"))),
    };
    let lease = QosDuration {
        sec: num("liveliness lease", l[1])?.unwrap_or(QosDuration::INFINITE.sec),
        nsec: num("liveliness lease", l[2])?.unwrap_or(QosDuration::INFINITE.nsec),
    };
    Ok(QosProfile {
        reliability,
        durability,
        history,
        deadline,
        lifespan,
        liveliness,
        liveliness_lease: lease,
    })
}

/// The kind of a graph entity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntityKind {
    /// `NN`: a node.
    Node,
    /// `MP`: a message publisher.
    Publisher,
    /// `MS`: a message subscription.
    Subscription,
    /// `SS`: a service server.
    Service,
    /// `SC`: a service client.
    Client,
}

impl EntityKind {
    /// The two-letter code in tokens.
    pub fn code(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::Service => "SS",
            EntityKind::Client => "SC",
        }
    }

    fn from_code(s: &str) -> Option<EntityKind> {
        Some(match s {
            "NN" => EntityKind::Node,
            "MP" => EntityKind::Publisher,
            "MS" => EntityKind::Subscription,
            "SS" => EntityKind::Service,
            "SC" => EntityKind::Client,
            _ => return None,
        })
    }
}

/// The node part of every token.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeName {
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The Zenoh session id as Zenoh prints it (lowercase hex).
    pub session_id: String,
    /// The node's id within the session.
    pub node_id: u64,
    /// The SROS enclave (`/` or empty: none).
    pub enclave: String,
    /// The namespace (`/`: none).
    pub namespace: String,
    /// The node name.
    pub name: String,
}

/// The topic part of an endpoint token.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicName {
    /// The fully qualified topic name (`/scan`).
    pub name: String,
    /// The DDS type name.
    pub dds_type: String,
    /// The type hash (`RIHS01_...`).
    pub type_hash: String,
    /// The QoS.
    pub qos: QosProfile,
}

/// A graph entity: a node, or an endpoint of a node.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entity {
    /// Its node.
    pub node: NodeName,
    /// Its id within the node (the node id for a node).
    pub entity_id: u64,
    /// Its kind.
    pub kind: EntityKind,
    /// The topic, for every kind but [`EntityKind::Node`].
    pub topic: Option<TopicName>,
}

impl Entity {
    /// The node's own entity.
    pub fn node(node: NodeName) -> Entity {
        Entity {
            entity_id: node.node_id,
            node,
            kind: EntityKind::Node,
            topic: None,
        }
    }

    /// The liveliness token key expression.
    pub fn token(&self) -> String {
        let n = &self.node;
        let mut s = format!(
            "{ADMIN_SPACE}/{}/{}/{}/{}/{}/{}/{}/{}",
            n.domain,
            n.session_id,
            n.node_id,
            self.entity_id,
            self.kind.code(),
            mangle(&n.enclave),
            mangle(&n.namespace),
            mangle(&n.name)
        );
        if let Some(t) = &self.topic {
            let _ = write!(
                s,
                "/{}/{}/{}/{}",
                mangle(&t.name),
                mangle(&t.dds_type),
                mangle(&t.type_hash),
                qos_string(&t.qos)
            );
        }
        s
    }

    /// The entity's GID: XXH3-128 of [`Entity::token`], low then high 64 bits, little endian.
    pub fn gid(&self) -> [u8; 16] {
        gid_of_token(&self.token())
    }
}

/// The GID rmw_zenoh gives the entity with liveliness token `token`.
pub fn gid_of_token(token: &str) -> [u8; 16] {
    xxhash_rust::xxh3::xxh3_128(token.as_bytes()).to_le_bytes()
}

/// Parses a liveliness token (the inverse of [`Entity::token`]).
pub fn parse_token(token: &str) -> Result<Entity, NameError> {
    let parts: Vec<&str> = token.split('/').collect();
    if parts.first() != Some(&ADMIN_SPACE) {
        return Err(NameError::NotRos(token.into()));
    }
    if parts.len() < 9 {
        return Err(NameError::TooFewParts {
            token: token.into(),
            parts: parts.len(),
            needed: 9,
        });
    }
    if let Some(index) = parts.iter().position(|p| p.is_empty()) {
        return Err(NameError::EmptyPart {
            token: token.into(),
            index,
        });
    }
    let number = |what: &'static str, s: &str| -> Result<u64, NameError> {
        s.parse().map_err(|_| NameError::BadNumber { what, value: s.into() })
    };
    let domain = u32::try_from(number("domain id", parts[1])?).map_err(|_| NameError::BadNumber {
        what: "domain id",
        value: parts[1].into(),
    })?;
    let kind = EntityKind::from_code(parts[5]).ok_or_else(|| NameError::UnknownKind(parts[5].into()))?;
    let node = NodeName {
        domain,
        session_id: parts[2].into(),
        node_id: number("node id", parts[3])?,
        // No enclave (`%`) is the empty one, as `NodeName` spells it.
        enclave: if parts[6] == "%" {
            String::new()
        } else {
            demangle(parts[6])
        },
        namespace: demangle(parts[7]),
        name: demangle(parts[8]),
    };
    let entity_id = number("entity id", parts[4])?;
    let topic = if kind == EntityKind::Node {
        None
    } else {
        if parts.len() < 13 {
            return Err(NameError::TooFewParts {
                token: token.into(),
                parts: parts.len(),
                needed: 13,
            });
        }
        Some(TopicName {
            name: demangle(parts[9]),
            dds_type: demangle(parts[10]),
            type_hash: demangle(parts[11]),
            qos: parse_qos(parts[12])?,
        })
    };
    Ok(Entity {
        node,
        entity_id,
        kind,
        topic,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const STRING_HASH: &str = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";
    const ADD_HASH: &str = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a";

    fn node(domain: u32, zid: &str, name: &str) -> NodeName {
        NodeName {
            domain,
            session_id: zid.into(),
            node_id: 0,
            enclave: String::new(),
            namespace: "/".into(),
            name: name.into(),
        }
    }

    fn endpoint(node: NodeName, kind: EntityKind, topic: &str, dds: &str, hash: &str, depth: u32) -> Entity {
        Entity {
            node,
            entity_id: 10,
            kind,
            topic: Some(TopicName {
                name: topic.into(),
                dds_type: dds.into(),
                type_hash: hash.into(),
                qos: QosProfile::reliable(depth),
            }),
        }
    }

    /// The key examples of rmw_zenoh's design document.
    #[test]
    fn design_doc_data_keys() {
        let dds = dds_type_name("std_msgs/msg/String").unwrap();
        assert_eq!(dds, "std_msgs::msg::dds_::String_");
        assert_eq!(
            topic_key(0, "/chatter", &dds, STRING_HASH),
            "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(
            topic_key(0, "/robot1/chatter", &dds, STRING_HASH),
            "0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(
            topic_key(2, "/add_two_ints", &dds_type_name("example_interfaces/srv/AddTwoInts").unwrap(), ADD_HASH),
            "2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
        );
        let k = parse_data_key("0/robot1/chatter/std_msgs::msg::dds_::String_/x").unwrap();
        assert_eq!(k.topic, "/robot1/chatter");
        assert_eq!(ros_type_name(&k.dds_type).unwrap(), "std_msgs/msg/String");
    }

    /// The liveliness token examples of rmw_zenoh's design document.
    #[test]
    fn design_doc_tokens() {
        let listener = node(2, "aac3178e146ba6f1fc6e6a4085e77f21", "listener");
        assert_eq!(
            Entity::node(listener.clone()).token(),
            "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
        );
        let dds = "std_msgs::msg::dds_::String_";
        assert_eq!(
            endpoint(listener, EntityKind::Subscription, "/chatter", dds, STRING_HASH, 10).token(),
            "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
        );
        let talker = node(2, "8b20917502ee955ac4476e0266340d5c", "talker");
        assert_eq!(
            endpoint(talker, EntityKind::Publisher, "/chatter", dds, STRING_HASH, 7).token(),
            "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
        );
        let add = "example_interfaces::srv::dds_::AddTwoInts_";
        let server = node(2, "f9980ee0495eaafb3e38f0d19e2eae12", "add_two_ints_server");
        assert_eq!(
            endpoint(server, EntityKind::Service, "/add_two_ints", add, ADD_HASH, 10).token(),
            "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/::,10:,:,:,,"
        );
        let client = node(2, "e1dc8d1b45ae8717fce78689cc655685", "add_two_ints_client");
        assert_eq!(
            endpoint(client, EntityKind::Client, "/add_two_ints", add, ADD_HASH, 10).token(),
            "@ros2_lv/2/e1dc8d1b45ae8717fce78689cc655685/0/10/SC/%/%/add_two_ints_client/%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/::,10:,:,:,,"
        );
    }

    #[test]
    fn tokens_round_trip() {
        let mut n = node(7, "abc123", "syncscan");
        n.namespace = "/cell/a".into();
        let e = Entity {
            node: n,
            entity_id: 3,
            kind: EntityKind::Publisher,
            topic: Some(TopicName {
                name: "/tf_static".into(),
                dds_type: "tf2_msgs::msg::dds_::TFMessage_".into(),
                type_hash: STRING_HASH.into(),
                qos: QosProfile::transient_local(1),
            }),
        };
        let t = e.token();
        assert!(t.contains("/%cell%a/syncscan/%tf_static/"), "{t}");
        assert!(t.ends_with("/:1:,1:,:,:,,"), "{t}");
        assert_eq!(parse_token(&t).unwrap(), e);
        let be = QosProfile::sensor_data(5);
        assert_eq!(qos_string(&be), "2::,5:,:,:,,");
        assert_eq!(parse_qos("2::,5:,:,:,,").unwrap(), be);
        assert_eq!(parse_qos("::,:,:,:,,").unwrap(), QosProfile::DEFAULT);
        let odd = QosProfile {
            history: History::KeepAll,
            deadline: QosDuration { sec: 1, nsec: 5 },
            liveliness: 3,
            ..QosProfile::DEFAULT
        };
        assert_eq!(qos_string(&odd), "::2,0:1,5:,:3,,");
        assert_eq!(parse_qos(&qos_string(&odd)).unwrap(), odd);
    }

    #[test]
    fn malformed_tokens_are_errors() {
        let bad = [
            "",
            "@ros2_lv",
            "0/chatter/std_msgs::msg::dds_::String_/x",
            "@ros2_lv/0/z/0/0/NN/%/%",
            "@ros2_lv/x/z/0/0/NN/%/%/n",
            "@ros2_lv/99999999999/z/0/0/NN/%/%/n",
            "@ros2_lv/0/z/a/0/NN/%/%/n",
            "@ros2_lv/0/z/0/0/XX/%/%/n",
            "@ros2_lv/0/z/0//NN/%/%/n",
            "@ros2_lv/0/z/0/1/MP/%/%/n/%t/T",
            "@ros2_lv/0/z/0/1/MP/%/%/n/%t/T/H/bad",
            "@ros2_lv/0/z/0/1/MP/%/%/n/%t/T/H/9::,1:,:,:,,",
            "@ros2_lv/0/z/0/1/MP/%/%/n/%t/T/H/::,x:,:,:,,",
            "@ros2_lv/0/z/0/1/MP/%/%/n/%t/T/H/::,99999999999:,:,:,,",
            "@ros2_lv/0/z/0/1/MP/%/%/n/%t/T/H/::,1:,:,:,",
        ];
        for t in bad {
            assert!(parse_token(t).is_err(), "{t:?} parsed");
        }
        for n in ["", "/", "scan", "/a//b", "/a/", "/a-b", "/1a"] {
            assert!(check_ros_name(n).is_err(), "{n:?} accepted");
        }
        check_ros_name("/cell/scan_1").unwrap();
        for t in ["a/b", "a/msg/", "a::msg::X_"] {
            assert!(dds_type_name(t).is_err(), "{t:?}");
        }
        for t in ["a/msg/X", "a::msg::dds_::_", "a::msg::X_"] {
            assert!(ros_type_name(t).is_err(), "{t:?}");
        }
        for k in ["0/a/b", "x/a/T::dds_::X_/h", "0/a/notatype/h"] {
            assert!(parse_data_key(k).is_err(), "{k:?}");
        }
    }

    #[test]
    fn gid_is_xxh3_128_of_the_token_low_then_high() {
        let token = "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener";
        let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
        let mut want = [0u8; 16];
        want[..8].copy_from_slice(&(h as u64).to_le_bytes());
        want[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
        assert_eq!(gid_of_token(token), want);
        assert_eq!(
            Entity::node(node(2, "aac3178e146ba6f1fc6e6a4085e77f21", "listener")).gid(),
            want
        );
    }
}
