//! `[record]` (the recording, its topics and format) and `[live]` (the Foxglove live view the
//! recorder serves).

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;

use super::errors::{ConfigError, Ctx, S};
use super::{RecordFormat, RecordSpec, SensorKind};

/// `[record]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRecord {
    out: S<String>,
    topics: Option<S<Vec<S<String>>>>,
    format: Option<S<String>>,
}

/// `[live]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLive {
    addr: S<String>,
}

/// Validates `[record]` against the `streams` the run has.
pub(super) fn validate(
    cx: &Ctx<'_>,
    raw: Option<&RawRecord>,
    streams: &BTreeMap<String, SensorKind>,
) -> Result<Option<RecordSpec>, ConfigError> {
    let record = match raw {
        Some(r) => {
            let topics = match &r.topics {
                Some(ts) => {
                    let mut out = Vec::new();
                    for (j, t) in ts.get_ref().iter().enumerate() {
                        if !streams.contains_key(t.get_ref()) {
                            return Err(cx.err(
                                t.span(),
                                format!("record.topics[{j}]"),
                                format!("no sensor produces {:?}", t.get_ref()),
                            ));
                        }
                        out.push(t.get_ref().clone());
                    }
                    if out.is_empty() {
                        return Err(cx.err(
                            ts.span(),
                            "record.topics",
                            "list at least one topic (or leave it out to record every sensor)",
                        ));
                    }
                    out
                }
                None => streams.keys().cloned().collect(),
            };
            if !r.out.get_ref().ends_with(".mcap") {
                return Err(cx.err(r.out.span(), "record.out", "the recording is an .mcap file"));
            }
            let format = match &r.format {
                None => RecordFormat::Mcap,
                Some(f) => RecordFormat::from_name(f.get_ref()).ok_or_else(|| {
                    cx.err(
                        f.span(),
                        "record.format",
                        format!(
                            "unknown format {:?} (one of {})",
                            f.get_ref(),
                            RecordFormat::NAMES.join(", ")
                        ),
                    )
                })?,
            };
            Some(RecordSpec {
                out: PathBuf::from(r.out.get_ref()),
                topics,
                format,
            })
        }
        None => None,
    };
    Ok(record)
}

/// Validates `[live]`; it needs a `record`.
pub(super) fn validate_live(
    cx: &Ctx<'_>,
    raw: Option<&RawLive>,
    record: Option<&RecordSpec>,
) -> Result<Option<String>, ConfigError> {
    let live = match raw {
        Some(l) => {
            if l.addr.get_ref().parse::<std::net::SocketAddr>().is_err() {
                return Err(cx.err(
                    l.addr.span(),
                    "live.addr",
                    format!("{:?} is not HOST:PORT (e.g. 127.0.0.1:8765)", l.addr.get_ref()),
                ));
            }
            if record.is_none() {
                return Err(cx.err(
                    l.addr.span(),
                    "live",
                    "the live view is served by the recorder: add a [record] section",
                ));
            }
            Some(l.addr.get_ref().clone())
        }
        None => None,
    };
    Ok(live)
}
