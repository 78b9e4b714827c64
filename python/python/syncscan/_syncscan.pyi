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
    """Pinhole intrinsics of a camera (pixels); lens distortion is assumed removed by the driver."""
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
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def height(self) -> int: ...
    def project(self, p: Sequence[float]) -> Optional[tuple[float, float]]:
        """Pixel coordinates `(u, v)` of a point in the camera frame (z forward), `None` behind it."""
    @property
    def width(self) -> int: ...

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
    def len(self) -> int: ...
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
    def released(self) -> bool: ...
    @property
    def seq(self) -> int: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def zero_copy(self) -> bool: ...

@final
class FifoReader:
    """Reader of the fifo pattern: every entry in order; zero-copy while it keeps up, spilled to
    private memory (bounded by `spill_limit` bytes) when it falls behind; losses beyond that
    are counted in `dropped`."""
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
    def closed(self) -> bool: ...
    @property
    def dropped(self) -> int: ...
    def next(self, timeout: _Timeout = None) -> Optional[Entry]:
        """Waits (GIL released) up to `timeout` seconds (`None`: forever) for the next entry;
        `None` on timeout. Raises `RecvError` when the writer closed or died and all is read."""
    @property
    def next_seq(self) -> int: ...
    @property
    def spilled(self) -> int: ...
    def try_next(self) -> Optional[Entry]:
        """The next entry in order if one is ready, else `None`. Never blocks."""
    @property
    def writer_status(self) -> WriterStatus: ...

@final
class FusedFrame:
    """A range frame placed in the world: its world points (with the sensor origin, for each
    point's line of sight), the poses used and how they were looked up. Arrays are numpy copies
    owned by the frame."""
    def __repr__(self) -> str:
        ...
    @property
    def after_ns(self) -> int: ...
    @property
    def before_ns(self) -> int: ...
    @property
    def fell_back(self) -> bool: ...
    @property
    def image(self) -> npt.NDArray[np.float32]: ...
    @property
    def method(self) -> LookupMethod: ...
    @property
    def origin(self) -> npt.NDArray[np.float64]: ...
    @property
    def points(self) -> _Points: ...
    @property
    def pose_sensor(self) -> int: ...
    @property
    def quality(self) -> float: ...
    @property
    def sensor_id(self) -> int: ...
    @property
    def sequence(self) -> int: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def world_t_local(self) -> _Matrix4: ...
    @property
    def world_t_sensor(self) -> _Matrix4: ...

@final
class Fuser:
    """Fuses one range stream with one or more pose streams (`syncscan_fusion::Fuser`).

    Feed it decoded wire messages (`push_message(entry_or_bytes)`), Multi-Buffer readers
    (`pump(reader, ...)`), or arrays (`push_range`, `push_pose`), in any order; `poll()` returns
    the next `FusedFrame`. A range frame whose stamp is not yet bracketed by pose samples waits
    (bounded by `max_delay_ns` on the global clock) instead of failing; pose sources are tried
    in order of preference, falling back when one goes silent; every frame not fused is counted
    in `stats["dropped"]` by reason."""
    def __new__(cls, config: FuserConfig) -> Self: ...
    def advance(self, stamp_ns: int) -> None:
        """Moves the global-clock watermark to `stamp_ns` without data (frames stop waiting for a
        silent stream)."""
    @property
    def config(self) -> FuserConfig: ...
    @property
    def ended(self) -> bool: ...
    def finish(self) -> None:
        """Ends the streams: waiting frames are fused if their poses are there, else dropped as
        `end_of_stream`."""
    def frames(self) -> list[FusedFrame]:
        """Every fused frame ready now, oldest first."""
    @staticmethod
    def from_info(info: SensorInfo, pose_sensor: int, **kwargs: Any) -> Fuser: ...
    @property
    def pending(self) -> int: ...
    def poll(self) -> Optional[FusedFrame]:
        """The next fused frame, or `None`."""
    def pump(self, *readers: Union[SyncReader, FifoReader, LatestReader]) -> int:
        """Takes every entry that is ready on each reader (`SyncReader`, `FifoReader`: the next
        entries; `LatestReader`: the newest if unseen) and pushes it, decoded in shared memory;
        never blocks. When every reader's writer has closed (or died) and all was taken, the
        streams ended: the fuser is finished once and `ended` becomes true.

        Returns:
            int: how many entries were taken.

        Raises:
            DecodeError: a bad entry.
            TypeError: an argument that is not a reader.
            ClosedError: a closed reader."""
    def push_message(self, data: Union[Entry, bytes, bytearray, memoryview, npt.NDArray[np.uint8]]) -> Routed:
        """Routes one wire message (an `Entry`, decoded in place, or any bytes-like object):
        range images of the range sensor and poses of a pose source. Returns `"range"`,
        `"pose:<outcome>"` (`stored`, `replaced`, `low_quality`, `too_old`) or `"ignored"`.
        `DecodeError` for a bad message, `ClosedError` for a released entry."""
    def push_pose(self, stamp_ns: int, matrix: _Matrix4, sensor_id: Optional[int] = None, quality: float = 1.0) -> PushOutcome:
        """Adds a `world_T_local` sample (4x4 float64) of pose sensor `sensor_id` (default: the
        most preferred source); returns the outcome (`"stored"`, `"replaced"`, `"low_quality"`,
        `"too_old"`, `"other_sensor"`)."""
    def push_range(self, ranges: npt.NDArray[np.float32], stamp_ns: int, sequence: int = 0, sync: _Sync = 'h_synced') -> None:
        """Adds a range frame of the range sensor: `ranges` is `(nu, nv)` float32 (copied only if
        the frame has to wait). `TypeError`/`ValueError` for a wrong dtype or shape."""
    @property
    def stats(self) -> dict[str, Any]: ...
    @property
    def watermark_ns(self) -> int: ...

