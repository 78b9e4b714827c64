"""`syncscan rosbag` against the `rosbags` library (PyPI): real ROS 1 / ROS 2 bags read by both,
and ROS 2 bags written by rosbags' writer (sqlite3 and MCAP storage, with and without zstd
message compression) decoded by syncscan to the exact values written.

Real bags come from SYNCSCAN_TEST_DATA (GPL / unlicensed data is never copied into the repo);
without it those tests print `skipped: ...` and return.
"""
import json
import math
import os
import pathlib
import sys

import pytest

rosbags = pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)


def data(rel):
    root = os.environ.get("SYNCSCAN_TEST_DATA")
    if not root:
        print("skipped: SYNCSCAN_TEST_DATA is not set", file=sys.stderr)
        return None
    p = pathlib.Path(root) / rel
    if not p.exists():
        print(f"skipped: {p} is missing", file=sys.stderr)
        return None
    return p


def norm(t):
    parts = t.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else t


def stamp(h):
    return h.stamp.sec * 10**9 + h.stamp.nanosec


def dump(run, path, *extra):
    out = run("rosbag", "dump", str(path), *extra, timeout=300).stdout
    return [json.loads(line) for line in out.splitlines()]


def vec(v):
    return [v.x, v.y, v.z]


def quat(q):
    return [q.x, q.y, q.z, q.w]


def expected(msgtype, m):
    """What `rosbag dump` must print for a message rosbags decoded."""
    t = norm(msgtype).split("/")[-1]
    hdr = lambda h: {"stamp_ns": stamp(h), "frame_id": h.frame_id}  # noqa: E731
    if t == "PoseStamped":
        return {"header": hdr(m.header), "pose": {"position": vec(m.pose.position), "orientation": quat(m.pose.orientation)}}
    if t == "TFMessage":
        return {"transforms": [{"header": hdr(x.header), "child_frame_id": x.child_frame_id,
                                "translation": vec(x.transform.translation), "rotation": quat(x.transform.rotation)}
                               for x in m.transforms]}
    if t == "Imu":
        return {"header": hdr(m.header), "orientation": quat(m.orientation),
                "angular_velocity": vec(m.angular_velocity), "linear_acceleration": vec(m.linear_acceleration)}
    if t == "NavSatFix":
        return {"header": hdr(m.header), "status": m.status.status, "service": m.status.service,
                "latitude": m.latitude, "longitude": m.longitude, "altitude": m.altitude,
                "position_covariance": [float(x) for x in m.position_covariance],
                "position_covariance_type": m.position_covariance_type}
    if t == "Odometry":
        return {"header": hdr(m.header), "child_frame_id": m.child_frame_id,
                "pose": {"position": vec(m.pose.pose.position), "orientation": quat(m.pose.pose.orientation)},
                "twist_linear": vec(m.twist.twist.linear), "twist_angular": vec(m.twist.twist.angular)}
    if t == "LaserScan":
        return {"header": hdr(m.header), "angle_min": float(m.angle_min), "angle_max": float(m.angle_max),
                "angle_increment": float(m.angle_increment), "time_increment": float(m.time_increment),
                "scan_time": float(m.scan_time), "range_min": float(m.range_min), "range_max": float(m.range_max),
                "ranges": [float(r) if math.isfinite(r) else str(r) for r in m.ranges],
                "intensities": [float(x) for x in m.intensities]}
    if t == "PointCloud2":
        return {"header": hdr(m.header), "height": m.height, "width": m.width,
                "fields": [{"name": f.name, "offset": f.offset, "datatype": f.datatype, "count": f.count} for f in m.fields],
                "is_bigendian": bool(m.is_bigendian), "point_step": m.point_step, "row_step": m.row_step,
                "data_len": len(m.data), "data_sum": int(sum(bytes(m.data))), "is_dense": bool(m.is_dense)}
    if t == "Image":
        return {"header": hdr(m.header), "height": m.height, "width": m.width, "encoding": m.encoding,
                "is_bigendian": m.is_bigendian, "step": m.step, "data_len": len(m.data), "data_sum": int(sum(bytes(m.data)))}
    raise AssertionError(f"no expectation for {msgtype}")


def f32(x):
    """x rounded to float32, as a Python float (what a float32 field holds)."""
    import numpy as np

    return float(np.float32(x))


