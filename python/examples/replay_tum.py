"""Fuse a TUM RGB-D sequence (depth + ground truth) like `syncscan replay tum DIR --json`.

    python python/examples/replay_tum.py ../shared/data/tum/rgbd_dataset_freiburg1_xyz [out.ply]
"""

import json
import sys

import syncscan


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out = sys.argv[2] if len(sys.argv) > 2 else None
    report = syncscan.replay_tum(sys.argv[1], out=out, cloud=True)
    cloud = report.pop("cloud")
    print(json.dumps(report, indent=2))
    print(f"cloud: {cloud.shape} float32, centroid {cloud.mean(axis=0)}")


if __name__ == "__main__":
    main()
