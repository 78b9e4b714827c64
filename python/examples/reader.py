"""Reads the newest range image of a topic, zero-copy, until the writer closes.

    python python/examples/reader.py demo-py
"""

import sys

import numpy as np

import syncscan


def main() -> None:
    topic = sys.argv[1] if len(sys.argv) > 1 else "demo-py"
    syncscan.wait_for_segment(topic, timeout=30.0)
    reader = syncscan.LatestReader(topic)
    while True:
        try:
            entry = reader.wait_newer(timeout=1.0)  # the GIL is released while waiting
        except syncscan.RecvError as e:
            print(f"done: {e}")
            break
        if entry is None:
            continue
        with entry:
            msg = entry.message()
            ranges = msg["array"]  # (nu, nv) float32 view of shared memory, no copy
            print(f"seq {entry.seq}: {msg['nu']}x{msg['nv']} mean range {np.nanmean(ranges):.3f} m")
        # `ranges` escaped the block: its slot stays pinned until it is garbage collected.
        del ranges


if __name__ == "__main__":
    main()
