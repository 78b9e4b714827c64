//! The live view speaks the Foxglove WebSocket protocol: a client on 127.0.0.1 sees the
//! channels advertised with their schemas, subscribes, and receives the entries.

use std::borrow::Cow;
use std::time::{Duration, Instant};

use foxglove::messages::FrameTransforms;
use foxglove::Decode;

use futures_util::{SinkExt, StreamExt};
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{Pose, RangeImage, RangeModel, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_record::{CaptureOptions, LiveOptions, LiveView, LoggerOptions};
use syncscan_shm::WriterOptions;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message as Ws;

fn encode(msg: &Message<'_>, seq: u64) -> Vec<u8> {
    let meta = Meta {
        sensor_id: 7,
        sequence: seq,
        stamp: Stamp(1_000 + seq as i64),
        sync: SyncKind::HSynced,
    };
    wire::encode_to_buf(msg, &meta).unwrap().as_slice().to_vec()
}

#[test]
fn foxglove_client_subscribes_and_receives_entries() {
    let topic = format!("live{}.lsp", std::process::id());
    let info = SensorInfo {
        id: 7,
        name: "lsp".into(),
        kind: SensorKind::Range,
        sync: SyncKind::HSynced,
        latency_ns: 0,
        local_t_sensor: Pose::identity(),
        model: SensorModel::Range {
            nu: 1,
            nv: 2,
            model: RangeModel::Polar { angle0: 0.0, step: 0.5 },
        },
    };
    let mut info_w = WriterOptions::new(format!("{topic}.info"))
        .slots(2)
        .capacity(4096)
        .create()
        .unwrap();
    info_w
        .publish_bytes(&encode(&Message::SensorInfo(Cow::Borrowed(&info)), 0), Stamp(0))
        .unwrap();
    let mut w = WriterOptions::new(&topic).slots(8).capacity(4096).create().unwrap();
    // The raw wire channels are served only when asked for.
    let live = LiveView::serve_configured(
        "127.0.0.1:0",
        std::slice::from_ref(&topic),
        &CaptureOptions::default(),
        &LiveOptions { raw: true },
        LoggerOptions::default(),
    )
    .unwrap();
    let port = live.port();
    assert_ne!(port, 0);

    let img = RangeImage::from_vec(1, 2, vec![1.0, 2.0]).unwrap();
    // One entry before the client connects, so that the point cloud channel exists.
    let first = encode(&Message::RangeImage(img.view()), 1);
    w.publish_bytes(&first, Stamp(1)).unwrap();
    let watchdog = Instant::now() + Duration::from_secs(60);
    while live.logger().stats(&topic).is_none_or(|s| s.entries < 1) {
        assert!(
            Instant::now() < watchdog,
            "watchdog: live view never captured the entry"
        );
        std::thread::sleep(Duration::from_millis(5));
    }

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let (cloud_schema, payload) = rt.block_on(async {
        let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (mut ws, resp) = tokio_tungstenite::connect_async(req).await.unwrap();
        assert_eq!(resp.headers()["sec-websocket-protocol"], "foxglove.sdk.v1");
        let mut channels: Vec<serde_json::Value> = Vec::new();
        let mut saw_server_info = false;
        let want_raw = format!("syncscan/{topic}");
        let want_cloud = format!("/{topic}");
        // Read JSON ops until both channels are advertised.
        while !(channels.iter().any(|c| c["topic"] == want_raw.as_str())
            && channels.iter().any(|c| c["topic"] == want_cloud.as_str()))
        {
            let msg = tokio::time::timeout(Duration::from_secs(60), ws.next())
                .await
                .expect("watchdog: no advertise")
                .unwrap()
                .unwrap();
            if let Ws::Text(t) = msg {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => saw_server_info = true,
                    Some("advertise") => channels.extend(v["channels"].as_array().unwrap().iter().cloned()),
                    _ => {}
                }
            }
        }
        assert!(saw_server_info);
        let cloud = channels.iter().find(|c| c["topic"] == want_cloud.as_str()).unwrap();
        let raw = channels.iter().find(|c| c["topic"] == want_raw.as_str()).unwrap();
        assert_eq!(raw["encoding"], "syncscan-wire-v1");
        let sub = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 42, "channelId": raw["id"]}]});
        ws.send(Ws::Text(sub.to_string().into())).await.unwrap();
        // Entries published from now on reach the subscriber; publish until one arrives.
        let mut seq = 2;
        loop {
            let bytes = encode(&Message::RangeImage(img.view()), seq);
            w.publish_bytes(&bytes, Stamp(seq as i64)).unwrap();
            seq += 1;
            match tokio::time::timeout(Duration::from_millis(200), ws.next()).await {
                Ok(Some(Ok(Ws::Binary(b)))) => {
                    assert_eq!(b[0], 0x01, "message data opcode");
                    assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 42);
                    let payload = b[13..].to_vec();
                    return (cloud["schemaName"].as_str().unwrap().to_owned(), payload);
                }
                Ok(Some(Ok(_))) | Err(_) => {}
                Ok(other) => panic!("connection ended: {other:?}"),
            }
            assert!(Instant::now() < watchdog, "watchdog: no message data");
        }
    });
    assert_eq!(cloud_schema, "foxglove.PointCloud");
    let (header, msg) = wire::decode(&payload).unwrap();
    assert!(header.meta.sequence >= 2);
    assert_eq!(msg, Message::RangeImage(img.view()));
    let stats = live.stop();
    assert!(stats.iter().any(|s| s.topic == topic && s.entries >= 2));
}

