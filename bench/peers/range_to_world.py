#!/usr/bin/env python3
"""Peer benchmark for `range_to_world`: one real 640x480 TUM depth image to world points, with
Open3D (`PointCloud.create_from_depth_image`) and with syncscan (`map_to_world`, timed by the
`range_to_world_timing` example), in the same run on the same image.

Prints one JSON line: {"syncscan_ms", "open3d_ms", "ratio", "image", "points": {...}}; the
times are medians over the iterations, `ratio` is open3d_ms / syncscan_ms (higher is better for
syncscan). Needs `pip install open3d` (and Debian's libusb-1.0-0 for its import).

    python3 bench/peers/range_to_world.py [--depth FILE.png] [--iters N]
"""
import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEFAULT_DEPTH = ROOT.parent / "shared/data/tum/rgbd_dataset_freiburg1_xyz/depth/1305031102.160407.png"


def open3d_ms(depth_path, iters):
    import numpy as np
    import open3d as o3d

    depth = o3d.io.read_image(str(depth_path))
    intr = o3d.camera.PinholeCameraIntrinsic(640, 480, 517.306408, 516.469215, 318.643040, 255.313989)
    extrinsic = np.eye(4)
    extrinsic[:3, 3] = [1.3, 0.6, 1.6]
    times = []
    n = 0
    for _ in range(iters):
        t = time.perf_counter()
        pcd = o3d.geometry.PointCloud.create_from_depth_image(depth, intr, extrinsic, depth_scale=5000.0, depth_trunc=1000.0)
        times.append((time.perf_counter() - t) * 1e3)
        n = len(pcd.points)
    return statistics.median(times), n


def syncscan_ms(depth_path, iters):
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "syncscan-core", "--example", "range_to_world_timing", "--", str(depth_path), str(iters)]
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
    row = json.loads(out.strip().splitlines()[-1])
    return row["median_ms"], row["points"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--depth", type=pathlib.Path, default=DEFAULT_DEPTH)
    ap.add_argument("--iters", type=int, default=200)
    args = ap.parse_args()
    if not args.depth.exists():
        sys.exit(f"error: depth image not found: {args.depth}")
    s_ms, s_n = syncscan_ms(args.depth, args.iters)
    o_ms, o_n = open3d_ms(args.depth, args.iters)
    print(json.dumps({"syncscan_ms": round(s_ms, 4), "open3d_ms": round(o_ms, 4), "ratio": round(o_ms / s_ms, 2),
                      "image": str(args.depth.name), "points": {"syncscan": s_n, "open3d": o_n}}))


if __name__ == "__main__":
    main()
