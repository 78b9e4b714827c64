"""Shared fixtures: unique topics and a watchdog so that no test can hang forever."""

import itertools
import os
import threading

import pytest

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
