"""ROS bags from Python: thin wrappers over the ``syncscan rosbag`` commands of the binary.

- :func:`export` writes a syncscan MCAP recording as a ROS 2 bag directory (``metadata.yaml`` +
  ``<name>_0.mcap``: point clouds, images, ``/tf``, ``/tf_static``, poses, the mesh as markers)
  and returns the command's ``--json`` document ``{"out_dir", "topics": [{"topic", "type",
  "messages", ...}], "skipped", ...}``.
- :func:`rosbag_play` plays a ROS 1 or ROS 2 bag into Multi-Buffers (each mapped topic a
  stream with its ``SensorInfo``) and returns ``{"streams": [...]}``.

The binary is found as in :mod:`syncscan.cli` (``binary``, else ``$SYNCSCAN_BIN``, else
``syncscan`` on ``PATH``); a failing command raises :class:`syncscan.CliError` with its stderr.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Optional, Sequence, Union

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
    """``syncscan rosbag export RECORDING... OUT_DIR --json``: the recording (one ``.mcap`` file,
    which brings its split parts ``NAME_1.mcap``... beside it, or a list of the parts in order)
    as the rosbag2 directory ``out_dir`` (new or empty). ``pose_stream`` names the pose stream
    the sensors are mounted on (default: the recording's only one); ``compress=False`` writes
    uncompressed chunks. Returns the parsed ``--json`` document."""
    files = [recording] if isinstance(recording, (str, bytes, os.PathLike)) else list(recording)
    if not files:
        raise ValueError("export needs at least one recording file")
    tail: list = [*files, out_dir]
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
    """``syncscan rosbag play PATH --json``: publishes the bag's mapped topics into
    Multi-Buffers. ``topics`` maps bag topics to stream names (``{"/scan": "lms"}``, or the
    command's own ``"/scan=lms,/tf=tracker"``); ``prefix`` is prepended to every stream's
    topic; ``rate`` scales the recorded timing (``fast=True``: no pauses; not both). Returns the
    parsed ``--json`` document ``{"streams": [{"topic", "stream", "type", "kind", "messages",
    "published", "skipped", "points"}]}``."""
    if fast and rate is not None:
        raise ValueError("rosbag_play takes rate or fast, not both")
    if rate is not None and not rate > 0:
        raise ValueError(f"rate must be positive, not {rate!r}")
    args: list = ["rosbag", "play", path]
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
