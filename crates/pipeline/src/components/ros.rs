//! The ROS 2 bridges of a run: one `syncscan bridge ros out|in` process per `[[ros]]`.

use super::Plan;
use crate::supervisor::{ComponentSpec, Stage};

/// The bridges (`ros-<k>`): an outbound one follows the run (recorder stage), an inbound one
/// is a source of its own. Both get the run's epoch, so ROS stamps and global stamps agree.
pub(super) fn bridges(plan: &Plan<'_>) -> Vec<ComponentSpec> {
    let p = plan.p;
    // A run's clock is real time; a virtual clock (tests) counts from 0, its epoch.
    let epoch = plan.clock.epoch_ns().unwrap_or(0).to_string();
    let seconds = p.seconds + plan.lead.as_secs_f64() + 5.0;
    let mut out = Vec::new();
    for (k, r) in p.ros.iter().enumerate() {
        let name = format!("ros-{k}");
        let mut a = r.bridge_args(plan.prefix, &epoch, seconds);
        if r.outbound {
            a.extend(plan.trust_args());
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
