#!/usr/bin/env python3
"""Peer benchmark for occupancy ray insertion: the same depth frames inserted at 20 mm into
syncscan's dense work-cell map (`syncscan_apps::explore::OccupancyMap`, timed by the
`occupancy_insert` example) and into OctoMap's `OcTree.insertPointCloud`, in the same run.

The frames are synthetic depth images of a pinhole camera (320 x 240 cells, 60 x 47 degrees)
at the middle of the seed's 4 x 4 x 2 m work cell, looking in four directions, with ranges
around 1.5 m, so every end point lies inside the cell. Both sides use OctoMap's per-frame rule
(each voxel updated once per frame, occupied wins) and its default log-odds model.

Prints one JSON line: {"syncscan_points_per_s", "octomap_points_per_s", "ratio", "points",
"frames", "voxels": {...}}; rates are medians over the repeats, `ratio` is syncscan / octomap
(the goal is >= 2). Without --json the same numbers are printed as text.

Needs `pip install pyoctomap numpy` (pyoctomap bundles the OctoMap library) and a Rust
toolchain (it runs `cargo run --release -p syncscan-apps --example occupancy_insert`).

    python3 bench/peers/occupancy.py [--json] [--frames N] [--repeats N]
"""
import argparse
import json
import math
import pathlib
import statistics
import struct
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
RES = 0.02


def make_frames(n_frames, width=320, height=240, fov_deg=60.0):
    import numpy as np

    f = (width / 2) / math.tan(math.radians(fov_deg) / 2)
    jj, ii = np.meshgrid(np.arange(width), np.arange(height))
    dirs = np.stack([(jj - (width - 1) / 2) / f, (ii - (height - 1) / 2) / f, np.ones_like(jj, dtype=float)], -1)
    dirs = dirs.reshape(-1, 3) / np.linalg.norm(dirs.reshape(-1, 3), axis=1, keepdims=True)
    frames = []
    for k in range(n_frames):
        yaw = k * math.pi / 2 + 0.3
        origin = np.array([0.1 * math.cos(k), 0.1 * math.sin(k), 1.0])
        # Camera z forward along yaw, rows down (-z world).
        z = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        x = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        y = np.cross(z, x)
        rot = np.stack([x, y, z], 1)
        d = 1.5 + 0.15 * np.sin(7 * dirs[:, 0] + k) * np.cos(5 * dirs[:, 1])
        pts = origin + (dirs * d[:, None]) @ rot.T
        frames.append((origin, pts))
    return frames


def write_frames(path, frames):
    with open(path, "wb") as out:
        out.write(b"SSRAYS1\0")
        out.write(struct.pack("<I", len(frames)))
        for origin, pts in frames:
            out.write(struct.pack("<3d", *origin))
            out.write(struct.pack("<I", len(pts)))
            out.write(pts.astype("<f4").tobytes())


def octomap_rate(frames, repeats):
    import numpy as np
    import pyoctomap

    points = sum(len(p) for _, p in frames)
    rates = []
    occupied = free = 0
    for _ in range(repeats):
        tree = pyoctomap.OcTree(RES)
        data = [(np.ascontiguousarray(o, dtype=np.float64), np.ascontiguousarray(p, dtype=np.float64)) for o, p in frames]
        t = time.perf_counter()
        for origin, pts in data:
            tree.insertPointCloud(pts, origin)
        rates.append(points / (time.perf_counter() - t))
    # Voxel counts of the last tree, in 20 mm voxels (a pruned leaf of depth d covers
    # 8^(16 - d) of them).
    occupied = free = 0
    depth = tree.getTreeDepth()
    for leaf in tree.begin_leafs():
        n = 1 << (3 * (depth - leaf.getDepth()))
        if tree.isNodeOccupied(leaf.current_node):
            occupied += n
        else:
            free += n
    return statistics.median(rates), occupied, free


def syncscan_rate(path, repeats):
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "syncscan-apps", "--example", "occupancy_insert", "--",
           str(path), str(repeats)]
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    if args.frames < 1 or args.repeats < 1:
        sys.exit("error: --frames and --repeats must be positive")
    try:
        import numpy  # noqa: F401
        import pyoctomap  # noqa: F401
    except ImportError as e:
        sys.exit(f"error: {e}; run `pip install pyoctomap numpy`")
    frames = make_frames(args.frames)
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "frames.bin"
        write_frames(path, frames)
        s = syncscan_rate(path, args.repeats)
    o_rate, o_occ, o_free = octomap_rate(frames, args.repeats)
    row = {
        "syncscan_points_per_s": round(s["points_per_s"]),
        "octomap_points_per_s": round(o_rate),
        "ratio": round(s["points_per_s"] / o_rate, 2),
        "points": s["points"],
        "frames": s["frames"],
        "voxels": {"syncscan_occupied": s["occupied"], "syncscan_free": s["free"],
                   "octomap_occupied": o_occ, "octomap_free": o_free},
    }
    if args.json:
        print(json.dumps(row))
    else:
        print(f"syncscan {row['syncscan_points_per_s']:,} points/s, OctoMap {row['octomap_points_per_s']:,} points/s, "
              f"ratio {row['ratio']} ({row['points']:,} points in {row['frames']} frames at {RES * 1000:.0f} mm)")
        print(f"voxels: {row['voxels']}")


if __name__ == "__main__":
    main()
