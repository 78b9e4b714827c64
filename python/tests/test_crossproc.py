"""Python writer with a Rust reader process, and the reverse, for each pattern.

The Rust side is the `syncscan` CLI (`syncscan pub` / `syncscan echo --json`), which writes and
checks self-verifying synthetic payloads. Set SYNCSCAN_BIN to its path; by default the test looks
in the workspace's target directories. Without the binary these tests are skipped (reported).
"""

import json
import os
import pathlib
import subprocess
import sys
import time

import pytest

import syncscan

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _find_bin():
    env = os.environ.get("SYNCSCAN_BIN")
    if env:
        return env
    bundled = syncscan.cli.bundled_binary()  # the wheel's own
    if bundled:
        return bundled
    for d in [os.environ.get("CARGO_TARGET_DIR"), ROOT / "target"]:
        if not d:
            continue
        for profile in ("release", "debug"):
            p = pathlib.Path(d) / profile / "syncscan"
            # A stale build without `pub`/`echo` does not count (SYNCSCAN_BIN is never second-guessed).
            if p.exists() and "echo" in subprocess.run([str(p), "--help"], capture_output=True, text=True).stdout:
                return str(p)
    return None


BIN = _find_bin()
needs_bin = pytest.mark.skipif(BIN is None, reason="syncscan CLI binary not built (set SYNCSCAN_BIN)")


@needs_bin
@pytest.mark.parametrize("pattern", ["sync", "fifo", "latest"])
def test_python_writer_rust_reader(topic, pattern):
    count = 30
    with syncscan.Writer(topic, slots=16, capacity=1024) as writer:
        echo = subprocess.Popen(
            [BIN, "echo", topic, "--pattern", pattern, "--json", "--count", str(count), "--wait", "60"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        # The reader sees only entries published after it attached: publish until it has
        # checked `count` entries and exited (the watchdog bounds a reader that never does).
        while echo.poll() is None:
            # `syncscan echo` checks that a payload carries its entry's sequence number.
            seq = writer.written + 1
            assert writer.publish(syncscan.synthetic_fill(1024, seq), stamp_ns=seq) == seq
            time.sleep(0.002)
    out, err = echo.communicate(timeout=120)
    assert echo.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["pattern"] == pattern
    assert summary["entries"] == count, summary
    assert summary["bad"] == 0, summary
    if pattern == "fifo":
        assert summary["gaps"] == 0 and summary["dropped"] == 0, summary


@needs_bin
@pytest.mark.parametrize("pattern", ["sync", "fifo", "latest"])
def test_rust_writer_python_reader(topic, pattern):
    count = 60
    pub = subprocess.Popen(
        [BIN, "pub", topic, "--bytes", "4096", "--rate", "200", "--count", str(count)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        syncscan.wait_for_segment(topic, 60.0)
        reader = {
            "sync": lambda: syncscan.SyncReader(topic),
            "fifo": lambda: syncscan.FifoReader(topic),
            "latest": lambda: syncscan.LatestReader(topic),
        }[pattern]()
        seqs = []
        while True:
            try:
                entry = reader.wait_newer(30.0) if pattern == "latest" else reader.next(30.0)
            except syncscan.RecvError:
                break  # the writer closed after `count` entries
            assert entry is not None, "no entry within 30 s from a live writer"
            with entry:
                assert entry.zero_copy or pattern == "fifo"
                seqs.append(syncscan.synthetic_verify(entry.array("u1", (entry.len,))))
        assert seqs, "nothing received"
        assert seqs == sorted(set(seqs))
        if pattern == "fifo":
            assert seqs == list(range(seqs[0], count + 1))  # entry seqs start at 1
    finally:
        pub.communicate(timeout=120)
    assert pub.returncode == 0
