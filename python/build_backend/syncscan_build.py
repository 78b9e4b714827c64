"""PEP 517 build backend of the syncscan package: maturin, plus the ``syncscan`` tool in the wheel.

maturin builds the wheel of the extension module (``syncscan._syncscan``) and the Python
sources. This backend then adds the ``syncscan`` command-line binary of the same workspace as
``syncscan/_bin/syncscan`` (the ``syncscan`` console script and :func:`syncscan.find_binary` run
it), so that ``pip install ./python`` alone gives everything the READMEs show.

The binary is ``cargo build --release -p syncscan-cli`` of the workspace around this directory
(in cargo's target directory, shared with maturin's build), or, when ``SYNCSCAN_WHEEL_BIN`` names
an executable, that file (a binary built already, e.g. ``target/debug/syncscan`` in CI). It is
stripped of debug info when ``strip`` is available. Every other hook is maturin's.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile

import maturin
from maturin import (  # noqa: F401  (re-exported hooks)
    build_editable,
    build_sdist,
    get_requires_for_build_sdist,
    get_requires_for_build_wheel,
    prepare_metadata_for_build_wheel,
)

#: Where the binary goes inside the wheel (and the installed package).
WHEEL_PATH = "syncscan/_bin/syncscan"

_HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # .../python
_WORKSPACE = os.path.dirname(_HERE)


def _log(msg: str) -> None:
    print(f"syncscan build: {msg}", file=sys.stderr, flush=True)


def _cargo_binary() -> str:
    """Builds the CLI in release mode and returns the path of the binary."""
    manifest = os.path.join(_WORKSPACE, "crates", "cli", "Cargo.toml")
    if not os.path.isfile(manifest):
        raise RuntimeError(
            f"syncscan build: the CLI crate {manifest} is not there (building from an sdist?); "
            "set SYNCSCAN_WHEEL_BIN to a syncscan binary to bundle"
        )
    cargo = os.environ.get("CARGO", "cargo")
    meta = subprocess.run(
        [cargo, "metadata", "--format-version", "1", "--no-deps", "--manifest-path", manifest],
        check=True, capture_output=True, text=True, cwd=_WORKSPACE,
    )
    target_dir = json.loads(meta.stdout)["target_directory"]
    _log("building the syncscan CLI (cargo build --release -p syncscan-cli)")
    subprocess.run([cargo, "build", "--release", "-p", "syncscan-cli", "--bin", "syncscan"],
                   check=True, cwd=_WORKSPACE)
    return os.path.join(target_dir, "release", "syncscan")


def _binary() -> str:
    given = os.environ.get("SYNCSCAN_WHEEL_BIN")
    path = given if given else _cargo_binary()
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        what = "SYNCSCAN_WHEEL_BIN" if given else "cargo's output"
        raise RuntimeError(f"syncscan build: {what} {path!r} is not an executable file")
    return path


def _record_line(name: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{name},sha256={digest},{len(data)}"


def add_binary(wheel: str, binary: str) -> None:
    """Rewrites ``wheel`` with ``binary`` (an ELF file stripped of debug info when ``strip`` exists) at
    :data:`WHEEL_PATH`, executable, listed in the RECORD."""
    with tempfile.TemporaryDirectory() as tmp:
        copy = os.path.join(tmp, "syncscan")
        shutil.copyfile(binary, copy)
        strip = shutil.which("strip")
        with open(copy, "rb") as f:
            elf = f.read(4) == b"\x7fELF"
        if strip is not None and elf:
            subprocess.run([strip, "--strip-debug", copy], check=True)
        with open(copy, "rb") as f:
            data = f.read()
        out = os.path.join(tmp, "out.whl")
        with zipfile.ZipFile(wheel) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
            records = [n for n in src.namelist() if n.endswith(".dist-info/RECORD")]
            if len(records) != 1:
                raise RuntimeError(f"syncscan build: {wheel} has {len(records)} RECORD files")
            for info in src.infolist():
                if info.filename == WHEEL_PATH:
                    continue
                body = src.read(info)
                if info.filename == records[0]:
                    lines = [l for l in body.decode().splitlines() if l and not l.startswith(WHEEL_PATH + ",")]
                    lines.insert(len(lines) - 1, _record_line(WHEEL_PATH, data))  # RECORD stays last
                    body = ("\n".join(lines) + "\n").encode()
                dst.writestr(info, body)
            entry = zipfile.ZipInfo(WHEEL_PATH, date_time=(1980, 1, 1, 0, 0, 0))
            entry.external_attr = (0o100755 & 0xFFFF) << 16
            entry.compress_type = zipfile.ZIP_DEFLATED
            dst.writestr(entry, data)
        shutil.move(out, wheel)


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    """maturin's wheel, with the ``syncscan`` binary added (see the module docs)."""
    name = maturin.build_wheel(wheel_directory, config_settings, metadata_directory)
    binary = _binary()
    _log(f"bundling {binary} as {WHEEL_PATH}")
    add_binary(os.path.join(wheel_directory, name), binary)
    return name