def same(got, want, path="msg"):
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), f"{path}: {sorted(got)} vs {sorted(want)}"
        for k in want:
            same(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{path}: length {len(got)} vs {len(want)}"
        for i, (g, w) in enumerate(zip(got, want)):
            same(g, w, f"{path}[{i}]")
    elif isinstance(want, float):
        # float32 fields print as the shortest float32 text in Rust: compare as float32.
        assert got == want or f32(got) == f32(want), f"{path}: {got!r} vs {want!r}"
    else:
        assert got == want, f"{path}: {got!r} vs {want!r}"


def compare_with_rosbags(run, path):
    info = json.loads(run("rosbag", "info", str(path), "--json").stdout)
    lines = dump(run, path)
    with AnyReader([pathlib.Path(path)], default_typestore=TS) as r:
        counts = {}
        for c in r.connections:
            key = (c.topic, norm(c.msgtype))
            counts[key] = counts.get(key, 0) + c.msgcount
        got = {(t["topic"], norm(t["type"])): t["messages"] for t in info["topics"]}
        assert got == counts
        assert len(lines) == sum(counts.values())
        # Same order (record time; ties in bag order) and the same values.
        theirs = list(r.messages())
        assert len(theirs) == len(lines)
        assert [x[1] for x in theirs] == [x["log_time_ns"] for x in lines]
        for (c, t, raw), line in zip(theirs, lines):
            assert line["topic"] == c.topic
            same(line["msg"], expected(c.msgtype, r.deserialize(raw, c.msgtype)))
    return info


@pytest.mark.parametrize(
    "rel",
    [
        "rosbags/robot_localization_test1.bag",
        "trajectories/bags/ROS_example.bag",
        "trajectories/bags/tf_example.bag",
        "trajectories/bags/tf_example",
    ],
)
def test_real_bags_read_as_rosbags_reads_them(run, rel):
    p = data(rel)
    if p is None:
        return
    info = compare_with_rosbags(run, p)
    assert info["format"] == ("ros2-sqlite3" if p.is_dir() else "ros1")
    assert info["duration_s"] > 0


def test_tf_bag_plays_as_a_pose_stream(run):
    p = data("trajectories/bags/tf_example.bag")
    if p is None:
        return
    prefix = f"test-rosbag-tf-{os.getpid()}"
    try:
        out = run("rosbag", "play", str(p), "--fast", "--json", "--prefix", prefix, "--topics", "/tf=base",
                  "--parent", "odom", "--child", "base_link").stdout
    finally:
        for f in pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}.*"):
            f.unlink()
    streams = json.loads(out)["streams"]
    (s,) = [s for s in streams if s["stream"] == "base"]
    assert s["kind"] == "pose" and s["messages"] == 517
    # Every /tf message here updates odom -> base_footprint; the static base_footprint ->
    # base_link completes the chain.
    assert s["published"] > 500 and s["skipped"] == 0


