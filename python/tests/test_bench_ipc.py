"""The Python IPC benchmark runs and prints the documented rows (format only: no timing asserted)."""

import json
import pathlib
import subprocess
import sys

import pytest

BENCH = pathlib.Path(__file__).resolve().parents[1] / "bench" / "ipc.py"


@pytest.mark.parametrize("touch", [False, True])
def test_ipc_bench_prints_one_json_line_of_rows(touch):
    cmd = [sys.executable, str(BENCH), "--json", "--impl", "syncscan", "--iterations", "30", "--cpus", "none",
           "--rounds", "2"]
    if touch:
        cmd.append("--touch")
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True).stdout
    lines = [l for l in out.splitlines() if l.strip()]
    assert len(lines) == 1, out
    rows = json.loads(lines[0])
    # Both syncscan paths (loan filled from numpy in place, publish of the array) per size.
    assert [(r["payload_bytes"], r["path"]) for r in rows] == [
        (16, "loan"), (16, "publish"), (1_351_680, "loan"), (1_351_680, "publish")]
    for r in rows:
        assert r["impl"] == "syncscan"
        assert r["touch"] is touch
        assert r["rounds"] == 2
        lo, hi = r["p50_spread_ns"]
        assert 0 < lo <= r["p50_ns"] <= hi
        assert 0 < r["p50_ns"] <= r["p99_ns"]


def test_ipc_bench_one_path_gives_one_row_per_size():
    cmd = [sys.executable, str(BENCH), "--json", "--impl", "syncscan", "--iterations", "20", "--cpus", "none",
           "--path", "publish"]
    rows = json.loads(subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True).stdout)
    assert [(r["payload_bytes"], r["path"], r["rounds"]) for r in rows] == [(16, "publish", 1), (1_351_680, "publish", 1)]


def test_ipc_bench_refuses_a_bad_cpu_list():
    r = subprocess.run([sys.executable, str(BENCH), "--cpus", "0"], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "--cpus" in r.stderr
