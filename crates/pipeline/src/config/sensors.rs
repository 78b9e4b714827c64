//! `[[sensors]]`: a driver of the protocol bridge's registry (built once here, so that its
//! parameters are checked and its kind known) or a replayed MCAP file.

use std::path::Path;
use std::sync::Arc;

use serde::Deserialize;
use syncscan_sensors::bridge::drivers;
use syncscan_sensors::bridge::DriverArgs;
use syncscan_sensors::sim::{Motion, SimWorld};

use super::errors::{positive_int, valid_name, ConfigError, Ctx, S};
use super::meta::Meta;
use super::{parse_motion, Sensor, SensorKind, Source};

/// One `[[sensors]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSensor {
    name: S<String>,
    driver: Option<S<String>>,
    params: Option<S<toml::Table>>,
    replay: Option<S<String>>,
    kind: Option<S<String>>,
    rate: Option<S<f64>>,
    slots: Option<S<i64>>,
}

/// Validates the `[[sensors]]`; `default_slots` is `[buffers] slots`, `base` the directory
/// replay files are relative to.
pub(super) fn validate(
    cx: &Ctx<'_>,
    raw: &[RawSensor],
    meta: &Meta,
    default_slots: u32,
    base: &Path,
) -> Result<Vec<Sensor>, ConfigError> {
    // Sensors: a world is built only if a driver needs one.
    let world: Option<Arc<SimWorld>> = if raw.iter().any(|s| s.driver.is_some()) {
        let motion_v = parse_motion(&meta.motion).unwrap_or(Motion::Sweep);
        Some(Arc::new(SimWorld::builtin(&meta.scene, motion_v, meta.seed).map_err(
            |e| cx.err(0..0, "pipeline.scene", format!("cannot build the simulated world: {e}")),
        )?))
    } else {
        None
    };
    let mut sensors = Vec::new();
    for (i, s) in raw.iter().enumerate() {
        let f = |k: &str| format!("sensors[{i}].{k}");
        let name = s.name.get_ref();
        if !valid_name(name) {
            return Err(cx.err(s.name.span(), f("name"), "use 1-64 of [A-Za-z0-9_.-]"));
        }
        if sensors.iter().any(|o: &Sensor| &o.name == name) {
            return Err(cx.err(s.name.span(), f("name"), format!("a second sensor named {name:?}")));
        }
        let slots = match &s.slots {
            Some(v) => {
                let n = positive_int(cx, v, &f("slots"), syncscan_shm::MAX_SLOTS as i64)?;
                if n < syncscan_shm::MIN_SLOTS {
                    return Err(cx.err(
                        v.span(),
                        f("slots"),
                        format!("must be at least {}", syncscan_shm::MIN_SLOTS),
                    ));
                }
                n
            }
            None => default_slots,
        };
        let (source, kind) = match (&s.driver, &s.replay) {
            (Some(_), Some(r)) => {
                return Err(cx.err(
                    r.span(),
                    f("replay"),
                    "a sensor has either a driver or a replay file, not both",
                ))
            }
            (None, None) => return Err(cx.err(s.name.span(), f("driver"), "missing: give a driver or a replay file")),
            (Some(d), None) => {
                if let Some(k) = &s.kind {
                    return Err(cx.err(
                        k.span(),
                        f("kind"),
                        "only replayed sensors declare a kind (a driver knows its own)",
                    ));
                }
                if let Some(r) = &s.rate {
                    return Err(cx.err(r.span(), f("rate"), "only replayed sensors have a rate"));
                }
                let driver = d.get_ref();
                if drivers::find(driver).is_none() {
                    let known: Vec<&str> = drivers::REGISTRY.iter().map(|e| e.name).collect();
                    return Err(cx.err(
                        d.span(),
                        f("driver"),
                        format!("no driver {driver:?} in the registry (known: {})", known.join(", ")),
                    ));
                }
                let mut params = match &s.params {
                    Some(p) => {
                        serde_json::to_value(p.get_ref()).map_err(|e| cx.err(p.span(), f("params"), e.to_string()))?
                    }
                    None => serde_json::Value::Null,
                };
                // The stream's name is the pipeline's sensor name.
                if let serde_json::Value::Object(m) = &mut params {
                    if m.contains_key("name") {
                        let span = s.params.as_ref().map_or(s.name.span(), |p| p.span());
                        return Err(cx.err(
                            span,
                            f("params.name"),
                            "the stream is named by sensors.name, not params.name",
                        ));
                    }
                    m.insert("name".into(), serde_json::Value::String(name.clone()));
                } else {
                    params = serde_json::json!({ "name": name });
                }
                let d_built = drivers::create(
                    driver,
                    &DriverArgs {
                        id: 1,
                        params: &params,
                        world: world.as_ref(),
                    },
                )
                .map_err(|e| {
                    let span = s.params.as_ref().map_or(d.span(), |p| p.span());
                    cx.err(span, f("params"), e.to_string())
                })?;
                let kind = d_built.describe().kind;
                (
                    Source::Driver {
                        driver: driver.clone(),
                        params,
                    },
                    kind,
                )
            }
            (None, Some(r)) => {
                if let Some(p) = &s.params {
                    return Err(cx.err(p.span(), f("params"), "a replayed sensor has no driver parameters"));
                }
                let Some(k) = &s.kind else {
                    return Err(cx.err(
                        r.span(),
                        f("kind"),
                        "missing: a replayed sensor declares its kind (range, pose or image)",
                    ));
                };
                let kind = SensorKind::from_name(k.get_ref()).ok_or_else(|| {
                    cx.err(
                        k.span(),
                        f("kind"),
                        format!("unknown kind {:?} (range, pose or image)", k.get_ref()),
                    )
                })?;
                let rate = s.rate.as_ref().map_or(Ok(1.0), |v| {
                    let x = *v.get_ref();
                    if x.is_finite() && x > 0.0 {
                        Ok(x)
                    } else {
                        Err(cx.err(v.span(), f("rate"), "must be a positive number"))
                    }
                })?;
                let file = base.join(r.get_ref());
                if !file.is_file() {
                    return Err(cx.err(r.span(), f("replay"), format!("no such file {}", file.display())));
                }
                (Source::Replay { file, rate }, kind)
            }
        };
        sensors.push(Sensor {
            name: name.clone(),
            source,
            kind,
            slots,
        });
    }
    Ok(sensors)
}
