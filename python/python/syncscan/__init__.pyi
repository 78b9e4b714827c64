"""Type stubs for syncscan (the native module is syncscan._syncscan)."""

from os import PathLike
from typing import Any, Optional, Sequence, Union
from types import TracebackType

import numpy as np
import numpy.typing as npt

MAX_READERS: int

class SyncscanError(Exception):
    """Base class of every syncscan error."""

class SegmentOpenError(SyncscanError):
    """Opening a segment failed (missing, not initialized, bad magic, version or layout mismatch)."""

class WriterOpenError(SyncscanError):
    """Creating a writer failed (bad configuration, another live writer, incompatible takeover)."""

class ReaderOpenError(SyncscanError):
    """Opening a reader failed (segment problem or too many readers)."""

class LoanError(SyncscanError):
    """The writer could not loan a slot."""

class PublishError(SyncscanError):
    """Publishing failed (entry larger than the slot capacity, or no slot to loan)."""

class RecvError(SyncscanError):
    """Receiving failed (writer dead or closed, or the segment is corrupt)."""

class EncodeError(SyncscanError):
    """Encoding a wire message failed."""

class DecodeError(SyncscanError):
    """Decoding a wire message failed (truncated, bad magic, bad field, ...)."""

class ConfigError(SyncscanError):
    """A fusion configuration (PoseTrack bounds) is invalid."""

class LookupError(SyncscanError):
    """A pose lookup failed (too old, not yet available, gap too large)."""

class TumError(SyncscanError):
    """Reading a TUM RGB-D sequence or trajectory failed."""

class ClosedError(SyncscanError):
    """The object was closed (a reader/writer after close(), an entry after its block)."""

class Writer:
    """The single writer of the Multi-Buffer ``/dev/shm/syncscan.<topic>``."""
    def __init__(self, topic: str, slots: int = 8, capacity: int = 1 << 20, group_access: bool = False) -> None: ...
    def publish(self, data: Any, stamp_ns: int = 0) -> int:
        """Copies a C-contiguous bytes-like object into a slot and publishes it; returns its seq.
        LoanError while a loan is open."""
    def loan(self, nbytes: Optional[int] = None, stamp_ns: int = 0) -> "Loan":
        """Loans a free slot to fill in place: ``with writer.loan(n) as buf:`` (buf: writable
        memoryview of the slot, n bytes, default the capacity); published at the end of the block,
        abandoned if it raises. PublishError if n > capacity, LoanError if no slot is free or a
        loan is already open. Never waits."""
    @property
    def topic(self) -> str: ...
    @property
    def segment(self) -> str: ...
    @property
    def capacity(self) -> int: ...
    @property
    def slots(self) -> int: ...
    @property
    def written(self) -> int: ...
    @property
    def busy_slots(self) -> int: ...
    @property
    def closed(self) -> bool: ...
    def close(self) -> None:
        """Closes the writer; readers see the writer closed. Abandons an open loan; LoanError
        while views of a loaned slot are alive."""
    def __enter__(self) -> "Writer": ...
    def __exit__(self, *args: object) -> bool: ...

