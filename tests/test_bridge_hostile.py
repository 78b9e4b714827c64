"""`syncscan bridge in` against a hostile peer: a raw Zenoh session of the independent Python
implementation (PyPI `eclipse-zenoh`) plays `bridge out` for the stream description and then
publishes garbage, truncated frames, frames with a bad checksum, oversized samples and broken
batches on the stream's key, answers another stream's description query with garbage, and a
third's with a description asking for a 1 TiB local buffer (over `--max-segment-bytes`).
Everything must be rejected and counted, warned about at a limited rate (not once per sample),
and nothing may be written into the local Multi-Buffer; a well-formed frame afterwards shows the
path was open all along.

The frames are built from the wire format's documented layout (`crates/core/src/wire/mod.rs`:
48-byte header, CRC-32 (IEEE) of bytes 0..44, payload padded to 8), with Python's `zlib.crc32`,
not with syncscan's encoder.
"""
import json
import os
import signal
import socket
import struct
import subprocess
import time
import zlib

import pytest

zenoh = pytest.importorskip("zenoh", reason="the PyPI package eclipse-zenoh is not installed (tests/requirements.txt)")

WATCHDOG = 60.0
CAPACITY = 4096
MSG_BYTES = 7  # MsgType::Bytes
MAX_SEGMENT = 64 << 20  # bridge in's --max-segment-bytes here; the good stream asks 16 x 4096


def frame(seq, payload, *, msg_type=MSG_BYTES, sensor_id=3, stamp=1_000, claimed=None):
    """One wire message: the fixed header (with its CRC), the payload, padding to 8 bytes.
    `claimed` overrides the payload length written in the header."""
    n = len(payload) if claimed is None else claimed
    head = struct.pack("<IHHIBBHQqQI", 0x4E435353, 1, msg_type, sensor_id, 2, 0, 0, seq, stamp, n, 0)
    assert len(head) == 44
    out = head + struct.pack("<I", zlib.crc32(head)) + payload
    return out + b"\0" * (-len(out) % 8)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def topic_stats(stats_path, topic):
    doc = read_json(stats_path)
    for t in (doc or {}).get("topics", []):
        if t["topic"] == topic:
            return t
    return None


def wait_for(what, ok, proc):
    deadline = time.monotonic() + WATCHDOG
    while True:
        v = ok()
        if v:
            return v
        assert proc.poll() is None, f"bridge in exited ({proc.returncode}) while waiting for {what}"
        assert time.monotonic() < deadline, f"watchdog: {what}"
        time.sleep(0.05)


def local_entries(syncscan_bin, topic):
    rows = json.loads(subprocess.run([str(syncscan_bin), "topics", "--json"], capture_output=True, text=True,
                                     timeout=60, check=True).stdout or "[]")
    for r in rows:
        if r.get("topic") == topic:
            return r.get("entries")
    return None


