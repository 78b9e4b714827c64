//! `[[sensors]]` with `driver = "rosbag"`: the bag's path is resolved against the pipeline
//! file's folder, and a `topics` table of several topics becomes one sensor (one driver, one
//! stream) per topic, named by its value: `topics = { "/scan" = "lms", "/tf" = "pose" }` gives
//! the streams `lms` and `pose`. Errors name the sensor's field as the rest of the file's do.

use std::path::Path;

use syncscan_sensors::bridge::drivers::rosbag;
use toml::Spanned;

use super::errors::{ConfigError, Ctx};
use super::sensors::RawSensor;

/// The sensors with every `rosbag` sensor's path resolved and its `topics` split, each with
/// the index of the `[[sensors]]` table it comes from.
pub(super) fn expand(cx: &Ctx<'_>, raw: &[RawSensor], base: &Path) -> Result<Vec<(usize, RawSensor)>, ConfigError> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, s) in raw.iter().enumerate() {
        let is_bag = s.driver.as_ref().is_some_and(|d| d.get_ref() == rosbag::ENTRY.name);
        let Some(params) = s.params.as_ref().filter(|_| is_bag) else {
            if is_bag {
                return Err(cx.err(
                    s.name.span(),
                    format!("sensors[{i}].params"),
                    "missing: a bag sensor needs params = { path = \"...\", topics = { \"/scan\" = \"lms\" } }",
                ));
            }
            out.push((i, s.clone()));
            continue;
        };
        let err = |field: &str, msg: String| cx.err(params.span(), format!("sensors[{i}].params.{field}"), msg);
        let mut table = params.get_ref().clone();
        match table.get("path") {
            Some(toml::Value::String(p)) => {
                let file = base.join(p);
                if !file.exists() {
                    return Err(err("path", format!("{}: no such bag", file.display())));
                }
                table.insert("path".into(), toml::Value::String(file.display().to_string()));
            }
            Some(_) => return Err(err("path", "a string: the bag file or ROS 2 bag folder".into())),
            None => return Err(err("path", "missing: the bag to play".into())),
        }
        let json = serde_json::to_value(&table).map_err(|e| err("topics", e.to_string()))?;
        let split = rosbag::split_topics(&json).map_err(|e| err("topics", e.to_string()))?;
        match split {
            Some(parts) if parts.len() > 1 || table.get("topic").is_none() => {
                for (stream, _) in parts {
                    let mut t = table.clone();
                    let topic = table
                        .get("topics")
                        .and_then(|v| v.as_table())
                        .and_then(|m| m.iter().find(|(_, v)| v.as_str() == Some(stream.as_str())))
                        .map(|(k, _)| k.clone())
                        .unwrap_or_default();
                    let mut one = toml::Table::new();
                    one.insert(topic, toml::Value::String(stream.clone()));
                    t.insert("topics".into(), toml::Value::Table(one));
                    let mut sensor = s.clone();
                    sensor.name = Spanned::new(params.span(), stream);
                    sensor.params = Some(Spanned::new(params.span(), t));
                    out.push((i, sensor));
                }
            }
            _ => {
                let mut sensor = s.clone();
                sensor.params = Some(Spanned::new(params.span(), table));
                out.push((i, sensor));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use crate::config::{Pipeline, SensorKind, Source};

    fn repo() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    fn pipeline(params: &str) -> String {
        format!(
            "[pipeline]\nname = \"bag\"\n\n[[sensors]]\nname = \"bag\"\ndriver = \"rosbag\"\nparams = {params}\n\n\
             [[apps]]\nname = \"surface\"\nnode = \"surface\"\ninputs = [ {{ topic = \"lms\", pattern = \"fifo\" }}, \
             {{ topic = \"pose\", pattern = \"fifo\" }} ]\n"
        )
    }

    const BAG: &str = "tests/data/laserscan/pushbroom.bag";

    #[test]
    fn topics_become_streams_with_their_kinds_and_the_path_is_resolved() {
        let file = repo().join("pipeline.toml");
        let text = pipeline(&format!(
            "{{ path = \"{BAG}\", topics = {{ \"/scan\" = \"lms\", \"/tf\" = \"pose\" }}, parent = \"odom\", child = \"laser\" }}"
        ));
        let p = Pipeline::parse(&file, &text).unwrap();
        let s: Vec<(&str, SensorKind)> = p.sensors.iter().map(|s| (s.name.as_str(), s.kind)).collect();
        assert_eq!(s, [("lms", SensorKind::Range), ("pose", SensorKind::Pose)]);
        let Source::Driver { driver, params } = &p.sensors[0].source else {
            panic!("not a driver")
        };
        assert_eq!(driver, "rosbag");
        assert_eq!(params["path"], repo().join(BAG).display().to_string());
        assert_eq!(params["topics"], serde_json::json!({ "/scan": "lms" }));
        assert_eq!(params["name"], "lms");
    }

    #[test]
    fn a_missing_bag_or_an_unknown_topic_is_named() {
        let file = repo().join("pipeline.toml");
        let e = Pipeline::parse(
            &file,
            &pipeline("{ path = \"nope.bag\", topics = { \"/scan\" = \"lms\", \"/tf\" = \"pose\" } }"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("sensors[0].params.path") && e.contains("nope.bag: no such bag"),
            "{e}"
        );
        let e = Pipeline::parse(
            &file,
            &pipeline(&format!(
                "{{ path = \"{BAG}\", topics = {{ \"/scna\" = \"lms\", \"/tf\" = \"pose\" }}, parent = \"odom\", child = \"laser\" }}"
            )),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("sensors[0].params") && e.contains("topic \"/scna\" is not in the bag") && e.contains("/scan"),
            "{e}"
        );
        // A tf topic without its frames.
        let e = Pipeline::parse(
            &file,
            &pipeline(&format!(
                "{{ path = \"{BAG}\", topics = {{ \"/scan\" = \"lms\", \"/tf\" = \"pose\" }} }}"
            )),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("a parent and a child frame"), "{e}");
        let e = Pipeline::parse(&file, &pipeline("{ topics = { \"/scan\" = \"lms\" } }"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("sensors[0].params.path") && e.contains("missing"), "{e}");
    }
}
