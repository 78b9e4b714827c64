//! NatNet decoder against the expected decodings shipped with the captures
//! (`shared/data/natnet/expected_decodings.json`), field by field, plus damaged packets.

mod common;

use serde_json::Value;
use syncscan_sensors::decode::natnet::{decode_packet, Message, ModelDef, NatNetError, Version};

/// Decodes `file` and checks every field of `expected` that the decoder models; returns the
/// number of fields compared.
fn check(file: &str, expected: &Value) -> usize {
    let bytes = common::data(&format!("natnet/{file}"));
    let msg = decode_packet(&bytes, Version::V3).unwrap_or_else(|e| panic!("{file}: {e}"));
    let mut n = 0;
    macro_rules! eq_u64 {
        ($what:expr, $got:expr, $key:expr) => {{
            assert_eq!(Some($got), $key.as_u64(), "{}: {}", file, $what);
            n += 1;
        }};
    }
    let id = u64::from(u16::from_le_bytes([bytes[0], bytes[1]]));
    eq_u64!("message_id", id, &expected["message_id"]);
    eq_u64!("payload_bytes", bytes.len() as u64 - 4, &expected["payload_bytes"]);
    let ver = |v: &Version| Value::from(v.0.to_vec());
    let f = |x: &Value| x.as_f64().unwrap();
    match msg {
        Message::Connect {
            app_name,
            version1,
            version2,
            ..
        } => {
            assert_eq!(app_name, expected["payload"].as_str().unwrap());
            assert_eq!(ver(&version1), expected["version1"]);
            assert_eq!(ver(&version2), expected["version2"]);
            n += 3;
        }
        Message::EchoRequest { timestamp } => eq_u64!("timestamp", timestamp, &expected["timestamp"]),
        Message::EchoResponse {
            request_timestamp,
            received_timestamp,
        } => {
            eq_u64!("request", request_timestamp, &expected["request_timestamp"]);
            eq_u64!("received", received_timestamp, &expected["received_timestamp"]);
        }
        Message::RequestModelDef => {}
        Message::ServerInfo(s) => {
            assert_eq!(s.app_name, expected["app_name"].as_str().unwrap());
            assert_eq!(ver(&s.app_version), expected["app_version"]);
            assert_eq!(ver(&s.natnet_version), expected["natnet_version"]);
            eq_u64!(
                "clock",
                s.clock_frequency_hz,
                &expected["high_resolution_clock_frequency"]
            );
            let c = &expected["connection_info"];
            eq_u64!("data_port", u64::from(s.data_port), &c["data_port"]);
            assert_eq!(Some(s.multicast), c["multicast"].as_bool());
            assert_eq!(
                s.multicast_address.to_string(),
                c["multicast_address"].as_str().unwrap()
            );
            n += 5;
        }
        Message::ModelDef { declared, models } => {
            eq_u64!("model_count", u64::from(declared), &expected["model_count"]);
            let exp = expected["models"].as_array().unwrap();
            assert_eq!(models.len(), exp.len(), "{file}: decoded models");
            for (m, e) in models.iter().zip(exp) {
                match m {
                    ModelDef::RigidBody {
                        name,
                        id,
                        parent_id,
                        offset_from_parent,
                        marker_positions,
                        required_active_labels,
                    } => {
                        assert_eq!(e["type"], "rigid_body");
                        assert_eq!(name, e["name"].as_str().unwrap());
                        assert_eq!(Some(i64::from(*id)), e["id"].as_i64());
                        assert_eq!(Some(i64::from(*parent_id)), e["parent_id"].as_i64());
                        n += 4;
                        for (a, b) in offset_from_parent
                            .iter()
                            .zip(e["offset_from_parent"].as_array().unwrap())
                        {
                            common::close("offset", f64::from(*a), f(b), 1e-6);
                            n += 1;
                        }
                        let ep = e["marker_positions"].as_array().unwrap();
                        assert_eq!(marker_positions.len(), ep.len());
                        for (p, q) in marker_positions.iter().zip(ep) {
                            for (a, b) in p.iter().zip(q.as_array().unwrap()) {
                                common::close("marker", f64::from(*a), f(b), 1e-6);
                                n += 1;
                            }
                        }
                        let el: Vec<u64> = e["required_active_labels"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_u64().unwrap())
                            .collect();
                        assert_eq!(
                            required_active_labels.iter().map(|&v| u64::from(v)).collect::<Vec<_>>(),
                            el
                        );
                        n += el.len();
                    }
                    ModelDef::Markerset { name, marker_names } => {
                        assert_eq!(e["type"], "markerset");
                        assert_eq!(name, e["name"].as_str().unwrap());
                        let en: Vec<&str> = e["marker_names"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_str().unwrap())
                            .collect();
                        assert_eq!(marker_names, &en);
                        n += 1 + en.len();
                    }
                    other => panic!("{file}: unexpected model {other:?}"),
                }
            }
        }
        Message::FrameOfData(fr) => {
            if expected.get("frame_number").is_none() {
                // No upstream expectations (the occluded frame): only its header was checked.
                return n;
            }
            eq_u64!("frame", u64::from(fr.frame), &expected["frame_number"]);
            eq_u64!("markersets", fr.marker_sets.len() as u64, &expected["markersets"]);
            eq_u64!("skeletons", fr.skeletons.len() as u64, &expected["skeletons"]);
            eq_u64!("force_plates", fr.force_plates.len() as u64, &expected["force_plates"]);
            eq_u64!("devices", fr.devices.len() as u64, &expected["devices"]);
            eq_u64!(
                "labelled",
                fr.labelled_markers.len() as u64,
                &expected["labelled_markers_count"]
            );
            eq_u64!("frame_params", fr.params as u64, &expected["frame_params"]);
            assert_eq!(Some(fr.is_recording()), expected["is_recording"].as_bool());
            assert_eq!(
                Some(fr.tracked_models_changed()),
                expected["tracked_models_changed"].as_bool()
            );
            n += 2;
            let er = expected["rigid_bodies"].as_array().unwrap();
            assert_eq!(fr.rigid_bodies.len(), er.len());
            for (b, e) in fr.rigid_bodies.iter().zip(er) {
                assert_eq!(Some(i64::from(b.id)), e["id"].as_i64());
                for (a, x) in b.position.iter().zip(e["position"].as_array().unwrap()) {
                    common::close("position", f64::from(*a), f(x), 1e-6);
                    n += 1;
                }
                for (a, x) in b.orientation.iter().zip(e["orientation_xyzw"].as_array().unwrap()) {
                    common::close("orientation", f64::from(*a), f(x), 1e-6);
                    n += 1;
                }
                common::close("mean_error", f64::from(b.mean_error), f(&e["mean_error"]), 1e-6);
                assert_eq!(Some(b.valid), e["tracking_valid"].as_bool());
                n += 3;
            }
            for e in expected["labelled_markers"].as_array().unwrap() {
                let m = &fr.labelled_markers[e["index"].as_u64().unwrap() as usize];
                eq_u64!("model_id", u64::from(m.model_id), &e["model_id"]);
                eq_u64!("marker_id", u64::from(m.marker_id), &e["marker_id"]);
                eq_u64!("params", m.params as u64, &e["params"]);
                for (a, x) in m.position.iter().zip(e["position"].as_array().unwrap()) {
                    common::close("marker position", f64::from(*a), f(x), 1e-6);
                    n += 1;
                }
                common::close("size", f64::from(m.size), f(&e["size"]), 1e-6);
                common::close("residual", f64::from(m.residual), f(&e["residual"]), 1e-6);
                assert_eq!(Some(m.occluded()), e["occluded"].as_bool());
                for (bit, key) in [
                    (2, "point_cloud_solved"),
                    (4, "model_solved"),
                    (8, "has_model"),
                    (16, "unlabelled"),
                    (32, "active"),
                ] {
                    assert_eq!(Some(m.params & bit != 0), e[key].as_bool(), "{key}");
                }
                n += 8;
            }
            let t = &expected["timing_info"];
            eq_u64!("timecode", u64::from(fr.timing.timecode), &t["timecode"]);
            eq_u64!(
                "subframe",
                u64::from(fr.timing.timecode_subframe),
                &t["timecode_subframe"]
            );
            common::close("timestamp", fr.timing.timestamp_s, f(&t["timestamp_s"]), 1e-12);
            eq_u64!(
                "mid",
                fr.timing.camera_mid_exposure,
                &t["camera_mid_exposure_timestamp"]
            );
            eq_u64!(
                "recv",
                fr.timing.camera_data_received,
                &t["camera_data_received_timestamp"]
            );
            eq_u64!("tx", fr.timing.transmit, &t["transmit_timestamp"]);
            n += 1;
        }
        other => panic!("{file}: unexpected {other:?}"),
    }
    n
}

