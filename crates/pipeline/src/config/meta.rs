//! `[pipeline]`: the run's name, topic prefix, length and simulated world.

use serde::Deserialize;

use super::errors::{valid_name, ConfigError, Ctx, S};
use super::parse_motion;

/// `[pipeline]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMeta {
    name: Option<S<String>>,
    prefix: Option<S<String>>,
    seconds: Option<S<f64>>,
    warmup: Option<S<f64>>,
    scene: Option<S<String>>,
    motion: Option<S<String>>,
    seed: Option<S<i64>>,
}

/// `[pipeline]`, validated, with its defaults.
pub(super) struct Meta {
    /// The pipeline's name.
    pub(super) name: String,
    /// Fixed topic prefix.
    pub(super) prefix: Option<String>,
    /// Run length, s.
    pub(super) seconds: f64,
    /// Stamp statistics skip this many seconds at the start.
    pub(super) warmup: f64,
    /// Seed of the simulation.
    pub(super) seed: u64,
    /// The simulated world's built-in scene.
    pub(super) scene: String,
    /// What moves the rig.
    pub(super) motion: String,
}

/// Validates `[pipeline]` (absent: every default).
pub(super) fn validate(cx: &Ctx<'_>, meta: Option<&RawMeta>) -> Result<Meta, ConfigError> {
    let pick = |o: Option<&S<String>>, d: &str| o.map_or(d.to_string(), |s| s.get_ref().clone());
    let name = pick(meta.and_then(|m| m.name.as_ref()), "pipeline");
    let mut seconds = 20.0;
    let mut warmup = 2.0;
    let mut seed = 1u64;
    let mut scene = "object".to_string();
    let mut motion = "sweep".to_string();
    if let Some(m) = meta {
        if let Some(n) = &m.name {
            if !valid_name(n.get_ref()) {
                return Err(cx.err(n.span(), "pipeline.name", "use 1-64 of [A-Za-z0-9_.-]"));
            }
        }
        if let Some(p) = &m.prefix {
            if !valid_name(p.get_ref()) {
                return Err(cx.err(p.span(), "pipeline.prefix", "use 1-64 of [A-Za-z0-9_.-]"));
            }
        }
        if let Some(s) = &m.seconds {
            seconds = *s.get_ref();
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 86_400.0) {
                return Err(cx.err(
                    s.span(),
                    "pipeline.seconds",
                    "must be a positive number of seconds, at most a day",
                ));
            }
        }
        if let Some(w) = &m.warmup {
            warmup = *w.get_ref();
            if !(warmup.is_finite() && warmup >= 0.0 && warmup < seconds) {
                return Err(cx.err(
                    w.span(),
                    "pipeline.warmup",
                    "must be at least 0 and shorter than pipeline.seconds",
                ));
            }
        }
        if let Some(s) = &m.seed {
            if *s.get_ref() < 0 {
                return Err(cx.err(s.span(), "pipeline.seed", "must not be negative"));
            }
            seed = *s.get_ref() as u64;
        }
        if let Some(s) = &m.scene {
            if syncscan_scene::Scene::builtin(s.get_ref()).is_err() {
                return Err(cx.err(
                    s.span(),
                    "pipeline.scene",
                    format!("no built-in scene {:?} (object, tabletop, workcell)", s.get_ref()),
                ));
            }
            scene = s.get_ref().clone();
        }
        if let Some(s) = &m.motion {
            if parse_motion(s.get_ref()).is_none() {
                return Err(cx.err(
                    s.span(),
                    "pipeline.motion",
                    format!("unknown motion {:?} (sweep or robot)", s.get_ref()),
                ));
            }
            motion = s.get_ref().clone();
        }
    }
    Ok(Meta {
        name,
        prefix: meta.and_then(|m| m.prefix.as_ref()).map(|p| p.get_ref().clone()),
        seconds,
        warmup,
        seed,
        scene,
        motion,
    })
}
