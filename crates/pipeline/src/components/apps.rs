//! The applications of a run: one `syncscan node <node>` process (or, in-process, a thread) per
//! `[[apps]]`.

use std::sync::Arc;
use std::time::Duration;

use super::Plan;
use crate::config::{NodeKind, SensorKind};
use crate::files::model_path;
use crate::nodes::invocation::NodeInvocation;
use crate::nodes::{self, NodeCtx};
use crate::supervisor::{ComponentError, ComponentSpec, Launch, Stage, ThreadBody};

/// One component per app, in the pipeline's order.
pub(super) fn apps(plan: &Plan<'_>) -> Vec<ComponentSpec> {
    let (p, files) = (plan.p, &plan.files);
    let mut out = Vec::new();
    for app in &p.apps {
        let launch = match invocation(app, plan) {
            Ok(inv) if plan.in_process => {
                let c = plan.node_ctx(&app.name);
                let body: ThreadBody = Arc::new(move |stop| {
                    let c = NodeCtx { stop, ..c.clone() };
                    inv.run(&c).map_err(ComponentError::failed)
                });
                Launch::Thread(body)
            }
            Ok(inv) => {
                let mut a: Vec<String> = vec!["node".into(), inv.name().into()];
                a.extend(plan.common_args(&app.name));
                a.extend(inv.to_args());
                plan.process(a, None)
            }
            // The pipeline's validation makes this unreachable; should it not, the component
            // fails with the reason instead of the run panicking.
            Err(e) => {
                let e = Arc::new(e);
                let body: ThreadBody = Arc::new(move |_| Err(ComponentError::failed(e.to_string())));
                Launch::Thread(body)
            }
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

/// The node of `app` with its arguments, the same for a thread and a child process.
fn invocation(app: &crate::config::App, plan: &Plan<'_>) -> Result<NodeInvocation, nodes::NodeError> {
    let (p, files) = (plan.p, &plan.files);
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
    Ok(match app.node {
        NodeKind::Surface => {
            let model = model_path(p, files, &app.name);
            NodeInvocation::Surface(nodes::surface::SurfaceArgs {
                name: app.name.clone(),
                range: of(SensorKind::Range),
                pose: first(SensorKind::Pose)?,
                camera: of(SensorKind::Image).into_iter().next(),
                voxel: (app.voxel_mm * 1e-3) as f32,
                max_range: app.max_range_m as f32,
                mesh_capacity: p.mesh_capacity,
                checkpoint: Some(syncscan_apps::surface::checkpoint::path_for(&model)),
                out: Some(model),
                publish_interval: interval,
                drain: Duration::from_secs(5),
            })
        }
        NodeKind::Explore => NodeInvocation::Explore(nodes::explore::ExploreArgs {
            range: first(SensorKind::Range)?,
            pose: first(SensorKind::Pose)?,
            resolution_mm: app.resolution_mm,
            interval,
            max_points: app.max_points,
            candidates: 16,
            goal: app.goal.clone(),
        }),
        NodeKind::Recognize => NodeInvocation::Recognize(nodes::recognize::RecognizeArgs {
            range: first(SensorKind::Range)?,
            pose: first(SensorKind::Pose)?,
            interval,
            frames: 3,
        }),
        NodeKind::View => NodeInvocation::View(nodes::view::ViewArgs {
            inputs: app.inputs.iter().map(|i| (i.topic.clone(), i.pattern)).collect(),
            mesh: p.apps.iter().any(|x| x.node == NodeKind::Surface),
            interval,
            // A thread's status line would interleave with the run's own output.
            status: !plan.in_process,
            augment: match &app.augment {
                Some(cam) => Some(nodes::augment::AugmentArgs {
                    camera: cam.clone(),
                    pose: first(SensorKind::Pose)?,
                    png: Some(files.augmented_png()),
                }),
                None => None,
            },
        }),
    })
}
