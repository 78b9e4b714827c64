//! `[[ros]]`: live ROS 2 topics over rmw_zenoh (`syncscan bridge ros out|in`).
//!
//! ```toml
//! [[ros]]
//! direction = "out"                 # the pipeline's streams as ROS 2 topics
//! topics = ["lsp", "tracker:/robot/pose", "mesh"]   # STREAM or STREAM:ROS_NAME
//! latest = ["lsp"]                  # optional: newest entry only, best effort
//! connect = ["tcp/localhost:7447"]  # optional (rmw_zenoh's router by default)
//! domain = 0                        # optional, ROS_DOMAIN_ID
//! node = "syncscan"                 # optional, the ROS 2 node name
//!
//! [[ros]]
//! direction = "in"                  # ROS 2 topics as streams
//! topics = ["/odom_pose=robot"]     # ROS_TOPIC=STREAM
//! kinds = ["pose"]                  # one kind per topic (range, pose, image, imu, gnss)
//! max_points = 200000               # optional: points a cloud stream's slots hold at least
//! ```

use serde::Deserialize;
use syncscan_rosbag::export::default_ros_name;

use super::errors::{direction_and_topics, positive_int, valid_name, ConfigError, Ctx, S};
use super::SensorKind;

/// One `[[ros]]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRos {
    direction: S<String>,
    topics: S<Vec<S<String>>>,
    kinds: Option<S<Vec<S<String>>>>,
    latest: Option<Vec<S<String>>>,
    connect: Option<Vec<String>>,
    domain: Option<S<i64>>,
    node: Option<S<String>>,
    max_points: Option<S<i64>>,
}

/// A ROS 2 bridge of the pipeline.
#[derive(Clone, Debug, PartialEq)]
pub struct Ros {
    /// `out` (streams as ROS 2 topics) or `in` (ROS 2 topics as streams).
    pub outbound: bool,
    /// `out`: `(stream, ROS name)` (the ROS name empty: `rosbag export`'s name of the stream);
    /// `in`: `(stream, ROS topic)`.
    pub topics: Vec<(String, String)>,
    /// `in`: the kind of each stream.
    pub kinds: Vec<SensorKind>,
    /// `out`: streams read with a latest reader and published best effort.
    pub latest: Vec<String>,
    /// Endpoints to connect to (empty: `tcp/localhost:7447`).
    pub connect: Vec<String>,
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The node name.
    pub node: String,
    /// `in`: points a cloud stream's slots hold at least (0: twice the first cloud's).
    pub max_points: u32,
}

impl Ros {
    /// The arguments of its `syncscan bridge ros out|in` component in a run with topic prefix
    /// `prefix`, global time 0 at Unix `epoch_ns`, lasting `seconds`.
    pub fn bridge_args(&self, prefix: &str, epoch_ns: &str, seconds: f64) -> Vec<String> {
        let mut a: Vec<String> = vec![
            "bridge".into(),
            "ros".into(),
            if self.outbound { "out" } else { "in" }.into(),
        ];
        for c in &self.connect {
            a.extend(["--connect".into(), c.clone()]);
        }
        a.extend([
            "--domain".into(),
            self.domain.to_string(),
            "--node".into(),
            self.node.clone(),
            "--epoch-ns".into(),
            epoch_ns.to_string(),
            "--seconds".into(),
            seconds.to_string(),
        ]);
        for (stream, ros) in &self.topics {
            let topic = format!("{prefix}.{stream}");
            a.push(match (self.outbound, ros.is_empty()) {
                (true, true) => format!("{topic}:{}", default_ros_name(stream)),
                (true, false) => format!("{topic}:{ros}"),
                (false, _) => format!("{ros}={topic}"),
            });
        }
        for l in &self.latest {
            a.extend(["--latest".into(), format!("{prefix}.{l}")]);
        }
        if self.max_points > 0 {
            a.extend(["--max-points".into(), self.max_points.to_string()]);
        }
        a
    }
}