@final
class FuserConfig:
    """The configuration of a `Fuser`: the range sensor and its model, the pose sources, and the
    bounds of waiting and of the pose tracks. Immutable; `Fuser(config)` runs it."""
    def __new__(cls, range_sensor: int, model: RangeModel, pose_sensor: Optional[int] = None, local_t_sensor: Optional[_Matrix4] = None, *, pose_sources: Optional[Sequence[tuple[int, Optional[_Matrix4]]]] = None, max_delay_ns: int = 200000000, silence_ns: int = 200000000, max_pending: int = 64, max_age_ns: int = 10000000000, max_samples: int = 8192, max_gap_ns: int = 100000000, interpolation: Interpolation = 'linear', min_quality: float = 0.0) -> Self: ...
    def __repr__(self) -> str:
        ...
    @property
    def interpolation(self) -> Interpolation: ...
    @property
    def max_delay_ns(self) -> int: ...
    @property
    def max_pending(self) -> int: ...
    @property
    def model(self) -> RangeModel: ...
    @property
    def pose_sources(self) -> list[tuple[int, _Matrix4]]: ...
    @property
    def range_sensor(self) -> int: ...
    @property
    def silence_ns(self) -> int: ...

@final
class LatestReader:
    """Reader of the latest pattern: the newest entry on demand, never torn."""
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
    def closed(self) -> bool: ...
    def latest(self) -> Optional[Entry]:
        """The newest entry, or `None` if nothing was published yet. Never blocks."""
    def wait_newer(self, timeout: _Timeout = None) -> Optional[Entry]:
        """Waits (GIL released) up to `timeout` seconds (`None`: forever) for an entry newer
        than the last one returned; `None` on timeout."""
    @property
    def writer_status(self) -> WriterStatus: ...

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
    def capacity(self) -> int: ...
    @property
    def nbytes(self) -> int: ...
    @nbytes.setter
    def nbytes(self, value: int) -> None: ...
    @property
    def open(self) -> bool: ...
    def publish(self, nbytes: Optional[int] = None, stamp_ns: Optional[int] = None) -> int:
        """Publishes the first `nbytes` bytes (default `loan.nbytes`) with `stamp_ns` (default
        `loan.stamp_ns`); returns the sequence number. Raises `LoanError` if views are alive
        (nothing published, the loan stays open), `PublishError` if `nbytes` exceeds the capacity."""
    def range_image(self, nu: int, nv: int, sensor_id: int = 0, sequence: Optional[int] = None, stamp_ns: Optional[int] = None, sync: _Sync = 'h_synced') -> npt.NDArray[np.float32]:
        """Encodes a range-image wire message in place: writes the header for an `nu x nv` image
        into the slot, sets `loan.nbytes` to the message's length and returns a writable `(nu, nv)`
        float32 numpy view of its cells (initialised to NaN, "no return") to compute the
        distances into: the zero-copy producer path. `sequence` defaults to the entry's `seq`,
        `stamp_ns` to `loan.stamp_ns` (the wire header and the entry carry the same stamp). The
        view counts as a view of the loan: delete it before the block ends. `EncodeError` if the
        message does not fit the slot, `ValueError` for a bad `sync`."""
    @property
    def seq(self) -> int: ...
    @property
    def stamp_ns(self) -> int: ...
    @stamp_ns.setter
    def stamp_ns(self, value: int) -> None: ...
    @property
    def views(self) -> int: ...

