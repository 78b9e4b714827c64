"""Every `python` block of README.md and python/README.md runs as written.

The blocks of one README run in order in one fresh interpreter (a user's session), from the
repository root; a block that starts the `syncscan` tool runs only when the binary is found
(`SYNCSCAN_BIN` or PATH), else the test prints `skipped: <reason>` and the blocks before it still
ran. Afterwards no segment of the session (`scan-<pid>`, `sim<pid>.*`) is left in /dev/shm.
"""

import os
import pathlib
import re
import subprocess
import sys
import textwrap

import pytest

import syncscan

ROOT = pathlib.Path(__file__).resolve().parents[2]
READMES = [ROOT / "README.md", ROOT / "python" / "README.md"]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
NEEDS_TOOL = ("run_cli(", "Process(", "Pipeline(", "demo(")

RUNNER = textwrap.dedent('''
    import json, os, sys
    blocks = json.load(sys.stdin)
    session = {"__name__": "__readme__"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"<readme block {i + 1}>", "exec"), session)
        print(f"BLOCK {i + 1} OK", flush=True)
    session.clear()  # readers and writers close: their segments go
    print(f"PID {os.getpid()}", flush=True)
''')


def blocks(path):
    return [m.group(1) for m in BLOCK.finditer(path.read_text(encoding="utf-8"))]


def have_tool():
    try:
        syncscan.find_binary()
        return True
    except syncscan.CliError:
        return False


@pytest.mark.parametrize("readme", READMES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_python_block_runs_as_written(readme):
    import json

    found = blocks(readme)
    if not found:
        print(f"skipped: {readme.relative_to(ROOT)} has no python block", file=sys.stderr)
        return
    run = found
    if not have_tool():
        cut = next((i for i, b in enumerate(found) if any(n in b for n in NEEDS_TOOL)), len(found))
        run = found[:cut]
        if cut < len(found):
            print(f"skipped: {len(found) - cut} README block(s) need the syncscan binary (SYNCSCAN_BIN)",
                  file=sys.stderr)
    proc = subprocess.run([sys.executable, "-c", RUNNER], input=json.dumps(run), cwd=ROOT,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, f"a README block failed:\n{proc.stdout}\n{proc.stderr}"
    for i in range(len(run)):
        assert f"BLOCK {i + 1} OK" in proc.stdout
    pid = re.search(r"^PID (\d+)$", proc.stdout, re.M).group(1)
    left = [n for n in os.listdir("/dev/shm") if n.startswith((f"syncscan.scan-{pid}", f"syncscan.sim{pid}"))]
    for n in left:
        os.unlink(f"/dev/shm/{n}")
    assert not left, f"the README session left segments: {left}"
