"""syncscan: Multi-Buffers (shared-memory rings with one writer and zero-copy readers) from Python.

Principal types:

- :class:`Writer` creates the segment ``/dev/shm/syncscan.<topic>`` and publishes entries.
- :class:`SyncReader`, :class:`FifoReader`, :class:`LatestReader` read it with the three patterns.
- :class:`Entry` is one pinned entry, a context manager::

      with reader.latest() as entry:
          ranges = entry.range_image(nu, nv)   # (nu, nv) float32, views shared memory

Arrays made from an entry are read-only views of the slot (no copy) and keep the slot pinned as
long as they live; the slot is released at the end of the ``with`` block when no array escaped.
An array therefore never changes under a writer that keeps publishing. Copy what you keep long.

Wire messages (the format of every syncscan tool): :func:`encode_range_image`,
:func:`encode_pose`, :func:`encode_image`, :func:`encode_points`, :func:`encode_sync_pulse`,
:func:`encode_bytes`, ``SensorInfo.encode``, :func:`decode_message` and ``Entry.message()``, which
decodes an entry with its arrays still viewing shared memory.

In-place loans: ``with writer.loan(nbytes) as buf:`` gives a writable ``memoryview`` of a slot
(no copy), published at the end of the block and abandoned if it raises; see :class:`Loan`.

Sensors and geometry: :class:`SensorInfo` (``SensorInfo.read(topic)`` reads a stream's companion
buffer ``<topic>.info``), :class:`RangeModel` (pinhole, polar, light plane, ray table) with
``map_to_sensor``/``map_to_world`` returning ``(n, 3)`` float32 points, :class:`CameraModel`.

Fusion: :class:`PoseTrack` (pose lookup at any stamp; ``PoseTrack.from_tum`` reads a TUM
trajectory), :class:`Fuser` (range frames + poses from messages, entries or readers ->
:class:`FusedFrame` with world points), :func:`replay_tum` (``syncscan replay tum --json``).

The command-line tool: :func:`run_cli`, :class:`Process`, :class:`Pipeline` (``syncscan run``)
and :func:`demo` (``syncscan demo``) in :mod:`syncscan.cli`; ROS bags: :func:`export` (a recording
as a ROS 2 bag) and :func:`rosbag_play` (a bag into Multi-Buffers) in :mod:`syncscan.rosbag`.

Every blocking wait releases the GIL. Errors derive from :class:`SyncscanError`, one class per
Rust error enum.
"""

from .errors import (
    ClosedError,
    ConfigError,
    DecodeError,
    EncodeError,
    LoanError,
    MessageTypeError,
    PoseLookupError,
    PublishError,
    ReaderOpenError,
    RecvError,
    SegmentOpenError,
    SegmentTimeoutError,
    SyncscanError,
    TumError,
    WaitTimeoutError,
    WriterOpenError,
)
from ._syncscan import (
    WriterStatus,
    MAX_READERS,
    CameraModel,
    FusedFrame,
    Fuser,
    FuserConfig,
    Loan,
    RangeModel,
    SensorInfo,
    replay_tum,
    Entry,
    FifoReader,
    LatestReader,
    PoseTrack,
    SyncReader,
    Writer,
    decode_message,
    encode_bytes,
    encode_image,
    encode_points,
    encode_sync_pulse,
    encode_pose,
    encode_range_image,
    segment_path,
    synthetic_fill,
    synthetic_verify,
    wait_for_segment,
)
from .cli import CliError, Pipeline, Process, demo, find_binary, run_cli
from .rosbag import export, rosbag_play

__all__ = [
    "MAX_READERS",
    "CameraModel",
    "CliError",
    "FusedFrame",
    "Fuser",
    "FuserConfig",
    "Loan",
    "Pipeline",
    "Process",
    "RangeModel",
    "SensorInfo",
    "demo",
    "export",
    "find_binary",
    "replay_tum",
    "rosbag_play",
    "run_cli",
    "ClosedError",
    "ConfigError",
    "DecodeError",
    "EncodeError",
    "Entry",
    "FifoReader",
    "LatestReader",
    "LoanError",
    "MessageTypeError",
    "PoseLookupError",
    "SegmentTimeoutError",
    "WaitTimeoutError",
    "WriterStatus",
    "PoseTrack",
    "PublishError",
    "ReaderOpenError",
    "RecvError",
    "SegmentOpenError",
    "SyncReader",
    "SyncscanError",
    "TumError",
    "Writer",
    "WriterOpenError",
    "decode_message",
    "encode_bytes",
    "encode_image",
    "encode_points",
    "encode_sync_pulse",
    "encode_pose",
    "encode_range_image",
    "segment_path",
    "synthetic_fill",
    "synthetic_verify",
    "wait_for_segment",
]
