//! Validation: the examples are valid, and every kind of mistake is an error naming the line,
//! the column and the field.

use super::*;

fn parse(text: &str) -> Result<Pipeline, ConfigError> {
    Pipeline::parse(Path::new("test.toml"), text)
}

/// The error of `text`, which must fail.
fn err(text: &str) -> ConfigError {
    match parse(text) {
        Ok(p) => panic!("expected an error, got {p:?}"),
        Err(e) => e,
    }
}

/// 1-based line of the first line of `text` containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).expect("needle in text") + 1
}

const SMALL: &str = r#"
[pipeline]
name = "small"
seconds = 3.0

[[sensors]]
name = "lsp"
driver = "sim_lsp"

[[sensors]]
name = "tracker"
driver = "sim_tracker"

[[apps]]
name = "surface"
node = "surface"
inputs = [
  { topic = "lsp", pattern = "fifo" },
  { topic = "tracker", pattern = "fifo" },
]
"#;

#[test]
fn examples_are_valid() {
    let p = parse(MODELLER_TOML).unwrap();
    assert_eq!(p.name, "modeller");
    let names: Vec<&str> = p.sensors.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["lsp", "stereo", "rgb", "tracker"]);
    let kinds: Vec<SensorKind> = p.sensors.iter().map(|s| s.kind).collect();
    assert_eq!(
        kinds,
        [
            SensorKind::Range,
            SensorKind::Range,
            SensorKind::Image,
            SensorKind::Pose
        ]
    );
    assert_eq!(p.sensors[0].slots, 256);
    assert_eq!(p.sensors[1].slots, 16);
    let nodes: Vec<NodeKind> = p.apps.iter().map(|a| a.node).collect();
    assert_eq!(nodes, [NodeKind::Surface, NodeKind::View, NodeKind::Explore]);
    assert_eq!(p.apps[0].inputs[3].pattern, Pattern::Latest);
    assert_eq!(p.record.as_ref().unwrap().topics.len(), 4);
    assert_eq!(p.report_model.as_deref(), Some(Path::new("model.ply")));
    // The stream is named by the pipeline, whatever the driver's default.
    let Source::Driver { params, .. } = &p.sensors[1].source else {
        panic!()
    };
    assert_eq!(params["name"], "stereo");
    assert_eq!(params["width"], 320);
    let tabletop = include_str!("../../../../examples/tabletop.toml");
    let t = parse(tabletop).unwrap();
    assert_eq!(t.scene, "tabletop");
    assert_eq!(t.apps[0].node, NodeKind::Recognize);
    assert_eq!(parse(SMALL).unwrap().seconds, 3.0);
}

#[test]
fn unknown_fields_name_their_line_and_field() {
    let text = SMALL.replace("driver = \"sim_lsp\"", "drivr = \"sim_lsp\"");
    let e = err(&text);
    assert_eq!(e.line, line_of(&text, "drivr"), "{e}");
    assert_eq!(e.field, "sensors[0].drivr", "{e}");
    assert!(e.message.contains("unknown field"), "{e}");
    assert!(e.to_string().starts_with(&format!("test.toml:{}:", e.line)), "{e}");

    let text = SMALL.replace("seconds = 3.0", "seconds = 3.0\ncolour = \"red\"");
    let e = err(&text);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&text, "colour"), "pipeline.colour"),
        "{e}"
    );
    // In the second sensor, and in a sub-table of it.
    let text = SMALL.replace("driver = \"sim_tracker\"", "driver = \"sim_tracker\"\nrate_hz = 5");
    let e = err(&text);
    assert_eq!(e.field, "sensors[1].rate_hz", "{e}");
    let text = format!("{SMALL}\n[buffers]\nslot = 4\n");
    assert_eq!(err(&text).field, "buffers.slot");
}

#[test]
fn an_app_reading_a_topic_no_sensor_produces() {
    let text = SMALL.replace(
        "{ topic = \"lsp\", pattern = \"fifo\" }",
        "{ topic = \"lps\", pattern = \"fifo\" }",
    );
    let e = err(&text);
    assert_eq!(e.line, line_of(&text, "lps"), "{e}");
    assert_eq!(e.field, "apps[0].inputs[0].topic");
    assert!(e.message.contains("no sensor produces \"lps\""), "{e}");
    assert!(e.message.contains("lsp, tracker"), "{e}");
}

#[test]
fn wrong_patterns_for_a_node() {
    let text = SMALL.replace(
        "{ topic = \"lsp\", pattern = \"fifo\" }",
        "{ topic = \"lsp\", pattern = \"latest\" }",
    );
    let e = err(&text);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&text, "\"latest\""), "apps[0].inputs[0].pattern"),
        "{e}"
    );
    assert!(e.message.contains("reads range streams with fifo"), "{e}");
    let text = SMALL.replace(
        "pattern = \"fifo\" },\n  { topic = \"tracker\"",
        "pattern = \"fast\" },\n  { topic = \"tracker\"",
    );
    let e = err(&text);
    assert!(e.message.contains("unknown pattern \"fast\""), "{e}");
    assert_eq!(e.line, line_of(&text, "fast"));
}

