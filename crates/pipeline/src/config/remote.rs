//! `[[remote]]`: Zenoh channels; `out` publishes local sensor streams, `in` writes remote
//! streams into local buffers (its topics become streams the apps may read).

use std::path::Path;

use serde::Deserialize;

use super::errors::{direction_and_topics, valid_name, ConfigError, Ctx, S};
use super::{Remote, Sensor, SensorKind};

/// One `[[remote]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRemote {
    direction: S<String>,
    topics: S<Vec<S<String>>>,
    kinds: Option<S<Vec<S<String>>>>,
    listen: Option<Vec<String>>,
    connect: Option<Vec<String>>,
    config: Option<S<String>>,
}

/// Validates the `[[remote]]` channels against the `sensors`; `base` is the directory
/// configuration files are relative to.
pub(super) fn validate(
    cx: &Ctx<'_>,
    raw: &[RawRemote],
    sensors: &[Sensor],
    base: &Path,
) -> Result<Vec<Remote>, ConfigError> {
    // Remote channels: `in` topics become streams.
    let mut remote = Vec::new();
    for (i, r) in raw.iter().enumerate() {
        let f = |k: &str| format!("remote[{i}].{k}");
        let outbound = direction_and_topics(cx, &format!("remote[{i}]"), &r.direction, &r.topics)?;
        let mut kinds = Vec::new();
        if outbound {
            if let Some(k) = &r.kinds {
                return Err(cx.err(k.span(), f("kinds"), "only `in` channels declare kinds"));
            }
            for (j, t) in r.topics.get_ref().iter().enumerate() {
                if !sensors.iter().any(|s| &s.name == t.get_ref()) {
                    return Err(cx.err(
                        t.span(),
                        format!("remote[{i}].topics[{j}]"),
                        format!("no sensor produces {:?}", t.get_ref()),
                    ));
                }
            }
        } else {
            let Some(k) = &r.kinds else {
                return Err(cx.err(
                    r.topics.span(),
                    f("kinds"),
                    "missing: an `in` channel declares the kind of each topic",
                ));
            };
            if k.get_ref().len() != r.topics.get_ref().len() {
                return Err(cx.err(k.span(), f("kinds"), "give one kind per topic"));
            }
            for (j, kk) in k.get_ref().iter().enumerate() {
                kinds.push(SensorKind::from_name(kk.get_ref()).ok_or_else(|| {
                    cx.err(
                        kk.span(),
                        format!("remote[{i}].kinds[{j}]"),
                        format!("unknown kind {:?} (range, pose or image)", kk.get_ref()),
                    )
                })?);
            }
            for (j, t) in r.topics.get_ref().iter().enumerate() {
                if !valid_name(t.get_ref()) {
                    return Err(cx.err(
                        t.span(),
                        format!("remote[{i}].topics[{j}]"),
                        "use 1-64 of [A-Za-z0-9_.-]",
                    ));
                }
                if sensors.iter().any(|s| &s.name == t.get_ref()) {
                    return Err(cx.err(
                        t.span(),
                        format!("remote[{i}].topics[{j}]"),
                        format!("{:?} is also a local sensor", t.get_ref()),
                    ));
                }
            }
        }
        if !outbound && r.connect.as_ref().is_none_or(|c| c.is_empty()) {
            return Err(cx.err(
                r.direction.span(),
                f("connect"),
                "missing: an `in` channel connects to a `bridge out`",
            ));
        }
        let config = match &r.config {
            Some(c) => {
                let p = base.join(c.get_ref());
                if !p.is_file() {
                    return Err(cx.err(c.span(), f("config"), format!("no such file {}", p.display())));
                }
                Some(p)
            }
            None => None,
        };
        remote.push(Remote {
            outbound,
            topics: r.topics.get_ref().iter().map(|t| t.get_ref().clone()).collect(),
            kinds,
            listen: r.listen.clone().unwrap_or_default(),
            connect: r.connect.clone().unwrap_or_default(),
            config,
        });
    }
    Ok(remote)
}