MAX_READERS: int

@final
class Pin:
    """Owner of one entry's lease; exports the bytes via the buffer protocol (read-only).

    Not made directly: `Entry` creates it, numpy arrays keep it alive as their base."""
    @property
    def zero_copy(self) -> bool: ...

@final
class PoseTrack:
    """One pose sensor's `world_T_local` samples, bounded by age and count; `lookup(stamp_ns)`
    interpolates between the bracketing samples (linear + SLERP, or cubic Hermite) and never
    extrapolates: a stamp outside the samples or across a gap longer than `max_gap_ns` raises
    `PoseLookupError`."""
    def __len__(self) -> int:
        ...
    def __new__(cls, sensor_id: int = 0, max_age_ns: int = 10000000000, max_samples: int = 8192, max_gap_ns: int = 100000000, interpolation: Interpolation = 'linear', min_quality: float = 0.0) -> Self: ...
    @staticmethod
    def from_tum(path: str, sensor_id: int = 0, max_gap_ns: int = 100000000) -> PoseTrack: ...
    def lookup(self, stamp_ns: int) -> dict[str, Any]:
        """`world_T_local` at `stamp_ns` as a dict: `pose` (4x4 float64), `method`, `before_ns`,
        `after_ns`, `quality`. Raises `PoseLookupError` (too old, not yet available, gap too large)."""
    @property
    def newest_ns(self) -> Optional[int]: ...
    @property
    def oldest_ns(self) -> Optional[int]: ...
    def push(self, stamp_ns: int, matrix: npt.NDArray[np.float64], quality: float = 1.0) -> PushOutcome:
        """Adds a sample (`matrix`: 4x4 float64 rigid transform); returns how it was stored
        `"stored"`, `"replaced"`, `"low_quality"`, `"too_old"` or `"other_sensor"`."""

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
    def kind(self) -> str: ...
    @staticmethod
    def light_plane(fx: float, cx: float, normal: Sequence[float], offset: float) -> RangeModel: ...
    def map_to_sensor(self, ranges: npt.NDArray[np.float32]) -> _Points:
        """The valid cells of an `(nu, nv)` float32 range image as `(n, 3)` float32 points in the
        sensor frame, row-major. `TypeError` for another dtype, `ValueError` for another shape or
        a ray table of another size."""
    def map_to_world(self, ranges: npt.NDArray[np.float32], world_t_sensor: _Matrix4) -> _Points:
        """The valid cells as `(n, 3)` float32 world points, `p_w = world_T_sensor * p_s`
        (`world_t_sensor`: 4x4 float64 rigid transform)."""
    def map_to_world_via(self, ranges: npt.NDArray[np.float32], world_t_local: _Matrix4, local_t_sensor: _Matrix4) -> _Points:
        """World points from the pose sensor's `world_T_local` and the calibrated `local_T_sensor`:
        `world_T_sensor = world_T_local * local_T_sensor`."""
    @property
    def params(self) -> dict[str, Any]: ...
    @staticmethod
    def pinhole(fx: float, fy: float, cx: float, cy: float, z_depth: bool = False) -> RangeModel: ...
    @staticmethod
    def polar(angle0: float, step: float) -> RangeModel: ...
    def ray(self, i: int, j: int, nv: int) -> Optional[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """The ray `(origin, unit direction)` of cell `(i, j)` in a grid of `nv` columns, or `None`
        where the model has no ray (a light-plane column parallel to the plane, outside a table)."""
    @staticmethod
    def ray_table(origins: _Points, dirs: _Points, z_depth: bool = False) -> RangeModel: ...
    def to_ray_table(self, nu: int, nv: int) -> RangeModel:
        """The equal ray table for an `nu x nv` grid."""
    def validate(self, nu: int, nv: int) -> None:
        """Checks the model for an `nu x nv` grid (a ray table must have `nu * nv` cells);
        `ValueError` otherwise."""
    @property
    def z_depth(self) -> bool: ...

@final
class SensorInfo:
    """Everything a consumer must know about the sensor behind a stream: id, name, kind, sync
    kind, latency, the calibrated `local_T_sensor` and the measurement model (a `RangeModel`
    with its `nu x nv` grid, a `CameraModel`, or none).

    A stream's `SensorInfo` is published in its companion buffer `<topic>.info`;
    `SensorInfo.read(topic)` reads it, `encode()`/`SensorInfo.decode()` give the wire message."""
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
    def decode(data: Any) -> SensorInfo: ...
    def encode(self, sequence: int = 0, stamp_ns: int = 0) -> bytes:
        """The wire message of this info (`sensor_id` = `id`, sync kind of the info)."""
    @property
    def id(self) -> int: ...
    @property
    def kind(self) -> str: ...
    @property
    def latency_ns(self) -> int: ...
    @property
    def local_t_sensor(self) -> _Matrix4: ...
    def map_to_sensor(self, ranges: npt.NDArray[np.float32]) -> _Points:
        """A range sensor's image as `(n, 3)` float32 points in the sensor frame.
        `ValueError` for a sensor without a range model or an image of another grid."""
    def map_to_world(self, ranges: npt.NDArray[np.float32], world_t_local: _Matrix4) -> _Points:
        """A range sensor's image as `(n, 3)` float32 world points given the pose sensor's
        `world_T_local` (4x4): `world_T_sensor = world_T_local * local_T_sensor`."""
    @property
    def model(self) -> Union[RangeModel, CameraModel, None]: ...
    @property
    def name(self) -> str: ...
    @property
    def nu(self) -> Optional[int]: ...
    @property
    def nv(self) -> Optional[int]: ...
    @staticmethod
    def read(topic: str, timeout: _Timeout = 5.0) -> SensorInfo: ...
    @property
    def sync(self) -> str: ...

@final
class SyncReader:
    """Reader of the sync pattern: woken for each new entry; entries it was too slow for are
    skipped and counted in `missed`."""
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
    def closed(self) -> bool: ...
    @property
    def missed(self) -> int: ...
    def next(self, timeout: _Timeout = None) -> Optional[Entry]:
        """Waits (GIL released) up to `timeout` seconds (`None`: forever) for the next entry;
        `None` on timeout. Raises `RecvError` when the writer closed or died."""
    def try_next(self) -> Optional[Entry]:
        """The next new entry if one is ready, else `None`. Never blocks."""
    @property
    def writer_status(self) -> WriterStatus: ...

@final
class Writer:
    """The single writer of a Multi-Buffer `/dev/shm/syncscan.<topic>`.

    `Writer(topic, slots=8, capacity=1<<20)` creates (or takes over) the segment. `publish(data,
    stamp_ns)` copies a bytes-like object (any C-contiguous buffer; numpy arrays included) into a
    free slot and makes it visible to readers; `loan(nbytes, stamp_ns)` gives a slot to fill in
    place (no copy) and publishes it at the end of its `with` block. The writer never waits for a
    reader. Use as a context manager or call `close()`; readers then see `RecvError`."""
    def __enter__(self) -> 'Writer':
        ...
    def __exit__(self, *_args: Any) -> bool:
        ...
    def __new__(cls, topic: str, slots: int = 8, capacity: int = 1048576, group_access: bool = False) -> Self: ...
    def __repr__(self) -> str:
        ...
    @property
    def busy_slots(self) -> int: ...
    @property
    def capacity(self) -> int: ...
    def close(self) -> None:
        """Closes the writer: readers see the writer closed. An open loan is abandoned; raises
        `LoanError` (and stays open) while views of a loaned slot are alive. Idempotent."""
    @property
    def closed(self) -> bool: ...
    def loan(self, nbytes: Optional[int] = None, stamp_ns: int = 0) -> 'Loan':
        """Loans a free slot to fill in place: `with writer.loan(nbytes) as buf:` gives `buf`, a
        writable `memoryview` of `nbytes` bytes (default: the capacity) viewing the slot itself
        (no copy); the entry is published at the end of the block (`loan.nbytes` bytes, stamped
        `loan.stamp_ns`) and abandoned if the block raises. See `Loan` for views and errors.
        Raises `PublishError` if `nbytes` exceeds the capacity, `LoanError` if every slot is
        leased or a loan is already open. Never waits."""
    def publish(self, data: Any, stamp_ns: int = 0) -> int:
        """Publishes one entry: copies `data` (a C-contiguous bytes-like object, e.g. `bytes` or a
        numpy array) into a slot. Returns the entry's sequence number. Raises `PublishError` if
        `data` is larger than `capacity`, `TypeError`/`ValueError` for a non-contiguous buffer,
        `LoanError` while a loan is open."""
    @property
    def segment(self) -> str: ...
    @property
    def slots(self) -> int: ...
    @property
    def topic(self) -> str: ...
    @property
    def written(self) -> int: ...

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
    def alive(self) -> bool: ...
    @property
    def epoch(self) -> Optional[int]: ...
    @property
    def pid(self) -> Optional[int]: ...
    @property
    def state(self) -> WriterState: ...

def decode_message(data: Any) -> dict[str, Any]:
    """Decodes a whole message from any bytes-like object (copying it once); see `Entry.message()`
    for the zero-copy path on an entry."""

def encode_bytes(data: Any, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes opaque bytes as a wire message."""

def encode_image(pixels: npt.NDArray[Any], format: PixelFormat = 'rgb8', sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes a camera image: `pixels` is `(h, w, 3)` uint8 for `rgb8`/`bgr8`, `(h, w)` (or
    `(h, w, 1)`) uint8 for `mono8`, `(h, w)` uint16 for `mono16`; rows are packed (stride = width
    times bytes per pixel). `TypeError` for another dtype, `ValueError` for another shape or format."""

def encode_points(points: npt.NDArray[np.float32], origin: tuple[float, float, float] = (0.0, 0.0, 0.0), sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes a batch of world points (`(n, 3)` float32) with the sensor origin (3 floats)."""

def encode_pose(matrix: npt.NDArray[np.float64], quality: float = 1.0, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes a 4x4 float64 homogeneous `world_T_local` pose with its quality in [0, 1]."""

def encode_range_image(ranges: npt.NDArray[np.float32], sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes an `(nu, nv)` float32 range image (metres, NaN = no return) as a wire message."""

def encode_sync_pulse(index: int, global_time_ns: int, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: _Sync = 'h_synced') -> bytes:
    """Encodes a sync bridge pulse: its index and its instant on the global clock."""

def replay_tum(dir: Union[str, PathLike[str]], every: int = 1, max_frames: Optional[int] = None, intrinsics: Union[str, Sequence[float], None] = None, voxel: float = 0.01, max_gap_ms: float = 100.0, cubic: bool = False, out: Union[str, PathLike[str], None] = None, cloud: bool = False) -> dict[str, Any]:
    """Fuses a TUM RGB-D sequence folder like `syncscan replay tum DIR --json` and returns the same
    document as a dict (`sequence`, `intrinsics`, `frames`, `fused`, `dropped`, `points_out`,
    `max_bracket_gap_ms`, `consistency_mm`, `consistency_far_mm`, `nearest`, `out`), plus
    `skipped` (unusable images: `(file, line, why)`) and, with `cloud=True`, `cloud`: the
    voxel-downsampled `(n, 3)` float32 points. `out` writes them as a binary PLY. Runs with the
    GIL released. `TumError` for an unreadable sequence, `ValueError` for bad options."""

def segment_path(topic: str) -> str:
    """The path of `topic`'s segment (`/dev/shm/syncscan.<topic>`)."""

def synthetic_fill(length: int, seq: int) -> bytes:
    """A synthetic payload of `length` bytes (at least 16) numbered `seq`."""

def synthetic_verify(data: Any) -> int:
    """Checks a synthetic payload (any bytes-like object) and returns its sequence number; raises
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

