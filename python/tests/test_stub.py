"""The stub and the docs cannot drift: the stub's docstrings are the runtime's
(`python/scripts/stub_docs.py --check`), and every public callable documents each of its
arguments. (`mypy.stubtest` checks the signatures: scripts/test.sh runs it.)"""

import inspect
import pathlib
import re
import subprocess
import sys

import syncscan

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_stub_docstrings_are_the_runtime_docstrings():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "stub_docs.py"), "--check"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (
        "run `python python/scripts/stub_docs.py` after changing a Rust doc comment:\n" + done.stdout + done.stderr)


def public_callables():
    for name in syncscan.__all__:
        obj = getattr(syncscan, name)
        if inspect.isclass(obj):
            if not issubclass(obj, BaseException):
                yield name, obj  # the constructor's arguments are documented on the class
                for attr, raw in vars(obj).items():
                    if not attr.startswith("_") and callable(getattr(obj, attr)) and not isinstance(raw, property):
                        yield f"{name}.{attr}", getattr(obj, attr)
        elif callable(obj):
            yield name, obj


def test_every_public_name_has_a_docstring_naming_each_argument():
    missing = []
    for name, obj in public_callables():
        doc = inspect.getdoc(obj) or ""
        if not doc.strip():
            missing.append(f"{name}: no docstring")
            continue
        try:
            params = inspect.signature(obj).parameters
        except (TypeError, ValueError):
            continue  # no signature to check
        undocumented = [p for p in params if p not in ("self", "cls", "_args")
                        and not re.search(rf"\b{re.escape(p)}\b", doc)]
        if undocumented:
            missing.append(f"{name}: {', '.join(undocumented)}")
    assert not missing, "undocumented:\n" + "\n".join(missing)