class Loan:
    """A slot loaned by ``Writer.loan()``, filled in place, published at the end of its block.

    The block's memoryview is released (invalidated: ValueError on use) when the loan ends.
    Any other view of the slot (numpy arrays from ``buf`` or ``array()``) is counted: if one is
    alive when the loan ends, nothing is published, the slot stays claimed and LoanError is raised;
    delete the views, then call ``publish()`` or ``abandon()``. A dropped handle abandons the slot."""
    def __enter__(self) -> memoryview:
        """The writable memoryview of the slot's first ``nbytes`` bytes (no copy)."""
    def __exit__(self, exc_type: Optional[type] = None, exc: Optional[BaseException] = None, tb: Optional[TracebackType] = None) -> bool:
        """Publishes the entry, or abandons it if the block raised."""
    def array(self, dtype: npt.DTypeLike, shape: Sequence[int], offset: int = 0) -> npt.NDArray[Any]:
        """A writable array viewing the slot from offset (no copy); delete it before the loan ends."""
    def publish(self, nbytes: Optional[int] = None, stamp_ns: Optional[int] = None) -> int:
        """Publishes the first nbytes (default ``loan.nbytes``); returns the seq. LoanError if views
        are alive (the loan stays open), PublishError if nbytes > capacity, ClosedError if ended."""
    def abandon(self) -> None:
        """Gives the slot back unpublished. LoanError if views are alive."""
    @property
    def seq(self) -> int:
        """The sequence number the entry gets when published."""
    @property
    def capacity(self) -> int: ...
    @property
    def nbytes(self) -> int:
        """Bytes published at the end of the block (settable, at most capacity)."""
    @nbytes.setter
    def nbytes(self, value: int) -> None: ...
    @property
    def stamp_ns(self) -> int:
        """The entry's stamp (settable)."""
    @stamp_ns.setter
    def stamp_ns(self, value: int) -> None: ...
    @property
    def open(self) -> bool:
        """Whether the slot is still claimed (not yet published or abandoned)."""
    @property
    def views(self) -> int:
        """Views of the slot currently alive."""

class Entry:
    """One pinned entry; arrays made from it are read-only zero-copy views that keep it pinned."""
    @property
    def seq(self) -> int: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def len(self) -> int: ...
    @property
    def zero_copy(self) -> bool: ...
    @property
    def released(self) -> bool: ...
    def __len__(self) -> int: ...
    def memoryview(self) -> memoryview:
        """A read-only view of the bytes (no copy)."""
    def bytes(self) -> bytes:
        """A copy of the bytes."""
    def array(self, dtype: npt.DTypeLike, shape: Sequence[int], offset: int = 0) -> npt.NDArray[Any]:
        """A read-only array of dtype and shape viewing the bytes from offset (no copy)."""
    def range_image(self, nu: int, nv: int, offset: int = 0) -> npt.NDArray[np.float32]:
        """An (nu, nv) float32 range image view."""
    def image(self, h: int, w: int, c: int = 3, offset: int = 0) -> npt.NDArray[np.uint8]:
        """An (h, w, c) uint8 image view."""
    def pose(self, offset: int = 0) -> npt.NDArray[np.float64]:
        """A 4x4 float64 pose view."""
    def message(self) -> dict[str, Any]:
        """Decodes the entry as a wire message; array payloads stay zero-copy views."""
    def release(self) -> None:
        """Drops this entry's hold on the lease (arrays keep it until they die)."""
    def __enter__(self) -> "Entry": ...
    def __exit__(self, *args: object) -> bool: ...

class SyncReader:
    """Sync pattern: woken for each new entry; skipped entries counted in ``missed``."""
    def __init__(self, topic: str, spin: bool = False, trust_uids: Optional[Sequence[int]] = None) -> None: ...
    def try_next(self) -> Optional[Entry]: ...
    def next(self, timeout: Optional[float] = None) -> Optional[Entry]:
        """Waits (GIL released) for the next entry; None on timeout."""
    @property
    def missed(self) -> int: ...
    @property
    def writer_status(self) -> str: ...
    def close(self) -> None: ...
    def __enter__(self) -> "SyncReader": ...
    def __exit__(self, *args: object) -> bool: ...

class FifoReader:
    """Fifo pattern: every entry in order, spilled to private memory when behind."""
    def __init__(self, topic: str, spin: bool = False, spill: bool = True, spill_limit: int = 256 << 20,
                 trust_uids: Optional[Sequence[int]] = None, name: Optional[str] = None) -> None: ...
    def try_next(self) -> Optional[Entry]: ...
    def next(self, timeout: Optional[float] = None) -> Optional[Entry]:
        """Waits (GIL released) for the next entry; None on timeout."""
    @property
    def dropped(self) -> int: ...
    @property
    def spilled(self) -> int: ...
    @property
    def next_seq(self) -> int: ...
    @property
    def writer_status(self) -> str: ...
    def close(self) -> None: ...
    def __enter__(self) -> "FifoReader": ...
    def __exit__(self, *args: object) -> bool: ...

