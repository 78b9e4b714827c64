"""ROS bags from Python: thin wrappers over the ``syncscan rosbag`` commands of the binary.

- :func:`export` writes a syncscan MCAP recording as a ROS 2 bag directory (``metadata.yaml`` +
  ``<name>_0.mcap``: point clouds, images, ``/tf``, ``/tf_static``, poses, the mesh as markers)
  and returns the command's ``--json`` document ``{"out_dir", "topics": [{"topic", "type",
  "messages", ...}], "skipped", ...}``.
- :func:`rosbag_play` plays a ROS 1 or ROS 2 bag into Multi-Buffers (each mapped topic a
  stream with its ``SensorInfo``) and returns ``{"streams": [...]}``.

The binary is found as in :mod:`syncscan.cli` (``binary``, else ``$SYNCSCAN_BIN``, else the
bundled one, else ``syncscan`` on ``PATH``); a failing command raises :class:`syncscan.CliError` with its stderr.
"""

from __future__ import annotations

import os
from typing import Any, List, Mapping, Optional, Sequence, Union

from .cli import PathLike, run_cli

__all__ = ["export", "rosbag_play"]


def export(
    recording: Union[PathLike, Sequence[PathLike]],
    out_dir: PathLike,
    *,
    pose_stream: Optional[str] = None,
    compress: bool = True,
    timeout: Optional[float] = None,
    binary: Optional[PathLike] = None,
) -> Any:
    """``syncscan rosbag export RECORDING... OUT_DIR --json``: a recording as a rosbag2 directory.

    Args:
        recording: one ``.mcap`` file (which brings its split parts ``NAME_1.mcap``... beside
            it), or a list of the parts in order.
        out_dir: the rosbag2 directory to write (new or empty).
        pose_stream: the pose stream the sensors are mounted on (default: the recording's only one).
        compress: ``False`` writes uncompressed chunks.
        timeout: seconds the command may take (``None``: no limit).
        binary: the ``syncscan`` binary (default: as :func:`syncscan.find_binary`).

    Returns:
        The parsed ``--json`` document (``out_dir``, ``topics``, ``skipped``, ...).

    Raises:
        ValueError: no recording file given.
        CliError: the binary is missing or the command failed.
        subprocess.TimeoutExpired: the command ran longer than ``timeout``."""
    files = [recording] if isinstance(recording, (str, bytes, os.PathLike)) else list(recording)
    if not files:
        raise ValueError("export needs at least one recording file")
    tail: List[Any] = [*files, out_dir]
    if pose_stream is not None:
        tail += ["--pose-stream", pose_stream]
    if not compress:
        tail.append("--no-compression")
    return run_cli(["rosbag", "export", *tail], timeout=timeout, binary=binary)


def rosbag_play(
    path: PathLike,
    topics: Union[None, str, Mapping[str, str]] = None,
    prefix: Optional[str] = None,
    rate: Optional[float] = None,
    fast: bool = False,
    *,
    timeout: Optional[float] = None,
    binary: Optional[PathLike] = None,
) -> Any:
    """``syncscan rosbag play PATH --json``: publishes the bag's mapped topics into Multi-Buffers.

    Args:
        path: a ROS 1 ``.bag`` file or a ROS 2 bag directory.
        topics: bag topics to stream names (``{"/scan": "lms"}``, or the command's own
            ``"/scan=lms,/tf=tracker"``); default: the command's mapping.
        prefix: prepended to every stream's topic.
        rate: scales the recorded timing (not with ``fast``).
        fast: ``True`` plays without pauses.
        timeout: seconds the command may take (``None``: no limit).
        binary: the ``syncscan`` binary (default: as :func:`syncscan.find_binary`).

    Returns:
        The parsed ``--json`` document ``{"streams": [{"topic", "stream", "type", "kind",
        "messages", "published", "skipped", "points"}]}``.

    Raises:
        ValueError: both ``rate`` and ``fast``, a rate that is not positive, an empty mapping.
        CliError: the binary is missing or the command failed.
        subprocess.TimeoutExpired: the command ran longer than ``timeout``."""
    if fast and rate is not None:
        raise ValueError("rosbag_play takes rate or fast, not both")
    if rate is not None and not rate > 0:
        raise ValueError(f"rate must be positive, not {rate!r}")
    args: List[Any] = ["rosbag", "play", path]
    if topics is not None:
        spec = topics if isinstance(topics, str) else ",".join(f"{t}={s}" for t, s in topics.items())
        if not spec:
            raise ValueError("topics must map at least one bag topic to a stream")
        args += ["--topics", spec]
    if prefix is not None:
        args += ["--prefix", prefix]
    if rate is not None:
        args += ["--rate", repr(float(rate))]
    if fast:
        args.append("--fast")
    return run_cli(args, timeout=timeout, binary=binary)
