"""Starting the ``syncscan`` command-line tool from Python: pipelines, the demo, any command.

A thin wrapper around the binary: ``SYNCSCAN_BIN`` if set, else the binary the wheel bundles
(``syncscan/_bin/syncscan``, what ``pip install ./python`` builds), else ``syncscan`` on ``PATH``.
The ``syncscan`` console script the package installs (and ``python -m syncscan``) runs the same
binary (:func:`main`).

- :func:`run_cli` runs one command to completion and returns its ``--json`` document (or the
  completed process); a non-zero exit raises :class:`CliError` with the tool's stderr.
- :class:`Process` starts a long-running command (``syncscan sim sensors``, ``syncscan run
  PIPELINE.toml``, ``syncscan demo``, ``syncscan bridge out``...) in the background, with
  ``stop()`` (SIGTERM, then SIGKILL after a grace period), ``wait()``, ``poll()`` and ``json()``;
  use it as a context manager to stop it at the end of a block.
- :class:`Pipeline` is a :class:`Process` running ``syncscan run PATH``; :func:`demo` starts
  ``syncscan demo``. Both commands are provided by the binary; a binary without them fails
  with :class:`CliError` naming the command.

The streams such a process writes are ordinary Multi-Buffers: read them with
:class:`syncscan.SyncReader` etc. and :meth:`syncscan.SensorInfo.read`.
"""

from __future__ import annotations

import json as _json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from typing import IO, Any, Dict, List, Optional, Sequence, Union

from .errors import SyncscanError

__all__ = ["CliError", "Pipeline", "Process", "bundled_binary", "demo", "find_binary", "main", "run_cli"]

PathLike = Union[str, "os.PathLike[str]"]


class CliError(SyncscanError):
    """The ``syncscan`` binary was not found, or a command failed (non-zero exit, bad JSON).

    ``returncode`` and ``stderr`` hold what the tool reported (``None`` if it never ran)."""

    def __init__(self, message: str, returncode: Optional[int] = None, stderr: Optional[str] = None):
        super().__init__(message)
        self.returncode = returncode
        self.stderr = stderr


def bundled_binary() -> Optional[str]:
    """The ``syncscan`` binary installed with the package (``syncscan/_bin/syncscan`` in the
    wheel), or ``None`` (an editable install, a build without it).

    Returns:
        The absolute path of the executable, or ``None``."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_bin", "syncscan")
    return path if os.path.isfile(path) and os.access(path, os.X_OK) else None


def find_binary(binary: Optional[PathLike] = None) -> str:
    """The path of the ``syncscan`` binary to run.

    Args:
        binary: an explicit path; if ``None``, ``$SYNCSCAN_BIN``, else :func:`bundled_binary`,
            else ``syncscan`` on ``PATH``.

    Returns:
        The path of an executable file.

    Raises:
        CliError: the given path (or ``SYNCSCAN_BIN``) is not an executable file, or no binary
            was found."""
    candidate = binary if binary is not None else os.environ.get("SYNCSCAN_BIN")
    if candidate is not None:
        path = os.fspath(candidate)
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            raise CliError(f"syncscan binary {path!r} does not exist or is not executable")
        return path
    found = bundled_binary() or shutil.which("syncscan")
    if found is None:
        raise CliError("syncscan binary not found: the package has none bundled (an editable or "
                       "partial install); set SYNCSCAN_BIN or put syncscan on PATH")
    return found


def main() -> None:
    """The ``syncscan`` console script (and ``python -m syncscan``): replaces this process with
    the binary (``SYNCSCAN_BIN``, else the bundled one, else another ``syncscan`` on ``PATH``
    than this script), passing the arguments on; exit status, signals and output are the
    binary's own. Exits with status 127 and a message if there is none."""
    me = os.path.realpath(sys.argv[0]) if sys.argv and sys.argv[0] else None
    target = os.environ.get("SYNCSCAN_BIN") or bundled_binary()
    if target is None:
        for d in os.environ.get("PATH", "").split(os.pathsep):
            c = os.path.join(d or ".", "syncscan")
            if os.path.isfile(c) and os.access(c, os.X_OK) and os.path.realpath(c) != me:
                target = c
                break
    if target is None or (me is not None and os.path.realpath(target) == me):
        sys.stderr.write("syncscan: this installation has no syncscan binary (install the wheel "
                         "built by `pip install ./python`, or set SYNCSCAN_BIN)\n")
        sys.exit(127)
    sys.stdout.flush()
    os.execv(target, [target, *sys.argv[1:]])