#[test]
fn unknown_drivers_and_bad_parameters() {
    let text = SMALL.replace("driver = \"sim_lsp\"", "driver = \"sim_laser\"");
    let e = err(&text);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&text, "sim_laser"), "sensors[0].driver"),
        "{e}"
    );
    assert!(e.message.contains("known: sim_lsp"), "{e}");
    let text = SMALL.replace("driver = \"sim_lsp\"", "driver = \"sim_lsp\"\nparams = { columns = 0 }");
    let e = err(&text);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&text, "columns"), "sensors[0].params"),
        "{e}"
    );
    assert!(e.message.contains("columns"), "{e}");
    let text = SMALL.replace(
        "driver = \"sim_lsp\"",
        "driver = \"sim_lsp\"\nparams = { colums = 100 }",
    );
    let e = err(&text);
    assert!(e.message.contains("colums"), "{e}");
}

#[test]
fn bad_values_and_types() {
    let e = err(&SMALL.replace("seconds = 3.0", "seconds = -1.0"));
    assert_eq!((e.line, e.field.as_str()), (4, "pipeline.seconds"), "{e}");
    let e = err(&SMALL.replace("seconds = 3.0", "seconds = \"long\""));
    assert_eq!(e.line, 4, "{e}");
    assert!(e.message.contains("invalid type"), "{e}");
    let e = err(&SMALL.replace("name = \"small\"", "name = \"small\"\nscene = \"moon\""));
    assert_eq!((e.line, e.field.as_str()), (4, "pipeline.scene"), "{e}");
    let text = SMALL.replace("node = \"surface\"", "node = \"mesher\"");
    let e = err(&text);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&text, "mesher"), "apps[0].node"),
        "{e}"
    );
    let text = SMALL.replace("name = \"tracker\"", "name = \"lsp\"");
    let e = err(&text);
    assert!(e.message.contains("a second sensor named"), "{e}");
    let e = err(&SMALL.replace("name = \"small\"", "name = \"small\"\nprefix = \"a b\""));
    assert_eq!((e.line, e.field.as_str()), (4, "pipeline.prefix"), "{e}");
    assert_eq!(
        parse(&SMALL.replace("name = \"small\"", "name = \"small\"\nprefix = \"lab\""))
            .unwrap()
            .prefix
            .as_deref(),
        Some("lab")
    );
    let e = err("[pipeline\nname = 1");
    assert_eq!(e.line, 1, "{e}");
}

#[test]
fn the_surface_range_limit_is_checked_and_surface_only() {
    let p = parse(SMALL).unwrap();
    assert_eq!(p.apps[0].max_range_m, 3.0);
    let text = SMALL.replace("node = \"surface\"", "node = \"surface\"\nmax_range_m = 25.0");
    assert_eq!(parse(&text).unwrap().apps[0].max_range_m, 25.0);
    let text = SMALL.replace("node = \"surface\"", "node = \"surface\"\nmax_range_m = 0.05");
    let e = err(&text);
    assert_eq!(
        (e.line, e.field.as_str()),
        (line_of(&text, "max_range_m"), "apps[0].max_range_m"),
        "{e}"
    );
    assert!(e.message.contains("must lie in"), "{e}");
    let text = SMALL
        .replace("node = \"surface\"", "node = \"explore\"\nmax_range_m = 25.0")
        .replace("pattern = \"fifo\"", "pattern = \"latest\"");
    let e = err(&text);
    assert!(e.message.contains("applies to surface nodes only"), "{e}");
}

#[test]
fn structural_rules() {
    // A surface node without a pose.
    let text = SMALL.replace("  { topic = \"tracker\", pattern = \"fifo\" },\n", "");
    let e = err(&text);
    assert_eq!(e.field, "apps[0].inputs");
    assert!(e.message.contains("exactly one pose input"), "{e}");
    // Recording a stream that does not exist; live without a recorder.
    let e = err(&format!(
        "{SMALL}\n[record]\nout = \"r.mcap\"\ntopics = [\"lsp\", \"rgb\"]\n"
    ));
    assert_eq!(e.field, "record.topics[1]", "{e}");
    let e = err(&format!("{SMALL}\n[live]\naddr = \"127.0.0.1:8765\"\n"));
    assert_eq!(e.field, "live", "{e}");
    let e = err(&format!(
        "{SMALL}\n[record]\nout = \"r.mcap\"\n[live]\naddr = \"localhost\"\n"
    ));
    assert_eq!(e.field, "live.addr", "{e}");
    // Remote channels.
    let e = err(&format!(
        "{SMALL}\n[[remote]]\ndirection = \"out\"\ntopics = [\"stereo\"]\n"
    ));
    assert_eq!(e.field, "remote[0].topics[0]", "{e}");
    let e = err(&format!(
        "{SMALL}\n[[remote]]\ndirection = \"in\"\ntopics = [\"far\"]\nconnect = [\"tcp/10.0.0.1:7447\"]\n"
    ));
    assert_eq!(e.field, "remote[0].kinds", "{e}");
    let ok = parse(&format!(
        "{SMALL}\n[[remote]]\ndirection = \"in\"\ntopics = [\"far\"]\nkinds = [\"range\"]\nconnect = [\"tcp/10.0.0.1:7447\"]\n"
    ))
    .unwrap();
    assert!(ok.streams().contains(&("far".to_string(), SensorKind::Range)));
    // A replayed sensor needs a file that exists and a kind.
    let e = err(&SMALL.replace("driver = \"sim_lsp\"", "replay = \"nope.mcap\"\nkind = \"range\""));
    assert_eq!(e.field, "sensors[0].replay", "{e}");
    let e = err(&SMALL.replace("driver = \"sim_lsp\"", "replay = \"nope.mcap\""));
    assert_eq!(e.field, "sensors[0].kind", "{e}");
}

