//! The key space and the topic list: which Zenoh keys a topic uses and how it is sent.
//!
//! ```text
//! <prefix>/<topic>          samples: one encoded syncscan wire message each, or several
//!                           whole messages back to back (a batch of small entries) (put)
//! <prefix>/<topic>/@info    queryable of `bridge out`: the stream description, for late joiners
//! <prefix>/<topic>/@out     liveliness token of `bridge out` while it serves the topic
//! ```
//! The prefix is `syncscan` by default. `@info` and `@out` are Zenoh *verbatim* chunks: no
//! wildcard matches them, so a subscriber on `syncscan/**` sees only samples.

use std::str::FromStr;

use crate::error::ConfigError;

/// The key prefix used unless another is given.
pub const DEFAULT_PREFIX: &str = "syncscan";

/// How a topic is sent, after the pattern its remote consumers use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Qos {
    /// For streams consumed as `fifo` (or `sync`): every entry, in order, sent reliably with
    /// congestion control `Block` (the link pushes back; the local fifo reader of `bridge out`
    /// spills up to its bound and counts what is lost beyond it).
    #[default]
    Fifo,
    /// For streams consumed as `latest`: the newest entry only, best-effort, express (no
    /// batching), congestion control `Drop`: stale entries are dropped, never queued.
    Latest,
}

impl Qos {
    /// `fifo` or `latest`.
    pub const fn name(self) -> &'static str {
        match self {
            Qos::Fifo => "fifo",
            Qos::Latest => "latest",
        }
    }
}

/// One topic to bridge: the Multi-Buffer name and how it is sent.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TopicSpec {
    /// The Multi-Buffer topic (also the key chunk on Zenoh).
    pub name: String,
    /// How it is sent.
    pub qos: Qos,
}

impl TopicSpec {
    /// A validated topic with the given QoS.
    pub fn new(name: &str, qos: Qos) -> Result<TopicSpec, ConfigError> {
        check_topic(name)?;
        Ok(TopicSpec {
            name: name.to_owned(),
            qos,
        })
    }
}

impl FromStr for TopicSpec {
    type Err = ConfigError;

    /// `NAME`, `NAME:fifo` or `NAME:latest` (fifo by default).
    fn from_str(spec: &str) -> Result<TopicSpec, ConfigError> {
        let (name, qos) = match spec.split_once(':') {
            None => (spec, Qos::Fifo),
            Some((name, "fifo")) => (name, Qos::Fifo),
            Some((name, "latest")) => (name, Qos::Latest),
            Some((_, other)) => {
                return Err(ConfigError::BadTopic {
                    spec: spec.to_owned(),
                    reason: format!("unknown QoS {other:?} (expected fifo or latest)"),
                })
            }
        };
        TopicSpec::new(name, qos).map_err(|e| match e {
            ConfigError::BadTopic { reason, .. } => ConfigError::BadTopic {
                spec: spec.to_owned(),
                reason,
            },
            other => other,
        })
    }
}

/// Parses a comma-separated topic list (`scan,pose:latest`); duplicates are refused.
pub fn parse_topics(list: &str) -> Result<Vec<TopicSpec>, ConfigError> {
    let mut out: Vec<TopicSpec> = Vec::new();
    for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let spec: TopicSpec = part.parse()?;
        if out.iter().any(|t| t.name == spec.name) {
            return Err(ConfigError::BadTopic {
                spec: part.to_owned(),
                reason: "listed twice".into(),
            });
        }
        out.push(spec);
    }
    if out.is_empty() {
        return Err(ConfigError::NoTopics);
    }
    Ok(out)
}

/// Checks a topic name with the Multi-Buffer's rules (1 to 200 of `A-Za-z0-9_-.`, not starting
/// with `.`), which also make it one valid Zenoh key chunk without wildcards.
pub fn check_topic(name: &str) -> Result<(), ConfigError> {
    let bad = |reason: &str| {
        Err(ConfigError::BadTopic {
            spec: name.to_owned(),
            reason: reason.to_owned(),
        })
    };
    if name.is_empty() || name.len() > 200 {
        return bad("must be 1 to 200 characters");
    }
    if name.starts_with('.') {
        return bad("must not start with '.'");
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
    {
        return bad("may contain only ASCII letters, digits, '_', '-' and '.'");
    }
    Ok(())
}

/// The keys of a deployment (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeySpace {
    prefix: String,
}

impl Default for KeySpace {
    fn default() -> KeySpace {
        KeySpace {
            prefix: DEFAULT_PREFIX.to_owned(),
        }
    }
}

impl KeySpace {
    /// A key space under `prefix` (one or more `/`-separated chunks, no wildcards, no `@`).
    pub fn new(prefix: &str) -> Result<KeySpace, ConfigError> {
        let bad = |reason: &str| {
            Err(ConfigError::BadPrefix {
                prefix: prefix.to_owned(),
                reason: reason.to_owned(),
            })
        };
        if prefix.is_empty() || prefix.split('/').any(|c| c.is_empty()) {
            return bad("chunks must not be empty");
        }
        if prefix.contains(['*', '$', '?', '#', '@']) {
            return bad("must not contain '*', '$', '?', '#' or '@'");
        }
        if let Err(e) = zenoh::key_expr::KeyExpr::try_from(prefix.to_owned()) {
            return bad(&e.to_string());
        }
        Ok(KeySpace {
            prefix: prefix.to_owned(),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The key of a topic's samples.
    pub fn data(&self, topic: &str) -> String {
        format!("{}/{topic}", self.prefix)
    }

    /// The key of a topic's stream description (queryable).
    pub fn info(&self, topic: &str) -> String {
        format!("{}/{topic}/@info", self.prefix)
    }

    /// The liveliness token of the `bridge out` serving a topic.
    pub fn token(&self, topic: &str) -> String {
        format!("{}/{topic}/@out", self.prefix)
    }

    /// The topic named by a liveliness token key, if it is one of this key space.
    pub fn topic_of_token<'k>(&self, key: &'k str) -> Option<&'k str> {
        key.strip_prefix(self.prefix.as_str())?
            .strip_prefix('/')?
            .strip_suffix("/@out")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_specs() {
        let t = parse_topics("scan, pose:latest,img:fifo").unwrap();
        assert_eq!(t[0], TopicSpec::new("scan", Qos::Fifo).unwrap());
        assert_eq!(t[1].qos, Qos::Latest);
        assert_eq!(t[2].qos, Qos::Fifo);
        assert!(parse_topics("a,a").is_err());
        assert!(parse_topics("a:sometimes").is_err());
        assert!(parse_topics("a/b").is_err());
        assert!(parse_topics("*").is_err());
        assert!(matches!(parse_topics(" , "), Err(ConfigError::NoTopics)));
    }

    #[test]
    fn keys() {
        let k = KeySpace::new("lab/cell1").unwrap();
        assert_eq!(k.data("scan"), "lab/cell1/scan");
        assert_eq!(k.info("scan"), "lab/cell1/scan/@info");
        assert_eq!(k.topic_of_token(&k.token("scan")), Some("scan"));
        assert_eq!(k.topic_of_token("other/scan/@out"), None);
        assert!(KeySpace::new("a/*").is_err());
        assert!(KeySpace::new("a//b").is_err());
        assert!(KeySpace::new("").is_err());
    }
}