def _argv(args: Sequence[Any], binary: Optional[PathLike]) -> List[str]:
    if isinstance(args, (str, bytes)):
        raise TypeError("args must be a sequence of arguments, e.g. ['sim', 'sensors', '--json'], not a string")
    return [find_binary(binary)] + [os.fspath(a) if isinstance(a, os.PathLike) else str(a) for a in args]


def _parse_json(text: str, argv: List[str], returncode: int, stderr: str) -> Any:
    try:
        return _json.loads(text)
    except ValueError as e:
        raise CliError(f"{' '.join(argv[1:])}: stdout is not one JSON document ({e})", returncode, stderr) from None


def run_cli(
    args: Sequence[Any],
    *,
    json: bool = True,
    timeout: Optional[float] = None,
    check: bool = True,
    binary: Optional[PathLike] = None,
) -> Any:
    """Runs ``syncscan ARGS...`` to completion.

    Args:
        args: the arguments, e.g. ``["sim", "sensors", "--seconds", "1"]`` (not one string).
        json: append ``--json`` (unless present) and parse the output.
        timeout: seconds the command may take (``None``: no limit); the process is killed after.
        check: raise on a non-zero exit.
        binary: the ``syncscan`` binary (default: :func:`find_binary`).

    Returns:
        The parsed document with ``json=True``, else the :class:`subprocess.CompletedProcess`
        (text output).

    Raises:
        CliError: the binary is missing, the command exited non-zero (with ``check``), or its
            output is not one JSON document.
        TypeError: ``args`` is a string.
        subprocess.TimeoutExpired: the command ran longer than ``timeout``."""
    argv = _argv(args, binary)
    if json and "--json" not in argv:
        argv.append("--json")
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    if check and done.returncode != 0:
        raise CliError(
            f"{' '.join(argv[1:])} exited with {done.returncode}: {done.stderr.strip()}",
            done.returncode,
            done.stderr,
        )
    if json:
        return _parse_json(done.stdout, argv, done.returncode, done.stderr)
    return done


