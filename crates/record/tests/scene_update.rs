//! Mesh deltas (`MeshChunk` wire messages) → `foxglove.SceneUpdate` in the MCAP: one entity per
//! chunk with vertex colours, replaced by each delta, deleted by a removal; the raw wire
//! channel keeps the deltas for replay.

use foxglove::messages::{scene_entity_deletion, SceneUpdate};
use foxglove::Decode;
use syncscan_core::wire::{self, MeshChunkView, Message, Meta};
use syncscan_core::{Stamp, SyncKind};
use syncscan_record::Recorder;

#[test]
fn mesh_deltas_become_scene_updates_with_deletions() {
    let dir = std::env::temp_dir().join(format!("syncscan-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mesh.mcap");
    let meta = |seq: u64| Meta {
        sensor_id: 0,
        sequence: seq,
        stamp: Stamp(1_000_000_000 + seq as i64),
        sync: SyncKind::Unsynced,
    };
    let keys = [7u64, 8, 9, 10];
    let pos = [
        [0.0f32, 0.0, 0.0],
        [0.01, 0.0, 0.0],
        [0.0, 0.01, 0.0],
        [0.01, 0.01, 0.0],
    ];
    let col = [[255u8, 0, 0], [0, 255, 0], [0, 0, 255], [51, 51, 51]];
    let tri = [[0u32, 1, 2], [1, 3, 2]];
    let chunk = MeshChunkView {
        key: [2, -1, 0],
        refresh: false,
        weld_keys: &keys,
        positions: &pos,
        colors: &col,
        triangles: &tri,
    };
    let entries = [
        wire::encode_to_buf(&Message::MeshChunk(chunk), &meta(0)).unwrap(),
        wire::encode_to_buf(&Message::MeshChunk(MeshChunkView::removal([2, -1, 0])), &meta(1)).unwrap(),
    ];
    let rec = Recorder::create(&path).unwrap();
    for (k, e) in entries.iter().enumerate() {
        rec.log("run.mesh", e.as_slice(), 2_000_000_000 + k as u64).unwrap();
    }
    let summary = rec.finish().unwrap();
    assert_eq!(summary.topics[0].stats.undecodable, 0);

    let data = std::fs::read(&path).unwrap();
    let mut scene = Vec::new();
    let mut raw = Vec::new();
    let mut rebuild = syncscan_record::Entries::new();
    let mut rebuilt = Vec::new();
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        if let Some(e) = rebuild.push(m.clone()).unwrap() {
            rebuilt.push(e.data.to_vec());
        }
        let schema = m.channel.schema.as_ref().map_or(String::new(), |s| s.name.clone());
        match m.channel.topic.as_str() {
            "/run.mesh" => {
                assert_eq!(
                    (schema.as_str(), m.channel.message_encoding.as_str()),
                    ("foxglove.SceneUpdate", "protobuf")
                );
                scene.push(SceneUpdate::decode(&m.data[..]).unwrap());
            }
            "syncscan/run.mesh" => raw.push(m.data.to_vec()),
            t => panic!("unexpected channel {t}"),
        }
    }
    assert_eq!((scene.len(), raw.len()), (2, 2));
    // The delta is stored once: the raw channel keeps its header, key, flags, counts and weld
    // keys (48 + 24 + 8 x 4 bytes), the scene update the rest; a removal is kept whole.
    let orig: Vec<Vec<u8>> = entries.iter().map(|e| e.as_slice().to_vec()).collect();
    assert_eq!(raw[0], orig[0][..48 + 24 + 8 * 4].to_vec());
    assert_eq!(raw[1], orig[1]);
    // Rebuilt byte for byte from the two.
    assert_eq!(rebuilt, orig);
    assert_eq!(rebuild.pending(), 0);

    // With `whole_raw` the raw channel keeps every entry whole.
    let whole = dir.join("whole.mcap");
    let options = syncscan_record::RecorderOptions {
        logger: syncscan_record::LoggerOptions {
            whole_raw: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let rec = Recorder::create_with(&whole, &options).unwrap();
    for (k, e) in entries.iter().enumerate() {
        rec.log("run.mesh", e.as_slice(), 2_000_000_000 + k as u64).unwrap();
    }
    rec.finish().unwrap();
    let data = std::fs::read(&whole).unwrap();
    let raw: Vec<Vec<u8>> = mcap::MessageStream::new(&data)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "syncscan/run.mesh")
        .map(|m| m.data.to_vec())
        .collect();
    assert_eq!(raw, orig);
    let add = &scene[0];
    assert!(add.deletions.is_empty());
    let e = &add.entities[0];
    assert_eq!((e.id.as_str(), e.frame_id.as_str()), ("chunk 2,-1,0", "world"));
    let t = &e.triangles[0];
    assert_eq!(t.indices, vec![0, 1, 2, 1, 3, 2]);
    assert_eq!(t.points.len(), 4);
    assert!((t.points[3].x - 0.01).abs() < 1e-9 && (t.points[3].y - 0.01).abs() < 1e-9);
    assert_eq!(t.colors.len(), 4);
    assert_eq!(
        (t.colors[0].r, t.colors[0].g, t.colors[3].b, t.colors[3].a),
        (1.0, 0.0, 0.2, 1.0)
    );
    let del = &scene[1];
    assert!(del.entities.is_empty());
    assert_eq!(del.deletions[0].id, "chunk 2,-1,0");
    assert_eq!(del.deletions[0].r#type, scene_entity_deletion::Type::MatchingId as i32);
    std::fs::remove_dir_all(&dir).unwrap();
}
