#!/usr/bin/env python3
"""Peer benchmark for reading ROS bags: `syncscan rosbag play --fast` (read, decode, convert
each PointCloud2 to a point batch and publish it into a Multi-Buffer) next to the `rosbags`
library (PyPI) reading and deserializing the same messages (`AnyReader.messages()` +
`deserialize`), in the same run.

The bag is a lidar-sized ROS 2 bag written with rosbags' writer: `--messages` PointCloud2
messages of `--points` points (x, y, z, intensity float32), sqlite3 storage by default. Both
sides are timed over the whole process work (open + every message), the median of `--repeats`.

Prints one JSON line: {"syncscan_msgs_per_s", "rosbags_msgs_per_s", "ratio", "messages",
"points", "storage"}; `ratio` is syncscan / rosbags (the goal is >= 5).

Needs `pip install rosbags numpy` and a built `syncscan` (SYNCSCAN_BIN, else
target/release/syncscan, else target/debug/syncscan).

    python3 bench/peers/rosbag.py [--messages N] [--points N] [--storage sqlite3|mcap] [--repeats N]
"""
import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def syncscan_bin():
    env = os.environ.get("SYNCSCAN_BIN")
    if env:
        return pathlib.Path(env)
    for p in (ROOT / "target" / "release" / "syncscan", ROOT / "target" / "debug" / "syncscan"):
        if p.exists():
            return p
    sys.exit("no syncscan binary: build it (cargo build --release -p syncscan-cli) or set SYNCSCAN_BIN")


def make_bag(path, messages, points, storage):
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    M = ts.types  # noqa: N806
    fields = [M["sensor_msgs/msg/PointField"](name=n, offset=4 * j, datatype=7, count=1) for j, n in enumerate(["x", "y", "z", "intensity"])]
    rng = np.random.default_rng(1)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conn = w.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=ts)
        base = rng.normal(size=(points, 4)).astype(np.float32)
        for k in range(messages):
            t = 1_700_000_000_000_000_000 + k * 100_000_000
            pts = base + np.float32(k * 1e-3)
            msg = M["sensor_msgs/msg/PointCloud2"](
                header=M["std_msgs/msg/Header"](stamp=M["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9), frame_id="lidar"),
                height=1, width=points, fields=fields, is_bigendian=False, point_step=16, row_step=16 * points,
                data=np.frombuffer(pts.tobytes(), dtype=np.uint8), is_dense=True)
            w.write(conn, t, ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))


def run_rosbags(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t0 = time.perf_counter()
    n = 0
    pts = 0
    with AnyReader([pathlib.Path(path)], default_typestore=ts) as r:
        for c, _, raw in r.messages():
            m = r.deserialize(raw, c.msgtype)
            pts += m.width * m.height
            n += 1
    return n, time.perf_counter() - t0


def run_syncscan(binary, path, prefix):
    t0 = time.perf_counter()
    try:
        out = subprocess.run([str(binary), "rosbag", "play", str(path), "--fast", "--json", "--prefix", prefix, "--slots", "8"],
                             capture_output=True, text=True, check=True).stdout
    finally:
        for f in pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}.*"):
            f.unlink()
    dt = time.perf_counter() - t0
    streams = json.loads(out)["streams"]
    return sum(s["published"] for s in streams), dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--messages", type=int, default=3000)
    ap.add_argument("--points", type=int, default=4000)
    ap.add_argument("--storage", choices=["sqlite3", "mcap"], default="sqlite3")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    binary = syncscan_bin()
    with tempfile.TemporaryDirectory() as d:
        path = pathlib.Path(d) / "bag"
        make_bag(path, a.messages, a.points, a.storage)
        s_rates, r_rates = [], []
        for i in range(a.repeats):
            n, dt = run_syncscan(binary, path, f"bench-rosbag-{os.getpid()}-{i}")
            assert n == a.messages, (n, a.messages)
            s_rates.append(n / dt)
            n, dt = run_rosbags(path)
            assert n == a.messages
            r_rates.append(n / dt)
    s, r = statistics.median(s_rates), statistics.median(r_rates)
    print(json.dumps({"syncscan_msgs_per_s": round(s, 1), "rosbags_msgs_per_s": round(r, 1), "ratio": round(s / r, 2),
                      "messages": a.messages, "points": a.points, "storage": a.storage, "syncscan_bin": str(binary)}))


if __name__ == "__main__":
    main()
