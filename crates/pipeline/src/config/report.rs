//! `[report]`: the HTML report and the model it shows.

use std::path::PathBuf;

use serde::Deserialize;

use super::errors::{ConfigError, Ctx, S};
use super::{App, NodeKind};

/// `[report]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawReport {
    out: S<String>,
    model: Option<S<String>>,
}

/// Validates `[report]` against the `apps`: the report file and the model file (the first
/// surface app's, `model.ply` unless `model` names it).
pub(super) fn validate(
    cx: &Ctx<'_>,
    raw: Option<&RawReport>,
    apps: &[App],
) -> Result<(Option<PathBuf>, Option<PathBuf>), ConfigError> {
    let (report, report_model) = match raw {
        Some(r) => {
            if !r.out.get_ref().ends_with(".html") {
                return Err(cx.err(r.out.span(), "report.out", "the report is an .html file"));
            }
            let model = match &r.model {
                Some(m) => {
                    if !apps.iter().any(|a| a.node == NodeKind::Surface) {
                        return Err(cx.err(m.span(), "report.model", "no surface app makes a model"));
                    }
                    Some(PathBuf::from(m.get_ref()))
                }
                None => apps
                    .iter()
                    .any(|a| a.node == NodeKind::Surface)
                    .then(|| PathBuf::from("model.ply")),
            };
            (Some(PathBuf::from(r.out.get_ref())), model)
        }
        None => (None, None),
    };
    Ok((report, report_model))
}
