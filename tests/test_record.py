"""`syncscan record` and `syncscan replay mcap` end to end, on the simulated 3D-Modeller.

The recording is read back with the `mcap` pip package, as any MCAP tool would: every stream has
its raw `syncscan/<topic>` channel and a channel with a Foxglove well-known schema.
"""
import glob
import json
import os
import signal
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


def test_a_replay_waits_for_its_fifo_readers_before_the_first_entry(recording, syncscan_bin):
    """`replay mcap --wait-readers TOPIC=N` publishes nothing before TOPIC has N lossless
    readers: a consumer that attaches late still gets every entry. (A fifo reader gets only what
    is published after it attached: in a run whose apps attached after the replay's first
    entries, the surface app got 147 of 150 replayed frames.)"""
    prefix, out, doc = recording
    counts = {t["topic"]: t["entries"] for t in doc["topics"]}
    topic = f"{prefix}.lsp"
    n = counts[topic]
    assert n > 10, counts
    rp = f"rw{os.getpid()}."
    # At 4 times the recorded rate, without the wait, every entry would be published (and the
    # buffer closed) before the late reader below attaches.
    replay = subprocess.Popen([str(syncscan_bin), "replay", "mcap", str(out), "--rate", "4", "--topic", topic,
                               "--prefix", rp, "--wait-readers", f"{rp}{topic}=1", "--wait-timeout", "120",
                               "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for("the replay created its buffer", lambda: os.path.exists(f"/dev/shm/syncscan.{rp}{topic}")
                 or replay.poll() is not None)
        time.sleep(1.0)  # the consumer comes late
        assert replay.poll() is None, "the replay did not wait for its reader"
        # (echo exits 1 as the entries are wire messages, not the synthetic ones whose checksum
        # it verifies: only the counts matter here.)
        echo = subprocess.run([str(syncscan_bin), "echo", f"{rp}{topic}", "--pattern", "fifo", "--count", str(n),
                               "--quiet", "--json"], capture_output=True, text=True, timeout=120)
        got = json.loads(echo.stdout)
        assert (got["entries"], got["dropped"], got["gaps"]) == (n, 0, 0), (got, echo.stderr)
        stdout, stderr = replay.communicate(timeout=120)
        assert replay.returncode == 0, stderr
        assert {t["topic"]: t["entries"] for t in json.loads(stdout)["topics"]} == {f"{rp}{topic}": n}
    finally:
        if replay.poll() is None:
            replay.kill()
            replay.wait()
        for f in glob.glob(f"/dev/shm/syncscan.{rp}*"):
            os.unlink(f)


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


def wire_counts(path):
    """{Multi-Buffer topic: entries} of the raw wire channels of a complete MCAP file."""
    return {ch[len("syncscan/"):]: n for ch, (_, enc, n) in read_mcap(path).items()
            if enc == "syncscan-wire-v1"}


def has_summary(path):
    with open(path, "rb") as f:
        return mcap_reader.make_reader(f).get_summary() is not None


def test_recover_rewrites_a_torn_recording(recording, run, tmp_path):
    _, out, doc = recording
    data = out.read_bytes()
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(data[: len(data) * 2 // 3])
    fixed = tmp_path / "fixed.mcap"
    rep = json.loads(run("record", "--recover", str(torn), "--out", str(fixed), "--json").stdout)
    assert rep["torn"] and not rep["was_complete"] and rep["messages"] > 0, rep
    assert has_summary(fixed)
    counts = wire_counts(fixed)
    assert counts == {t: n for t, n in rep["topics"].items() if n}, (counts, rep["topics"])
    full = {t["topic"]: t["entries"] for t in doc["topics"]}
    assert all(0 < n <= full[t] for t, n in counts.items()), (counts, full)
    # In place, on a copy: the same messages.
    torn2 = tmp_path / "torn2.mcap"
    torn2.write_bytes(data[: len(data) * 2 // 3])
    rep2 = json.loads(run("record", "--recover", str(torn2), "--json").stdout)
    assert rep2["messages"] == rep["messages"] and wire_counts(torn2) == counts
    proc = run("record", "--recover", str(tmp_path / "missing.mcap"), check=False)
    assert proc.returncode == 1 and "missing.mcap" in proc.stderr and "panicked" not in proc.stderr


def test_a_killed_recorder_is_restarted_into_the_next_part(syncscan_bin, tmp_path, run):
    """`kill -9` of the record component of a demo: the supervisor restarts it, it continues into
    recording_1.mcap; the run ends cleanly, both parts are valid MCAP, the summary counts both and
    a replay of the first reads the whole set."""
    out = tmp_path / "demo"
    demo = subprocess.Popen([str(syncscan_bin), "demo", "--seconds", "10", "--out", str(out), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    status = out / "status.json"

    def record_pid():
        try:
            st = json.loads(status.read_text())
        except (OSError, ValueError):
            return None
        c = next((c for c in st["components"] if c["name"] == "record"), None)
        return c["pid"] if c and c["state"] == "running" and c["pid"] else None

    try:
        wait_for("the recorder runs", lambda: record_pid() is not None or demo.poll() is not None)
        time.sleep(3.0)  # a few chunks into the recording
        pid = record_pid()
        assert pid, "the recorder is not running"
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = demo.communicate(timeout=240)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["restarts"]["record"] == 1 and summary["exits"]["record"] == "ok", summary
    parts = [out / "recording.mcap", out / "recording_1.mcap"]
    assert all(p.exists() and has_summary(p) for p in parts), list(out.iterdir())
    assert not (out / "recording_2.mcap").exists()
    total = {}
    for p in parts:
        for t, n in wire_counts(p).items():
            total[t] = total.get(t, 0) + n
    prefix = summary["prefix"]
    # The recorder's named readers: what they lost across the restart (counted in the buffer's
    # reader table, so the killed process's losses are not forgotten).
    record_stats = json.loads((out / "stats" / "record.json").read_text())
    lost = {t["topic"]: t["dropped"] for t in record_stats["topics"]}
    for s in summary["streams"]:
        topic = f"{prefix}.{s['stream']}"
        assert s["recorded"] == total[topic], (s, total)
        assert 0 < s["recorded"] <= s["entries"], s
        # Nothing silent: what the killed recorder had taken but not yet written is delivered
        # again to its successor (or counted lost), and the bridge's count is the buffer's.
        assert s["recorded"] + lost.get(topic, 0) == s["entries"], (s, lost)
    assert summary["files"]["recording_1"] == str(parts[1])
    replay = json.loads(run("replay", "mcap", str(parts[0]), "--rate", "inf", "--prefix", f"rp{os.getpid()}.",
                            "--json").stdout)
    assert {t["topic"]: t["entries"] for t in replay["topics"]} == {f"rp{os.getpid()}.{t}": n for t, n in total.items()}
