"""Range image to world points from Python: `RangeModel.map_to_world` next to the same mapping
written in vectorized numpy, in the same run.

    python python/bench/map_points.py [--json] [--repeat N]

A 640x480 z-depth pinhole image (TUM freiburg1 intrinsics) with 10 % invalid cells and a
rigid pose. Prints the median time per image of each (and that both give the same points);
`--json` prints one line {"cells", "syncscan_us", "numpy_us", "ratio"}. A benchmark, not a test.
"""

import argparse
import json
import time

import numpy as np

import syncscan

FX, FY, CX, CY = 517.306408, 516.469215, 318.643040, 255.313989
NU, NV = 480, 640


def numpy_map(ranges, pose, rays):
    valid = np.isfinite(ranges) & (ranges > 0)
    p = rays[valid] * ranges[valid][:, None]
    return (p @ pose[:3, :3].T + pose[:3, 3]).astype(np.float32)


def median_us(f, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter_ns()
        f()
        times.append(time.perf_counter_ns() - t)
    times.sort()
    return times[len(times) // 2] / 1000


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=50)
    a = ap.parse_args()
    rng = np.random.default_rng(1)
    ranges = rng.uniform(0.5, 4.0, (NU, NV)).astype(np.float32)
    ranges[rng.random((NU, NV)) < 0.1] = np.nan
    c, s = np.cos(0.3), np.sin(0.3)
    pose = np.array([[c, -s, 0, 0.5], [s, c, 0, -0.2], [0, 0, 1, 1.0], [0, 0, 0, 1]])
    model = syncscan.RangeModel.pinhole(FX, FY, CX, CY, z_depth=True)
    i, j = np.mgrid[0:NU, 0:NV]
    rays = np.stack([(j - CX) / FX, (i - CY) / FY, np.ones((NU, NV))], axis=-1)
    ours, ref = model.map_to_world(ranges, pose), numpy_map(ranges, pose, rays)
    np.testing.assert_allclose(ours, ref, atol=1e-4)
    t_ours = median_us(lambda: model.map_to_world(ranges, pose), a.repeat)
    t_np = median_us(lambda: numpy_map(ranges, pose, rays), a.repeat)
    doc = {"cells": NU * NV, "syncscan_us": round(t_ours, 1), "numpy_us": round(t_np, 1),
           "ratio": round(t_np / t_ours, 2)}
    if a.json:
        print(json.dumps(doc))
    else:
        print(f"{NU}x{NV} cells, {len(ours)} points: syncscan {t_ours:.0f} us, numpy {t_np:.0f} us "
              f"({doc['ratio']}x)")


if __name__ == "__main__":
    main()
