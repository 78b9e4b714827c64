"""Encode/decode of wire messages, and decoding an entry in place (zero-copy)."""

import numpy as np
import pytest

import syncscan
from test_shm import data_pointer, mapped_ranges


def test_range_image_roundtrip():
    ranges = np.full((5, 7), np.nan, dtype=np.float32)
    ranges[2, 3] = 1.5
    msg = syncscan.decode_message(
        syncscan.encode_range_image(ranges, sensor_id=7, sequence=3, stamp_ns=99, sync="s_synced")
    )
    assert (msg["type"], msg["sensor_id"], msg["sequence"], msg["stamp_ns"], msg["sync"]) == (
        "range_image", 7, 3, 99, "s_synced")
    assert (msg["nu"], msg["nv"]) == (5, 7)
    np.testing.assert_array_equal(msg["array"], ranges)


def test_sync_names_match_the_cli_and_json():
    """The sync kinds are spelt as `syncscan` prints them (h_synced, ...), in and out."""
    for name in ("h_synced", "s_synced", "unsynced"):
        msg = syncscan.decode_message(syncscan.encode_bytes(b"x", sync=name))
        assert msg["sync"] == name
    # The older spelling is still read, and answered in the one spelling.
    assert syncscan.decode_message(syncscan.encode_bytes(b"x", sync="hsynced"))["sync"] == "h_synced"
    with pytest.raises(ValueError, match="h_synced, s_synced or unsynced"):
        syncscan.encode_bytes(b"x", sync="hardware")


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


def test_image_points_and_pulse_round_trip():
    rgb = np.random.default_rng(2).integers(0, 255, (4, 5, 3), dtype=np.uint8)
    d = syncscan.decode_message(syncscan.encode_image(rgb, "bgr8", sensor_id=5, sequence=2, stamp_ns=7))
    assert (d["type"], d["width"], d["height"], d["stride"], d["format"]) == ("image", 5, 4, 15, "bgr8")
    assert (d["sensor_id"], d["sequence"], d["stamp_ns"]) == (5, 2, 7)
    np.testing.assert_array_equal(d["array"].reshape(4, 5, 3), rgb)
    mono = np.arange(12, dtype=np.uint16).reshape(3, 4) * 1000
    d = syncscan.decode_message(syncscan.encode_image(mono, "mono16"))
    assert d["stride"] == 8 and d["format"] == "mono16"
    np.testing.assert_array_equal(d["array"].view("<u2").reshape(3, 4), mono)
    d = syncscan.decode_message(syncscan.encode_image(np.zeros((2, 3, 1), np.uint8), "mono8"))
    assert (d["width"], d["height"]) == (3, 2)
    pts = np.arange(12, dtype=np.float32).reshape(4, 3)
    d = syncscan.decode_message(syncscan.encode_points(pts, origin=(1.0, 2.0, 3.0), sync="unsynced"))
    assert d["type"] == "point_batch" and d["origin"].tolist() == [1.0, 2.0, 3.0] and d["sync"] == "unsynced"
    np.testing.assert_array_equal(d["array"], pts)
    d = syncscan.decode_message(syncscan.encode_sync_pulse(41, 123_456, sensor_id=9))
    assert (d["type"], d["index"], d["global_time_ns"], d["sensor_id"]) == ("sync_pulse", 41, 123_456, 9)


def test_image_points_bad_input():
    with pytest.raises(ValueError, match="format"):
        syncscan.encode_image(np.zeros((2, 2, 3), np.uint8), "yuv")
    with pytest.raises(ValueError, match=r"\(h, w, 3\)"):
        syncscan.encode_image(np.zeros((2, 2), np.uint8), "rgb8")
    with pytest.raises(TypeError, match="uint16"):
        syncscan.encode_image(np.zeros((2, 2), np.uint8), "mono16")
    with pytest.raises(TypeError, match="uint8"):
        syncscan.encode_image(np.zeros((2, 2, 3), np.float32), "rgb8")
    with pytest.raises(ValueError, match="contiguous"):
        syncscan.encode_image(np.zeros((4, 4, 3), np.uint8)[:, ::2], "rgb8")
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        syncscan.encode_points(np.zeros((4, 2), np.float32))
    with pytest.raises(TypeError, match="float32"):
        syncscan.encode_points(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="sync"):
        syncscan.encode_sync_pulse(1, 2, sync="never")
