#!/usr/bin/env python3
"""Where the bytes of a syncscan MCAP recording go (issue #24, recording size).

Per channel: messages, uncompressed bytes, and bytes after zstd level 3 of the channel alone in
1 MiB blocks (an estimate: the recorder's chunks interleave channels, so the file can be
smaller where two channels carry the same bytes, e.g. a raw image and its foxglove.RawImage).
With `--mesh-interval MS,...`: how many mesh deltas (and raw bytes) a recorder would write if
it kept each mesh chunk at most once per interval (by log time), the newest one held and
written when the interval has passed.

Needs `pip install mcap zstandard` (tests/requirements.txt).

    python3 scripts/recording_sizes.py RECORDING.mcap [--mesh-interval 500,1000,2000]
"""
import argparse
import collections

import zstandard
from mcap.reader import make_reader


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mcap")
    ap.add_argument("--mesh-interval", default="", help="comma-separated intervals, ms")
    a = ap.parse_args()
    data = collections.defaultdict(bytearray)
    counts = collections.Counter()
    mesh = []  # (log time, chunk key bytes, size) of the raw mesh deltas
    with open(a.mcap, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages():
            data[ch.topic] += msg.data
            counts[ch.topic] += 1
            if ch.topic.startswith("syncscan/") and ch.topic.endswith(".mesh") and len(msg.data) >= 60:
                mesh.append((msg.log_time, bytes(msg.data[48:60]), len(msg.data)))
    z = zstandard.ZstdCompressor(level=3)
    rows = []
    for topic, b in data.items():
        packed = sum(len(z.compress(bytes(b[i:i + (1 << 20)]))) for i in range(0, len(b), 1 << 20))
        rows.append((packed, len(b), counts[topic], topic))
    print(f"{'channel':50s} {'messages':>8s} {'MB':>8s} {'zstd MB':>8s}")
    for packed, n, c, topic in sorted(rows, reverse=True):
        print(f"{topic:50s} {c:8d} {n / 1e6:8.1f} {packed / 1e6:8.1f}")
    print(f"{'all channels':50s} {sum(counts.values()):8d} {sum(r[1] for r in rows) / 1e6:8.1f} "
          f"{sum(r[0] for r in rows) / 1e6:8.1f}")
    if mesh:
        print(f"mesh: {len(mesh)} deltas of {len(set(k for _, k, _ in mesh))} chunks")
    for iv in [int(x) for x in a.mesh_interval.split(",") if x]:
        last, held, n, size = {}, {}, 0, 0
        for t, k, s in mesh:
            for due in [h for h in held if t - last[h] >= iv * 1_000_000]:
                n, size = n + 1, size + held.pop(due)
                last[due] = t
            if k not in last or t - last[k] >= iv * 1_000_000:
                n, size = n + 1, size + s
                last[k] = t
                held.pop(k, None)
            else:
                held[k] = s
        n, size = n + len(held), size + sum(held.values())
        print(f"mesh at most once per {iv} ms per chunk: {n} deltas, {size / 1e6:.1f} MB raw")


if __name__ == "__main__":
    main()
