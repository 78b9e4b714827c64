//! `[[apps]]`: application nodes, each input with the coupling pattern its node accepts for
//! that kind of stream.

use std::collections::BTreeMap;
use std::ops::Range;

use serde::Deserialize;

use super::errors::{positive_int, valid_name, ConfigError, Ctx, S};
use super::{App, Input, NodeKind, Pattern, SensorKind};

/// One input of an app.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInput {
    topic: S<String>,
    pattern: S<String>,
}

/// One `[[apps]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawApp {
    name: S<String>,
    node: S<String>,
    inputs: S<Vec<RawInput>>,
    voxel_mm: Option<S<f64>>,
    max_range_m: Option<S<f64>>,
    resolution_mm: Option<S<f64>>,
    max_points: Option<S<i64>>,
    interval_ms: Option<S<i64>>,
    restarts: Option<S<i64>>,
    goal: Option<S<String>>,
    augment: Option<S<String>>,
}

/// Whether a `surface` app is declared (it writes the stream `mesh`, which `[[ros]] direction =
/// "out"` may publish).
pub(super) fn declares_surface(raw: &[RawApp]) -> bool {
    raw.iter().any(|a| a.node.get_ref() == "surface")
}

/// Validates the `[[apps]]` against the `streams` the run has (sensors and `in` topics).
pub(super) fn validate(
    cx: &Ctx<'_>,
    raw: &[RawApp],
    streams: &BTreeMap<String, SensorKind>,
) -> Result<Vec<App>, ConfigError> {
    // Applications.
    let mut apps: Vec<App> = Vec::new();
    for (i, a) in raw.iter().enumerate() {
        let f = |k: &str| format!("apps[{i}].{k}");
        let name = a.name.get_ref();
        if !valid_name(name) {
            return Err(cx.err(a.name.span(), f("name"), "use 1-64 of [A-Za-z0-9_.-]"));
        }
        if apps.iter().any(|o| &o.name == name) || name == "bridge" || name == "record" {
            return Err(cx.err(
                a.name.span(),
                f("name"),
                format!("{name:?} is taken (app names are unique; bridge and record are reserved)"),
            ));
        }
        let node = NodeKind::parse(a.node.get_ref()).ok_or_else(|| {
            cx.err(
                a.node.span(),
                f("node"),
                format!(
                    "unknown node {:?} (surface, explore, recognize or view)",
                    a.node.get_ref()
                ),
            )
        })?;
        let mut inputs = Vec::new();
        for (j, inp) in a.inputs.get_ref().iter().enumerate() {
            let fi = |k: &str| format!("apps[{i}].inputs[{j}].{k}");
            let topic = inp.topic.get_ref();
            let Some(kind) = streams.get(topic).copied() else {
                let known: Vec<&str> = streams.keys().map(String::as_str).collect();
                return Err(cx.err(
                    inp.topic.span(),
                    fi("topic"),
                    format!("no sensor produces {topic:?} (streams: {})", known.join(", ")),
                ));
            };
            let pattern: Pattern = inp
                .pattern
                .get_ref()
                .parse()
                .map_err(|e: syncscan_shm::UnknownPattern| cx.err(inp.pattern.span(), fi("pattern"), e.to_string()))?;
            let ok = node.accepts(kind);
            if !ok.contains(&pattern) {
                let msg = if ok.is_empty() {
                    format!("the {} node does not read {} streams", node.name(), kind.name())
                } else {
                    let names: Vec<&str> = ok.iter().map(|p| p.name()).collect();
                    format!(
                        "the {} node reads {} streams with {} (not {})",
                        node.name(),
                        kind.name(),
                        names.join(" or "),
                        pattern.name()
                    )
                };
                return Err(cx.err(inp.pattern.span(), fi("pattern"), msg));
            }
            if inputs.iter().any(|x: &Input| &x.topic == topic) {
                return Err(cx.err(inp.topic.span(), fi("topic"), format!("{topic:?} is an input twice")));
            }
            inputs.push(Input {
                topic: topic.clone(),
                pattern,
                kind,
            });
        }
        let count = |k: SensorKind| inputs.iter().filter(|x| x.kind == k).count();
        let need = |cond: bool, what: &str| {
            if cond {
                Ok(())
            } else {
                Err(cx.err(
                    a.inputs.span(),
                    f("inputs"),
                    format!("the {} node needs {what}", node.name()),
                ))
            }
        };
        match node {
            NodeKind::Surface => {
                need(count(SensorKind::Range) >= 1, "at least one range input")?;
                need(count(SensorKind::Pose) == 1, "exactly one pose input")?;
                need(count(SensorKind::Image) <= 1, "at most one camera input")?;
            }
            NodeKind::Explore | NodeKind::Recognize => {
                need(count(SensorKind::Range) == 1, "exactly one range input")?;
                need(count(SensorKind::Pose) == 1, "exactly one pose input")?;
            }
            NodeKind::View => need(!inputs.is_empty(), "at least one input")?,
        }
        let float = |v: &Option<S<f64>>, k: &str, d: f64, lo: f64, hi: f64| -> Result<f64, ConfigError> {
            match v {
                None => Ok(d),
                Some(v) => {
                    let x = *v.get_ref();
                    if x.is_finite() && x >= lo && x <= hi {
                        Ok(x)
                    } else {
                        Err(cx.err(v.span(), f(k), format!("must lie in [{lo}, {hi}], got {x}")))
                    }
                }
            }
        };
        let only = |v: bool, span: Option<Range<usize>>, k: &str, nodes: &str| match (v, span) {
            (false, Some(s)) => Err(cx.err(s, f(k), format!("applies to {nodes} nodes only"))),
            _ => Ok(()),
        };
        only(
            node == NodeKind::Surface,
            a.voxel_mm.as_ref().map(|v| v.span()),
            "voxel_mm",
            "surface",
        )?;
        only(
            node == NodeKind::Surface,
            a.max_range_m.as_ref().map(|v| v.span()),
            "max_range_m",
            "surface",
        )?;
        only(
            node == NodeKind::Explore,
            a.resolution_mm.as_ref().map(|v| v.span()),
            "resolution_mm",
            "explore",
        )?;
        only(
            node == NodeKind::Explore,
            a.max_points.as_ref().map(|v| v.span()),
            "max_points",
            "explore",
        )?;
        let max_points = match &a.max_points {
            Some(v) => positive_int(cx, v, &f("max_points"), 10_000_000)? as usize,
            None => super::DEFAULT_EXPLORE_MAX_POINTS,
        };
        let voxel_mm = float(&a.voxel_mm, "voxel_mm", 4.0, 0.5, 100.0)?;
        let max_range_m = float(&a.max_range_m, "max_range_m", 3.0, 0.2, 1000.0)?;
        let resolution_mm = float(&a.resolution_mm, "resolution_mm", 20.0, 5.0, 500.0)?;
        let interval_ms = match &a.interval_ms {
            Some(v) => positive_int(cx, v, &f("interval_ms"), 60_000)? as u64,
            None => match node {
                NodeKind::View => 200,
                NodeKind::Explore | NodeKind::Recognize => 500,
                NodeKind::Surface => 50,
            },
        };
        let restarts = match &a.restarts {
            Some(v) if *v.get_ref() == 0 => 0,
            Some(v) => positive_int(cx, v, &f("restarts"), 100)?,
            None => 3,
        };
        let augment = match &a.augment {
            None => None,
            Some(c) => Some(
                check_augment(c.get_ref(), node, &inputs, streams)
                    .map_err(|m| cx.err(c.span(), f("augment"), m.to_string()))?,
            ),
        };
        apps.push(App {
            name: name.clone(),
            node,
            inputs,
            voxel_mm,
            max_range_m,
            resolution_mm,
            max_points,
            interval_ms,
            restarts,
            goal: match &a.goal {
                None => None,
                Some(g) => Some(
                    crate::nodes::explore_loop::check_goal(g.get_ref(), node == NodeKind::Explore, streams)
                        .map_err(|m| cx.err(g.span(), f("goal"), m.to_string()))?,
                ),
            },
            augment,
        });
    }
    Ok(apps)
}

