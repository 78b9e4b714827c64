"""Type stubs of the native module (generated from the runtime, then kept by stubtest)."""

from os import PathLike
from types import TracebackType
from typing import Any, Iterator, Literal, Optional, Sequence, Union, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

from .kinds import Interpolation, LookupMethod, PixelFormat, PushOutcome, Routed, SyncKind, WriterState

__all__ = ["CameraModel", "Entry", "FifoReader", "FusedFrame", "Fuser", "FuserConfig", "LatestReader", "Loan", "MAX_READERS", "Pin", "PoseTrack", "RangeModel", "SensorInfo", "SyncReader", "Writer", "WriterStatus", "decode_message", "encode_bytes", "encode_image", "encode_points", "encode_pose", "encode_range_image", "encode_sync_pulse", "replay_tum", "segment_path", "synthetic_fill", "synthetic_verify", "wait_for_segment"]

_Matrix4 = npt.NDArray[np.float64]
_Points = npt.NDArray[np.float32]
_Sync = SyncKind
_Timeout = Optional[float]

@final
class CameraModel:
    """Pinhole intrinsics of a camera (pixels); lens distortion is assumed removed by the driver.

    Args:
        width: image width, pixels.
        height: image height, pixels.
        fx: focal length along x, pixels.
        fy: focal length along y, pixels.
        cx: principal point x, pixels.
        cy: principal point y, pixels.

    Raises:
        ValueError: a non-finite intrinsic or a zero focal length."""
    def __eq__(self, value: Any, /) -> bool:
        ...
    def __ge__(self, value: Any, /) -> bool:
        ...
    def __gt__(self, value: Any, /) -> bool:
        ...
    def __le__(self, value: Any, /) -> bool:
        ...
    def __lt__(self, value: Any, /) -> bool:
        ...
    def __ne__(self, value: Any, /) -> bool:
        ...
    def __new__(cls, width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> Self: ...
    def __repr__(self) -> str:
        ...
    @property
    def cx(self) -> float:
        """Principal point x, pixels."""
    @property
    def cy(self) -> float:
        """Principal point y, pixels."""
    @property
    def fx(self) -> float:
        """Focal length along x, pixels."""
    @property
    def fy(self) -> float:
        """Focal length along y, pixels."""
    @property
    def height(self) -> int:
        """Image height, pixels."""
    def project(self, p: Sequence[float]) -> Optional[tuple[float, float]]:
        """Pixel coordinates `(u, v)` of a point `p` (3 floats, camera frame, z forward), `None`
        behind the camera. `ValueError` for a `p` of another length."""
    @property
    def width(self) -> int:
        """Image width, pixels."""

@final
class Entry:
    """One entry from a reader: use as `with reader.latest() as entry:`.

    `seq`, `stamp_ns`, `len` and `zero_copy` describe it; `array`, `range_image`, `image` and
    `pose` return read-only numpy arrays that view its bytes without a copy; `bytes()` copies.
    The arrays keep the entry pinned while they live (see the package docs); after the block,
    making new arrays raises `ClosedError`."""
    def __enter__(self) -> Entry:
        ...
    def __exit__(self, *_args: Any) -> bool:
        ...
    def __len__(self) -> int:
        ...
    def __repr__(self) -> str:
        ...
    def array(self, dtype: npt.DTypeLike, shape: Sequence[int], offset: int = 0) -> npt.NDArray[Any]:
        """A read-only numpy array of `dtype` and `shape` viewing the bytes from `offset`, no copy.

        Raises `ValueError` if the entry is too short for the shape or the offset is not a
        multiple of the dtype's size, `TypeError` for an unknown dtype."""
    def bytes(self) -> bytes:
        """A copy of the bytes."""
    def image(self) -> npt.NDArray[Union[np.uint8, np.uint16]]:
        """The camera image the entry holds (an `image` wire message), no copy: `(h, w, 3)` uint8
        for `rgb8`/`bgr8`, `(h, w)` uint8 for `mono8`, `(h, w)` uint16 for `mono16`; rows padded
        to a larger stride are viewed without the padding. The format is in `message()["format"]`.

        Returns:
            numpy.ndarray: a read-only view of the pixels (keeps the entry pinned).

        Raises:
            MessageTypeError: the entry holds another message type.
            DecodeError: the entry is not a wire message.
            ClosedError: the entry was released."""
    @property
    def len(self) -> int:
        """Length of the entry in bytes."""
    def memoryview(self) -> memoryview:
        """A read-only `memoryview` of the bytes (no copy; keeps the entry pinned while it lives)."""
    def message(self) -> dict[str, Any]:
        """Decodes the entry as a wire message (see `syncscan.decode_message`); array payloads
        (range image cells, image bytes, points) are zero-copy views of the entry."""
    def points(self) -> _Points:
        """The world points the entry holds (a `point_batch` wire message): an `(n, 3)` float32
        read-only view, no copy. The sensor origin is `message()["origin"]`.

        Returns:
            numpy.ndarray: `(n, 3)` float32, viewing the entry (keeps it pinned).

        Raises:
            MessageTypeError: the entry holds another message type.
            DecodeError: the entry is not a wire message.
            ClosedError: the entry was released."""
    def pose(self) -> npt.NDArray[np.float64]:
        """The pose the entry holds (a `pose` wire message): its `world_T_local` as a new 4x4
        float64 array (the wire stores it compactly, so this is a small copy). The quality is
        `message()["quality"]`.

        Returns:
            numpy.ndarray: 4x4 float64 homogeneous matrix.

        Raises:
            MessageTypeError: the entry holds another message type.
            DecodeError: the entry is not a wire message.
            ClosedError: the entry was released."""
    def range_image(self, nu: Optional[int] = None, nv: Optional[int] = None) -> npt.NDArray[np.float32]:
        """The range image the entry holds (a `range_image` wire message): an `(nu, nv)` float32
        read-only view of the cells (metres, NaN = no return), no copy.

        Args:
            nu: if given, the number of rows the image must have.
            nv: if given, the number of columns the image must have.

        Returns:
            numpy.ndarray: `(nu, nv)` float32, viewing the entry (keeps it pinned).

        Raises:
            MessageTypeError: the entry holds another message type.
            DecodeError: the entry is not a wire message.
            ValueError: the image is not `nu x nv`.
            ClosedError: the entry was released."""
    def release(self) -> None:
        """Drops this entry's hold on the lease; arrays made from it keep it until they die."""
    @property
    def released(self) -> bool:
        """Whether the entry was released (its block ended)."""
    @property
    def seq(self) -> int:
        """Sequence number of the entry (1, 2, 3, ... per writer)."""
    @property
    def stamp_ns(self) -> int:
        """Acquisition stamp, nanoseconds of the global clock."""
    @property
    def zero_copy(self) -> bool:
        """Whether the bytes are viewed in shared memory (false for a spilled fifo entry)."""

@final
class FifoReader:
    """Reader of the fifo pattern: every entry in order; zero-copy while it keeps up, spilled to
    private memory (bounded by `spill_limit` bytes) when it falls behind; losses beyond that
    are counted in `dropped`. Iterable like `SyncReader`.

    Args:
        topic: the topic (the segment must exist).
        spin: busy-wait instead of sleeping on a futex.
        spill: copy entries to private memory when the reader falls behind (else count them
            as dropped).
        spill_limit: bytes of private memory the spilled entries may take.
        trust_uids: as for `SyncReader`.
        name: a named reader, re-opened with the same name (say after a crash), continues
            after the last entry it returned, counting what was overwritten meanwhile in
            `dropped`.

    Raises:
        SegmentOpenError: the segment is missing, not initialized, or not trusted.
        ReaderOpenError: too many readers, or a bad or live `name`.
        ValueError: too many `trust_uids`."""
    def __enter__(self) -> Self:
        ...
    def __exit__(self, *_args: Any) -> bool:
        ...
    def __iter__(self) -> Self:
        ...
    def __new__(cls, topic: str, spin: bool = False, spill: bool = True, spill_limit: int = 268435456, trust_uids: Optional[Sequence[int]] = None, name: Optional[str] = None) -> Self: ...
    def __next__(self) -> Entry:
        ...
    def __repr__(self) -> str:
        ...
    def close(self) -> None:
        """Closes the reader (entries still held stay valid). Idempotent. The last one out
        (writer or reader) removes a closed segment."""
    @property
    def closed(self) -> bool:
        """Whether `close()` was called."""
    @property
    def dropped(self) -> int:
        """Entries lost (the spill bound was exceeded)."""
    def next(self, timeout: _Timeout = None) -> Optional[Entry]:
        """Waits (GIL released) up to `timeout` seconds (`None`: forever) for the next entry;
        `None` on timeout. Raises `RecvError` when the writer closed or died and all is read."""
    @property
    def next_seq(self) -> int:
        """Sequence number of the next entry this reader returns."""
    @property
    def spilled(self) -> int:
        """Entries copied to private memory because this reader fell behind."""
    def try_next(self) -> Optional[Entry]:
        """The next entry in order if one is ready, else `None`. Never blocks."""
    @property
    def writer_status(self) -> WriterStatus:
        """The writer's state: a `WriterStatus` (`state` is `"alive"`, `"closed"` or
        `"dead"`). Raises `ClosedError` after `close()`."""

@final
class FusedFrame:
    """A range frame placed in the world: its world points (with the sensor origin, for each
    point's line of sight), the poses used and how they were looked up. Arrays are numpy copies
    owned by the frame."""
    def __repr__(self) -> str:
        ...
    @property
    def after_ns(self) -> int:
        """Stamp of the pose sample after (or at) the frame, ns."""
    @property
    def before_ns(self) -> int:
        """Stamp of the pose sample before (or at) the frame, ns."""
    @property
    def fell_back(self) -> bool:
        """Whether that was not the most preferred pose source."""
    @property
    def image(self) -> npt.NDArray[np.float32]:
        """The range image, `(nu, nv)` float32."""
    @property
    def method(self) -> LookupMethod:
        """How the pose was looked up: `"exact"`, `"linear"` or `"cubic"`."""
    @property
    def origin(self) -> npt.NDArray[np.float64]:
        """The sensor origin in the world, `(3,)` float64."""
    @property
    def points(self) -> _Points:
        """The valid cells as `(n, 3)` float32 world points, row-major."""
    @property
    def pose_sensor(self) -> int:
        """The pose sensor whose track gave the pose."""
    @property
    def quality(self) -> float:
        """The lower quality of the pose samples used."""
    @property
    def sensor_id(self) -> int:
        """The range sensor's id."""
    @property
    def sequence(self) -> int:
        """The range message's sequence number."""
    @property
    def stamp_ns(self) -> int:
        """Acquisition stamp of the frame (and of the pose), ns."""
    @property
    def world_t_local(self) -> _Matrix4:
        """`world_T_local` of the pose sensor at the stamp, 4x4 float64."""
    @property
    def world_t_sensor(self) -> _Matrix4:
        """`world_T_sensor = world_T_local * local_T_sensor` at the stamp, 4x4 float64."""

@final
class Fuser:
    """Fuses one range stream with one or more pose streams (`syncscan_fusion::Fuser`).

    Feed it decoded wire messages (`push_message(entry_or_bytes)`), Multi-Buffer readers
    (`pump(reader, ...)`), or arrays (`push_range`, `push_pose`), in any order; `poll()` returns
    the next `FusedFrame`. A range frame whose stamp is not yet bracketed by pose samples waits
    (bounded by `max_delay_ns` on the global clock) instead of failing; pose sources are tried
    in order of preference, falling back when one goes silent; every frame not fused is counted
    in `stats["dropped"]` by reason.

    Args:
        config: a `FuserConfig` (or use `Fuser.from_info(info, pose_sensor, ...)`).

    Raises:
        ConfigError: the configuration is invalid."""
    def __new__(cls, config: FuserConfig) -> Self: ...
    def advance(self, stamp_ns: int) -> None:
        """Moves the global-clock watermark to `stamp_ns` without data (frames stop waiting for a
        silent stream)."""
    @property
    def config(self) -> FuserConfig:
        """The configuration this fuser runs with."""
    @property
    def ended(self) -> bool:
        """Whether the streams ended: the last `pump` found every reader's writer closed (or dead)
        and drained, and finished the fuser (see `finish()`); `frames()` gives the rest."""
    def finish(self) -> None:
        """Ends the streams: waiting frames are fused if their poses are there, else dropped as
        `end_of_stream`."""
    def frames(self) -> list[FusedFrame]:
        """Every fused frame ready now, oldest first."""
    @staticmethod
    def from_info(info: SensorInfo, pose_sensor: int, **kwargs: Any) -> Fuser:
        """A fuser for the range sensor `info` describes (its id, model and `local_t_sensor`).

        Args:
            info: a range sensor's `SensorInfo`.
            pose_sensor: the pose sensor placing it.
            kwargs: the bounds, as for `FuserConfig(...)` (`max_delay_ns=...`).

        Returns:
            Fuser: the fuser.

        Raises:
            ValueError: `info` has no range model.
            ConfigError: the configuration is invalid."""
    @property
    def pending(self) -> int:
        """Frames waiting for poses."""
    def poll(self) -> Optional[FusedFrame]:
        """The next fused frame, or `None`."""
    def pump(self, *readers: Union[SyncReader, FifoReader, LatestReader]) -> int:
        """Takes every entry that is ready on each reader and pushes it, decoded in shared memory;
        never blocks. When every reader's writer has closed (or died) and all was taken, the
        streams ended: the fuser is finished once and `ended` becomes true.

        Args:
            readers: `SyncReader`s, `FifoReader`s (the next entries) or `LatestReader`s (the
                newest, if unseen).

        Returns:
            int: how many entries were taken.

        Raises:
            DecodeError: a bad entry.
            TypeError: an argument that is not a reader.
            ClosedError: a closed reader."""
    def push_message(self, data: Union[Entry, bytes, bytearray, memoryview, npt.NDArray[np.uint8]]) -> Routed:
        """Routes one wire message: range images of the range sensor and poses of a pose source.

        Args:
            data: an `Entry` (decoded in place) or any bytes-like object.

        Returns:
            str: `"range"`, `"pose:<outcome>"` (`stored`, `replaced`, `low_quality`, `too_old`)
            or `"ignored"`.

        Raises:
            DecodeError: a bad message.
            ClosedError: a released entry."""
    def push_pose(self, stamp_ns: int, matrix: _Matrix4, sensor_id: Optional[int] = None, quality: float = 1.0) -> PushOutcome:
        """Adds a pose sample.

        Args:
            stamp_ns: the sample's stamp, ns of the global clock.
            matrix: its `world_T_local`, 4x4 float64 rigid transform.
            sensor_id: the pose sensor (default: the most preferred source).
            quality: in [0, 1].

        Returns:
            str: `"stored"`, `"replaced"`, `"low_quality"`, `"too_old"` or `"other_sensor"`.

        Raises:
            TypeError: a wrong dtype.
            ValueError: not 4x4 or not rigid."""
    def push_range(self, ranges: npt.NDArray[np.float32], stamp_ns: int, sequence: int = 0, sync: _Sync = 'h_synced') -> None:
        """Adds a range frame of the range sensor.

        Args:
            ranges: `(nu, nv)` float32 (copied only if the frame has to wait).
            stamp_ns: its acquisition stamp, ns of the global clock.
            sequence: its sequence number.
            sync: its sync kind (`"h_synced"`, `"s_synced"`, `"unsynced"`).

        Raises:
            TypeError: a wrong dtype.
            ValueError: a wrong shape or sync kind."""
    @property
    def stats(self) -> dict[str, Any]:
        """Counters: `received`, `fused`, `waited`, `fell_back`, `poses_stored`, `poses_ignored`,
        and `dropped` (a dict of every drop reason to its count)."""
    @property
    def watermark_ns(self) -> int:
        """The newest stamp seen or given to `advance`, ns."""

@final
class FuserConfig:
    """The configuration of a `Fuser`: the range sensor and its model, the pose sources, and the
    bounds of waiting and of the pose tracks. Immutable; `Fuser(config)` runs it.

    Args:
        range_sensor: the range sensor's id.
        model: its `RangeModel`.
        pose_sensor: the pose sensor placing it (or give `pose_sources`).
        local_t_sensor: the calibrated 4x4 float64 `local_T_sensor` (default identity).
        pose_sources: several pose sources, `[(sensor_id, local_t_sensor or None), ...]` in
            order of preference (instead of `pose_sensor`).
        max_delay_ns: how far a frame may fall behind the watermark while it waits for poses.
        silence_ns: a source whose newest sample is further behind is skipped (fallback).
        max_pending: at most this many frames wait.
        max_age_ns: pose samples older than this (behind the newest) are dropped.
        max_samples: at most this many samples per pose track.
        max_gap_ns: no interpolation across a longer gap between samples.
        interpolation: `"linear"` (linear + SLERP) or `"cubic"` (cubic Hermite).
        min_quality: pose samples of a lower quality are ignored.

    Raises:
        ConfigError: an invalid configuration (checked here, not only by `Fuser`).
        ValueError: neither or both of `pose_sensor` and `pose_sources`; a non-rigid pose."""
    def __new__(cls, range_sensor: int, model: RangeModel, pose_sensor: Optional[int] = None, local_t_sensor: Optional[_Matrix4] = None, *, pose_sources: Optional[Sequence[tuple[int, Optional[_Matrix4]]]] = None, max_delay_ns: int = 200000000, silence_ns: int = 200000000, max_pending: int = 64, max_age_ns: int = 10000000000, max_samples: int = 8192, max_gap_ns: int = 100000000, interpolation: Interpolation = 'linear', min_quality: float = 0.0) -> Self: ...
    def __repr__(self) -> str:
        ...
    @property
    def interpolation(self) -> Interpolation:
        """The pose-track interpolation: `"linear"` or `"cubic"`."""
    @property
    def max_delay_ns(self) -> int:
        """How far (ns) a frame may fall behind the watermark while it waits for poses."""
    @property
    def max_pending(self) -> int:
        """At most this many frames wait."""
    @property
    def model(self) -> RangeModel:
        """The range sensor's model."""
    @property
    def pose_sources(self) -> list[tuple[int, _Matrix4]]:
        """The pose sources in order of preference: `(sensor_id, local_t_sensor 4x4 float64)`."""
    @property
    def range_sensor(self) -> int:
        """The range sensor's id."""
    @property
    def silence_ns(self) -> int:
        """A source whose newest sample is further (ns) behind the watermark is skipped."""

@final
class LatestReader:
    """Reader of the latest pattern: the newest entry on demand, never torn. Iterating waits for
    each newer entry and ends once the writer closed.

    Args:
        topic: the topic (the segment must exist).
        spin: busy-wait instead of sleeping on a futex.
        trust_uids: as for `SyncReader`.

    Raises:
        SegmentOpenError: the segment is missing, not initialized, or not trusted.
        ReaderOpenError: too many readers.
        ValueError: too many `trust_uids`."""
    def __enter__(self) -> Self:
        ...
    def __exit__(self, *_args: Any) -> bool:
        ...
    def __iter__(self) -> Self:
        ...
    def __new__(cls, topic: str, spin: bool = False, trust_uids: Optional[Sequence[int]] = None) -> Self: ...
    def __next__(self) -> Entry:
        ...
    def __repr__(self) -> str:
        ...
    def close(self) -> None:
        """Closes the reader (entries still held stay valid). Idempotent. The last one out
        (writer or reader) removes a closed segment."""
    @property
    def closed(self) -> bool:
        """Whether `close()` was called."""
    def latest(self) -> Optional[Entry]:
        """The newest entry, or `None` if nothing was published yet. Never blocks."""
    def wait_newer(self, timeout: _Timeout = None) -> Optional[Entry]:
        """Waits (GIL released) up to `timeout` seconds (`None`: forever) for an entry newer
        than the last one returned; `None` on timeout."""
    @property
    def writer_status(self) -> WriterStatus:
        """The writer's state: a `WriterStatus` (`state` is `"alive"`, `"closed"` or
        `"dead"`). Raises `ClosedError` after `close()`."""

@final
class Loan:
    """A slot loaned by `Writer.loan()`, filled in place and published at the end of its block.

    ```python
    with writer.loan(nbytes, stamp_ns=t) as buf:     # buf: writable memoryview of the slot
        np.frombuffer(buf, np.float32)[:] = ranges.ravel()
    # published here (abandoned if the block raised)
    ```

    **Views never outlive the loan.** The `memoryview` given by the block is *released* when the
    loan ends, so using it afterwards raises `ValueError` (invalidated). Every other view of the
    slot (a numpy array made from `buf` or by `loan.array()`, a slice, a memoryview of those)
    holds a buffer export of the loan, which is counted: if any is still alive when the block ends
    (or at `publish()`/`abandon()`), the loan is **refused**: nothing is published, the slot stays
    claimed, and `LoanError` names the number of live views. Delete them and call `publish()` or
    `abandon()`; if the handle itself is dropped, the slot is abandoned. While a loan is open the
    writer refuses `publish`, `loan` and `written` with `LoanError`."""
    def __enter__(self) -> memoryview:
        ...
    def __exit__(self, exc_type: Optional[type] = None, _exc: Any = None, _tb: Any = None) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def abandon(self) -> None:
        """Gives the slot back without publishing. Raises `LoanError` if views are alive."""
    def array(self, dtype: npt.DTypeLike, shape: Sequence[int], offset: int = 0) -> npt.NDArray[Any]:
        """A writable numpy array of `dtype` and `shape` viewing the slot from `offset` (no copy).
        It counts as a view of the loan (see the class docs): delete it before the block ends.
        Raises `ValueError` if it does not fit the capacity or `offset` is misaligned."""
    @property
    def capacity(self) -> int:
        """Slot capacity in bytes (the most `nbytes` can be)."""
    @property
    def nbytes(self) -> int:
        """Bytes published at the end of the block (settable, at most `capacity`)."""
    @nbytes.setter
    def nbytes(self, value: int) -> None: ...
    @property
    def open(self) -> bool:
        """Whether the slot is still claimed (not yet published or abandoned)."""
    def publish(self, nbytes: Optional[int] = None, stamp_ns: Optional[int] = None) -> int:
        """Publishes the first `nbytes` bytes (default `loan.nbytes`) with `stamp_ns` (default
        `loan.stamp_ns`); returns the sequence number. Raises `LoanError` if views are alive
        (nothing published, the loan stays open), `PublishError` if `nbytes` exceeds the capacity."""
    def range_image(self, nu: int, nv: int, sensor_id: int = 0, sequence: Optional[int] = None, stamp_ns: Optional[int] = None, sync: _Sync = 'h_synced') -> npt.NDArray[np.float32]:
        """Encodes a range-image wire message in place: writes the header for an `nu x nv` image
        into the slot, sets `loan.nbytes` to the message's length and returns a writable `(nu, nv)`
        float32 numpy view of its cells (initialised to NaN, "no return") to compute the
        distances into: the zero-copy producer path. `sensor_id` goes into the wire header,
        `sequence` defaults to the entry's `seq`,
        `stamp_ns` to `loan.stamp_ns` (the wire header and the entry carry the same stamp). The
        view counts as a view of the loan: delete it before the block ends. `EncodeError` if the
        message does not fit the slot, `ValueError` for a bad `sync`."""
    @property
    def seq(self) -> int:
        """The sequence number the entry gets when published."""
    @property
    def stamp_ns(self) -> int:
        """The entry's stamp, nanoseconds of the global clock (settable)."""
    @stamp_ns.setter
    def stamp_ns(self, value: int) -> None: ...
    @property
    def views(self) -> int:
        """Views of the slot currently alive (memoryviews and numpy arrays)."""

MAX_READERS: int

@final
class Pin:
    """Owner of one entry's lease; exports the bytes via the buffer protocol (read-only).

    Not made directly: `Entry` creates it, numpy arrays keep it alive as their base."""
    @property
    def zero_copy(self) -> bool:
        """Whether the bytes are in shared memory (false for a fifo entry spilled to private memory)."""

@final
class PoseTrack:
    """One pose sensor's `world_T_local` samples, bounded by age and count; `lookup(stamp_ns)`
    interpolates between the bracketing samples (linear + SLERP, or cubic Hermite) and never
    extrapolates: a stamp outside the samples or across a gap longer than `max_gap_ns` raises
    `PoseLookupError`.

    Args:
        sensor_id: the pose sensor whose samples it holds.
        max_age_ns: samples older than this behind the newest are dropped.
        max_samples: at most this many samples.
        max_gap_ns: no interpolation across a longer gap.
        interpolation: `"linear"` or `"cubic"`.
        min_quality: samples of a lower quality are not stored.

    Raises:
        ConfigError: invalid bounds; `ValueError` for an unknown interpolation."""
    def __len__(self) -> int:
        ...
    def __new__(cls, sensor_id: int = 0, max_age_ns: int = 10000000000, max_samples: int = 8192, max_gap_ns: int = 100000000, interpolation: Interpolation = 'linear', min_quality: float = 0.0) -> Self: ...
    @staticmethod
    def from_tum(path: str, sensor_id: int = 0, max_gap_ns: int = 100000000) -> PoseTrack:
        """Reads the TUM trajectory file `path` (`timestamp tx ty tz qx qy qz qw` lines) into a
        track of pose sensor `sensor_id` that holds all of it (no age or count bound; gaps up to
        `max_gap_ns` interpolated). Raises `TumError`."""
    def lookup(self, stamp_ns: int) -> dict[str, Any]:
        """`world_T_local` at `stamp_ns` as a dict: `pose` (4x4 float64), `method`, `before_ns`,
        `after_ns`, `quality`. Raises `PoseLookupError` (too old, not yet available, gap too large)."""
    @property
    def newest_ns(self) -> Optional[int]:
        """Stamp of the newest sample, or `None`."""
    @property
    def oldest_ns(self) -> Optional[int]:
        """Stamp of the oldest sample, or `None`."""
    def push(self, stamp_ns: int, matrix: npt.NDArray[np.float64], quality: float = 1.0) -> PushOutcome:
        """Adds a sample at `stamp_ns` (`matrix`: 4x4 float64 rigid transform, `quality` in
        [0, 1]); returns how it was stored: `"stored"`, `"replaced"`, `"low_quality"`,
        `"too_old"` or `"other_sensor"`. `ValueError` for a matrix that is not 4x4 or not rigid."""

@final
class RangeModel:
    """How the cells of a range image map to rays in the sensor frame.

    Made by `RangeModel.pinhole(...)`, `.polar(...)`, `.light_plane(...)` or `.ray_table(...)`;
    `map_to_sensor(ranges)` and `map_to_world(ranges, world_T_sensor)` turn an `(nu, nv)` float32
    range image (a numpy array, also a zero-copy entry view) into an `(n, 3)` float32 array of
    the valid cells' points, row-major. Cell `(i, j)` is row `i` of `nu`, column `j` of `nv`."""
    def __eq__(self, value: Any, /) -> bool:
        ...
    def __ge__(self, value: Any, /) -> bool:
        ...
    def __gt__(self, value: Any, /) -> bool:
        ...
    def __le__(self, value: Any, /) -> bool:
        ...
    def __lt__(self, value: Any, /) -> bool:
        ...
    def __ne__(self, value: Any, /) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    @property
    def kind(self) -> str:
        """`pinhole`, `polar`, `light_plane` or `ray_table`."""
    @staticmethod
    def light_plane(fx: float, cx: float, normal: Sequence[float], offset: float) -> RangeModel:
        """A laser stripe profiler: a camera (`fx`, `cx`, looking along z) sees the laser plane
        `normal . p = offset`; column `j`'s ray is the line where the column's plane of rays cuts
        the laser plane."""
    def map_to_sensor(self, ranges: npt.NDArray[np.float32]) -> _Points:
        """The valid cells of a range image as points in the sensor frame, row-major.

        Args:
            ranges: `(nu, nv)` float32 (a numpy array or an entry's view).

        Returns:
            numpy.ndarray: `(n, 3)` float32, a new array.

        Raises:
            TypeError: another dtype.
            ValueError: not 2-D, or a ray table of another size."""
    def map_to_world(self, ranges: npt.NDArray[np.float32], world_t_sensor: _Matrix4) -> _Points:
        """The valid cells as world points, `p_w = world_T_sensor * p_s`, row-major.

        Args:
            ranges: `(nu, nv)` float32 (a numpy array or an entry's view).
            world_t_sensor: 4x4 float64 rigid transform.

        Returns:
            numpy.ndarray: `(n, 3)` float32, a new array.

        Raises:
            TypeError: another dtype.
            ValueError: a wrong shape or a transform that is not rigid."""
    def map_to_world_via(self, ranges: npt.NDArray[np.float32], world_t_local: _Matrix4, local_t_sensor: _Matrix4) -> _Points:
        """World points from the pose sensor's pose and the calibration:
        `world_T_sensor = world_T_local * local_T_sensor`.

        Args:
            ranges: `(nu, nv)` float32.
            world_t_local: the pose sensor's 4x4 float64 `world_T_local`.
            local_t_sensor: the calibrated 4x4 float64 `local_T_sensor`.

        Returns:
            numpy.ndarray: `(n, 3)` float32 world points.

        Raises:
            TypeError: another dtype.
            ValueError: a wrong shape or a transform that is not rigid."""
    @property
    def params(self) -> dict[str, Any]:
        """The parameters as a dict (a ray table's `origins`/`dirs` as `(n, 3)` float32 arrays)."""
    @staticmethod
    def pinhole(fx: float, fy: float, cx: float, cy: float, z_depth: bool = False) -> RangeModel:
        """A pinhole camera (ToF, stereo, structured light): cell `(i, j)` looks along
        `((j - cx) / fx, (i - cy) / fy, 1)`; `z_depth` means ranges are z-depths, not distances
        along the ray. `ValueError` for zero or non-finite focal lengths."""
    @staticmethod
    def polar(angle0: float, step: float) -> RangeModel:
        """A scanning line in the sensor's x-y plane: cell `k = i * nv + j` looks along
        `(cos a, sin a, 0)` with `a = angle0 + k * step` (radians)."""
    def ray(self, i: int, j: int, nv: int) -> Optional[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """The ray `(origin, unit direction)` of cell `(i, j)` in a grid of `nv` columns, or `None`
        where the model has no ray (a light-plane column parallel to the plane, outside a table)."""
    @staticmethod
    def ray_table(origins: _Points, dirs: _Points, z_depth: bool = False) -> RangeModel:
        """Fully generic per-cell rays: `origins` and unit `dirs` are `(nu * nv, 3)` float32 arrays,
        row-major; `z_depth` means ranges are depths along z (`p = o + d / r.z * r`)."""
    def to_ray_table(self, nu: int, nv: int) -> RangeModel:
        """The equal ray table for an `nu x nv` grid."""
    def validate(self, nu: int, nv: int) -> None:
        """Checks the model for an `nu x nv` grid (a ray table must have `nu * nv` cells);
        `ValueError` otherwise."""
    @property
    def z_depth(self) -> bool:
        """Whether ranges are z-depths rather than distances along the ray."""

@final
class SensorInfo:
    """Everything a consumer must know about the sensor behind a stream: id, name, kind, sync
    kind, latency, the calibrated `local_T_sensor` and the measurement model (a `RangeModel`
    with its `nu x nv` grid, a `CameraModel`, or none).

    A stream's `SensorInfo` is published in its companion buffer `<topic>.info`;
    `SensorInfo.read(topic)` reads it, `encode()`/`SensorInfo.decode()` give the wire message.

    Args:
        id: the sensor id (the wire header's `sensor_id` of its stream).
        name: the sensor's name (at most 255 bytes).
        kind: `"range"`, `"pose"` or `"image"`.
        sync: `"h_synced"`, `"s_synced"` or `"unsynced"`.
        latency_ns: calibrated constant latency, nanoseconds.
        local_t_sensor: 4x4 float64 rigid transform (default identity).
        model: a `RangeModel` (then `nu`, `nv` give the grid and `kind` should be `"range"`),
            a `CameraModel`, or `None`.
        nu: rows of a range sensor's grid.
        nv: columns of a range sensor's grid.

    Raises:
        ValueError: bad values (a long name, an unknown kind or sync, a model that does not fit
            the grid, a non-rigid transform).
        TypeError: a wrong model type."""
    def __eq__(self, value: Any, /) -> bool:
        ...
    def __ge__(self, value: Any, /) -> bool:
        ...
    def __gt__(self, value: Any, /) -> bool:
        ...
    def __le__(self, value: Any, /) -> bool:
        ...
    def __lt__(self, value: Any, /) -> bool:
        ...
    def __ne__(self, value: Any, /) -> bool:
        ...
    def __new__(cls, id: int, name: str, kind: str, sync: _Sync = 'h_synced', latency_ns: int = 0, local_t_sensor: Optional[_Matrix4] = None, model: Union[RangeModel, CameraModel, None] = None, nu: Optional[int] = None, nv: Optional[int] = None) -> Self: ...
    def __repr__(self) -> str:
        ...
    @staticmethod
    def decode(data: Any) -> SensorInfo:
        """Decodes `data`, a `sensor_info` wire message (bytes-like or an `Entry`); `DecodeError`
        for anything else or a corrupt message."""
    def encode(self, sequence: int = 0, stamp_ns: int = 0) -> bytes:
        """The wire message of this info (`sensor_id` = `id`, sync kind of the info), with the
        header's `sequence` and `stamp_ns`."""
    @property
    def id(self) -> int:
        """The sensor id (the wire header's `sensor_id` of its stream)."""
    @property
    def kind(self) -> str:
        """`range`, `pose` or `image`."""
    @property
    def latency_ns(self) -> int:
        """Calibrated constant latency, nanoseconds."""
    @property
    def local_t_sensor(self) -> _Matrix4:
        """`local_T_sensor` as a 4x4 float64 array."""
    def map_to_sensor(self, ranges: npt.NDArray[np.float32]) -> _Points:
        """A range sensor's image `ranges` (`(nu, nv)` float32) as `(n, 3)` float32 points in the
        sensor frame. `ValueError` for a sensor without a range model or an image of another grid."""
    def map_to_world(self, ranges: npt.NDArray[np.float32], world_t_local: _Matrix4) -> _Points:
        """A range sensor's image `ranges` (`(nu, nv)` float32) as `(n, 3)` float32 world points
        given the pose sensor's `world_t_local` (4x4 float64): `world_T_sensor = world_T_local *
        local_T_sensor`. `ValueError` as for `map_to_sensor`, or for a non-rigid pose."""
    @property
    def model(self) -> Union[RangeModel, CameraModel, None]:
        """The `RangeModel`, the `CameraModel`, or `None`."""
    @property
    def name(self) -> str:
        """The sensor's name."""
    @property
    def nu(self) -> Optional[int]:
        """Rows of a range sensor's grid, else `None`."""
    @property
    def nv(self) -> Optional[int]:
        """Columns of a range sensor's grid, else `None`."""
    @staticmethod
    def read(topic: str, timeout: _Timeout = 5.0) -> SensorInfo:
        """Reads the `SensorInfo` of stream `topic` from its companion buffer `<topic>.info`
        (`topic` may also name the `.info` buffer itself), waiting (GIL released, signals seen)
        for it to exist and hold an entry.

        Args:
            topic: the stream's topic (or its `.info` topic).
            timeout: seconds to wait; `None` or `inf` wait forever.

        Returns:
            SensorInfo: the description published there.

        Raises:
            SegmentTimeoutError: nothing appeared in time (also `TimeoutError`, `SegmentOpenError`).
            SegmentOpenError: the buffer cannot be opened.
            DecodeError: it holds something else."""
    @property
    def sync(self) -> str:
        """`h_synced`, `s_synced` or `unsynced`."""

@final
class SyncReader:
    """Reader of the sync pattern: woken for each new entry; entries it was too slow for are
    skipped and counted in `missed`. Iterable: `for entry in reader:` waits for each entry
    and ends once the writer closed.

    Args:
        topic: the topic (the segment must exist; see `wait_for_segment`).
        spin: busy-wait instead of sleeping on a futex (lower latency, a busy core).
        trust_uids: owners of segments to accept besides this process's effective uid (and
            root); any other owner raises `SegmentOpenError` naming the owner and mode.

    Raises:
        SegmentOpenError: the segment is missing, not initialized, or not trusted.
        ReaderOpenError: too many readers (`MAX_READERS`).
        ValueError: too many `trust_uids`."""
    def __enter__(self) -> Self:
        ...
    def __exit__(self, *_args: Any) -> bool:
        ...
    def __iter__(self) -> Self:
        ...
    def __new__(cls, topic: str, spin: bool = False, trust_uids: Optional[Sequence[int]] = None) -> Self: ...
    def __next__(self) -> Entry:
        ...
    def __repr__(self) -> str:
        ...
    def close(self) -> None:
        """Closes the reader (entries still held stay valid). Idempotent. The last one out
        (writer or reader) removes a closed segment."""
    @property
    def closed(self) -> bool:
        """Whether `close()` was called."""
    @property
    def missed(self) -> int:
        """Entries skipped because this reader was slower than the writer."""
    def next(self, timeout: _Timeout = None) -> Optional[Entry]:
        """Waits (GIL released) up to `timeout` seconds (`None`: forever) for the next entry;
        `None` on timeout. Raises `RecvError` when the writer closed or died."""
    def try_next(self) -> Optional[Entry]:
        """The next new entry if one is ready, else `None`. Never blocks."""
    @property
    def writer_status(self) -> WriterStatus:
        """The writer's state: a `WriterStatus` (`state` is `"alive"`, `"closed"` or
        `"dead"`). Raises `ClosedError` after `close()`."""

@final
class Writer:
    """The single writer of a Multi-Buffer `/dev/shm/syncscan.<topic>`.

    `Writer(topic, slots=8, capacity=1<<20)` creates (or takes over) the segment. `publish(data,
    stamp_ns)` copies a bytes-like object (any C-contiguous buffer; numpy arrays included) into a
    free slot and makes it visible to readers; `loan(nbytes, stamp_ns)` gives a slot to fill in
    place (no copy) and publishes it at the end of its `with` block. The writer never waits for a
    reader. Use as a context manager or call `close()`; readers then see `RecvError`.

    Args:
        topic: the topic name (the segment is `/dev/shm/syncscan.<topic>`).
        slots: number of slots (2 to `syncscan_shm::MAX_SLOTS`).
        capacity: bytes per slot, the largest entry.
        group_access: create the segment with mode 0660 instead of 0600 (readers of the
            owner's group may open it).

    Raises:
        WriterOpenError: bad configuration, another live writer, an incompatible takeover."""
    def __enter__(self) -> 'Writer':
        ...
    def __exit__(self, *_args: Any) -> bool:
        ...
    def __new__(cls, topic: str, slots: int = 8, capacity: int = 1048576, group_access: bool = False) -> Self: ...
    def __repr__(self) -> str:
        ...
    @property
    def busy_slots(self) -> int:
        """Slots currently leased by readers (`LoanError` while a loan is open)."""
    @property
    def capacity(self) -> int:
        """Bytes per slot: the largest entry."""
    def close(self) -> None:
        """Closes the writer: readers see the writer closed. An open loan is abandoned; raises
        `LoanError` (and stays open) while views of a loaned slot are alive. Idempotent."""
    @property
    def closed(self) -> bool:
        """Whether `close()` was called."""
    def loan(self, nbytes: Optional[int] = None, stamp_ns: int = 0) -> 'Loan':
        """Loans a free slot to fill in place: `with writer.loan(nbytes) as buf:` gives `buf`, a
        writable `memoryview` of `nbytes` bytes (default: the capacity) viewing the slot itself
        (no copy); the entry is published at the end of the block (`loan.nbytes` bytes, stamped
        `loan.stamp_ns`) and abandoned if the block raises. See `Loan` for views and errors.
        Raises `PublishError` if `nbytes` exceeds the capacity, `LoanError` if every slot is
        leased or a loan is already open. Never waits."""
    def publish(self, data: Any, stamp_ns: int = 0) -> int:
        """Publishes one entry: copies `data` (a C-contiguous bytes-like object, e.g. `bytes` or a
        numpy array) into a slot, stamped `stamp_ns` (ns of the global clock). Returns the
        entry's sequence number. Raises `PublishError` if `data` is larger than `capacity`,
        `TypeError`/`ValueError` for a non-contiguous buffer, `LoanError` while a loan is open."""
    @property
    def segment(self) -> str:
        """The segment path (`/dev/shm/syncscan.<topic>`)."""
    @property
    def slots(self) -> int:
        """Number of slots."""
    @property
    def topic(self) -> str:
        """The topic name."""
    @property
    def written(self) -> int:
        """Entries published so far (`LoanError` while a loan is open)."""

@final
class WriterStatus:
    """The state of a segment's writer, as `reader.writer_status` reports it."""
    def __eq__(self, value: Any, /) -> bool:
        ...
    def __ge__(self, value: Any, /) -> bool:
        ...
    def __gt__(self, value: Any, /) -> bool:
        ...
    def __le__(self, value: Any, /) -> bool:
        ...
    def __lt__(self, value: Any, /) -> bool:
        ...
    def __ne__(self, value: Any, /) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    @property
    def alive(self) -> bool:
        """Whether the writer is alive."""
    @property
    def epoch(self) -> Optional[int]:
        """The writer's epoch (1 for the first writer, +1 per takeover) while alive, else `None`."""
    @property
    def pid(self) -> Optional[int]:
        """The writer's process id (alive or dead), else `None`."""
    @property
    def state(self) -> WriterState:
        """`"alive"`, `"closed"` (closed normally) or `"dead"` (its process died without closing)."""

def decode_message(data: Any) -> dict[str, Any]:
    """Decodes `data`, a whole message in any bytes-like object (copying it once), into a dict:
    the header fields (`type`, `sensor_id`, `sequence`, `stamp_ns`, `sync`, `payload_len`) and
    the type's fields (`array` the payload as a numpy array). See `Entry.message()` for the
    zero-copy path on an entry. Raises `DecodeError` for a bad message."""

def encode_bytes(data: Any, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes `data` (any bytes-like object) as an opaque-bytes wire message; header fields
    `sensor_id`, `sequence`, `stamp_ns`, `sync` as for `encode_range_image`."""

def encode_image(pixels: npt.NDArray[Any], format: PixelFormat = 'rgb8', sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes a camera image: `pixels` is `(h, w, 3)` uint8 for `rgb8`/`bgr8`, `(h, w)` (or
    `(h, w, 1)`) uint8 for `mono8`, `(h, w)` uint16 for `mono16`; rows are packed (stride = width
    times bytes per pixel). Header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for
    `encode_range_image`. `TypeError` for another dtype, `ValueError` for another shape or format."""

def encode_points(points: npt.NDArray[np.float32], origin: tuple[float, float, float] = (0.0, 0.0, 0.0), sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes a batch of world `points` (`(n, 3)` float32) with the sensor `origin` (3 floats);
    header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for `encode_range_image`."""

def encode_pose(matrix: npt.NDArray[np.float64], quality: float = 1.0, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes `matrix`, a 4x4 float64 homogeneous `world_T_local` pose, with its `quality` in
    [0, 1]; header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for
    `encode_range_image`. `ValueError` for a matrix that is not 4x4 or not rigid."""

def encode_range_image(ranges: npt.NDArray[np.float32], sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes `ranges`, an `(nu, nv)` float32 range image (metres, NaN = no return), as a wire
    message. Every encoder takes the header fields `sensor_id`, `sequence`, `stamp_ns` (ns of the
    global clock) and `sync` (`"h_synced"`, `"s_synced"`, `"unsynced"`), and returns `bytes`;
    `TypeError` for a wrong dtype, `ValueError` for a wrong shape or sync kind."""

def encode_sync_pulse(index: int, global_time_ns: int, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes a sync bridge pulse: its `index` and `global_time_ns`, its instant on the global
    clock; header fields `sensor_id`, `sequence`, `stamp_ns`, `sync` as for `encode_range_image`."""

def replay_tum(dir: Union[str, PathLike[str]], every: int = 1, max_frames: Optional[int] = None, intrinsics: Union[str, Sequence[float], None] = None, voxel: float = 0.01, max_gap_ms: float = 100.0, cubic: bool = False, out: Union[str, PathLike[str], None] = None, cloud: bool = False) -> dict[str, Any]:
    """Fuses a TUM RGB-D sequence folder like `syncscan replay tum DIR --json` and returns the same
    document as a dict (`sequence`, `intrinsics`, `frames`, `fused`, `dropped`, `points_out`,
    `max_bracket_gap_ms`, `consistency_mm`, `consistency_far_mm`, `nearest`, `out`), plus
    `skipped` (unusable images: `(file, line, why)`) and, with `cloud=True`, `cloud`: the
    voxel-downsampled `(n, 3)` float32 points. Runs with the GIL released.

    Args:
        dir: the sequence folder (`rgb.txt`, `depth.txt`, `groundtruth.txt`, ...).
        every: fuse every `every`-th depth frame.
        max_frames: stop after this many frames (`None`: all).
        intrinsics: `"fr1"`/`"fr2"`/`"fr3"`, or `[fx, fy, cx, cy]` (default: from the name).
        voxel: the voxel size of the downsampled cloud, metres.
        max_gap_ms: no pose interpolation across a longer gap of the ground truth.
        cubic: cubic Hermite instead of linear pose interpolation.
        out: write the cloud there as a binary PLY.
        cloud: add the cloud to the result.

    Returns:
        dict: the document (see above).

    Raises:
        TumError: an unreadable sequence.
        ValueError: bad options."""

def segment_path(topic: str) -> str:
    """The path of `topic`'s segment (`/dev/shm/syncscan.<topic>`)."""

def synthetic_fill(length: int, seq: int) -> bytes:
    """A synthetic payload of `length` bytes (at least 16) numbered `seq`."""

def synthetic_verify(data: Any) -> int:
    """Checks a synthetic payload `data` (any bytes-like object) and returns its sequence number; raises
    `ValueError` for a short, torn or corrupt payload."""

def wait_for_segment(topic: str, timeout: float = 5.0) -> None:
    """Waits (GIL released, signals seen every few milliseconds) until `topic`'s segment exists
    and is initialized.

    Args:
        topic: the topic name.
        timeout: seconds to wait; `None` or `inf` wait forever.

    Raises:
        SegmentTimeoutError: the segment did not appear in time (also a `TimeoutError` and a
            `SegmentOpenError`).
        SegmentOpenError: the segment exists but cannot be opened (bad magic, owner, ...).
        ValueError: a negative or NaN timeout."""

