#!/usr/bin/env python3
"""Peer benchmark for the Velodyne decoder (issue #20): syncscan against `velodyne-decoder`
3.1.0 (PyPI) on the same capture, in the same run.

- syncscan: `syncscan decode velodyne FILE --bench N --json`: the capture is read once, then
  decoded N times in-process (data packets into per-scan summaries, every point's x, y, z
  computed and summed; position packets with their NMEA parsed); the command reports the packet
  rate of those N passes on stderr (file reading and JSON output are outside the clock).
- velodyne-decoder: the capture's datagrams are read into memory once (`vd.util.iter_pcap`), then
  decoded N times: data packets through `vd.StreamDecoder(Config(model=...)).decode(...)` (scan
  batching and point clouds, its own loop of `vd.read_pcap`), position packets through
  `vd.TelemetryPacket` (with its NMEA parse), clocked with `time.perf_counter`.

Both decode the same packets the same number of times; the rate is packets (data + position)
per second of wall time. Prints a table on stderr and one JSON line on stdout:
{"syncscan_packets_per_s", "velodyne_decoder_packets_per_s", "ratio", "file", "packets", "passes"}
The machine may be loaded: the ratio of the two, measured side by side, is the figure to read.

Needs: python3 with velodyne-decoder (tests/requirements.txt) and a built syncscan binary
(SYNCSCAN_BIN, default target/release/syncscan, else target/debug/syncscan). Installs nothing.

    python3 bench/peers/velodyne.py [--file tests/data/velodyne/mrpt_sample_velodyne_vlp16_gps.pcap]
        [--model VLP16] [--passes 20]
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def syncscan_bin():
    env = os.environ.get("SYNCSCAN_BIN")
    if env:
        return pathlib.Path(env)
    for p in (ROOT / "target" / "release" / "syncscan", ROOT / "target" / "debug" / "syncscan"):
        if p.exists():
            return p
    sys.exit("no syncscan binary: build it (cargo build --release -p syncscan-cli) or set SYNCSCAN_BIN")


def run_syncscan(path, model, passes):
    cmd = [str(syncscan_bin()), "decode", "velodyne", str(path), "--json", "--bench", str(passes)]
    if model:
        cmd += ["--model", model]
    p = subprocess.run(cmd, capture_output=True, text=True, check=True)
    line = [l for l in p.stderr.splitlines() if l.startswith("{\"bench_packets\"")][-1]
    b = json.loads(line)
    return b["bench_packets"], b["packets_per_s"]


def run_velodyne_decoder(path, model, passes):
    import velodyne_decoder as vd

    models = {"VLP16": vd.Model.VLP16, "HDL32E": vd.Model.HDL32E, "VLP32C": vd.Model.VLP32C, "PuckHiRes": vd.Model.PuckHiRes}
    pk = [(float(t), bytes(d)) for t, d in vd.util.iter_pcap(str(path))]
    pk = [(t, d) for t, d in pk if len(d) in (vd.PACKET_SIZE, vd.TELEMETRY_PACKET_SIZE)]
    n = 0
    t0 = time.perf_counter()
    for _ in range(passes):
        cfg = vd.Config(model=models[model]) if model else vd.Config()
        dec = vd.StreamDecoder(cfg)
        for t, d in pk:
            if len(d) == vd.PACKET_SIZE:
                dec.decode(t, d, False)
            else:
                vd.TelemetryPacket(d).parse_nmea()
            n += 1
        dec.finish(False)
    s = time.perf_counter() - t0
    return n, n / s


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--file", default=str(ROOT / "tests/data/velodyne/mrpt_sample_velodyne_vlp16_gps.pcap"))
    ap.add_argument("--model", default=None, help="force the model on both sides (default: from the packets)")
    ap.add_argument("--passes", type=int, default=20)
    a = ap.parse_args()
    n_s, ours = run_syncscan(a.file, a.model, a.passes)
    n_v, theirs = run_velodyne_decoder(a.file, a.model, a.passes)
    if n_s != n_v:
        sys.exit(f"packet counts differ: syncscan {n_s}, velodyne-decoder {n_v}")
    print(f"{'decoder':<18} {'packets/s':>14}", file=sys.stderr)
    print(f"{'syncscan':<18} {ours:>14,.0f}", file=sys.stderr)
    print(f"{'velodyne-decoder':<18} {theirs:>14,.0f}", file=sys.stderr)
    print(json.dumps({
        "syncscan_packets_per_s": round(ours, 1),
        "velodyne_decoder_packets_per_s": round(theirs, 1),
        "ratio": round(ours / theirs, 2),
        "file": pathlib.Path(a.file).name,
        "packets": n_s // a.passes,
        "passes": a.passes,
    }))


if __name__ == "__main__":
    main()