/// Connects with `subprotocol`, subscribes to every channel advertised, and returns
/// (the accepted subprotocol, the advertised topics, the first payload per topic) after
/// `listen` (a watchdog bounds the connection).
async fn late_client(
    port: u16,
    subprotocol: &str,
    listen: Duration,
) -> (String, Vec<String>, std::collections::BTreeMap<String, Vec<u8>>) {
    let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", subprotocol.parse().unwrap());
    let (mut ws, resp) = tokio::time::timeout(Duration::from_secs(60), tokio_tungstenite::connect_async(req))
        .await
        .expect("watchdog: no handshake")
        .unwrap();
    let accepted = resp.headers()["sec-websocket-protocol"].to_str().unwrap().to_owned();
    let mut topics = Vec::new();
    let mut subs: std::collections::BTreeMap<u32, String> = Default::default();
    let mut got: std::collections::BTreeMap<String, Vec<u8>> = Default::default();
    let end = tokio::time::Instant::now() + listen;
    while let Ok(Some(Ok(msg))) = tokio::time::timeout_at(end, ws.next()).await {
        match msg {
            Ws::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                if v["op"] == "advertise" {
                    let mut s = Vec::new();
                    for c in v["channels"].as_array().unwrap() {
                        let id = subs.len() as u32 + 1;
                        let t = c["topic"].as_str().unwrap().to_owned();
                        topics.push(t.clone());
                        subs.insert(id, t);
                        s.push(serde_json::json!({"id": id, "channelId": c["id"]}));
                    }
                    let sub = serde_json::json!({"op": "subscribe", "subscriptions": s});
                    ws.send(Ws::Text(sub.to_string().into())).await.unwrap();
                }
            }
            Ws::Binary(b) if b[0] == 1 => {
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                got.entry(subs[&sub].clone()).or_insert_with(|| b[13..].to_vec());
            }
            _ => {}
        }
    }
    (accepted, topics, got)
}

