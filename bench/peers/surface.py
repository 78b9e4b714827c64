#!/usr/bin/env python3
"""Peer benchmark for online surface reconstruction (issue #8): syncscan's TSDF against Open3D's
`open3d.t.geometry.VoxelBlockGrid` TSDF, on identical input, in the same run.

1. Renders a sequence of simulated depth frames (640x480, the simulated ToF's default noise,
   the simulated hand-guided sweep around a built-in scene) with the `render_frames` example:
   16-bit depth PNGs and a `frames.txt` index with the camera poses (skipped with --frames-dir).
2. syncscan integrates them in-process (`integrate_frames` example, timed in Rust; PNG decoding
   happens before the clock starts; like Open3D's loop, integration only, the mesh is extracted
   once at the end and timed as `ms_final_mesh`; the per-frame incremental re-mesh is measured
   by `cargo bench -p syncscan-apps --bench integrate_frame`) and writes its mesh as binary PLY.
3. Open3D integrates the same PNGs with the same poses, intrinsics, voxel size, truncation
   (`trunc_voxel_multiplier`), depth limit and 8^3 blocks (`compute_unique_block_coordinates` +
   `integrate` timed per frame, images decoded before the clock starts), then
   `extract_triangle_mesh` with the same weight threshold; the mesh is written as binary PLY.
4. Both meshes are scored by the same evaluator, `syncscan eval surface --views frames.txt`:
   accuracy = mean distance from the mesh to the true surface, completeness = share of the
   true surface visible from the frames that lies within 2 voxels of the mesh.

Prints a table on stderr; with --json one line on stdout:
{"syncscan": {"ms_per_frame", "accuracy_mm", "completeness", ...}, "open3d": {...same...}, "setup": {...}}
`ms_per_frame` is wall time per frame; `cpu_ms_per_frame` the process CPU time of the same calls
(all threads), the per-core cost. Both sides use every core unless --threads N is given: then
syncscan runs with --threads N and Open3D in this process pinned to N cores (its CPU kernels use
OpenMP and TBB; OMP_NUM_THREADS alone does not bound TBB).

Needs: python3 with numpy and open3d (0.20 is what it was written against; Open3D's import needs
Debian's libusb-1.0-0), and cargo (it builds and runs the syncscan examples and CLI). It installs
nothing. Set SYNCSCAN_WORKSPACE to run cargo in another checkout of the workspace. Usage:

    python3 bench/peers/surface.py [--voxel 0.01] [--scene object] [--frames 60] [--json]
        [--frames-dir DIR] [--keep DIR] [--trunc-voxels 4] [--weight-threshold 1] [--threads N]
        [--evaluator cli|example]
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def cargo(args, capture=True):
    cmd = ["cargo"] + args
    res = subprocess.run(cmd, cwd=os.environ.get("SYNCSCAN_WORKSPACE", ROOT), check=True, capture_output=capture, text=True)
    return res.stdout if capture else ""


def read_frames(index):
    camera, scale, drange, frames = None, None, (0.1, 3.0), []
    for raw in open(index):
        line = raw.split("#")[0].split()
        if not line:
            continue
        if line[0] == "camera":
            camera = [float(v) for v in line[1:7]]
        elif line[0] == "depth_scale":
            scale = float(line[1])
        elif line[0] == "depth_range":
            drange = (float(line[1]), float(line[2]))
        elif line[0] == "frame":
            frames.append((line[1], [float(v) for v in line[2:9]]))
    return camera, scale, drange, frames


def pose_matrix(v):
    """world_T_camera from tx ty tz qx qy qz qw."""
    import numpy as np

    tx, ty, tz, x, y, z, w = v
    n = (x * x + y * y + z * z + w * w) ** 0.5
    x, y, z, w = x / n, y / n, z / n, w / n
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, 3] = [tx, ty, tz]
    return m


def run_open3d(index, voxel, trunc_voxels, weight_threshold, out_ply):
    import numpy as np
    import open3d as o3d
    import open3d.core as o3c

    camera, scale, drange, frames = read_frames(index)
    w, h, fx, fy, cx, cy = camera
    device = o3c.Device("CPU:0")
    K = o3c.Tensor(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]]), o3c.float64)
    base = pathlib.Path(index).parent
    depths = [o3d.t.io.read_image(str(base / f)).to(device) for f, _ in frames]
    extr = [o3c.Tensor(np.linalg.inv(pose_matrix(p)), o3c.float64) for _, p in frames]
    vbg = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight"),
        attr_dtypes=(o3c.float32, o3c.float32),
        attr_channels=((1), (1)),
        voxel_size=voxel,
        block_resolution=8,
        block_count=100000,
        device=device,
    )
    times = []
    cpu = 0.0
    blocks = 0
    for d, e in zip(depths, extr):
        c = time.process_time()
        t = time.perf_counter()
        coords = vbg.compute_unique_block_coordinates(d, K, e, scale, drange[1], trunc_voxels)
        vbg.integrate(coords, d, K, e, scale, drange[1], trunc_voxels)
        times.append(time.perf_counter() - t)
        cpu += time.process_time() - c
        blocks += coords.shape[0]
    t = time.perf_counter()
    mesh = vbg.extract_triangle_mesh(weight_threshold=weight_threshold).to_legacy()
    mesh_s = time.perf_counter() - t
    o3d.io.write_triangle_mesh(str(out_ply), mesh, write_ascii=False)
    return {
        "ms_per_frame": 1e3 * sum(times) / len(times),
        "ms_per_frame_median": 1e3 * sorted(times)[len(times) // 2],
        "cpu_ms_per_frame": 1e3 * cpu / len(times),
        "blocks_touched_per_frame": blocks / len(times),
        "threads": len(os.sched_getaffinity(0)),
        "ms_final_mesh": 1e3 * mesh_s,
        "triangles": len(mesh.triangles),
        "version": o3d.__version__,
    }


EVALUATOR = {"cmd": None}


def pick_evaluator(choice):
    """`syncscan eval surface` (the CLI) if it builds, else the `eval_surface` example, which makes
    the same library call and prints the same fields (`--evaluator example` skips the CLI)."""
    if choice == "example":
        EVALUATOR["cmd"] = ["run", "--quiet", "--release", "-p", "syncscan-apps", "--example", "eval_surface", "--"]
        EVALUATOR["name"] = "eval_surface example"
        return
    try:
        cargo(["build", "--quiet", "--release", "-p", "syncscan-cli"])
        EVALUATOR["cmd"] = ["run", "--quiet", "--release", "-p", "syncscan-cli", "--", "eval", "surface"]
        EVALUATOR["name"] = "syncscan eval surface"
    except subprocess.CalledProcessError:
        print("warning: syncscan-cli does not build; evaluating with the eval_surface example", file=sys.stderr)
        EVALUATOR["cmd"] = ["run", "--quiet", "--release", "-p", "syncscan-apps", "--example", "eval_surface", "--"]
        EVALUATOR["name"] = "eval_surface example"


def evaluate(mesh, scene, index, voxel):
    out = cargo(EVALUATOR["cmd"] + ["--mesh", str(mesh), "--scene", scene, "--views", str(index), "--voxel", str(voxel), "--json"])
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voxel", type=float, default=0.01, help="voxel size, metres")
    ap.add_argument("--scene", default="object")
    ap.add_argument("--frames", type=int, default=60, help="frames to render")
    ap.add_argument("--frames-dir", type=pathlib.Path, help="use frames already rendered here")
    ap.add_argument("--keep", type=pathlib.Path, help="write frames and meshes here instead of a temp dir")
    ap.add_argument("--trunc-voxels", type=float, default=4.0)
    ap.add_argument("--weight-threshold", type=float, default=1.0)
    ap.add_argument("--threads", type=int, help="threads for both: syncscan's --threads; Open3D pinned to that many "
                    "cores (and OMP_NUM_THREADS) (default: each uses every core)")
    ap.add_argument("--evaluator", choices=["cli", "example"], default="cli",
                    help="score with `syncscan eval surface` (cli, falls back to the example if it does not build) or "
                         "the eval_surface example (same library call, no CLI build)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.threads:
        # Read by Open3D's OpenMP runtime when open3d is first imported (in run_open3d).
        os.environ["OMP_NUM_THREADS"] = str(args.threads)

    tmp = None
    if args.keep:
        work = args.keep
        work.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="syncscan-surface-")
        work = pathlib.Path(tmp.name)
    cargo(["build", "--quiet", "--release", "-p", "syncscan-apps", "--example", "render_frames", "--example", "integrate_frames",
           "--example", "eval_surface"])
    pick_evaluator(args.evaluator)
    if args.frames_dir:
        index = args.frames_dir / "frames.txt"
    else:
        fdir = work / "frames"
        cargo(["run", "--quiet", "--release", "-p", "syncscan-apps", "--example", "render_frames", "--", "--out", str(fdir),
               "--scene", args.scene, "--frames", str(args.frames)])
        index = fdir / "frames.txt"
    if not index.exists():
        sys.exit(f"error: no frames index at {index}")

    s_ply = work / f"syncscan_{args.voxel}.ply"
    o_ply = work / f"open3d_{args.voxel}.ply"
    s = json.loads(cargo(["run", "--quiet", "--release", "-p", "syncscan-apps", "--example", "integrate_frames", "--",
                          "--frames", str(index), "--voxel", str(args.voxel), "--out", str(s_ply),
                          "--trunc-voxels", str(args.trunc_voxels), "--min-weight", str(args.weight_threshold),
                          "--no-mesh-per-frame"] + (["--threads", str(args.threads)] if args.threads else [])).strip().splitlines()[-1])
    if args.threads:
        # Open3D 0.20's CPU kernels run on TBB as well as OpenMP, and TBB ignores OMP_NUM_THREADS:
        # pin this process (Open3D is imported below, in it) to the first N cores.
        os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[: args.threads])
    o = run_open3d(index, args.voxel, args.trunc_voxels, args.weight_threshold, o_ply)
    se = evaluate(s_ply, args.scene, index, args.voxel)
    oe = evaluate(o_ply, args.scene, index, args.voxel)

    def row(t, e):
        return {"ms_per_frame": round(t["ms_per_frame"], 3), "accuracy_mm": round(e["accuracy_mm"], 3),
                "completeness": round(e["completeness"], 4), "accuracy_p95_mm": round(e["accuracy_p95_mm"], 3),
                "ms_per_frame_median": round(t["ms_per_frame_median"], 3), "ms_final_mesh": round(t["ms_final_mesh"], 3),
                "cpu_ms_per_frame": round(t["cpu_ms_per_frame"], 3), "blocks_touched_per_frame": round(t["blocks_touched_per_frame"], 1),
                "triangles": e["triangles"]}

    result = {"syncscan": dict(row(s, se), threads=s["threads"]),
              "open3d": dict(row(o, oe), version=o["version"], threads=o["threads"]),
              "setup": {"voxel_m": args.voxel, "scene": args.scene, "frames": s["frames"], "trunc_voxels": args.trunc_voxels,
                        "weight_threshold": args.weight_threshold, "truth_samples": se["truth_samples"],
                        "evaluator": EVALUATOR["name"],
                        "cpus": os.cpu_count(), "loadavg_1min_at_end": round(os.getloadavg()[0], 2)}}
    for name in ("syncscan", "open3d"):
        r = result[name]
        print(f"{name:9s} {r['ms_per_frame']:8.2f} ms/frame (cpu {r['cpu_ms_per_frame']:6.2f})  accuracy {r['accuracy_mm']:6.3f} mm (p95 {r['accuracy_p95_mm']:6.3f})"
              f"  completeness {r['completeness']:.4f}  triangles {r['triangles']}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    if tmp:
        tmp.cleanup()


if __name__ == "__main__":
    main()
