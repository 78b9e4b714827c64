"""The package ships the `syncscan` command: the build backend bundles the binary in the wheel,
`find_binary` and the `syncscan` console script (`python -m syncscan`) run it."""

import base64
import hashlib
import importlib.util
import os
import pathlib
import stat
import subprocess
import sys
import zipfile

import pytest

import syncscan
import syncscan.cli

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load_backend():
    """The build backend module (imports maturin, which the test venv has for building)."""
    pytest.importorskip("maturin")
    spec = importlib.util.spec_from_file_location("syncscan_build", ROOT / "build_backend" / "syncscan_build.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_backend_adds_the_binary_executable_and_recorded(tmp_path):
    backend = load_backend()
    wheel = tmp_path / "syncscan-0.1.0-cp311-cp311-linux_x86_64.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        z.writestr("syncscan/__init__.py", "x = 1\n")
        z.writestr("syncscan-0.1.0.dist-info/RECORD",
                   "syncscan/__init__.py,sha256=abc,6\nsyncscan-0.1.0.dist-info/RECORD,,\n")
    binary = tmp_path / "syncscan"
    binary.write_bytes(b"#!/bin/sh\necho hello\n")
    binary.chmod(0o755)
    backend.add_binary(str(wheel), str(binary))
    backend.add_binary(str(wheel), str(binary))  # idempotent: one entry, one RECORD line
    with zipfile.ZipFile(wheel) as z:
        assert z.namelist().count(backend.WHEEL_PATH) == 1
        info = z.getinfo(backend.WHEEL_PATH)
        data = z.read(info)
        record = z.read("syncscan-0.1.0.dist-info/RECORD").decode().splitlines()
    assert data == binary.read_bytes()
    assert stat.S_IMODE(info.external_attr >> 16) == 0o755
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    assert record.count(f"{backend.WHEEL_PATH},sha256={digest},{len(data)}") == 1
    assert "syncscan/__init__.py,sha256=abc,6" in record and record[-1] == "syncscan-0.1.0.dist-info/RECORD,,"


def test_backend_refuses_a_missing_binary(monkeypatch, tmp_path):
    backend = load_backend()
    monkeypatch.setenv("SYNCSCAN_WHEEL_BIN", str(tmp_path / "nope"))
    with pytest.raises(RuntimeError, match="SYNCSCAN_WHEEL_BIN"):
        backend._binary()


def fake_tool(tmp_path, code=3):
    tool = tmp_path / "fake-syncscan"
    tool.write_text(f'#!/bin/sh\necho "args:$*"\nexit {code}\n')
    tool.chmod(0o755)
    return tool


def test_console_entry_runs_the_binary_with_the_arguments(tmp_path):
    tool = fake_tool(tmp_path)
    env = dict(os.environ, SYNCSCAN_BIN=str(tool))
    done = subprocess.run([sys.executable, "-m", "syncscan", "run", "a b.toml", "--json"],
                          env=env, capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout) == (3, "args:run a b.toml --json\n")


def test_console_entry_without_a_binary_says_so(tmp_path):
    code = ("import sys, syncscan.cli as c; c.bundled_binary = lambda: None; "
            "sys.argv = [sys.argv[0], '--help']; c.main()")
    env = {k: v for k, v in os.environ.items() if k != "SYNCSCAN_BIN"}
    env["PATH"] = str(tmp_path)  # nothing named syncscan there
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 127 and "no syncscan binary" in done.stderr


def test_the_installed_package_bundles_a_working_binary():
    path = syncscan.cli.bundled_binary()
    if path is None:
        print("skipped: this installation has no bundled binary (editable install or maturin develop)")
        return
    env = {k: v for k, v in os.environ.items() if k != "SYNCSCAN_BIN"}
    done = subprocess.run([sys.executable, "-m", "syncscan", "--help"], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "run" in done.stdout, done.stderr
    script = pathlib.Path(sys.executable).parent / "syncscan"
    assert script.exists(), "the console script is installed next to the interpreter"
    done = subprocess.run([str(script), "--help"], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "run" in done.stdout, done.stderr
