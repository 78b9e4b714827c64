"""Type stubs for syncscan (the native module is syncscan._syncscan)."""

from typing import Any, Optional, Sequence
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
        """Copies a C-contiguous bytes-like object into a slot and publishes it; returns its seq."""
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
        """Closes the writer; readers see the writer closed."""
    def __enter__(self) -> "Writer": ...
    def __exit__(self, *args: object) -> bool: ...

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
    def __init__(self, topic: str, spin: bool = False) -> None: ...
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
    def __init__(self, topic: str, spin: bool = False, spill: bool = True, spill_limit: int = 256 << 20) -> None: ...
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
    def __init__(self, topic: str, spin: bool = False) -> None: ...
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

def encode_range_image(ranges: npt.NDArray[np.float32], sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "hsynced") -> bytes:
    """Encodes an (nu, nv) float32 range image as a wire message."""

def encode_pose(matrix: npt.NDArray[np.float64], quality: float = 1.0, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "hsynced") -> bytes:
    """Encodes a 4x4 float64 world_T_local pose as a wire message."""

def encode_bytes(data: Any, sensor_id: int = 0, sequence: int = 0, stamp_ns: int = 0, sync: str = "hsynced") -> bytes:
    """Encodes opaque bytes as a wire message."""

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
