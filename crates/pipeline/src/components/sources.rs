//! The sources of a run: the protocol bridge over the driver sensors, and one `syncscan replay
//! mcap` process per replayed sensor.

use std::sync::Arc;

use super::{Plan, SOURCE_RESTARTS};
use crate::config::Source;
use crate::nodes::{self, NodeCtx};
use crate::supervisor::{ComponentError, ComponentSpec, Launch, Stage, ThreadBody};

/// The bridge, if the pipeline has driver sensors.
pub(super) fn bridge(plan: &Plan<'_>) -> Option<ComponentSpec> {
    let p = plan.p;
    p.driver_sensors().next()?;
    let launch = if plan.in_process {
        let (pp, c) = (p.clone(), plan.node_ctx("bridge"));
        let body: ThreadBody = Arc::new(move |stop| {
            let c = NodeCtx { stop, ..c.clone() };
            nodes::bridge::run(&pp, &c).map(|_| ()).map_err(ComponentError::failed)
        });
        Launch::Thread(body)
    } else {
        let mut a = vec![
            "node".into(),
            "bridge".into(),
            "--pipeline".into(),
            plan.pipeline_file.display().to_string(),
        ];
        a.extend(plan.common_args("bridge"));
        a.extend(["--seconds".into(), p.seconds.to_string()]);
        plan.process(a, None)
    };
    Some(ComponentSpec {
        name: "bridge".into(),
        launch,
        stage: Stage::Source,
        max_restarts: SOURCE_RESTARTS,
        log: Some(plan.files.log("bridge")),
    })
}

/// One replay process per replayed sensor (`replay-<sensor>`), with its description topic.
pub(super) fn replays(plan: &Plan<'_>) -> Vec<ComponentSpec> {
    let mut out = Vec::new();
    for s in &plan.p.sensors {
        if let Source::Replay { file, rate } = &s.source {
            let name = format!("replay-{}", s.name);
            let a = vec![
                "replay".into(),
                "mcap".into(),
                file.display().to_string(),
                "--rate".into(),
                rate.to_string(),
                "--topic".into(),
                s.name.clone(),
                "--topic".into(),
                syncscan_core::info_topic(&s.name),
                "--prefix".into(),
                format!("{}.", plan.prefix),
                "--start-delay".into(),
                plan.lead.as_secs_f64().to_string(),
                "--json".into(),
            ];
            out.push(ComponentSpec {
                name: name.clone(),
                launch: plan.process(a, Some(plan.files.stats(&name))),
                stage: Stage::Source,
                max_restarts: 0,
                log: Some(plan.files.log(&name)),
            });
        }
    }
    out
}