class LatestReader:
    """Latest pattern: the newest entry on demand, never torn."""
    def __init__(self, topic: str, spin: bool = False, trust_uids: Optional[Sequence[int]] = None) -> None: ...
    def latest(self) -> Optional[Entry]: ...
    def wait_newer(self, timeout: Optional[float] = None) -> Optional[Entry]:
        """Waits (GIL released) for an entry newer than the last returned; None on timeout."""
    @property
    def writer_status(self) -> str: ...
    def close(self) -> None: ...
    def __enter__(self) -> "LatestReader": ...
    def __exit__(self, *args: object) -> bool: ...

def wait_for_segment(topic: str, timeout: float = 5.0) -> None:
    """Waits (GIL released) until the topic's segment exists; raises SegmentOpenError otherwise."""

def segment_path(topic: str) -> str:
    """The segment path of a topic."""

def synthetic_fill(length: int, seq: int) -> bytes:
    """A self-checking synthetic payload (the format of `syncscan pub`/`echo`)."""

def synthetic_verify(data: Any) -> int:
    """Checks a synthetic payload and returns its seq; ValueError if torn or corrupt."""

def encode_range_image(ranges: npt.NDArray[np.float32], sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "h_synced") -> bytes:
    """Encodes an (nu, nv) float32 range image as a wire message."""

def encode_pose(matrix: npt.NDArray[np.float64], quality: float = 1.0, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "h_synced") -> bytes:
    """Encodes a 4x4 float64 world_T_local pose as a wire message."""

def encode_bytes(data: Any, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "h_synced") -> bytes:
    """Encodes opaque bytes as a wire message."""

def encode_image(pixels: npt.NDArray[Any], format: str = "rgb8", sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "h_synced") -> bytes:
    """Encodes a camera image: (h, w, 3) uint8 rgb8/bgr8, (h, w) uint8 mono8 or uint16 mono16."""

def encode_points(points: npt.NDArray[np.float32], origin: tuple[float, float, float] = (0.0, 0.0, 0.0), sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "h_synced") -> bytes:
    """Encodes (n, 3) float32 world points with the sensor origin."""

def encode_sync_pulse(index: int, global_time_ns: int, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "h_synced") -> bytes:
    """Encodes a sync bridge pulse."""

def decode_message(data: Any) -> dict[str, Any]:
    """Decodes a whole wire message into a dict of header and payload fields (arrays as numpy)."""

class PoseTrack:
    """One pose sensor's samples with interpolated lookup at any stamp (never extrapolates)."""
    def __init__(self, sensor_id: int = 0, max_age_ns: int = 10_000_000_000, max_samples: int = 8192, max_gap_ns: int = 100_000_000, interpolation: str = "linear", min_quality: float = 0.0) -> None: ...
    def push(self, stamp_ns: int, matrix: npt.NDArray[np.float64], quality: float = 1.0) -> str:
        """Adds a 4x4 float64 world_T_local sample; returns how it was stored."""
    def lookup(self, stamp_ns: int) -> dict[str, Any]:
        """world_T_local at stamp_ns: {pose, method, before_ns, after_ns, quality}; LookupError if unavailable."""
    def __len__(self) -> int: ...
    @property
    def oldest_ns(self) -> Optional[int]: ...
    @property
    def newest_ns(self) -> Optional[int]: ...
    @staticmethod
    def from_tum(path: str, sensor_id: int = 0, max_gap_ns: int = 100_000_000) -> "PoseTrack":
        """Reads a TUM trajectory file into a track holding all of it."""

_Matrix4 = npt.NDArray[np.float64]
_Points = npt.NDArray[np.float32]

