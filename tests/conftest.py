"""Shared fixtures for the end-to-end tests of the `syncscan` binary."""
import os
import pathlib
import subprocess

import pytest

import syncscan_testdata

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture
def test_data():
    """`test_data("natnet/x.bin")`: the path of a real data file (tests/data, else
    SYNCSCAN_TEST_DATA), or the test is skipped with the reason."""
    return syncscan_testdata.require


@pytest.fixture(scope="session")
def syncscan_bin():
    """Path of the built `syncscan` binary (SYNCSCAN_BIN, or target/debug/syncscan)."""
    path = pathlib.Path(os.environ.get("SYNCSCAN_BIN", ROOT / "target" / "debug" / "syncscan"))
    if not path.exists():
        subprocess.run(["cargo", "build", "-p", "syncscan-cli"], cwd=ROOT, check=True)
    return path


@pytest.fixture
def run(syncscan_bin):
    """Runs syncscan with arguments and returns the CompletedProcess (text mode)."""

    def _run(*args, check=True, timeout=120):
        proc = subprocess.run([str(syncscan_bin), *args], capture_output=True, text=True, timeout=timeout)
        if check and proc.returncode != 0:
            raise AssertionError(f"syncscan {' '.join(args)} exited {proc.returncode}:\n{proc.stderr}")
        return proc

    return _run
