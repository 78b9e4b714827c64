//! The live view speaks the Foxglove WebSocket protocol: a client on 127.0.0.1 sees the
//! channels advertised with their schemas, subscribes, and receives the entries.

use std::borrow::Cow;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{Pose, RangeImage, RangeModel, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_record::LiveView;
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
    let live = LiveView::serve("127.0.0.1:0", std::slice::from_ref(&topic)).unwrap();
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