def make_messages():
    """A few messages of each type (the values rosbags serializes)."""
    M = TS.types
    H = lambda i, f: M["std_msgs/msg/Header"](stamp=M["builtin_interfaces/msg/Time"](sec=1_700_000_000 + i, nanosec=1000 * i + 7), frame_id=f)  # noqa: E731,N806
    import numpy as np

    out = []
    for i in range(6):
        ranges = np.array([0.5 + 0.25 * k + i for k in range(40)], dtype=np.float32)
        ranges[3] = np.inf
        out.append(("/scan", "sensor_msgs/msg/LaserScan", M["sensor_msgs/msg/LaserScan"](
            header=H(i, "laser"), angle_min=-1.2, angle_max=1.2, angle_increment=2.4 / 39, time_increment=1e-4,
            scan_time=0.1, range_min=0.2, range_max=8.0, ranges=ranges, intensities=np.arange(40, dtype=np.float32))))
        pts = np.array([[k * 0.1, -k * 0.2 + i, 1.5, float(k)] for k in range(25)], dtype=np.float32)
        fields = [M["sensor_msgs/msg/PointField"](name=n, offset=4 * j, datatype=7, count=1) for j, n in enumerate("xyz")]
        fields.append(M["sensor_msgs/msg/PointField"](name="intensity", offset=12, datatype=7, count=1))
        out.append(("/points", "sensor_msgs/msg/PointCloud2", M["sensor_msgs/msg/PointCloud2"](
            header=H(i, "lidar"), height=1, width=25, fields=fields, is_bigendian=False, point_step=16, row_step=400,
            data=np.frombuffer(pts.tobytes(), dtype=np.uint8), is_dense=True)))
        img = (np.arange(4 * 6 * 3, dtype=np.uint32) * (i + 1) % 251).astype(np.uint8)
        out.append(("/camera/image", "sensor_msgs/msg/Image", M["sensor_msgs/msg/Image"](
            header=H(i, "cam"), height=4, width=6, encoding="rgb8", is_bigendian=0, step=18, data=img)))
        Q = M["geometry_msgs/msg/Quaternion"]  # noqa: N806
        P = M["geometry_msgs/msg/Point"]  # noqa: N806
        out.append(("/pose", "geometry_msgs/msg/PoseStamped", M["geometry_msgs/msg/PoseStamped"](
            header=H(i, "map"), pose=M["geometry_msgs/msg/Pose"](position=P(x=i * 1.5, y=-2.25, z=0.125),
                                                                 orientation=Q(x=0.0, y=0.0, z=math.sin(i / 10), w=math.cos(i / 10))))))
        V = M["geometry_msgs/msg/Vector3"]  # noqa: N806
        tr = lambda p, c, x: M["geometry_msgs/msg/TransformStamped"](header=H(i, p), child_frame_id=c, transform=M["geometry_msgs/msg/Transform"](translation=V(x=x, y=0.5, z=0.0), rotation=Q(x=0.0, y=0.0, z=0.0, w=1.0)))  # noqa: E731
        out.append(("/tf", "tf2_msgs/msg/TFMessage", M["tf2_msgs/msg/TFMessage"](transforms=[tr("odom", "base_link", 0.1 * i), tr("base_link", "laser", 0.3)])))
    return out


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize("zstd", [False, True])
@pytest.mark.parametrize("version", [8, 9])
def test_bags_written_by_rosbags_decode_exactly(run, tmp_path, storage, zstd, version):
    path = tmp_path / f"bag_{storage}_{zstd}_{version}"
    w = Writer(path, version=version, storage_plugin=StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP)
    if zstd:
        w.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    msgs = make_messages()
    with w:
        conns = {}
        for topic, typ, _ in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
        for k, (topic, typ, m) in enumerate(msgs):
            w.write(conns[topic], 1_700_000_000_000_000_000 + k * 1_000_000, TS.serialize_cdr(m, typ))
    info = json.loads(run("rosbag", "info", str(path), "--json").stdout)
    assert info["format"] == f"ros2-{storage}"
    assert {t["topic"]: t["messages"] for t in info["topics"]} == {"/scan": 6, "/points": 6, "/camera/image": 6, "/pose": 6, "/tf": 6}
    assert abs(info["duration_s"] - 0.029) < 1e-9
    lines = dump(run, path)
    assert [(x["topic"], x["log_time_ns"]) for x in lines] == [(t, 1_700_000_000_000_000_000 + k * 1_000_000) for k, (t, _, _) in enumerate(msgs)]
    for line, (topic, typ, m) in zip(lines, msgs):
        same(line["msg"], expected(typ, m))
    # And rosbags reads the same from it (our comparison path is symmetric).
    compare_with_rosbags(run, path)
    # Played as sensors: every scan, cloud, image and pose published; tf chained.
    prefix = f"test-rosbag-w-{os.getpid()}-{storage}-{zstd}-{version}"
    try:
        out = run("rosbag", "play", str(path), "--fast", "--json", "--prefix", prefix,
                  "--parent", "odom", "--child", "laser").stdout
    finally:
        for f in pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}.*"):
            f.unlink()
    streams = {s["topic"]: s for s in json.loads(out)["streams"]}
    assert streams["/scan"]["kind"] == "range" and streams["/scan"]["published"] == 6
    # 39 of 40 ranges finite and within [0.2, 8]; the rest beyond range_max as i grows.
    want_valid = sum(sum(1 for k in range(40) if k != 3 and 0.2 <= 0.5 + 0.25 * k + i <= 8.0) for i in range(6))
    assert streams["/scan"]["points"] == want_valid
    assert streams["/points"]["published"] == 6 and streams["/points"]["points"] == 6 * 25
    assert streams["/camera/image"]["kind"] == "image" and streams["/camera/image"]["published"] == 6
    assert streams["/pose"]["kind"] == "pose" and streams["/pose"]["published"] == 6
    assert streams["/tf"]["kind"] == "pose" and streams["/tf"]["published"] == 6
    assert all(s["skipped"] == 0 for s in streams.values())


def test_bare_ros2_mcap_and_a_missing_storage_file(run, tmp_path):
    path = tmp_path / "b"
    msgs = make_messages()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for topic, typ, _ in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
        for k, (topic, typ, m) in enumerate(msgs):
            w.write(conns[topic], 1_700_000_000_000_000_000 + k, TS.serialize_cdr(m, typ))
    (mcap,) = path.glob("*.mcap")
    info = json.loads(run("rosbag", "info", str(mcap), "--json").stdout)
    assert info["format"] == "mcap"
    assert sum(t["messages"] for t in info["topics"]) == len(msgs)
    assert {norm(t["type"]) for t in info["topics"]} >= {"sensor_msgs/msg/LaserScan", "tf2_msgs/msg/TFMessage"}
    lines = dump(run, mcap)
    for line, (topic, typ, m) in zip(lines, msgs):
        same(line["msg"], expected(typ, m))
    mcap.rename(mcap.with_suffix(".gone"))
    proc = run("rosbag", "dump", str(path), check=False)
    assert proc.returncode != 0
    assert "metadata.yaml" in proc.stderr and "does not exist" in proc.stderr