class Process:
    """A ``syncscan`` command running in the background: ``Process(["sim", "sensors",
    "--seconds", "5", "--json"])``.

    ``start()`` launches it (done by the constructor unless ``start=False``); its stdout is
    collected in a temporary file (``stdout()``, ``json()`` once it ended), stderr likewise
    (``stderr()``), so a chatty process never blocks on a full pipe. ``stop()`` sends SIGTERM
    and waits, killing it after ``grace`` seconds; ``wait()`` waits for it to end on its own.
    As a context manager it is stopped at the end of the block.

    Args:
        args: the command's arguments (not one string).
        start: launch it now.
        binary: the ``syncscan`` binary (default: :func:`find_binary`).
        env: the environment of the process (default: this one's).
        cwd: its working directory (default: this one's).

    Raises:
        CliError: no binary.
        TypeError: ``args`` is a string."""

    def __init__(self, args: Sequence[Any], *, start: bool = True, binary: Optional[PathLike] = None,
                 env: Optional[Dict[str, str]] = None, cwd: Optional[PathLike] = None):
        self.argv = _argv(args, binary)
        self._env = env
        self._cwd = cwd
        self._proc: Optional["subprocess.Popen[bytes]"] = None
        self._out: Optional[IO[str]] = None
        self._err: Optional[IO[str]] = None
        if start:
            self.start()

    def start(self) -> "Process":
        """Launches the process; raises :class:`CliError` if it is already running."""
        if self._proc is not None and self._proc.poll() is None:
            raise CliError(f"{' '.join(self.argv[1:])} is already running (pid {self._proc.pid})")
        self._out = tempfile.TemporaryFile(mode="w+")
        self._err = tempfile.TemporaryFile(mode="w+")
        self._proc = subprocess.Popen(self.argv, stdout=self._out, stderr=self._err, stdin=subprocess.DEVNULL,
                                      env=self._env, cwd=self._cwd)
        return self

    def _need(self) -> "subprocess.Popen[bytes]":
        if self._proc is None:
            raise CliError(f"{' '.join(self.argv[1:])} was not started")
        return self._proc

    @property
    def pid(self) -> int:
        """The process id."""
        return self._need().pid

    @property
    def returncode(self) -> Optional[int]:
        """The exit code once the process ended (negative: killed by that signal), else ``None``."""
        return self._need().poll()

    @property
    def running(self) -> bool:
        """Whether the process was started and has not ended."""
        return self._proc is not None and self._proc.poll() is None

    def poll(self) -> Optional[int]:
        """The exit code if the process ended, else ``None`` (never blocks)."""
        return self._need().poll()

    def wait(self, timeout: Optional[float] = None) -> int:
        """Waits for the process to end (``subprocess.TimeoutExpired`` after ``timeout`` s) and
        returns its exit code."""
        return self._need().wait(timeout)

    def stop(self, grace: float = 5.0) -> int:
        """Sends SIGTERM (the tools finish their streams and exit), waits up to ``grace`` seconds,
        then SIGKILLs. Returns the exit code (``-15`` if SIGTERM ended it without a handler).
        Idempotent."""
        proc = self._need()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(grace)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def _read(self, f: Optional[IO[str]]) -> str:
        self._need()
        assert f is not None  # set together with the process in start()
        f.flush()
        f.seek(0)
        return f.read()

    def stdout(self) -> str:
        """Everything the process wrote to stdout so far."""
        return self._read(self._out)

    def stderr(self) -> str:
        """Everything the process wrote to stderr so far."""
        return self._read(self._err)

    def json(self, timeout: Optional[float] = None) -> Any:
        """Waits for the process to end and parses its stdout.

        Args:
            timeout: seconds to wait (``None``: as long as it takes).

        Returns:
            The stdout parsed as one JSON document.

        Raises:
            CliError: the process exited non-zero or printed something else.
            subprocess.TimeoutExpired: it did not end within ``timeout``."""
        code = self.wait(timeout)
        err = self.stderr()
        if code != 0:
            raise CliError(f"{' '.join(self.argv[1:])} exited with {code}: {err.strip()}", code, err)
        return _parse_json(self.stdout(), self.argv, code, err)

    def __enter__(self) -> "Process":
        return self

    def __exit__(self, *exc: object) -> None:
        if self._proc is not None:
            self.stop()

    def __del__(self) -> None:
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()

    def __repr__(self) -> str:
        state = "not started" if self._proc is None else (
            "running" if self._proc.poll() is None else f"exited {self._proc.returncode}")
        return f"Process({' '.join(self.argv[1:])!r}, {state})"


class Pipeline(Process):
    """``syncscan run PATH [ARGS...]``: a pipeline described by a TOML file, in the background.

    ``Pipeline("scan.toml")`` starts it; ``stop()`` ends it with SIGTERM. A binary without the
    ``run`` command fails when started (the process exits non-zero: see
    ``returncode``/``stderr()``).

    Args:
        path: the pipeline file (relative to ``cwd`` if given).
        args: more arguments of ``syncscan run``.
        start: launch it now.
        binary: the ``syncscan`` binary (default: :func:`find_binary`).
        env: the environment of the process (default: this one's).
        cwd: its working directory (default: this one's).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        CliError: no binary."""

    def __init__(self, path: PathLike, *args: Any, start: bool = True, binary: Optional[PathLike] = None,
                 env: Optional[Dict[str, str]] = None, cwd: Optional[PathLike] = None):
        path = os.fspath(path)
        if not os.path.isfile(path if cwd is None or os.path.isabs(path) else os.path.join(os.fspath(cwd), path)):
            raise FileNotFoundError(f"pipeline file {path!r} does not exist")
        self.path = path
        super().__init__(["run", path, *args], start=start, binary=binary, env=env, cwd=cwd)


def demo(*args: Any, start: bool = True, binary: Optional[PathLike] = None) -> Process:
    """``syncscan demo [ARGS...]`` (the end-to-end simulated 3D-Modeller) in the background.

    Args:
        args: arguments of ``syncscan demo`` (``"--seconds", "5"``).
        start: launch it now.
        binary: the ``syncscan`` binary (default: :func:`find_binary`).

    Returns:
        The :class:`Process`.

    Raises:
        CliError: no binary."""
    return Process(["demo", *args], start=start, binary=binary)