#[test]
fn agrees_with_expected_decodings() {
    let expected: Value = serde_json::from_slice(&common::data("natnet/expected_decodings.json")).unwrap();
    let mut fields = 0;
    let mut files = 0;
    for (file, exp) in expected.as_object().unwrap() {
        if file.starts_with('_') {
            continue;
        }
        fields += check(file, exp);
        files += 1;
    }
    assert_eq!(files, 9);
    eprintln!("natnet: {fields} fields checked in {files} packets");
    assert!(fields > 100, "only {fields} fields compared");
}

#[test]
fn occluded_frame_decodes_with_an_occluded_marker() {
    let bytes = common::data("natnet/mocapframe_packet_occluded_v3.bin");
    let Message::FrameOfData(fr) = decode_packet(&bytes, Version::V3).unwrap() else {
        panic!()
    };
    assert!(fr.labelled_markers.iter().any(|m| m.occluded()));
    assert_eq!(fr.rigid_bodies.len(), 1);
}

const PACKETS: &[&str] = &[
    "connect_packet_v3.bin",
    "discovery_packet_v3.bin",
    "echorequest_packet_v3.bin",
    "echoresponse_packet_v3.bin",
    "mocapframe_packet_occluded_v3.bin",
    "mocapframe_packet_v3.bin",
    "modeldef_packet_v3.bin",
    "requestmodeldef_packet_v3.bin",
    "serverinfo_packet_v3.bin",
];

