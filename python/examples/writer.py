"""Publishes simulated 64x48 range images on a topic at 50 Hz, as wire messages.

    python python/examples/writer.py demo-py 200      # then, elsewhere: python python/examples/reader.py demo-py
"""

import sys
import time

import numpy as np

import syncscan


def main() -> None:
    topic = sys.argv[1] if len(sys.argv) > 1 else "demo-py"
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    nu, nv = 64, 48
    with syncscan.Writer(topic, slots=8, capacity=64 * 1024) as writer:
        print(f"writing {count} range images to {writer.segment}")
        u = np.linspace(0, np.pi, nu, dtype=np.float32)[:, None]
        for i in range(count):
            ranges = (2.0 + 0.5 * np.sin(u + 0.1 * i)) * np.ones((nu, nv), np.float32)
            msg = syncscan.encode_range_image(ranges, sensor_id=1, sequence=i, stamp_ns=time.time_ns())
            writer.publish(msg, stamp_ns=time.time_ns())
            time.sleep(0.02)


if __name__ == "__main__":
    main()
