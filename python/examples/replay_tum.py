"""Fuse a TUM RGB-D sequence (depth + ground truth) like `syncscan replay tum DIR --json`.

    python python/examples/replay_tum.py [DIR [out.ply]]

DIR defaults to `$SYNCSCAN_TEST_DATA/tum/rgbd_dataset_freiburg1_xyz` (the team's data directory;
any TUM RGB-D sequence folder works, e.g. one downloaded from the TUM benchmark site).
"""

import json
import os
import sys

import syncscan


def main() -> None:
    data = os.environ.get("SYNCSCAN_TEST_DATA")
    if len(sys.argv) >= 2:
        folder = sys.argv[1]
    elif data:
        folder = os.path.join(data, "tum", "rgbd_dataset_freiburg1_xyz")
    else:
        sys.exit(f"no sequence given and SYNCSCAN_TEST_DATA is unset\n{__doc__}")
    out = sys.argv[2] if len(sys.argv) > 2 else None
    report = syncscan.replay_tum(folder, out=out, cloud=True)
    cloud = report.pop("cloud")
    print(json.dumps(report, indent=2))
    print(f"cloud: {cloud.shape} float32, centroid {cloud.mean(axis=0)}")


if __name__ == "__main__":
    main()