#[test]
fn every_truncation_is_a_typed_error_and_the_next_packet_still_decodes() {
    let good = common::data("natnet/mocapframe_packet_v3.bin");
    for file in PACKETS {
        let bytes = common::data(&format!("natnet/{file}"));
        for len in 0..bytes.len() {
            let err = decode_packet(&bytes[..len], Version::V3).unwrap_err();
            assert!(
                matches!(err, NatNetError::NoHeader { .. } | NatNetError::SizeMismatch { .. }),
                "{file}[..{len}]: {err}"
            );
            // A truncated packet whose header is patched to match must fail on a named field.
            if len >= 4 && len < bytes.len() {
                let mut b = bytes[..len].to_vec();
                b[2..4].copy_from_slice(&((len - 4) as u16).to_le_bytes());
                if let Err(e) = decode_packet(&b, Version::V3) {
                    assert!(
                        matches!(e, NatNetError::Truncated { .. } | NatNetError::BadCount { .. }),
                        "{file}[..{len}] patched: {e}"
                    );
                }
            }
            assert!(decode_packet(&good, Version::V3).is_ok());
        }
    }
}

#[test]
fn flipped_bytes_never_panic() {
    for file in PACKETS {
        let bytes = common::data(&format!("natnet/{file}"));
        for i in 0..bytes.len() {
            for mask in [0x01u8, 0x80, 0xff] {
                let mut b = bytes.clone();
                b[i] ^= mask;
                let _ = decode_packet(&b, Version::V3);
            }
        }
    }
    let good = common::data("natnet/mocapframe_packet_v3.bin");
    assert!(decode_packet(&good, Version::V3).is_ok());
}
