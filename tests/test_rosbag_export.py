"""`syncscan rosbag export` read back by two independent readers from PyPI: `rosbags`
(`AnyReader`, every message deserialized) and `mcap-ros2-support` (`DecoderFactory`). The
expected per-topic counts are derived here from the recording's raw wire channels (read with the
`mcap` package and the wire header layout), not from the tool's own report.
"""
import collections
import json
import pathlib
import struct
import subprocess

import pytest

mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2 = pytest.importorskip("mcap_ros2.decoder")
rosbags_highlevel = pytest.importorskip("rosbags.highlevel")
yaml = pytest.importorskip("yaml")

WIRE = "syncscan-wire-v1"
# Wire message types (crates/core/src/wire/mod.rs).
SENSOR_INFO, RANGE, POSE, IMAGE, POINTS, SYNC, BYTES, MESH = range(1, 9)
HEADER = 48


def export_command(syncscan_bin):
    """The export subcommand."""
    return ["rosbag", "export"]


@pytest.fixture(scope="module")
def exported(syncscan_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("rosexport")
    demo = subprocess.run([str(syncscan_bin), "demo", "--seconds", "3", "--out", str(out / "demo"), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert demo.returncode == 0, demo.stderr
    recording = out / "demo" / "recording.mcap"
    bag = out / "bag"
    proc = subprocess.run([str(syncscan_bin), *export_command(syncscan_bin), str(recording), str(bag), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return recording, bag, json.loads(proc.stdout)


def ros_name(stream, prefix):
    rest = stream[len(prefix) + 1:] if prefix else stream
    parts = []
    for p in rest.replace("/", ".").split("."):
        if p:
            p = "".join(c if c.isascii() and (c.isalnum() or c == "_") else "_" for c in p)
            parts.append(("_" + p) if p[0].isdigit() else p)
    return "/" + "/".join(parts)


def expected_counts(recording):
    """Per ROS topic, what the export must hold (module docs of crates/rosbag/src/export.rs)."""
    entries = []  # (stream, type, payload)
    # The recorder stores a range image once: its 48-byte header on the raw channel, its cells
    # in the `32FC1` foxglove.RawImage on `/<topic>/range` logged right after it.
    protobuf = pytest.importorskip("mcap_protobuf.decoder").DecoderFactory()
    stored_once = {}  # `/<topic>/range` -> index in entries waiting for its cells
    with open(recording, "rb") as f:
        for schema, channel, message in mcap_reader.make_reader(f).iter_messages(log_time_order=False):
            if channel.topic in stored_once:
                img = protobuf.decoder_for("protobuf", schema)(message.data)
                k = stored_once.pop(channel.topic)
                entries[k] = (entries[k][0], entries[k][1], struct.pack("<II", img.height, img.width) + img.data)
                continue
            if channel.message_encoding != WIRE:
                continue
            topic = channel.metadata.get("syncscan.topic") or channel.topic[len("syncscan/"):]
            (mtype,) = struct.unpack_from("<H", message.data, 6)
            stream = topic[: -len(".info")] if topic.endswith(".info") else topic
            entries.append((stream, mtype, bytes(message.data[HEADER:])))
            if mtype == RANGE and len(message.data) == HEADER:
                stored_once[f"/{topic}/range"] = len(entries) - 1
    streams = list(dict.fromkeys(s for s, _, _ in entries))
    firsts = {s.split(".")[0] if "." in s else None for s in streams}
    prefix = firsts.pop() if len(firsts) == 1 else None
    pose_streams = {s for s, t, _ in entries if t == POSE}
    camera = {s for s, t, p in entries if t == SENSOR_INFO and p[1] == 5}  # model tag 5: camera
    counts = collections.Counter()
    valid_cells = collections.defaultdict(list)
    for stream, t, p in entries:
        name = ros_name(stream, prefix)
        if t == RANGE:
            nu, nv = struct.unpack_from("<II", p, 0)
            cells = struct.unpack_from(f"<{nu * nv}f", p, 8)
            valid_cells[name].append(sum(1 for d in cells if 0 < d < float("inf")))
            counts[name] += 1
        elif t == POSE:
            (quality,) = struct.unpack_from("<f", p, 0)
            if quality > 0:
                counts[name] += 1
                counts["/tf"] += 1
        elif t == IMAGE:
            counts[name + "/image"] += 1
            if stream in camera:
                counts[name + "/camera_info"] += 1
        elif t in (POINTS, MESH):
            counts[name] += 1
        elif t == SENSOR_INFO and stream not in pose_streams and p[0] != 2:  # kind 2: pose
            counts["/tf_static"] += 1
    return counts, valid_cells


def test_both_readers_deserialize_every_message_and_counts_match(exported):
    recording, bag, doc = exported
    want, valid_cells = expected_counts(recording)
    assert {t["topic"]: t["messages"] for t in doc["topics"]} == dict(want)
    for t in ["/lsp", "/stereo", "/rgb/image", "/rgb/camera_info", "/tracker", "/tf", "/tf_static"]:
        assert want[t] > 0, t

    # rosbags: the rosbag2 directory, every message deserialized with the bag's own definitions.
    got = collections.Counter()
    first_cloud = {}
    with rosbags_highlevel.AnyReader([bag]) as reader:
        assert reader.message_count == sum(want.values())
        for conn, _timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            got[conn.topic] += 1
            if conn.msgtype == "sensor_msgs/msg/PointCloud2":
                assert [f.name for f in msg.fields] == ["x", "y", "z"]
                assert msg.point_step == 12 and msg.height == 1
                if conn.topic in valid_cells:
                    # The n-th cloud has the n-th range image's valid cells.
                    assert msg.width == valid_cells[conn.topic][got[conn.topic] - 1], conn.topic
                    assert msg.header.frame_id == conn.topic.strip("/")
                first_cloud.setdefault(conn.topic, msg)
            elif conn.topic == "/tf_static":
                assert all(t.header.frame_id == "tracker" for t in msg.transforms)
            elif conn.topic == "/tf":
                assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == [("world", "tracker")]
    assert got == want
    assert set(first_cloud) >= {"/lsp", "/stereo"}

    # mcap-ros2-support: the storage file alone, decoded from its ros2msg schemas.
    storage = pathlib.Path(doc["storage_file"])
    got = collections.Counter()
    with open(storage, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
            got[channel.topic] += 1
            if channel.topic == "/tracker":
                assert decoded.header.frame_id == "world"
                # Unix-epoch stamps: after 2020.
                assert decoded.header.stamp.sec > 1_577_836_800
    assert got == want


def test_metadata_yaml_is_rosbag2_version_9(exported):
    _recording, bag, doc = exported
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [pathlib.Path(doc["storage_file"]).name]
    assert (bag / info["relative_file_paths"][0]).is_file()
    assert info["message_count"] == doc["messages"] == sum(t["messages"] for t in doc["topics"])
    assert info["files"][0]["message_count"] == info["message_count"]
    assert info["duration"]["nanoseconds"] >= 0 and info["starting_time"]["nanoseconds_since_epoch"] > 0
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in topics.items()} == {t["topic"]: t["messages"] for t in doc["topics"]}
    for name, t in topics.items():
        meta = t["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        (qos,) = meta["offered_qos_profiles"]
        assert qos["reliability"] == "reliable"
        assert qos["durability"] == ("transient_local" if name == "/tf_static" else "volatile"), name
