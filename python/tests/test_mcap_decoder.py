"""`syncscan.mcap.DecoderFactory`: the raw `syncscan/<topic>` channels of a recording decode with
the `mcap` package's `iter_decoded_messages()`, next to `mcap-protobuf-support` for the Foxglove
channels."""

import io
import os
import pathlib
import subprocess

import numpy as np
import pytest

import syncscan
from syncscan.mcap import WIRE_ENCODING, WIRE_SCHEMA_NAME, DecoderFactory, wall_clock_offset_ns

mcap_reader = pytest.importorskip("mcap.reader")
mcap_writer = pytest.importorskip("mcap.writer")

ROOT = pathlib.Path(__file__).resolve().parents[2]
OFFSET = 1_765_000_000_000_000_000


def synthetic_recording():
    """An MCAP file shaped like a syncscan recording: two raw wire channels, the metadata."""
    buf = io.BytesIO()
    w = mcap_writer.Writer(buf)
    w.start(profile="", library="test")
    schema = w.register_schema(name=WIRE_SCHEMA_NAME, encoding=WIRE_ENCODING, data=b"syncscan wire format")
    pose_ch = w.register_channel(topic="syncscan/t.tracker", message_encoding=WIRE_ENCODING, schema_id=schema)
    range_ch = w.register_channel(topic="syncscan/t.lsp", message_encoding=WIRE_ENCODING, schema_id=schema)
    msgs = []
    for i in range(5):
        m = np.eye(4)
        m[0, 3] = i * 0.5
        pose = syncscan.encode_pose(m, sensor_id=2, sequence=i, stamp_ns=1_000_000 * i)
        ranges = syncscan.encode_range_image(np.full((2, 3), 1.5 + i, dtype=np.float32), sensor_id=1,
                                             sequence=i, stamp_ns=1_000_000 * i + 10)
        for ch, data in ((pose_ch, pose), (range_ch, ranges)):
            t = OFFSET + 1_000_000 * i + 20
            w.add_message(channel_id=ch, log_time=t, publish_time=t, data=bytes(data))
            msgs.append((ch, bytes(data)))
    w.add_metadata("syncscan", {"wall_clock_offset_ns": str(OFFSET), "wall_clock_source": "run"})
    w.finish()
    buf.seek(0)
    return buf, msgs


def test_raw_channels_decode_with_the_factory():
    buf, msgs = synthetic_recording()
    assert wall_clock_offset_ns(buf) == OFFSET
    assert buf.tell() == 0
    reader = mcap_reader.make_reader(buf, decoder_factories=[DecoderFactory(OFFSET)])
    decoded = list(reader.iter_decoded_messages())
    assert len(decoded) == len(msgs) == 10
    poses = [d for _, c, _, d in decoded if c.topic == "syncscan/t.tracker"]
    ranges = [d for _, c, _, d in decoded if c.topic == "syncscan/t.lsp"]
    assert [p["type"] for p in poses] == ["pose"] * 5
    assert [float(p["matrix"][0, 3]) for p in poses] == [0.0, 0.5, 1.0, 1.5, 2.0]  # 4x4 world_T_local: x translation
    assert [p["unix_ns"] - p["stamp_ns"] for p in poses] == [OFFSET] * 5
    assert ranges[2]["type"] == "range_image" and ranges[2]["array"].shape == (2, 3)
    assert float(ranges[2]["array"][1, 2]) == 3.5


def test_other_encodings_are_left_to_other_factories():
    f = DecoderFactory()
    assert f.decoder_for("protobuf", None) is None
    assert f.decoder_for("json", None) is None
    assert f.decoder_for(WIRE_ENCODING, None) is not None


def test_a_corrupt_message_is_a_decode_error_naming_the_problem():
    buf, _ = synthetic_recording()
    decode = DecoderFactory().decoder_for(WIRE_ENCODING, None)
    good = syncscan.encode_pose(np.eye(4), stamp_ns=5)
    assert decode(bytes(good))["stamp_ns"] == 5
    bad = bytearray(good)
    bad[0:4] = b"XXXX"
    with pytest.raises(syncscan.DecodeError):
        decode(bytes(bad))
    with pytest.raises(syncscan.DecodeError):
        decode(bytes(good)[:20])


def syncscan_bin():
    path = pathlib.Path(os.environ.get("SYNCSCAN_BIN", ROOT / "target" / "debug" / "syncscan"))
    return path if path.exists() else None


def test_a_whole_recording_decodes_with_the_factory_and_protobuf(tmp_path):
    protobuf = pytest.importorskip("mcap_protobuf.decoder")
    exe = syncscan_bin()
    if exe is None:
        reason = "no syncscan binary (set SYNCSCAN_BIN or cargo build -p syncscan-cli)"
        log = os.environ.get("SYNCSCAN_SKIP_LOG")
        if log:
            with open(log, "a", encoding="utf-8") as f:
                f.write(f"pytest {__name__}::test_a_whole_recording_decodes_with_the_factory_and_protobuf: {reason}\n")
        pytest.skip(reason)
    out = tmp_path / "run"
    toml = tmp_path / "p.toml"
    toml.write_text((ROOT / "examples" / "modeller.toml").read_text().replace(
        'name = "modeller"', f'name = "pytest-dec-{os.getpid()}"'))
    subprocess.run([str(exe), "run", str(toml), "--out", str(out), "--seconds", "3", "--json"],
                   check=True, capture_output=True, timeout=300)
    path = out / "recording.mcap"
    with open(path, "rb") as f:
        offset = wall_clock_offset_ns(f)
        assert offset is not None
        reader = mcap_reader.make_reader(f, decoder_factories=[DecoderFactory(offset), protobuf.DecoderFactory()])
        counts = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.message_encoding] = counts.get(channel.message_encoding, 0) + 1
            if channel.message_encoding == WIRE_ENCODING:
                assert decoded["sequence"] >= 0 and "type" in decoded
                assert decoded["unix_ns"] == decoded["stamp_ns"] + offset
    assert counts.get(WIRE_ENCODING, 0) > 100 and counts.get("protobuf", 0) > 100, counts


def test_an_entry_stored_once_decodes_to_its_header():
    # The recorder keeps an image's or range image's first 48 bytes on the raw channel (the rest
    # is in the Foxglove message beside it): the factory gives its header fields.
    decode = DecoderFactory(OFFSET).decoder_for(WIRE_ENCODING, None)
    whole = bytes(syncscan.encode_range_image(np.full((2, 3), 1.5, dtype=np.float32), sensor_id=4,
                                              sequence=17, stamp_ns=99))
    d = decode(whole[:48])
    assert d["stored_once"] is True and d["type"] == "range_image"
    assert (d["sensor_id"], d["sequence"], d["stamp_ns"], d["payload_len"]) == (4, 17, 99, 8 + 2 * 3 * 4)
    assert d["unix_ns"] == 99 + OFFSET
    assert "stored_once" not in decode(whole)
    bad = bytearray(whole[:48])
    bad[16] ^= 1  # the sequence: the header checksum no longer holds
    with pytest.raises(syncscan.DecodeError, match="checksum"):
        decode(bytes(bad))
