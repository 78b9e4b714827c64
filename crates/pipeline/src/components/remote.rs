//! The remote channels of a run: one `syncscan bridge out|in` process per `[[remote]]`.

use super::Plan;
use crate::supervisor::{ComponentSpec, Stage};

/// The channels (`remote-<k>`): an outbound one follows the run (recorder stage), an inbound
/// one is a source of its own.
pub(super) fn channels(plan: &Plan<'_>) -> Vec<ComponentSpec> {
    let p = plan.p;
    let mut out = Vec::new();
    for (k, r) in p.remote.iter().enumerate() {
        let name = format!("remote-{k}");
        let mut a: Vec<String> = vec!["bridge".into(), if r.outbound { "out" } else { "in" }.into()];
        // Each stream travels with its sensor description (`<topic>.info`, newest only).
        let topics: Vec<String> = r
            .topics
            .iter()
            .map(|t| {
                if r.outbound {
                    format!("{}.{t}", plan.prefix)
                } else {
                    t.clone()
                }
            })
            .flat_map(|t| [format!("{t}:fifo"), format!("{t}.info:latest")])
            .collect();
        a.extend(["--topics".into(), topics.join(",")]);
        a.extend([
            "--seconds".into(),
            (p.seconds + plan.lead.as_secs_f64() + 5.0).to_string(),
        ]);
        for l in &r.listen {
            a.extend(["--listen".into(), l.clone()]);
        }
        for c in &r.connect {
            a.extend(["--connect".into(), c.clone()]);
        }
        if let Some(c) = &r.config {
            a.extend(["--config".into(), c.display().to_string()]);
        }
        if !r.outbound {
            a.extend(["--local-prefix".into(), format!("{}.", plan.prefix)]);
        }
        a.extend(["--stats".into(), plan.files.stats(&name).display().to_string()]);
        if r.outbound {
            a.extend(plan.trust_args());
            // Named fifo readers: a restarted channel resumes after what it forwarded.
            a.extend(["--component".into(), name.clone()]);
        }
        out.push(ComponentSpec {
            name: name.clone(),
            launch: plan.process(a, None),
            stage: if r.outbound { Stage::Recorder } else { Stage::Source },
            max_restarts: 3,
            log: Some(plan.files.log(&name)),
        });
    }
    out
}