#[test]
fn table_paths_of_offsets() {
    let text =
        "[pipeline]\nname = \"x\"\n[[sensors]]\nname = \"a\"\n[[sensors]]\nname = \"b\"\n[sensors.params]\nf = 1\n";
    assert_eq!(table_path(text, 0), "pipeline");
    assert_eq!(table_path(text, text.find("\"a\"").unwrap()), "sensors[0]");
    assert_eq!(table_path(text, text.find("\"b\"").unwrap()), "sensors[1]");
    assert_eq!(table_path(text, text.find("f = 1").unwrap()), "sensors[1].params");
}

#[test]
fn line_and_column_of_offsets() {
    assert_eq!(line_col("ab\ncd\n", 0), (1, 1));
    assert_eq!(line_col("ab\ncd\n", 4), (2, 2));
    assert_eq!(line_col("ab", 99), (1, 3));
}

#[test]
fn buffers_trust_uids_are_parsed_and_checked() {
    assert!(parse(SMALL).unwrap().trust_uids.is_empty());
    let text = format!("{SMALL}\n[buffers]\ntrust_uids = [1000, 65534, 1000]\n");
    assert_eq!(parse(&text).unwrap().trust_uids, vec![1000, 65534]);
    let text = format!("{SMALL}\n[buffers]\ntrust_uids = [-1]\n");
    let e = err(&text);
    assert_eq!(
        (e.field.as_str(), e.line),
        ("buffers.trust_uids", line_of(&text, "trust_uids")),
        "{e}"
    );
    let text = format!("{SMALL}\n[buffers]\ntrust_uids = [1, 2, 3, 4, 5, 6, 7, 8, 9]\n");
    assert_eq!(err(&text).field, "buffers.trust_uids");
}

#[test]
fn record_format_is_mcap_by_default_and_ros2_on_request() {
    let p = parse(&format!("{SMALL}\n[record]\nout = \"r.mcap\"\n")).unwrap();
    assert_eq!(p.record.as_ref().unwrap().format, RecordFormat::Mcap);
    let p = parse(&format!("{SMALL}\n[record]\nout = \"r.mcap\"\nformat = \"ros2\"\n")).unwrap();
    assert_eq!(p.record.as_ref().unwrap().format, RecordFormat::Ros2);
    let text = format!("{SMALL}\n[record]\nout = \"r.mcap\"\nformat = \"bag\"\n");
    let e = err(&text);
    assert_eq!(e.field, "record.format", "{e}");
    assert_eq!(e.line, line_of(&text, "format = \"bag\""), "{e}");
    assert!(e.message.contains("\"bag\"") && e.message.contains("mcap, ros2"), "{e}");
}

#[test]
fn augment_names_a_camera_input_of_a_view_app_with_one_pose() {
    let p = parse(MODELLER_TOML).unwrap();
    let view = p.apps.iter().find(|a| a.node == NodeKind::View).unwrap();
    assert_eq!(view.augment.as_deref(), Some("rgb"));
    assert!(p
        .apps
        .iter()
        .filter(|a| a.node != NodeKind::View)
        .all(|a| a.augment.is_none()));
    let bad = |from: &str, to: &str| {
        let text = MODELLER_TOML.replacen(from, to, 1);
        assert_ne!(text, MODELLER_TOML, "{from}");
        err(&text).to_string()
    };
    let e = bad("augment = \"rgb\"", "augment = \"tracker\"");
    assert!(e.contains("apps[1].augment") && e.contains("not a camera input"), "{e}");
    let e = bad("augment = \"rgb\"", "augment = \"nothing\"");
    assert!(e.contains("not a camera input"), "{e}");
    // Only view nodes draw the model into the camera image.
    let e = bad("voxel_mm = 4.0", "voxel_mm = 4.0\naugment = \"rgb\"");
    assert!(e.contains("apps[0].augment") && e.contains("view nodes only"), "{e}");
    // The camera's pose comes from the app's one pose input.
    let e = bad(
        "  { topic = \"rgb\", pattern = \"latest\" },\n  { topic = \"tracker\", pattern = \"latest\" },\n]\n\n# Exploration",
        "  { topic = \"rgb\", pattern = \"latest\" },\n]\n\n# Exploration",
    );
    assert!(e.contains("exactly one pose input"), "{e}");
}
