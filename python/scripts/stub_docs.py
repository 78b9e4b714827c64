"""Copies the native module's docstrings into its stub, so the two cannot drift.

``python python/scripts/stub_docs.py`` rewrites ``syncscan/_syncscan.pyi``: every public class,
method, property and function the stub declares gets the docstring the runtime has (the Rust doc
comments, which ``help()`` shows), so that editors show the same text. ``--check`` changes
nothing and exits 1 listing the names whose stub docstring differs (``python/tests/test_stub.py``
runs it). Signatures and types stay hand-written and are checked by ``mypy.stubtest``.
"""

from __future__ import annotations

import ast
import inspect
import pathlib
import sys
from typing import Any, List, Optional, Tuple

STUB = pathlib.Path(__file__).resolve().parents[1] / "python" / "syncscan" / "_syncscan.pyi"


def runtime_doc(module: Any, path: List[str]) -> Optional[str]:
    """The cleaned docstring of ``module.<path>`` (``None`` if it has none or is missing)."""
    obj: Any = module
    for i, name in enumerate(path):
        try:
            obj = inspect.getattr_static(obj, name) if i else getattr(obj, name)
        except AttributeError:
            return None
        if isinstance(obj, (staticmethod, classmethod)):
            obj = obj.__func__
    doc = getattr(obj, "__doc__", None)
    return inspect.cleandoc(doc) if isinstance(doc, str) and doc.strip() else None


def render(doc: str, indent: str) -> List[str]:
    """``doc`` as the lines of a triple-quoted docstring at ``indent``."""
    doc = doc.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')
    lines = doc.splitlines()
    if len(lines) == 1:
        return [f'{indent}"""{lines[0]}"""']
    out = [f'{indent}"""{lines[0]}']
    out += [f"{indent}{l}" if l.strip() else "" for l in lines[1:]]
    out[-1] += '"""'
    return out


def plan(module: Any, source: str) -> List[Tuple[str, int, int, List[str], Optional[str]]]:
    """(name, first line, last line, new lines, old docstring) of every docstring to set
    (1-based inclusive line ranges of the stub)."""
    tree = ast.parse(source)
    lines = source.splitlines()
    todo: List[Tuple[str, int, int, List[str], Optional[str]]] = []

    def visit(node: ast.AST, path: List[str]) -> None:
        for child in ast.iter_child_nodes(node):
            if not isinstance(child, (ast.ClassDef, ast.FunctionDef)) or child.name.startswith("_"):
                continue
            # A property's setter has the getter's name: only the first definition gets the doc.
            if any(isinstance(d, ast.Attribute) and d.attr == "setter" for d in child.decorator_list):
                continue
            name = path + [child.name]
            doc = runtime_doc(module, name)
            if isinstance(child, ast.ClassDef):
                visit(child, name)
            if doc is None:
                continue
            old = ast.get_docstring(child, clean=True)
            if old == doc:
                continue
            body0 = child.body[0]
            # The body's first line (a decorated def starts at its first decorator).
            start = min([body0.lineno] + [d.lineno for d in getattr(body0, "decorator_list", [])])
            header_end = start - 1 if start > child.lineno else child.lineno
            if body0.lineno == child.lineno:  # `def f(...) -> T: ...` on one line
                head = lines[child.lineno - 1]
                cut = head.rstrip().rfind(":")
                indent = " " * (child.col_offset + 4)
                new = [head[:cut + 1]] + render(doc, indent)
                todo.append((".".join(name), child.lineno, child.end_lineno or child.lineno, new, old))
                continue
            indent = " " * body0.col_offset
            if old is not None:
                first, last = body0.lineno, body0.end_lineno or body0.lineno
                new = render(doc, indent)
            else:  # insert before the body (keep the `...`)
                first, last = header_end + 1, header_end
                new = render(doc, indent)
            todo.append((".".join(name), first, last, new, old))

    visit(tree, [])
    return todo


def main(argv: List[str]) -> int:
    import syncscan._syncscan as native

    source = STUB.read_text(encoding="utf-8")
    todo = plan(native, source)
    if "--check" in argv:
        for name, *_ in todo:
            print(f"{STUB.name}: docstring of {name} differs from the runtime's")
        return 1 if todo else 0
    lines = source.splitlines()
    for _, first, last, new, _old in sorted(todo, key=lambda t: t[1], reverse=True):
        lines[first - 1:last] = new
    STUB.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"{len(todo)} docstring(s) updated in {STUB}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
