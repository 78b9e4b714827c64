#!/usr/bin/env python3
"""Peer benchmark for reading ROS bags: `syncscan rosbag play --fast` (read, decode, convert
each PointCloud2 to a point batch and publish it into a Multi-Buffer) next to the `rosbags`
library (PyPI) reading and deserializing the same messages (`AnyReader.messages()` +
`deserialize`), in the same run.

The bag is a lidar-sized bag written with rosbags' writers: `--messages` PointCloud2 messages
of `--points` points (x, y, z, intensity float32) at 10 Hz, as a ROS 2 bag with sqlite3
(default) or MCAP storage, or as a ROS 1 bag (`--storage ros1`). Or an existing bag (`--bag
PATH`, e.g. the real bags of SYNCSCAN_TEST_DATA): then both sides handle the messages of the
topics `syncscan rosbag play` publishes (rosbags reads and deserializes the same topics).

syncscan is timed over the whole process (start, open, every message read, decoded, converted
and published into its Multi-Buffer, exit); rosbags over opening the bag and reading and
deserializing every message (`AnyReader.messages()` + `deserialize`; its import and typestore
are outside the clock). Rounds alternate the two; the figure is the median of `--repeats`
rounds. The machine may be loaded: the ratio of the two, measured side by side, is the figure.

Prints one JSON line: {"syncscan_msgs_per_s", "rosbags_msgs_per_s", "ratio", "messages",
"points", "storage", "rounds": [[syncscan, rosbags], ...]}; `ratio` is syncscan / rosbags (the
goal is >= 5). Also per CPU second (`syncscan_msgs_per_cpu_s`, `rosbags_msgs_per_cpu_s`,
`cpu_ratio`: the syncscan process's user + system time, every thread, against the Python
process's), the steadier figure on a loaded machine.

Needs `pip install rosbags numpy` and a built `syncscan` (SYNCSCAN_BIN, else
target/release/syncscan, else target/debug/syncscan).

    python3 bench/peers/rosbag.py [--messages N] [--points N] [--storage sqlite3|mcap|ros1]
        [--bag PATH] [--repeats N]
"""
import argparse
import json
import os
import pathlib
import resource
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

    ros1 = storage == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    M = ts.types  # noqa: N806
    ty = "sensor_msgs/msg/PointCloud2"
    fields = [M["sensor_msgs/msg/PointField"](name=n, offset=4 * j, datatype=7, count=1) for j, n in enumerate(["x", "y", "z", "intensity"])]
    rng = np.random.default_rng(1)
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        path = path.with_suffix(".bag")
        w = Writer1(path)
        w.open()
        serialize = lambda m: ts.serialize_ros1(m, ty)  # noqa: E731
    else:
        plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
        w = Writer(path, version=8, storage_plugin=plugin)
        w.open()
        serialize = lambda m: ts.serialize_cdr(m, ty)  # noqa: E731
    try:
        conn = w.add_connection("/points", ty, typestore=ts)
        base = rng.normal(size=(points, 4)).astype(np.float32)
        for k in range(messages):
            t = 1_700_000_000_000_000_000 + k * 100_000_000
            pts = base + np.float32(k * 1e-3)
            stamp = M["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
            header = M["std_msgs/msg/Header"](seq=k, stamp=stamp, frame_id="lidar") if ros1 else M["std_msgs/msg/Header"](stamp=stamp, frame_id="lidar")
            msg = M[ty](header=header, height=1, width=points, fields=fields, is_bigendian=False, point_step=16, row_step=16 * points,
                        data=np.frombuffer(pts.tobytes(), dtype=np.uint8), is_dense=True)
            w.write(conn, t, serialize(msg))
    finally:
        w.close()
    return path


def run_rosbags(path, topics):
    """Reads and deserializes every message of `topics` (all when None)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t0, c0 = time.perf_counter(), time.process_time()
    n = 0
    with AnyReader([pathlib.Path(path)], default_typestore=ts) as r:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        for c, _, raw in r.messages(connections=conns):
            r.deserialize(raw, c.msgtype)
            n += 1
    return n, time.perf_counter() - t0, time.process_time() - c0


def child_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_syncscan(binary, path, prefix):
    """Plays the bag; returns (entries published, wall s, CPU s of the process, topics played)."""
    t0, c0 = time.perf_counter(), child_cpu()
    try:
        out = subprocess.run([str(binary), "rosbag", "play", str(path), "--fast", "--json", "--prefix", prefix, "--slots", "8"],
                             capture_output=True, text=True, check=True).stdout
    finally:
        for f in pathlib.Path("/dev/shm").glob(f"syncscan.{prefix}.*"):
            f.unlink()
    dt, cpu = time.perf_counter() - t0, child_cpu() - c0
    streams = json.loads(out)["streams"]
    return sum(s["published"] for s in streams), dt, cpu, {s["topic"] for s in streams if s["published"] > 0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--messages", type=int, default=3000)
    ap.add_argument("--points", type=int, default=4000)
    ap.add_argument("--storage", choices=["sqlite3", "mcap", "ros1"], default="sqlite3")
    ap.add_argument("--bag", type=pathlib.Path, help="an existing bag instead of the generated lidar bag")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    binary = syncscan_bin()
    with tempfile.TemporaryDirectory() as d:
        if a.bag:
            path, storage, points = a.bag, "given", None
        else:
            path = make_bag(pathlib.Path(d) / "bag", a.messages, a.points, a.storage)
            storage, points = a.storage, a.points
        s_rates, r_rates, s_cpu, r_cpu = [], [], [], []
        for i in range(a.repeats):
            n, dt, cpu, topics = run_syncscan(binary, path, f"bench-rosbag-{os.getpid()}-{i}")
            if n == 0:
                sys.exit(f"syncscan rosbag play published nothing from {path} (a tf-only bag needs --parent/--child)")
            if not a.bag:
                assert n == a.messages, (n, a.messages)
            s_rates.append(n / dt)
            s_cpu.append(n / cpu)
            m, dt, cpu = run_rosbags(path, topics)
            assert m == n, f"rosbags read {m} messages of {sorted(topics)}, syncscan published {n}"
            r_rates.append(m / dt)
            r_cpu.append(m / cpu)
    s, r = statistics.median(s_rates), statistics.median(r_rates)
    sc, rc = statistics.median(s_cpu), statistics.median(r_cpu)
    print(json.dumps({"syncscan_msgs_per_s": round(s, 1), "rosbags_msgs_per_s": round(r, 1), "ratio": round(s / r, 2),
                      "syncscan_msgs_per_cpu_s": round(sc, 1), "rosbags_msgs_per_cpu_s": round(rc, 1), "cpu_ratio": round(sc / rc, 2),
                      "messages": n, "points": points, "storage": storage, "bag": str(a.bag) if a.bag else None,
                      "rounds": [[round(x, 1), round(y, 1)] for x, y in zip(s_rates, r_rates)],
                      "syncscan_bin": str(binary)}))


if __name__ == "__main__":
    main()
