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
"""

from __future__ import annotations

from typing import Any, BinaryIO, Callable, Optional

try:  # the mcap package is optional for the rest of syncscan
    from mcap.decoder import DecoderFactory as _McapDecoderFactory
except ImportError:  # pragma: no cover - exercised only without mcap installed
    _McapDecoderFactory = object  # type: ignore[assignment,misc]

from ._syncscan import decode_message

#: The message encoding of the raw wire channels.
WIRE_ENCODING = "syncscan-wire-v1"
#: The schema name of the raw wire channels.
WIRE_SCHEMA_NAME = "syncscan.wire.v1"
#: The MCAP metadata record and key of the wall-clock offset (Unix ns of global time 0).
METADATA_NAME = "syncscan"
OFFSET_KEY = "wall_clock_offset_ns"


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
            d = decode_message(data)
            if offset is not None and "stamp_ns" in d:
                d["unix_ns"] = d["stamp_ns"] + offset
            return d

        return decode
