"""The exceptions of the syncscan package, all deriving from :class:`SyncscanError`.

They are defined here, in Python, so that they are ordinary picklable classes named
``syncscan.<Name>`` in tracebacks (the native module raises these very classes), and so that
they can also derive from the builtin exception they refine: a pose lookup failure is a
:class:`LookupError`, a wait that ran out of time a :class:`TimeoutError`, an entry that holds
another message type a :class:`TypeError`.
"""

from __future__ import annotations

__all__ = [
    "SyncscanError",
    "SegmentOpenError",
    "SegmentTimeoutError",
    "WriterOpenError",
    "ReaderOpenError",
    "LoanError",
    "PublishError",
    "RecvError",
    "EncodeError",
    "DecodeError",
    "MessageTypeError",
    "ConfigError",
    "PoseLookupError",
    "TumError",
    "ClosedError",
    "WaitTimeoutError",
]


class SyncscanError(Exception):
    """Base class of every syncscan error."""


class WaitTimeoutError(SyncscanError, TimeoutError):
    """A wait ran out of time (also a builtin :class:`TimeoutError`)."""


class SegmentOpenError(SyncscanError):
    """Opening a segment failed (missing, not initialized, bad magic, version or layout mismatch)."""


class SegmentTimeoutError(SegmentOpenError, WaitTimeoutError):
    """``wait_for_segment`` ran out of time before the segment existed and was initialized."""


class WriterOpenError(SyncscanError):
    """Creating a writer failed (bad configuration, another live writer, incompatible takeover)."""


class ReaderOpenError(SyncscanError):
    """Opening a reader failed (segment problem or too many readers)."""


class LoanError(SyncscanError):
    """The writer could not loan a slot (all slots leased, a lossless fifo reader is behind, or a
    loan is open / was refused)."""


class PublishError(SyncscanError):
    """Publishing failed (entry larger than the slot capacity, or no slot to loan)."""


class RecvError(SyncscanError):
    """Receiving failed (writer dead or closed, or the segment is corrupt)."""


class EncodeError(SyncscanError):
    """Encoding a wire message failed."""


class DecodeError(SyncscanError):
    """Decoding a wire message failed (truncated, bad magic, ...)."""


class MessageTypeError(DecodeError, TypeError):
    """An entry holds another wire message type than the accessor reads (``entry.pose()`` on a
    range image, ...); also a builtin :class:`TypeError`."""


class ConfigError(SyncscanError, ValueError):
    """A fusion configuration (``FuserConfig``, ``PoseTrack`` bounds) is invalid."""


class PoseLookupError(SyncscanError, LookupError):
    """A pose lookup failed (too old, not yet available, gap too large); also a builtin
    :class:`LookupError`."""


class TumError(SyncscanError):
    """Reading a TUM RGB-D sequence or trajectory failed."""


class ClosedError(SyncscanError):
    """The object was closed (a reader or writer after ``close()``, an entry after its ``with``
    block, an ended loan)."""


for _cls in [globals()[_n] for _n in __all__]:
    # Tracebacks and pickle name the class where users import it from.
    _cls.__module__ = "syncscan"
del _cls
