"""`syncscan.replay_tum` against `syncscan replay tum --json` on the real TUM data (SYNCSCAN_TEST_DATA), and the
subprocess wrappers (`run_cli`, `Process`, `Pipeline`) on existing commands of the binary."""

import os
import signal
import time

import numpy as np
import pytest

import syncscan
from test_crossproc import BIN, needs_bin


CLI_KEYS = ["sequence", "intrinsics", "frames", "fused", "dropped", "points_out", "max_bracket_gap_ms",
            "consistency_mm", "consistency_far_mm", "nearest", "out"]


def test_replay_tum_figures(tmp_path, tum):
    out = tmp_path / "cloud.ply"
    d = syncscan.replay_tum(tum, every=2, out=out, cloud=True)
    assert d["sequence"] == tum.name and d["frames"] > 0 and d["fused"] > 0
    assert d["fused"] + sum(d["dropped"].values()) == d["frames"]
    assert d["intrinsics"] == pytest.approx([517.306408, 516.469215, 318.643040, 255.313989])
    assert d["cloud"].dtype == np.float32 and d["cloud"].shape == (d["points_out"], 3)
    assert d["out"] == str(out) and out.read_bytes().startswith(b"ply\n")
    assert all(len(s) == 3 for s in d["skipped"])
    assert d["consistency_mm"] is not None and 0 < d["consistency_mm"] < 50


@needs_bin
def test_replay_tum_matches_the_cli(tum):
    cli = syncscan.run_cli(["replay", "tum", tum, "--every", "2", "--max-frames", "8", "--cubic"], binary=BIN,
                           timeout=600)
    py = syncscan.replay_tum(tum, every=2, max_frames=8, cubic=True)
    assert sorted(k for k in py if k not in ("skipped", "cloud")) == sorted(CLI_KEYS)
    for k in CLI_KEYS:
        if isinstance(cli[k], float):
            assert py[k] == pytest.approx(cli[k], rel=1e-9), k
        else:
            assert py[k] == pytest.approx(cli[k], rel=1e-9) if k in ("intrinsics", "nearest") else py[k] == cli[k], k


def test_replay_tum_bad_input(tmp_path, tum):
    with pytest.raises(syncscan.TumError, match="replaying"):
        syncscan.replay_tum(tmp_path / "missing")
    with pytest.raises(syncscan.TumError):
        syncscan.replay_tum(tmp_path)  # no depth.txt
    with pytest.raises(ValueError, match="intrinsics"):
        syncscan.replay_tum(tum, intrinsics="fr9")
    with pytest.raises(ValueError, match="intrinsics"):
        syncscan.replay_tum(tum, intrinsics=[1.0, 2.0])
    with pytest.raises(TypeError, match="intrinsics"):
        syncscan.replay_tum(tum, intrinsics={"fx": 1})
    with pytest.raises(ValueError, match="every"):
        syncscan.replay_tum(tum, every=0)
    with pytest.raises(ValueError, match="voxel"):
        syncscan.replay_tum(tum, voxel=-1.0)
    with pytest.raises(ValueError, match="max_gap_ms"):
        syncscan.replay_tum(tum, max_gap_ms=float("nan"))
    d = syncscan.replay_tum(tum, max_frames=2, intrinsics=(517.3, 516.5, 318.6, 255.3))
    assert d["intrinsics"] == [517.3, 516.5, 318.6, 255.3]


@needs_bin
def test_run_cli_json_and_errors():
    rows = syncscan.run_cli(["sim", "sensors", "--seconds", "2", "--warmup", "1", "--virtual", "--prefix",
                             f"pytest-cli-{os.getpid()}"], binary=BIN, timeout=300)
    assert {r["stream"] for r in rows} >= {"lsp", "tracker"} and all(r["entries"] > 0 for r in rows)
    done = syncscan.run_cli(["info"], json=False, binary=BIN)
    assert done.returncode == 0 and done.stdout
    with pytest.raises(syncscan.CliError) as e:
        syncscan.run_cli(["no-such-command"], binary=BIN)
    assert e.value.returncode != 0 and "no-such-command" in e.value.stderr
    with pytest.raises(syncscan.CliError, match="does not exist"):
        syncscan.run_cli(["info"], binary="/nonexistent/syncscan")
    with pytest.raises(TypeError, match="sequence"):
        syncscan.run_cli("info --json", binary=BIN)


