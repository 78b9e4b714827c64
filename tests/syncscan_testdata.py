"""Where the pytest suites find real sensor data (the Python side of `crates/testdata`).

Small samples are in the repository (`tests/data/<folder>/`, each with a SOURCES.md); larger or
GPL data are read from the directory `SYNCSCAN_TEST_DATA` names (CI: `../shared/data`), with the
same relative paths. A test whose file is in neither place is skipped with the reason (and the
reason is appended to the file `SYNCSCAN_SKIP_LOG` names, which `scripts/test.sh` lists).
"""
import os
import pathlib

import pytest

REPO_DATA = pathlib.Path(__file__).resolve().parent / "data"


def locate(rel):
    """(path, None) if `rel` is found, else (None, reason)."""
    here = REPO_DATA / rel
    if here.exists():
        return here, None
    env = os.environ.get("SYNCSCAN_TEST_DATA")
    if not env:
        return None, f"SYNCSCAN_TEST_DATA is unset and tests/data has no {rel}"
    p = pathlib.Path(env) / rel
    if p.exists():
        return p, None
    return None, f"{p} is missing"


def require(rel):
    """The path of `rel`, or `pytest.skip` with the reason."""
    path, reason = locate(rel)
    if path is None:
        log = os.environ.get("SYNCSCAN_SKIP_LOG")
        if log:
            test = os.environ.get("PYTEST_CURRENT_TEST", "?").split(" ")[0]
            with open(log, "a", encoding="utf-8") as f:
                f.write(f"pytest {test}: {reason}\n")
        pytest.skip(reason)
    return path