class RangeModel:
    """How the cells of a range image map to rays in the sensor frame (cell (i, j): row i, column j)."""
    @staticmethod
    def pinhole(fx: float, fy: float, cx: float, cy: float, z_depth: bool = False) -> "RangeModel":
        """A pinhole camera: cell (i, j) looks along ((j - cx)/fx, (i - cy)/fy, 1). ValueError for bad values."""
    @staticmethod
    def polar(angle0: float, step: float) -> "RangeModel":
        """A scanning line in the x-y plane: cell k = i*nv + j looks at angle angle0 + k*step."""
    @staticmethod
    def light_plane(fx: float, cx: float, normal: Sequence[float], offset: float) -> "RangeModel":
        """A laser stripe profiler: the camera's column rays cut by the plane normal . p = offset."""
    @staticmethod
    def ray_table(origins: _Points, dirs: _Points, z_depth: bool = False) -> "RangeModel":
        """Per-cell rays: (nu*nv, 3) float32 origins and unit directions, row-major."""
    @property
    def kind(self) -> str:
        """pinhole, polar, light_plane or ray_table."""
    @property
    def params(self) -> dict[str, Any]:
        """The parameters (a ray table's origins/dirs as (n, 3) float32 arrays)."""
    @property
    def z_depth(self) -> bool: ...
    def validate(self, nu: int, nv: int) -> None:
        """ValueError if the model does not fit an nu x nv grid."""
    def ray(self, i: int, j: int, nv: int) -> Optional[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """(origin, unit direction) of cell (i, j), or None where the model has no ray."""
    def to_ray_table(self, nu: int, nv: int) -> "RangeModel":
        """The equal ray table for an nu x nv grid."""
    def map_to_sensor(self, ranges: npt.NDArray[np.float32]) -> _Points:
        """Valid cells of an (nu, nv) float32 range image as (n, 3) float32 sensor-frame points."""
    def map_to_world(self, ranges: npt.NDArray[np.float32], world_t_sensor: _Matrix4) -> _Points:
        """Valid cells as (n, 3) float32 world points: p_w = world_T_sensor * p_s."""
    def map_to_world_via(self, ranges: npt.NDArray[np.float32], world_t_local: _Matrix4, local_t_sensor: _Matrix4) -> _Points:
        """World points with world_T_sensor = world_T_local * local_T_sensor."""
    def __eq__(self, other: object) -> bool: ...

class CameraModel:
    """Pinhole intrinsics of a camera (pixels)."""
    def __init__(self, width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> None: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    def project(self, p: Sequence[float]) -> Optional[tuple[float, float]]:
        """Pixel coordinates of a camera-frame point, None behind the camera."""
    def __eq__(self, other: object) -> bool: ...

class SensorInfo:
    """What a stream's consumers must know about its sensor; published in ``<topic>.info``."""
    def __init__(self, id: int, name: str, kind: str, sync: str = "h_synced", latency_ns: int = 0,
                 local_t_sensor: Optional[_Matrix4] = None, model: Union[RangeModel, CameraModel, None] = None,
                 nu: Optional[int] = None, nv: Optional[int] = None) -> None:
        """kind: range, pose or image; a RangeModel needs nu and nv. ValueError/TypeError for bad input."""
    def encode(self, sequence: int = 0, stamp_ns: int = 0) -> bytes:
        """The sensor_info wire message."""
    @staticmethod
    def decode(data: Any) -> "SensorInfo":
        """Decodes a sensor_info message (bytes-like or Entry); DecodeError otherwise."""
    @staticmethod
    def read(topic: str, timeout: float = 5.0) -> "SensorInfo":
        """Reads ``<topic>.info`` (GIL released while waiting); SegmentOpenError if nothing appears."""
    @property
    def id(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def kind(self) -> str: ...
    @property
    def sync(self) -> str: ...
    @property
    def latency_ns(self) -> int: ...
    @property
    def local_t_sensor(self) -> _Matrix4: ...
    @property
    def model(self) -> Union[RangeModel, CameraModel, None]: ...
    @property
    def nu(self) -> Optional[int]: ...
    @property
    def nv(self) -> Optional[int]: ...
    def map_to_sensor(self, ranges: npt.NDArray[np.float32]) -> _Points:
        """The range image as sensor-frame points (ValueError without a range model or for another grid)."""
    def map_to_world(self, ranges: npt.NDArray[np.float32], world_t_local: _Matrix4) -> _Points:
        """World points with world_T_sensor = world_t_local * local_t_sensor."""
    def __eq__(self, other: object) -> bool: ...

class FusedFrame:
    """A range frame placed in the world (arrays are copies owned by the frame)."""
    @property
    def sensor_id(self) -> int: ...
    @property
    def sequence(self) -> int: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def pose_sensor(self) -> int: ...
    @property
    def fell_back(self) -> bool: ...
    @property
    def method(self) -> str: ...
    @property
    def before_ns(self) -> int: ...
    @property
    def after_ns(self) -> int: ...
    @property
    def quality(self) -> float: ...
    @property
    def origin(self) -> npt.NDArray[np.float64]: ...
    @property
    def points(self) -> _Points:
        """(n, 3) float32 world points of the valid cells."""
    @property
    def image(self) -> npt.NDArray[np.float32]: ...
    @property
    def world_t_local(self) -> _Matrix4: ...
    @property
    def world_t_sensor(self) -> _Matrix4: ...

class Fuser:
    """Fuses one range stream with pose streams; frames wait (bounded) for the bracketing poses."""
    def __init__(self, range_sensor: int, model: RangeModel, pose_sensor: Optional[int] = None,
                 local_t_sensor: Optional[_Matrix4] = None, *,
                 pose_sources: Optional[Sequence[tuple[int, Optional[_Matrix4]]]] = None,
                 max_delay_ns: int = 200_000_000, silence_ns: int = 200_000_000, max_pending: int = 64,
                 max_age_ns: int = 10_000_000_000, max_samples: int = 8192, max_gap_ns: int = 100_000_000,
                 interpolation: str = "linear", min_quality: float = 0.0) -> None:
        """ConfigError for an invalid configuration."""
    @staticmethod
    def from_info(info: SensorInfo, pose_sensor: int, **kwargs: Any) -> "Fuser":
        """A fuser for the range sensor an info describes."""
    def push_message(self, data: Any) -> str:
        """Routes a wire message (Entry or bytes-like): 'range', 'pose:<outcome>' or 'ignored'."""
    def pump(self, *readers: Union[SyncReader, FifoReader, LatestReader]) -> int:
        """Pushes every entry ready on the readers (never blocks); returns how many."""
    def push_range(self, ranges: npt.NDArray[np.float32], stamp_ns: int, sequence: int = 0, sync: str = "h_synced") -> None: ...
    def push_pose(self, stamp_ns: int, matrix: _Matrix4, sensor_id: Optional[int] = None, quality: float = 1.0) -> str: ...
    def advance(self, stamp_ns: int) -> None: ...
    def poll(self) -> Optional[FusedFrame]: ...
    def frames(self) -> list[FusedFrame]: ...
    def finish(self) -> None: ...
    @property
    def pending(self) -> int: ...
    @property
    def watermark_ns(self) -> int: ...
    @property
    def stats(self) -> dict[str, Any]:
        """received, fused, waited, fell_back, poses_stored, poses_ignored, dropped {reason: n}."""

def replay_tum(dir: Union[str, PathLike[str]], every: int = 1, max_frames: Optional[int] = None,
               intrinsics: Union[str, Sequence[float], None] = None, voxel: float = 0.01,
               max_gap_ms: float = 100.0, cubic: bool = False, out: Union[str, PathLike[str], None] = None,
               cloud: bool = False) -> dict[str, Any]:
    """The document of ``syncscan replay tum DIR --json`` (+ skipped, + cloud if asked)."""

from .cli import CliError as CliError
from .cli import Pipeline as Pipeline
from .cli import Process as Process
from .cli import demo as demo
from .cli import find_binary as find_binary
from .cli import run_cli as run_cli
from .rosbag import export as export
from .rosbag import rosbag_play as rosbag_play