fn ros_name_ok(n: &str) -> bool {
    let Some(rest) = n.strip_prefix('/') else {
        return false;
    };
    !rest.is_empty()
        && rest.split('/').all(|t| {
            !t.is_empty()
                && !t.starts_with(|c: char| c.is_ascii_digit())
                && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
}

/// Validates the `[[ros]]` tables; `is_stream` says whether a stream exists (for `out`).
pub(super) fn validate(
    cx: &Ctx<'_>,
    raw: &[RawRos],
    is_stream: &dyn Fn(&str) -> bool,
) -> Result<Vec<Ros>, ConfigError> {
    let mut out = Vec::new();
    for (i, r) in raw.iter().enumerate() {
        let f = |k: &str| format!("ros[{i}].{k}");
        let outbound = direction_and_topics(cx, &format!("ros[{i}]"), &r.direction, &r.topics)?;
        let mut topics = Vec::new();
        for (j, t) in r.topics.get_ref().iter().enumerate() {
            let field = format!("ros[{i}].topics[{j}]");
            let (stream, ros) = if outbound {
                match t.get_ref().split_once(':') {
                    Some((s, n)) => (s.to_string(), n.to_string()),
                    None => (t.get_ref().clone(), String::new()),
                }
            } else {
                match t.get_ref().split_once('=') {
                    Some((n, s)) => (s.to_string(), n.to_string()),
                    None => return Err(cx.err(t.span(), field, "an `in` topic is ROS_TOPIC=STREAM")),
                }
            };
            if !valid_name(&stream) {
                return Err(cx.err(
                    t.span(),
                    field,
                    format!("stream {stream:?}: use 1-64 of [A-Za-z0-9_.-]"),
                ));
            }
            if (!outbound || !ros.is_empty()) && !ros_name_ok(&ros) {
                return Err(cx.err(
                    t.span(),
                    field,
                    format!("ROS name {ros:?}: / then tokens of [A-Za-z0-9_] (not starting with a digit)"),
                ));
            }
            if outbound && !is_stream(&stream) {
                return Err(cx.err(t.span(), field, format!("no sensor or app produces {stream:?}")));
            }
            if !outbound && is_stream(&stream) {
                return Err(cx.err(t.span(), field, format!("{stream:?} is also a local stream")));
            }
            topics.push((stream, ros));
        }
        let mut kinds = Vec::new();
        match (&r.kinds, outbound) {
            (Some(k), true) => return Err(cx.err(k.span(), f("kinds"), "only `in` bridges declare kinds")),
            (None, false) => {
                return Err(cx.err(
                    r.topics.span(),
                    f("kinds"),
                    "missing: an `in` bridge declares the kind of each topic",
                ))
            }
            (Some(k), false) => {
                if k.get_ref().len() != topics.len() {
                    return Err(cx.err(k.span(), f("kinds"), "give one kind per topic"));
                }
                for (j, kk) in k.get_ref().iter().enumerate() {
                    kinds.push(SensorKind::from_name(kk.get_ref()).ok_or_else(|| {
                        cx.err(
                            kk.span(),
                            format!("ros[{i}].kinds[{j}]"),
                            format!("unknown kind {:?} (range, pose, image, imu or gnss)", kk.get_ref()),
                        )
                    })?);
                }
            }
            (None, true) => {}
        }
        let mut latest = Vec::new();
        for (j, l) in r.latest.iter().flatten().enumerate() {
            if !outbound || !topics.iter().any(|(s, _)| s == l.get_ref()) {
                return Err(cx.err(
                    l.span(),
                    format!("ros[{i}].latest[{j}]"),
                    "name one of the topics of an `out` bridge",
                ));
            }
            latest.push(l.get_ref().clone());
        }
        let domain = match &r.domain {
            Some(d) => u32::try_from(*d.get_ref())
                .ok()
                .filter(|d| *d <= 232)
                .ok_or_else(|| cx.err(d.span(), f("domain"), "a ROS domain id is 0..=232"))?,
            None => 0,
        };
        let node = match &r.node {
            Some(n) => {
                let ok = !n.get_ref().is_empty() && n.get_ref().chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
                if !ok {
                    return Err(cx.err(n.span(), f("node"), "a node name is one token of [A-Za-z0-9_]"));
                }
                n.get_ref().clone()
            }
            None => "syncscan".into(),
        };
        let max_points = match &r.max_points {
            Some(m) if outbound => return Err(cx.err(m.span(), f("max_points"), "only `in` bridges size clouds")),
            Some(m) => positive_int(cx, m, &f("max_points"), i64::from(u32::MAX))?,
            None => 0,
        };
        out.push(Ros {
            outbound,
            max_points,
            topics,
            kinds,
            latest,
            connect: r.connect.clone().unwrap_or_default(),
            domain,
            node,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn parse(text: &str) -> Result<Vec<Ros>, ConfigError> {
        #[derive(Deserialize)]
        struct F {
            ros: Vec<RawRos>,
        }
        let f: F = toml::from_str(text).unwrap();
        let cx = Ctx {
            file: Path::new("t.toml"),
            text,
        };
        validate(&cx, &f.ros, &|s| s == "lsp" || s == "tracker")
    }

    #[test]
    fn out_and_in() {
        let r = parse(
            "[[ros]]\ndirection = \"out\"\ntopics = [\"lsp\", \"tracker:/robot/pose\"]\nlatest = [\"lsp\"]\n\n\
             [[ros]]\ndirection = \"in\"\ntopics = [\"/odom=robot\"]\nkinds = [\"pose\"]\ndomain = 3\nnode = \"n1\"\n\
             max_points = 5000\n",
        )
        .unwrap();
        assert!(r[0].outbound);
        assert_eq!(
            r[0].topics,
            vec![("lsp".into(), String::new()), ("tracker".into(), "/robot/pose".into())]
        );
        assert_eq!(r[0].latest, vec!["lsp".to_string()]);
        assert_eq!((r[1].outbound, r[1].domain, r[1].node.as_str()), (false, 3, "n1"));
        assert_eq!(r[1].topics, vec![("robot".into(), "/odom".into())]);
        assert_eq!(r[1].kinds, vec![SensorKind::Pose]);
        let a = r[0].bridge_args("p", "5", 10.0);
        assert_eq!(&a[..3], &["bridge", "ros", "out"]);
        assert!(
            a.contains(&"p.lsp:/lsp".to_string()) && a.contains(&"p.tracker:/robot/pose".to_string()),
            "{a:?}"
        );
        assert_eq!(a[a.len() - 2..], ["--latest".to_string(), "p.lsp".to_string()]);
        let a = r[1].bridge_args("p", "5", 10.0);
        assert!(a.contains(&"/odom=p.robot".to_string()), "{a:?}");
        assert_eq!(a[a.len() - 2..], ["--max-points".to_string(), "5000".to_string()]);
        assert_eq!(r[0].max_points, 0);
    }

    #[test]
    fn errors_name_the_field() {
        let cases = [
            ("[[ros]]\ndirection = \"up\"\ntopics = [\"lsp\"]\n", "ros[0].direction"),
            (
                "[[ros]]\ndirection = \"out\"\ntopics = [\"nope\"]\n",
                "ros[0].topics[0]",
            ),
            (
                "[[ros]]\ndirection = \"out\"\ntopics = [\"lsp:bad\"]\n",
                "ros[0].topics[0]",
            ),
            ("[[ros]]\ndirection = \"in\"\ntopics = [\"/a=b\"]\n", "ros[0].kinds"),
            (
                "[[ros]]\ndirection = \"in\"\ntopics = [\"a\"]\nkinds = [\"pose\"]\n",
                "ros[0].topics[0]",
            ),
            (
                "[[ros]]\ndirection = \"in\"\ntopics = [\"/a=lsp\"]\nkinds = [\"pose\"]\n",
                "ros[0].topics[0]",
            ),
            (
                "[[ros]]\ndirection = \"out\"\ntopics = [\"lsp\"]\ndomain = 999\n",
                "ros[0].domain",
            ),
            (
                "[[ros]]\ndirection = \"out\"\ntopics = [\"lsp\"]\nlatest = [\"x\"]\n",
                "ros[0].latest[0]",
            ),
            (
                "[[ros]]\ndirection = \"out\"\ntopics = [\"lsp\"]\nnode = \"a/b\"\n",
                "ros[0].node",
            ),
            (
                "[[ros]]\ndirection = \"out\"\ntopics = [\"lsp\"]\nmax_points = 10\n",
                "ros[0].max_points",
            ),
            (
                "[[ros]]\ndirection = \"in\"\ntopics = [\"/a=b\"]\nkinds = [\"range\"]\nmax_points = 0\n",
                "ros[0].max_points",
            ),
        ];
        for (text, field) in cases {
            let e = parse(text).unwrap_err();
            assert_eq!(e.field, field, "{text}: {e}");
        }
    }
}