#[test]
fn a_late_client_gets_every_channel_and_the_latched_messages_with_either_subprotocol() {
    let topic = format!("live{}.late.lsp", std::process::id());
    let pose_topic = format!("live{}.late.tracker", std::process::id());
    let mount = Pose::from_translation_quaternion([0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]).unwrap();
    let mut infos = Vec::new();
    for (t, name, kind, model) in [
        (
            &topic,
            "lsp",
            SensorKind::Range,
            SensorModel::Range {
                nu: 1,
                nv: 2,
                model: RangeModel::Polar { angle0: 0.0, step: 0.5 },
            },
        ),
        (&pose_topic, "tracker", SensorKind::Pose, SensorModel::None),
    ] {
        let info = SensorInfo {
            id: 7,
            name: name.into(),
            kind,
            sync: SyncKind::HSynced,
            latency_ns: 0,
            local_t_sensor: if kind == SensorKind::Range {
                mount
            } else {
                Pose::identity()
            },
            model,
        };
        let mut w = WriterOptions::new(format!("{t}.info"))
            .slots(2)
            .capacity(4096)
            .create()
            .unwrap();
        w.publish_bytes(&encode(&Message::SensorInfo(Cow::Borrowed(&info)), 0), Stamp(0))
            .unwrap();
        infos.push(w);
    }
    let _w = WriterOptions::new(&topic).slots(8).capacity(4096).create().unwrap();
    let _p = WriterOptions::new(&pose_topic)
        .slots(8)
        .capacity(4096)
        .create()
        .unwrap();
    let live = LiveView::serve_configured(
        "127.0.0.1:0",
        &[topic.clone(), pose_topic.clone()],
        &CaptureOptions::default(),
        &LiveOptions::default(),
        LoggerOptions {
            wall_clock_offset_ns: Some(1_700_000_000_000_000_000),
            local_frame: None,
            ..Default::default()
        },
    )
    .unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    // Clients connect after the descriptions were published and no entry has come: every
    // channel is advertised and the latched ones are delivered on subscription.
    for proto in ["foxglove.sdk.v1", "foxglove.websocket.v1"] {
        let (accepted, topics, got) = rt.block_on(late_client(live.port(), proto, Duration::from_millis(1500)));
        assert_eq!(accepted, proto);
        for want in [
            format!("/{topic}"),
            format!("/{topic}/range"),
            format!("/{pose_topic}"),
            "/tf".to_owned(),
            "/tf_static".to_owned(),
            format!("syncscan/{topic}.info"),
            format!("syncscan/{pose_topic}.info"),
        ] {
            assert!(topics.contains(&want), "{proto}: {want} not advertised in {topics:?}");
        }
        assert!(
            !topics.contains(&format!("syncscan/{topic}")),
            "raw data channels are off by default"
        );
        let tf = FrameTransforms::decode(got["/tf_static"].as_slice()).unwrap();
        assert_eq!(tf.transforms.len(), 1);
        let t = &tf.transforms[0];
        assert_eq!(
            (t.parent_frame_id.as_str(), t.child_frame_id.as_str()),
            ("tracker", "lsp")
        );
        let tr = t.translation.unwrap();
        assert_eq!((tr.x, tr.y, tr.z), (0.1, 0.2, 0.3));
        // Stamped at global time 0 on the wall clock.
        let ts = t.timestamp.unwrap();
        assert_eq!((ts.sec(), ts.nsec()), (1_700_000_000, 0));
        let info = &got[&format!("syncscan/{topic}.info")];
        let aligned = wire::AlignedBuf::from_bytes(info);
        let (_, msg) = wire::decode(aligned.as_slice()).unwrap();
        assert!(matches!(msg, Message::SensorInfo(i) if i.name == "lsp"));
    }
    // A client offering neither name is refused, and the next one is served.
    let refused = rt.block_on(async {
        let mut req = format!("ws://127.0.0.1:{}", live.port()).into_client_request().unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "other.v1".parse().unwrap());
        tokio_tungstenite::connect_async(req).await.is_err()
    });
    assert!(refused);
    let (accepted, _, got) = rt.block_on(late_client(live.port(), "foxglove.sdk.v1", Duration::from_millis(800)));
    assert_eq!(accepted, "foxglove.sdk.v1");
    assert!(got.contains_key("/tf_static"));
    live.stop();
}
