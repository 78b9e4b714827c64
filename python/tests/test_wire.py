"""Encode/decode of wire messages, and decoding an entry in place (zero-copy)."""

import numpy as np
import pytest

import syncscan
from test_shm import data_pointer, mapped_ranges


def test_range_image_roundtrip():
    ranges = np.full((5, 7), np.nan, dtype=np.float32)
    ranges[2, 3] = 1.5
    msg = syncscan.decode_message(
        syncscan.encode_range_image(ranges, sensor_id=7, sequence=3, stamp_ns=99, sync="ssynced")
    )
    assert (msg["type"], msg["sensor_id"], msg["sequence"], msg["stamp_ns"], msg["sync"]) == (
        "range_image", 7, 3, 99, "ssynced")
    assert (msg["nu"], msg["nv"]) == (5, 7)
    np.testing.assert_array_equal(msg["array"], ranges)


def test_pose_and_bytes_roundtrip():
    pose = np.eye(4)
    pose[:3, 3] = [1.0, -2.0, 0.5]
    msg = syncscan.decode_message(syncscan.encode_pose(pose, quality=0.25))
    assert msg["type"] == "pose" and msg["quality"] == 0.25
    np.testing.assert_allclose(np.array(msg["matrix"]).reshape(4, 4), pose)
    msg = syncscan.decode_message(syncscan.encode_bytes(b"hello"))
    assert bytes(msg["array"]) == b"hello"


def test_bad_input():
    with pytest.raises(TypeError):
        syncscan.encode_range_image(np.zeros((2, 2), dtype=np.float64))
    with pytest.raises(ValueError):
        syncscan.encode_range_image(np.zeros(4, dtype=np.float32))
    with pytest.raises(ValueError):
        syncscan.encode_pose(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        syncscan.encode_pose(np.full((4, 4), 2.0))  # not a rigid transform
    with pytest.raises(ValueError):
        syncscan.encode_range_image(np.zeros((2, 2), dtype=np.float32), sync="sometimes")
    good = syncscan.encode_bytes(b"hello")
    with pytest.raises(syncscan.DecodeError):
        syncscan.decode_message(good[:10])
    with pytest.raises(syncscan.DecodeError):
        syncscan.decode_message(b"\0" * len(good))


def test_entry_message_is_zero_copy(topic):
    ranges = np.arange(32 * 16, dtype=np.float32).reshape(32, 16)
    with syncscan.Writer(topic, slots=4, capacity=4096) as writer:
        reader = syncscan.LatestReader(topic)
        writer.publish(syncscan.encode_range_image(ranges, sensor_id=2))
        with reader.wait_newer(5.0) as entry:
            msg = entry.message()
            view = msg["array"]
            np.testing.assert_array_equal(view, ranges)
            ptr = data_pointer(view)
            assert any(lo <= ptr and ptr + view.nbytes <= hi for lo, hi in mapped_ranges(topic))
