//! A node as a run starts it: its typed arguments, whether it runs as a thread of this process
//! or as a `syncscan node <kind>` child process.
//!
//! A run builds one [`NodeInvocation`] per application from the pipeline file. `--in-process`
//! runs call [`NodeInvocation::run`]; process runs pass [`NodeInvocation::to_args`] to the
//! `syncscan` executable, whose `node` command parses them back into the same arguments (the
//! CLI crate's tests round-trip every kind through its clap parser). The flags every node
//! takes (prefix, clock epoch, stats file, component name, trusted owners) are the run's, not
//! the node's, and are added by the caller.

use std::time::Duration;

use super::{explore, recognize, surface, view, NodeCtx, NodeError};

/// One application node with its arguments.
#[derive(Clone, Debug, PartialEq)]
pub enum NodeInvocation {
    /// Online surface reconstruction.
    Surface(surface::SurfaceArgs),
    /// Exploration (occupancy map, next-best view, optionally the closed loop).
    Explore(explore::ExploreArgs),
    /// Table-top recognition.
    Recognize(recognize::RecognizeArgs),
    /// A viewer (and the augmented live image).
    View(view::ViewArgs),
}

impl NodeInvocation {
    /// The node's name as `syncscan node <name>` takes it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Surface(_) => "surface",
            Self::Explore(_) => "explore",
            Self::Recognize(_) => "recognize",
            Self::View(_) => "view",
        }
    }

    /// The node's own flags, after `syncscan node <name>` and the common flags: every field of
    /// its arguments, defaults included, so that the child does not depend on the CLI's
    /// defaults. Values are written so that parsing them back gives the same arguments
    /// (lengths in the CLI's units at full precision, durations in whole milliseconds or
    /// seconds as the flag takes them; a mesh capacity is rounded up to whole MiB).
    pub fn to_args(&self) -> Vec<String> {
        let mut a: Vec<String> = Vec::new();
        let flag = |a: &mut Vec<String>, name: &str, value: String| {
            a.push(format!("--{name}"));
            a.push(value);
        };
        match self {
            Self::Surface(s) => {
                flag(&mut a, "name", s.name.clone());
                for r in &s.range {
                    flag(&mut a, "range", r.clone());
                }
                flag(&mut a, "pose", s.pose.clone());
                if let Some(c) = &s.camera {
                    flag(&mut a, "camera", c.clone());
                }
                // f32 metres through f64 millimetres: the f64 product holds the f32 exactly
                // enough that `(mm * 1e-3) as f32` gives it back.
                flag(&mut a, "voxel-mm", (f64::from(s.voxel) * 1e3).to_string());
                flag(&mut a, "max-range-m", f64::from(s.max_range).to_string());
                flag(
                    &mut a,
                    "mesh-capacity-mib",
                    s.mesh_capacity.div_ceil(1 << 20).max(1).to_string(),
                );
                if let Some(out) = &s.out {
                    flag(&mut a, "out", out.display().to_string());
                }
                flag(&mut a, "publish-ms", millis(s.publish_interval));
                flag(&mut a, "drain", s.drain.as_secs_f64().to_string());
                if let Some(c) = &s.checkpoint {
                    flag(&mut a, "checkpoint", c.display().to_string());
                }
            }
            Self::Explore(e) => {
                flag(&mut a, "range", e.range.clone());
                flag(&mut a, "pose", e.pose.clone());
                flag(&mut a, "resolution-mm", e.resolution_mm.to_string());
                flag(&mut a, "interval-ms", millis(e.interval));
                flag(&mut a, "max-points", e.max_points.to_string());
                flag(&mut a, "candidates", e.candidates.to_string());
                if let Some(g) = &e.goal {
                    flag(&mut a, "goal", g.clone());
                }
            }
            Self::Recognize(r) => {
                flag(&mut a, "range", r.range.clone());
                flag(&mut a, "pose", r.pose.clone());
                flag(&mut a, "interval-ms", millis(r.interval));
                flag(&mut a, "frames", r.frames.to_string());
            }
            Self::View(v) => {
                for (topic, pattern) in &v.inputs {
                    flag(&mut a, "input", format!("{topic}:{}", pattern.name()));
                }
                flag(&mut a, "interval-ms", millis(v.interval));
                if let Some(aug) = &v.augment {
                    flag(&mut a, "augment", aug.camera.clone());
                    flag(&mut a, "augment-pose", aug.pose.clone());
                    if let Some(png) = &aug.png {
                        flag(&mut a, "augment-png", png.display().to_string());
                    }
                }
                if v.mesh {
                    a.push("--mesh".into());
                }
                if !v.status {
                    a.push("--quiet".into());
                }
            }
        }
        a
    }

    /// Runs the node in this thread until `ctx`'s stop flag is set or its inputs end.
    pub fn run(&self, ctx: &NodeCtx) -> Result<(), NodeError> {
        match self {
            Self::Surface(a) => surface::run(a, ctx).map(|_| ()),
            Self::Explore(a) => explore::run(a, ctx).map(|_| ()),
            Self::Recognize(a) => recognize::run(a, ctx).map(|_| ()),
            Self::View(a) => view::run(a, ctx).map(|_| ()),
        }
    }
}

/// A duration as whole milliseconds (what the `--*-ms` flags take).
fn millis(d: Duration) -> String {
    d.as_millis().to_string()
}
