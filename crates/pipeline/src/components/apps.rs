//! The applications of a run: one `syncscan node <node>` process (or, in-process, a thread) per
//! `[[apps]]`.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use super::Plan;
use crate::config::{NodeKind, SensorKind};
use crate::files::model_path;
use crate::nodes::{self, NodeCtx};
use crate::supervisor::{ComponentError, ComponentSpec, Launch, Stage, ThreadBody};

/// One component per app, in the pipeline's order.
pub(super) fn apps(plan: &Plan<'_>) -> Vec<ComponentSpec> {
    let (p, files) = (plan.p, &plan.files);
    let mut out = Vec::new();
    for app in &p.apps {
        let of = |k: SensorKind| -> Vec<&str> {
            app.inputs
                .iter()
                .filter(|i| i.kind == k)
                .map(|i| i.topic.as_str())
                .collect()
        };
        let launch = if plan.in_process {
            let c = plan.node_ctx(&app.name);
            let app2 = app.clone();
            let model = model_path(p, files, &app.name);
            let mesh_capacity = p.mesh_capacity;
            let png = files.augmented_png();
            let body: ThreadBody = Arc::new(move |stop| {
                let c = NodeCtx { stop, ..c.clone() };
                run_app_in_process(&app2, &c, &model, &png, mesh_capacity).map_err(ComponentError::failed)
            });
            Launch::Thread(body)
        } else {
            let mut a: Vec<String> = vec!["node".into(), app.node.name().into()];
            a.extend(plan.common_args(&app.name));
            match app.node {
                NodeKind::Surface => {
                    a.extend(["--name".into(), app.name.clone()]);
                    for r in of(SensorKind::Range) {
                        a.extend(["--range".into(), r.into()]);
                    }
                    a.extend(["--pose".into(), of(SensorKind::Pose)[0].into()]);
                    if let Some(c) = of(SensorKind::Image).first() {
                        a.extend(["--camera".into(), (*c).into()]);
                    }
                    a.extend([
                        "--voxel-mm".into(),
                        app.voxel_mm.to_string(),
                        "--max-range-m".into(),
                        app.max_range_m.to_string(),
                        "--mesh-capacity-mib".into(),
                        (p.mesh_capacity >> 20).to_string(),
                        "--out".into(),
                        model_path(p, files, &app.name).display().to_string(),
                        "--publish-ms".into(),
                        app.interval_ms.to_string(),
                        "--checkpoint".into(),
                        syncscan_apps::surface::checkpoint::path_for(&model_path(p, files, &app.name))
                            .display()
                            .to_string(),
                    ]);
                }
                NodeKind::Explore | NodeKind::Recognize => {
                    a.extend([
                        "--range".into(),
                        of(SensorKind::Range)[0].into(),
                        "--pose".into(),
                        of(SensorKind::Pose)[0].into(),
                    ]);
                    a.extend(["--interval-ms".into(), app.interval_ms.to_string()]);
                    if app.node == NodeKind::Explore {
                        a.extend(["--resolution-mm".into(), app.resolution_mm.to_string()]);
                        a.extend(["--max-points".into(), app.max_points.to_string()]);
                        if let Some(g) = &app.goal {
                            a.extend(["--goal".into(), g.clone()]);
                        }
                    }
                }
                NodeKind::View => {
                    for i in &app.inputs {
                        a.extend(["--input".into(), format!("{}:{}", i.topic, i.pattern.name())]);
                    }
                    a.extend(["--interval-ms".into(), app.interval_ms.to_string()]);
                    if p.apps.iter().any(|x| x.node == NodeKind::Surface) {
                        a.push("--mesh".into());
                    }
                    if let Some(cam) = &app.augment {
                        a.extend([
                            "--augment".into(),
                            cam.clone(),
                            "--augment-pose".into(),
                            of(SensorKind::Pose)[0].into(),
                            "--augment-png".into(),
                            files.augmented_png().display().to_string(),
                        ]);
                    }
                }
            }
            plan.process(a, None)
        };
        out.push(ComponentSpec {
            name: app.name.clone(),
            launch,
            stage: Stage::App,
            max_restarts: app.restarts,
            log: Some(files.log(&app.name)),
        });
    }
    out
}

/// Runs one app in this process (for `--in-process`).
fn run_app_in_process(
    app: &crate::config::App,
    c: &NodeCtx,
    model: &Path,
    augmented_png: &Path,
    mesh_capacity: usize,
) -> Result<(), nodes::NodeError> {
    let of = |k: SensorKind| -> Vec<String> {
        app.inputs
            .iter()
            .filter(|i| i.kind == k)
            .map(|i| i.topic.clone())
            .collect()
    };
    let first = |k: SensorKind| {
        of(k)
            .into_iter()
            .next()
            .ok_or_else(|| nodes::NodeError::Config(format!("{}: no {} input", app.name, k.name())))
    };
    let interval = Duration::from_millis(app.interval_ms);
    match app.node {
        NodeKind::Surface => nodes::surface::run(
            &nodes::surface::SurfaceArgs {
                name: app.name.clone(),
                range: of(SensorKind::Range),
                pose: first(SensorKind::Pose)?,
                camera: of(SensorKind::Image).into_iter().next(),
                voxel: (app.voxel_mm * 1e-3) as f32,
                max_range: app.max_range_m as f32,
                mesh_capacity,
                out: Some(model.to_owned()),
                publish_interval: Duration::from_millis(app.interval_ms),
                drain: Duration::from_secs(5),
                checkpoint: Some(syncscan_apps::surface::checkpoint::path_for(model)),
            },
            c,
        )
        .map(|_| ()),
        NodeKind::Explore => nodes::explore::run(
            &nodes::explore::ExploreArgs {
                range: first(SensorKind::Range)?,
                pose: first(SensorKind::Pose)?,
                resolution: app.resolution_mm * 1e-3,
                interval,
                max_points: app.max_points,
                candidates: 16,
                goal: app.goal.clone(),
            },
            c,
        )
        .map(|_| ()),
        NodeKind::Recognize => nodes::recognize::run(
            &nodes::recognize::RecognizeArgs {
                range: first(SensorKind::Range)?,
                pose: first(SensorKind::Pose)?,
                interval,
                frames: 3,
            },
            c,
        )
        .map(|_| ()),
        NodeKind::View => nodes::view::run(
            &nodes::view::ViewArgs {
                inputs: app.inputs.iter().map(|i| (i.topic.clone(), i.pattern)).collect(),
                mesh: true,
                interval,
                status: false,
                augment: match &app.augment {
                    Some(cam) => Some(nodes::augment::AugmentArgs {
                        camera: cam.clone(),
                        pose: first(SensorKind::Pose)?,
                        png: Some(augmented_png.to_owned()),
                    }),
                    None => None,
                },
            },
            c,
        )
        .map(|_| ()),
    }
}