def test_bridge_in_rejects_counts_and_rate_limits_hostile_samples(syncscan_bin, tmp_path):
    pid = os.getpid()
    good, evil, huge = f"hostile-{pid}", f"hostile-info-{pid}", f"hostile-huge-{pid}"
    local = f"pytest-{pid}-"  # the suite checks that no pytest-* segment is left
    port = free_port()
    stats = tmp_path / "in.json"
    stderr = open(tmp_path / "in.stderr", "w")
    # The hostile peer listens where bridge in expects its bridge out.
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    session, proc = None, None
    try:
        session = zenoh.open(conf)
        desc = json.dumps({"topic": good, "qos": "fifo", "slots": 16, "capacity": CAPACITY}).encode()

        def answer(query):
            # The description bridge out serves, with no SensorInfo: the local buffer starts empty.
            query.reply(query.key_expr, b"", attachment=desc)

        def answer_evil(query):
            # Not a stream description at all.
            query.reply(query.key_expr, b"\xff" * 64, attachment=b"{ not json")

        # Well-formed, but 256 slots of 4 GiB: a 1 TiB (sparse) segment if it were believed.
        huge_desc = json.dumps({"topic": huge, "qos": "fifo", "slots": 256, "capacity": 1 << 32}).encode()

        def answer_huge(query):
            query.reply(query.key_expr, b"", attachment=huge_desc)

        queryables = [session.declare_queryable(f"syncscan/{good}/@info", answer),
                      session.declare_queryable(f"syncscan/{evil}/@info", answer_evil),
                      session.declare_queryable(f"syncscan/{huge}/@info", answer_huge)]
        proc = subprocess.Popen(
            [str(syncscan_bin), "bridge", "in", "--topics", f"{good},{evil},{huge}", "--connect",
             f"tcp/127.0.0.1:{port}", "--local-prefix", local, "--max-segment-bytes", str(MAX_SEGMENT), "--stats", str(stats), "--stats-interval", "0.1", "--seconds", "120"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=stderr)
        publisher = session.declare_publisher(f"syncscan/{good}", reliability=zenoh.Reliability.RELIABLE,
                                              congestion_control=zenoh.CongestionControl.BLOCK)
        wait_for("the local writer from the served description",
                 lambda: (topic_stats(stats, good) or {}).get("writer_ready"), proc)
        assert local_entries(syncscan_bin, local + good) == 0
        wait_for("bridge in subscribed", lambda: publisher.matching_status.matching, proc)

        valid = frame(1, bytes(range(40)))
        assert len(valid) == 88
        hostile = [
            b"",                                           # empty
            b"hello, not syncscan",                        # garbage
            os.urandom(200),                               # noise
            b"\0" * 48,                                    # a zero header
            valid[:40],                                    # cut inside the header
            valid[:-16],                                   # cut inside the payload
            frame(1, bytes(40), claimed=4000),             # header claims more than is there
            valid[:44] + b"\0\0\0\0" + valid[48:],         # bad CRC
            valid + b"\0" * 8,                             # trailing bytes
            valid + valid[:30],                            # a batch whose second frame is cut
            valid + b"garbage!",                           # a batch with garbage after a frame
            frame(2, bytes(40), msg_type=99),              # unknown message type
            frame(3, bytes(8), msg_type=3),                # a Pose too short for its type
            frame(4, bytes(2 * CAPACITY)),                 # a valid frame larger than a slot
            os.urandom(100_000),                           # oversized garbage (one large sample)
        ]
        rounds = 8
        for _ in range(rounds):
            for s in hostile:
                publisher.put(s)
        n = rounds * len(hostile)

        def counted():
            t = topic_stats(stats, good) or {}
            return t if t.get("rejected", 0) + t.get("too_large", 0) >= n else None

        t = wait_for(f"{n} rejections", counted, proc)
        # Every hostile sample is counted, by kind; nothing reached the buffer.
        assert t["rejected"] + t["too_large"] == n, t
        assert t["too_large"] >= 2 * rounds, t
        assert (t["written"], t["gaps"], t["resets"]) == (0, 0, 0), t
        assert t["received"] == n, t
        assert "rejected sample" in (t.get("last_error") or ""), t
        assert local_entries(syncscan_bin, local + good) == 0
        # The other stream's description was garbage: rejected, counted, no local buffer.
        e = wait_for("the bad description counted", lambda: (lambda s: s if s and s["rejected"] > 0 else None)(
            topic_stats(stats, evil)), proc)
        assert not e["writer_ready"] and e["written"] == 0, e
        assert "info reply rejected" in (e.get("last_error") or ""), e
        assert local_entries(syncscan_bin, local + evil) is None
        # The oversized description: rejected, counted, with an error naming the stream, the size
        # asked and the limit; no local buffer.
        h = wait_for("the oversized description counted", lambda: (lambda s: s if s and s["rejected"] > 0 else None)(
            topic_stats(stats, huge)), proc)
        assert not h["writer_ready"] and h["written"] == 0, h
        why = h.get("last_error") or ""
        assert huge in why and str(256 * (1 << 32)) in why and str(MAX_SEGMENT) in why, h
        assert local_entries(syncscan_bin, local + huge) is None
        assert not os.path.exists(f"/dev/shm/syncscan.{local}{huge}")
        # The path was open: a well-formed frame is written.
        publisher.put(frame(10, b"legit payload bytes!"))
        wait_for("the valid frame written", lambda: (topic_stats(stats, good) or {}).get("written") == 1, proc)
        assert local_entries(syncscan_bin, local + good) == 1
        for q in queryables:
            q.undeclare()
        publisher.undeclare()
    finally:
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if session is not None:
            session.close()
        stderr.close()
        # The local buffers this test made (bridge in leaves them for its successor).
        for t in (good, evil, huge):
            try:
                os.unlink(f"/dev/shm/syncscan.{local}{t}")
            except FileNotFoundError:
                pass
    log = (tmp_path / "in.stderr").read_text()
    assert proc.returncode == 0, log
    # Warned, but not once per sample: the first rejection and then every power of two.
    warnings = [l for l in log.splitlines() if "bridge in rejected a sample" in l]
    assert 1 <= len(warnings) <= n.bit_length() + 1, (len(warnings), n, log[-3000:])
    assert len(warnings) < n // 4, log[-3000:]
    # The garbage description came back to every query (four a second): warned at the same rate.
    for t in (evil, huge):
        info_warnings = [l for l in log.splitlines()
                         if " WARN " in l and "rejected a stream description" in l and t in l]
        bad_descriptions = topic_stats(stats, t)["rejected"]
        assert 1 <= len(info_warnings) <= bad_descriptions.bit_length() + 1, (t, bad_descriptions, log[-3000:])
    assert any("over the limit" in l and huge in l for l in log.splitlines()), log[-3000:]
