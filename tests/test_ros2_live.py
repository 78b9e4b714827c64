"""`syncscan bridge ros out` seen by implementations others wrote: the Python `eclipse-zenoh`
(the same Zenoh version as syncscan's) receives the liveliness tokens, keys, attachments and
payloads, `rosbags` decodes the CDR payloads and computes the RIHS01 type hashes, and `xxhash`
recomputes the GIDs (rmw_zenoh: XXH3-128 of the entity's token, low then high 64 bits, little
endian). The expected names come from rmw_zenoh's `docs/design.md`, not from syncscan.

The stream is real data: a VLP-16 capture (`velodyne/` of the test data) replayed by
`syncscan drive`.
"""
import collections
import json
import os
import pathlib
import signal
import socket
import struct
import subprocess
import threading
import time

import pytest

zenoh = pytest.importorskip("zenoh")
zenoh_ext = pytest.importorskip("zenoh.ext")
xxhash = pytest.importorskip("xxhash")
typesys = pytest.importorskip("rosbags.typesys")

PCAP = "velodyne/mrpt_sample_velodyne_vlp16_gps.pcap"
TYPESTORE = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def peer_config(listen=None, connect=None):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
    return conf


def dds(ros_type):
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def wait_for(cond, seconds, what):
    end = time.time() + seconds
    while time.time() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def clean_segments(prefix):
    for p in pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}*"):
        try:
            p.unlink()
        except OSError:
            pass


def test_bridge_ros_out_read_by_eclipse_zenoh_and_rosbags(syncscan_bin, test_data):
    pcap = test_data(PCAP)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"test-roslive-{os.getpid()}"
    lock = threading.Lock()
    tokens = set()  # live now
    seen = set()  # ever declared
    samples = collections.defaultdict(list)

    def on_token(s):
        with lock:
            if s.kind == zenoh.SampleKind.PUT:
                tokens.add(str(s.key_expr))
                seen.add(str(s.key_expr))
            else:
                tokens.discard(str(s.key_expr))

    def on_data(s):
        att = s.attachment.to_bytes() if s.attachment is not None else None
        with lock:
            samples[str(s.key_expr)].append((s.payload.to_bytes(), att))

    session = zenoh.open(peer_config(listen=endpoint))
    bridge = None
    try:
        liv = session.liveliness().declare_subscriber("@ros2_lv/0/**", on_token, history=True)
        sub = session.declare_subscriber("0/**", on_data)
        bridge = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "out", "--connect", endpoint, "--node", "scanner",
             f"{prefix}.velodyne:/lidar", "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: any(t.endswith("/NN/%/%/scanner") for t in tokens), 30, "the node token")
        drive = subprocess.run(
            [str(syncscan_bin), "drive", "velodyne", "--capture", str(pcap), "--prefix", prefix,
             "--name", "velodyne", "--json"],
            capture_output=True, text=True, timeout=300)
        assert drive.returncode == 0, drive.stderr
        cloud_hash = TYPESTORE.hash_rihs01("sensor_msgs/msg/PointCloud2")
        tf_hash = TYPESTORE.hash_rihs01("tf2_msgs/msg/TFMessage")
        cloud_key = f"0/lidar/{dds('sensor_msgs/msg/PointCloud2')}/{cloud_hash}"
        static_key = f"0/tf_static/{dds('tf2_msgs/msg/TFMessage')}/{tf_hash}"
        wait_for(lambda: samples.get(cloud_key), 30, f"a sample on {cloud_key}")
        time.sleep(1.0)
        bridge.send_signal(signal.SIGINT)
        out, err = bridge.communicate(timeout=60)
        assert bridge.returncode == 0, err
        report = json.loads(out)
        time.sleep(0.5)
        with lock:
            got = {k: list(v) for k, v in samples.items()}
            toks = set(seen)
            live_after_exit = set(tokens)
        liv.undeclare()
        sub.undeclare()
    finally:
        if bridge is not None and bridge.poll() is None:
            bridge.kill()
            bridge.wait()
        session.close()
        clean_segments(prefix)

    zid = report["zid"]
    # Tokens: the node and each publisher, names mangled, QoS strings as rmw_zenoh writes them
    # (rmw_zenoh's default profile: reliable, volatile, keep last 42).
    node_token = f"@ros2_lv/0/{zid}/0/0/NN/%/%/scanner"
    assert node_token in toks, toks
    # The bridge undeclared every token of its session when it exited.
    assert not [t for t in live_after_exit if f"/{zid}/" in t], live_after_exit
    by_topic = {}
    for t in toks:
        parts = t.split("/")
        if len(parts) == 13 and parts[5] == "MP":
            assert parts[:4] == ["@ros2_lv", "0", zid, "0"], t
            by_topic[parts[9].replace("%", "/")] = (t, parts)
    cloud_token, parts = by_topic["/lidar"]
    assert parts[10] == dds("sensor_msgs/msg/PointCloud2") and parts[11] == cloud_hash, cloud_token
    assert parts[12] == "::,10:,:,:,,", cloud_token
    static_token, parts = by_topic["/tf_static"]
    assert parts[10] == dds("tf2_msgs/msg/TFMessage") and parts[11] == tf_hash
    assert parts[12] == ":1:,1:,:,:,,", static_token  # transient local, depth 1

    # The --json report.
    rows = {r["ros_name"]: r for r in report["topics"]}
    assert rows["/lidar"]["key"] == cloud_key and rows["/lidar"]["type"] == "sensor_msgs/msg/PointCloud2"
    assert rows["/lidar"]["topic"] == f"{prefix}.velodyne"
    assert rows["/tf_static"]["key"] == static_key

    # Every published cloud arrived, with rmw_zenoh's attachment.
    clouds = got[cloud_key]
    assert len(clouds) == rows["/lidar"]["published"] > 0
    gid = xxhash.xxh3_128_intdigest(cloud_token.encode()).to_bytes(16, "little")
    now = time.time_ns()
    for i, (payload, att) in enumerate(clouds):
        assert att is not None and len(att) == 33
        seq, ts, n = struct.unpack_from("<qqB", att)
        assert (seq, n) == (i + 1, 16)
        assert abs(now - ts) < 600e9
        assert att[17:] == gid
        assert payload[:4] == b"\x00\x01\x00\x00"  # CDR little endian
        msg = TYPESTORE.deserialize_cdr(payload, "sensor_msgs/msg/PointCloud2")
        assert [f.name for f in msg.fields] == ["x", "y", "z"]
        assert msg.point_step == 12 and msg.height == 1
        assert len(msg.data) == msg.width * 12 and msg.width > 0
        assert msg.header.frame_id
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert abs(now - stamp) < 600e9

    # /tf_static names the lidar's frame under world.
    static = got[static_key]
    assert len(static) == rows["/tf_static"]["published"] >= 1
    tf = TYPESTORE.deserialize_cdr(static[-1][0], "tf2_msgs/msg/TFMessage")
    assert [t.child_frame_id for t in tf.transforms] == [msg.header.frame_id]
    assert tf.transforms[0].header.frame_id == "world"
    static_gid = xxhash.xxh3_128_intdigest(static_token.encode()).to_bytes(16, "little")
    assert static[-1][1][17:] == static_gid