def test_find_binary(monkeypatch, tmp_path):
    monkeypatch.setenv("SYNCSCAN_BIN", str(tmp_path / "nope"))
    with pytest.raises(syncscan.CliError, match="nope"):
        syncscan.find_binary()
    monkeypatch.delenv("SYNCSCAN_BIN")
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setattr(syncscan.cli, "bundled_binary", lambda: None)
    with pytest.raises(syncscan.CliError, match="SYNCSCAN_BIN"):
        syncscan.find_binary()
    fake = tmp_path / "bundled"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    monkeypatch.setattr(syncscan.cli, "bundled_binary", lambda: str(fake))
    assert syncscan.find_binary() == str(fake), "the bundled binary comes before PATH"


@needs_bin
def test_process_runs_to_the_end_and_json():
    with syncscan.Process(["sim", "sensors", "--seconds", "2", "--warmup", "1", "--json", "--prefix",
                           f"pytest-proc-{os.getpid()}"], binary=BIN) as p:
        rows = p.json(timeout=300)
        assert p.returncode == 0 and not p.running
    assert any(r["stream"] == "tof" for r in rows)


@needs_bin
def test_process_stop_and_streams_from_python():
    """A long simulation in the background: its streams are read from Python (SensorInfo from the
    companion buffers, frames fused by a Python Fuser), then it is stopped with SIGTERM."""
    prefix = f"pytest-stop-{os.getpid()}"
    p = syncscan.Process(["sim", "sensors", "--seconds", "120", "--warmup", "1", "--prefix", prefix], binary=BIN)
    try:
        assert p.running and p.poll() is None
        lsp = syncscan.SensorInfo.read(f"{prefix}.lsp", timeout=60.0)
        tracker = syncscan.SensorInfo.read(f"{prefix}.tracker", timeout=60.0)
        assert lsp.kind == "range" and lsp.name == "lsp" and lsp.nu == 1 and lsp.model.kind == "light_plane"
        assert tracker.kind == "pose" and tracker.model is None
        fuser = syncscan.Fuser.from_info(lsp, tracker.id, max_delay_ns=500_000_000)
        ranges = syncscan.FifoReader(f"{prefix}.lsp")
        poses = syncscan.FifoReader(f"{prefix}.tracker")
        fused = []
        deadline = time.monotonic() + 60
        while len(fused) < 5 and time.monotonic() < deadline:
            fuser.pump(ranges, poses)
            fused += fuser.frames()
            time.sleep(0.02)
        assert len(fused) >= 5, fuser.stats
        assert all(f.points.shape[1] == 3 and np.isfinite(f.points).all() for f in fused)
        ranges.close()
        poses.close()
        t0 = time.monotonic()
        code = p.stop(grace=10.0)
        assert code is not None and not p.running
        assert code in (0, -signal.SIGTERM, 128 + signal.SIGTERM), (code, p.stderr())
        assert time.monotonic() - t0 < 10.0, "SIGTERM did not end the process (it was killed)"
        assert p.stop() == code  # idempotent
    finally:
        if p.running:
            p.stop(grace=1.0)


@needs_bin
def test_pipeline_and_demo_wrappers(tmp_path):
    with pytest.raises(FileNotFoundError, match="pipeline"):
        syncscan.Pipeline(tmp_path / "missing.toml", binary=BIN)
    bad = tmp_path / "bad.toml"
    bad.write_text("this is [not toml\n")
    pipe = syncscan.Pipeline(bad, binary=BIN)
    # either the binary has no `run` command yet or it rejects the file: a non-zero exit either way
    code = pipe.wait(timeout=120)
    assert code != 0 and pipe.stderr()
    with pytest.raises(syncscan.CliError):
        pipe.json()
    assert pipe.argv[1:] == ["run", str(bad)]
    d = syncscan.demo("--help", start=False, binary=BIN)
    assert d.argv[1:] == ["demo", "--help"] and not d.running
    with pytest.raises(syncscan.CliError, match="not started"):
        d.wait()
    d.start()
    d.wait(timeout=60)
    with pytest.raises(syncscan.CliError, match="already running"):
        p = syncscan.Process(["sim", "sensors", "--seconds", "30", "--prefix", f"pytest-twice-{os.getpid()}"],
                             binary=BIN)
        try:
            p.start()
        finally:
            p.stop(grace=1.0)
