//! The sources of a run: the protocol bridge over the driver sensors, and one `syncscan replay
//! mcap` process per replayed sensor.

use std::sync::Arc;

use super::{Plan, SOURCE_RESTARTS};
use crate::config::{Pattern, Pipeline, Source};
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
    let p = plan.p;
    // Every replay waits, before its first entry, for the lossless readers of every replayed
    // stream (a fifo reader gets only what is published after it attached): they start together
    // once the apps, the recorder and the outbound channels are there.
    let wait_readers: Vec<String> = p
        .sensors
        .iter()
        .filter(|s| matches!(s.source, Source::Replay { .. }))
        .filter_map(|s| {
            let n = lossless_readers(p, &s.name);
            (n > 0).then(|| format!("{}.{}={n}", plan.prefix, s.name))
        })
        .flat_map(|w| ["--wait-readers".to_string(), w])
        .collect();
    let mut out = Vec::new();
    for s in &p.sensors {
        if let Source::Replay { file, rate } = &s.source {
            let name = format!("replay-{}", s.name);
            let mut a = vec![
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
                // The first recorded entry plays at global time 0 (the readers attach during
                // the run's lead) or once they are all there: one timeline for every replayed
                // stream, whichever process starts first.
                "--epoch-ns".into(),
                plan.clock.epoch_ns.to_string(),
                "--json".into(),
            ];
            a.extend(wait_readers.iter().cloned());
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

/// How many lossless (fifo or sync) readers the components of a run of `p` open on stream
/// `stream`: the apps' fifo and sync inputs, the recorder, the outbound remote channels.
pub fn lossless_readers(p: &Pipeline, stream: &str) -> usize {
    let apps = p
        .apps
        .iter()
        .flat_map(|a| &a.inputs)
        .filter(|i| i.topic == stream && matches!(i.pattern, Pattern::Fifo | Pattern::Sync))
        .count();
    let recorder = p.record.as_ref().is_some_and(|r| r.topics.iter().any(|t| t == stream));
    let remotes = p
        .remote
        .iter()
        .filter(|r| r.outbound && r.topics.iter().any(|t| t == stream))
        .count();
    apps + usize::from(recorder) + remotes
}
