"""Run the simulated 3D-Modeller (`syncscan sim sensors`) and fuse its stripe profiler with its
tracker in Python: SensorInfo from the companion buffers, a Fuser pumped from fifo readers,
world points as numpy arrays; then stop the simulation (SIGTERM).

    python python/examples/fuse_sim.py [--seconds 5]

It runs the `syncscan` binary the package bundles (`SYNCSCAN_BIN` overrides it).
"""

import argparse
import os
import time

import numpy as np

import syncscan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    a = ap.parse_args()
    prefix = f"example-{os.getpid()}"
    with syncscan.Process(["sim", "sensors", "--seconds", "600", "--warmup", "1", "--prefix", prefix]) as sim:
        lsp = syncscan.SensorInfo.read(f"{prefix}.lsp", timeout=60)
        tracker = syncscan.SensorInfo.read(f"{prefix}.tracker", timeout=60)
        print(lsp)
        print(tracker)
        fuser = syncscan.Fuser.from_info(lsp, tracker.id)
        readers = [syncscan.FifoReader(f"{prefix}.lsp"), syncscan.FifoReader(f"{prefix}.tracker")]
        points = []
        end = time.monotonic() + a.seconds
        while time.monotonic() < end:
            fuser.pump(*readers)
            points += [f.points for f in fuser.frames()]
            time.sleep(0.01)
        cloud = np.concatenate(points) if points else np.zeros((0, 3), np.float32)
        print(f"{len(points)} stripes fused, {len(cloud)} world points, bounds "
              f"{cloud.min(axis=0) if len(cloud) else None} .. {cloud.max(axis=0) if len(cloud) else None}")
        print("fuser stats:", fuser.stats)
        for r in readers:
            r.close()
    print("simulation stopped, exit code", sim.returncode)


if __name__ == "__main__":
    main()