def test_tf_static_reaches_a_late_joiner(syncscan_bin, test_data):
    """A subscriber that joins after /tf_static was published gets it (advanced publisher's
    cache, queried by zenoh-ext's advanced subscriber, as rmw_zenoh's transient-local
    subscriptions do)."""
    pcap = test_data(PCAP)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"test-roslate-{os.getpid()}"
    router = zenoh.open(peer_config(listen=endpoint))
    bridge = None
    late = None
    try:
        bridge = subprocess.Popen(
            [str(syncscan_bin), "bridge", "ros", "out", "--connect", endpoint, f"{prefix}.velodyne:/lidar",
             "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # The bridge is up (its node token) before the capture plays, with its timing (a fast
        # replay can end before the bridge has attached to the stream).
        nodes = []
        liv = router.liveliness().declare_subscriber(
            "@ros2_lv/0/**", lambda s: nodes.append(str(s.key_expr)), history=True)
        wait_for(lambda: any("/NN/" in t for t in nodes), 30, "the node token")
        liv.undeclare()
        drive = subprocess.run(
            [str(syncscan_bin), "drive", "velodyne", "--capture", str(pcap), "--prefix", prefix,
             "--name", "velodyne", "--json"],
            capture_output=True, text=True, timeout=300)
        assert drive.returncode == 0, drive.stderr
        time.sleep(2.0)
        # Joins now, after the capture ended.
        late = zenoh.open(peer_config(connect=endpoint))
        got = []
        tf_hash = TYPESTORE.hash_rihs01("tf2_msgs/msg/TFMessage")
        key = f"0/tf_static/{dds('tf2_msgs/msg/TFMessage')}/{tf_hash}"
        sub = zenoh_ext.declare_advanced_subscriber(
            late, key, lambda s: got.append(s.payload.to_bytes()),
            history=zenoh_ext.HistoryConfig(detect_late_publishers=True))
        try:
            wait_for(lambda: got, 20, "the cached /tf_static")
        except AssertionError:
            bridge.send_signal(signal.SIGINT)
            out, err = bridge.communicate(timeout=60)
            raise AssertionError(f"no cached /tf_static; the bridge reported {out} {err[-2000:]}")
        tf = TYPESTORE.deserialize_cdr(got[0], "tf2_msgs/msg/TFMessage")
        assert len(tf.transforms) == 1 and tf.transforms[0].header.frame_id == "world"
        sub.undeclare()
        bridge.send_signal(signal.SIGINT)
        out, err = bridge.communicate(timeout=60)
        assert bridge.returncode == 0, err
    finally:
        if bridge is not None and bridge.poll() is None:
            bridge.kill()
            bridge.wait()
        if late is not None:
            late.close()
        router.close()
        clean_segments(prefix)
