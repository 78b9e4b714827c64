"""Shared fixtures: unique topics and a watchdog so that no test can hang forever."""

import importlib.util
import itertools
import os
import pathlib
import threading

import pytest

# The data lookup shared with the end-to-end suite (tests/syncscan_testdata.py).
_spec = importlib.util.spec_from_file_location(
    "syncscan_testdata", pathlib.Path(__file__).resolve().parents[2] / "tests" / "syncscan_testdata.py")
syncscan_testdata = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syncscan_testdata)


@pytest.fixture
def test_data():
    """`test_data("tum/...")`: the path of a real data file (tests/data, else SYNCSCAN_TEST_DATA),
    or the test is skipped with the reason."""
    return syncscan_testdata.require


@pytest.fixture
def tum(test_data):
    """The TUM RGB-D fr1/xyz excerpt (SYNCSCAN_TEST_DATA/tum/...; not in the repository: it came
    to the team by a GPL repository), or a skip."""
    return test_data("tum/rgbd_dataset_freiburg1_xyz")

_counter = itertools.count()


@pytest.fixture
def topic():
    """A topic name unique to this test and process; its segment is removed afterwards."""
    name = f"pytest-{os.getpid()}-{next(_counter)}"
    yield name
    try:
        os.unlink(f"/dev/shm/syncscan.{name}")
    except FileNotFoundError:
        pass


@pytest.fixture(autouse=True)
def watchdog():
    """Aborts the process if a test deadlocks (a watchdog, not a timing assertion)."""
    timer = threading.Timer(300.0, lambda: os._exit(70))
    timer.daemon = True
    timer.start()
    yield
    timer.cancel()
