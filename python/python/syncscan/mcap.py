"""A decoder for the raw ``syncscan/<topic>`` channels of a syncscan MCAP recording.

Those channels carry every Multi-Buffer entry unchanged in the syncscan wire format (message
encoding ``syncscan-wire-v1``, schema ``syncscan.wire.v1`` whose data describes the layout).
:class:`DecoderFactory` plugs into the ``mcap`` package's reader, next to other factories::

    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
    from syncscan.mcap import DecoderFactory

    with open("recording.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), ProtobufDecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            ...  # decoded: a dict for syncscan/<topic>, a protobuf message for the Foxglove ones

A decoded raw message is the dict of :func:`syncscan.decode_message` (header fields
``type``, ``sensor_id``, ``sequence``, ``stamp_ns``, ``sync`` and the payload's fields, its array as
numpy), plus ``unix_ns``: the stamp on the Unix epoch when the factory knows the recording's
wall-clock offset (pass ``wall_clock_offset_ns``, or use :func:`wall_clock_offset_ns`).
A message that does not decode raises :class:`syncscan.DecodeError` naming what is wrong.

**Entries stored once.** The recorder stores an image, a range image or a mesh delta once: its
raw message is the entry's first bytes (the 48-byte header; for a mesh delta also the key, flags,
counts and weld keys), and the rest is the Foxglove message logged with it (``/<topic>``
``foxglove.RawImage`` or ``foxglove.SceneUpdate``, ``/<topic>/range`` for a range image; the
channel's metadata ``syncscan.payload = foxglove`` says so). Such a message decodes to the header
fields, ``payload_len`` and ``stored_once = True``; the Foxglove message has the data.
"""

from __future__ import annotations

import struct
import zlib
from typing import Any, BinaryIO, Callable, Optional

try:  # the mcap package is optional for the rest of syncscan
    from mcap.decoder import DecoderFactory as _McapDecoderFactory
except ImportError:  # pragma: no cover - exercised only without mcap installed
    _McapDecoderFactory = object  # type: ignore[assignment,misc]

from ._syncscan import decode_message
from .errors import DecodeError

#: The message encoding of the raw wire channels.
WIRE_ENCODING = "syncscan-wire-v1"
#: The schema name of the raw wire channels.
WIRE_SCHEMA_NAME = "syncscan.wire.v1"
#: The MCAP metadata record and key of the wall-clock offset (Unix ns of global time 0).
METADATA_NAME = "syncscan"
OFFSET_KEY = "wall_clock_offset_ns"
#: The raw channel metadata key (value ``foxglove``) of channels that may hold entries stored once.
PAYLOAD_KEY = "syncscan.payload"

_TYPES = {1: "sensor_info", 2: "range_image", 3: "pose", 4: "image", 5: "point_batch", 6: "sync_pulse",
          7: "bytes", 8: "mesh_chunk", 9: "imu", 10: "gnss_fix"}
_SYNC = {1: "h_synced", 2: "s_synced", 3: "unsynced"}


def _stored_once(data: bytes) -> Optional[dict[str, Any]]:
    """The header fields of an entry stored once (a syncscan header whose payload is longer than
    what follows it), or None for any other message. A bad header raises DecodeError."""
    if len(data) < 48 or data[:4] != b"SSCN":
        return None
    (_, version, code, sensor_id, sync, flags, reserved, sequence, stamp, payload_len, _, crc) = struct.unpack_from(
        "<4sHHIBBHQqQII", data, 0)
    if payload_len <= len(data) - 48:
        return None
    if zlib.crc32(data[:44]) != crc:
        raise DecodeError(f"header checksum: stored {crc:#010x}, computed {zlib.crc32(data[:44]):#010x}")
    if version != 1 or code not in _TYPES or sync not in _SYNC or flags or reserved:
        raise DecodeError(f"bad header of an entry stored once: version {version}, type {code}, sync {sync}")
    return {"type": _TYPES[code], "sensor_id": sensor_id, "sequence": sequence, "stamp_ns": stamp,
            "sync": _SYNC[sync], "payload_len": payload_len, "stored_once": True}


def wall_clock_offset_ns(stream: BinaryIO) -> Optional[int]:
    """The recording's ``syncscan``/``wall_clock_offset_ns`` metadata (None if it has none).

    Reads the summary's metadata index (or scans the file when it has no summary); the
    stream's position is restored afterwards.
    """
    from mcap.reader import make_reader

    pos = stream.tell()
    try:
        stream.seek(0)
        for meta in make_reader(stream).iter_metadata():
            if meta.name == METADATA_NAME and OFFSET_KEY in meta.metadata:
                try:
                    return int(meta.metadata[OFFSET_KEY])
                except ValueError:
                    return None
        return None
    finally:
        stream.seek(pos)


class DecoderFactory(_McapDecoderFactory):  # type: ignore[misc,valid-type,unused-ignore]
    """An ``mcap`` decoder factory for the ``syncscan-wire-v1`` channels.

    ``wall_clock_offset_ns``: the recording's offset (see :func:`wall_clock_offset_ns`); when
    given, every decoded dict also has ``unix_ns = stamp_ns + offset``.
    """

    def __init__(self, wall_clock_offset_ns: Optional[int] = None) -> None:
        self.wall_clock_offset_ns = wall_clock_offset_ns

    def decoder_for(self, message_encoding: str, schema: Any) -> Optional[Callable[[bytes], Any]]:
        """A decoder for ``syncscan-wire-v1`` messages; None for any other encoding."""
        if message_encoding != WIRE_ENCODING:
            return None
        if schema is not None and schema.name not in ("", WIRE_SCHEMA_NAME):
            return None
        offset = self.wall_clock_offset_ns

        def decode(data: bytes) -> dict[str, Any]:
            d = _stored_once(data) or decode_message(data)
            if offset is not None and "stamp_ns" in d:
                d["unix_ns"] = d["stamp_ns"] + offset
            return d

        return decode
