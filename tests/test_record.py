"""`syncscan record` and `syncscan replay mcap` end to end, on the simulated 3D-Modeller.

The recording is read back with the `mcap` pip package, as any MCAP tool would: every stream has
its raw `syncscan/<topic>` channel and a channel with a Foxglove well-known schema.
"""
import glob
import json
import os
import subprocess
import time

import pytest

mcap_reader = pytest.importorskip("mcap.reader")

FOXGLOVE_SCHEMAS = {"foxglove.PointCloud", "foxglove.RawImage", "foxglove.PoseInFrame", "foxglove.FrameTransform"}


def wait_for(what, cond, watchdog=60.0):
    """Polls `cond` until true; a watchdog turns a hang into a failure (not a timing check)."""
    deadline = time.monotonic() + watchdog
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"watchdog: {what}")
        time.sleep(0.05)


def read_mcap(path):
    """Returns {topic: (schema name, message encoding, message count)}."""
    out = {}
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        for schema, channel, _message in reader.iter_messages():
            name, enc, n = out.get(channel.topic, (schema.name if schema else "", channel.message_encoding, 0))
            out[channel.topic] = (name, enc, n + 1)
    return out


@pytest.fixture(scope="module")
def recording(syncscan_bin, tmp_path_factory):
    prefix = f"rec{os.getpid()}"
    out = tmp_path_factory.mktemp("record") / "recording.mcap"
    sim = subprocess.Popen([str(syncscan_bin), "sim", "sensors", "--seconds", "8", "--warmup", "1",
                            "--prefix", prefix], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for("simulated sensors created their Multi-Buffers",
                 lambda: len(glob.glob(f"/dev/shm/syncscan.{prefix}.*")) >= 2 or sim.poll() is not None)
        assert sim.poll() is None, sim.stderr.read()
        time.sleep(0.5)  # let every stream create its buffer; --prefix records those that exist
        rec = subprocess.run([str(syncscan_bin), "record", "--prefix", prefix, "--out", str(out),
                              "--seconds", "3", "--json"], capture_output=True, text=True, timeout=120)
        assert rec.returncode == 0, rec.stderr
    finally:
        sim.wait(timeout=120)
    return prefix, out, json.loads(rec.stdout)


def test_every_stream_is_recorded_with_foxglove_schemas(recording):
    prefix, out, doc = recording
    assert doc["file_bytes"] == out.stat().st_size > 0
    streams = [t for t in doc["topics"] if not t["topic"].endswith(".info")]
    assert len(streams) >= 2, doc
    channels = read_mcap(out)
    for t in streams:
        topic = t["topic"]
        assert t["entries"] > 0, t
        schema, enc, n = channels[f"syncscan/{topic}"]
        assert enc == "syncscan-wire-v1" and n == t["entries"], (topic, channels[f"syncscan/{topic}"], t)
        foxglove = {name for ch, (name, _, _) in channels.items()
                    if ch == f"/{topic}" or ch.startswith(f"/{topic}/")}
        assert foxglove & FOXGLOVE_SCHEMAS, (topic, foxglove)
        assert channels[f"/{topic}"][1] == "protobuf"


def test_replay_publishes_every_recorded_entry(recording, run):
    prefix, out, doc = recording
    replay = json.loads(run("replay", "mcap", str(out), "--rate", "4", "--prefix", "replayed.", "--json").stdout)
    recorded = {t["topic"]: t["entries"] for t in doc["topics"]}
    replayed = {t["topic"]: t["entries"] for t in replay["topics"]}
    assert replayed == {f"replayed.{k}": v for k, v in recorded.items() if v > 0}
    # Entries are published at their recorded offsets divided by the rate: a lower bound only.
    assert replay["elapsed_seconds"] >= replay["recorded_seconds"] / 4 - 0.01
    assert replay["recorded_seconds"] > 1.0


def test_corrupt_recording_is_a_clear_error(recording, run, tmp_path):
    _, out, _ = recording
    data = out.read_bytes()
    bad = tmp_path / "truncated.mcap"
    bad.write_bytes(data[: len(data) // 3])
    proc = run("replay", "mcap", str(bad), check=False)
    assert proc.returncode == 1
    assert "not a valid MCAP recording" in proc.stderr
    assert "panicked" not in proc.stderr
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 100)
    proc = run("replay", "mcap", str(junk), check=False)
    assert proc.returncode == 1 and "panicked" not in proc.stderr, proc.stderr