/// Why a view app's `augment` was refused (config validation).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AugmentConfigError {
    /// The app is not a view node.
    #[error("applies to view nodes only")]
    NotView,
    /// The named stream is not one of the app's camera inputs.
    #[error("{0:?} is not a camera input of this app")]
    NotACameraInput(String),
    /// The app does not have exactly one pose input.
    #[error("needs exactly one pose input (the pose the camera is mounted on), the app has {0}")]
    PoseInputs(usize),
    /// A stream of the run already has the output's name.
    #[error("the output stream {0:?} is already a stream of the pipeline")]
    OutputTaken(&'static str),
}

/// Checks a view app's `augment` (the camera whose images get the model drawn in): a camera
/// input of the app, which also has exactly one pose input (the camera's mounting), and no
/// stream of the run is already called `augmented`.
fn check_augment(
    camera: &str,
    node: NodeKind,
    inputs: &[Input],
    streams: &BTreeMap<String, SensorKind>,
) -> Result<String, AugmentConfigError> {
    if node != NodeKind::View {
        return Err(AugmentConfigError::NotView);
    }
    if !inputs.iter().any(|i| i.topic == camera && i.kind == SensorKind::Image) {
        return Err(AugmentConfigError::NotACameraInput(camera.to_string()));
    }
    let poses = inputs.iter().filter(|i| i.kind == SensorKind::Pose).count();
    if poses != 1 {
        return Err(AugmentConfigError::PoseInputs(poses));
    }
    let out = crate::nodes::augment::AUGMENTED_STREAM;
    if streams.contains_key(out) {
        return Err(AugmentConfigError::OutputTaken(out));
    }
    Ok(camera.to_string())
}
