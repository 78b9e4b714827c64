"""Writer and the three reader patterns in one process: zero-copy views, lease lifetime, errors."""

import gc
import os

import numpy as np
import pytest

import syncscan


def mapped_ranges(topic):
    """Address ranges of this process's mappings of the topic's segment (from /proc/self/maps)."""
    path = syncscan.segment_path(topic)
    ranges = []
    with open("/proc/self/maps") as maps:
        for line in maps:
            fields = line.split()
            if len(fields) >= 6 and fields[5] == path:
                lo, hi = (int(x, 16) for x in fields[0].split("-"))
                ranges.append((lo, hi))
    return ranges


def data_pointer(array):
    return array.__array_interface__["data"][0]


def readers(topic):
    return {
        "sync": syncscan.SyncReader(topic),
        "fifo": syncscan.FifoReader(topic),
        "latest": syncscan.LatestReader(topic),
    }


def get(pattern, reader, timeout=5.0):
    if pattern == "latest":
        return reader.wait_newer(timeout)
    return reader.next(timeout)


@pytest.mark.parametrize("pattern", ["sync", "fifo", "latest"])
def test_roundtrip_and_zero_copy(topic, pattern):
    with syncscan.Writer(topic, slots=4, capacity=64 * 48 * 4 + 1024) as writer:
        reader = readers(topic)[pattern]
        ranges = np.arange(64 * 48, dtype=np.float32).reshape(64, 48)
        seq = writer.publish(syncscan.encode_range_image(ranges, sensor_id=1), stamp_ns=123)
        entry = get(pattern, reader)
        assert entry is not None
        with entry:
            assert entry.stamp_ns == 123 and entry.seq == seq and entry.zero_copy
            view = entry.range_image(64, 48)
            assert view.dtype == np.float32 and view.shape == (64, 48)
            np.testing.assert_array_equal(view, ranges)
            assert not view.flags.writeable
            ptr = data_pointer(view)
            spans = mapped_ranges(topic)
            assert spans, "segment not mapped in this process"
            assert any(lo <= ptr and ptr + view.nbytes <= hi for lo, hi in spans), (hex(ptr), spans)
        del view
        reader.close()


def test_views_of_every_kind(topic):
    with syncscan.Writer(topic, slots=8, capacity=4096) as writer:
        reader = syncscan.FifoReader(topic)
        image = np.random.default_rng(1).integers(0, 255, (8, 10, 3), dtype=np.uint8)
        mono16 = np.arange(8 * 10, dtype=np.uint16).reshape(8, 10)
        pose = np.eye(4)
        pose[:3, 3] = [1.0, 2.0, 3.0]
        points = np.arange(21, dtype=np.float32).reshape(7, 3)
        writer.publish(syncscan.encode_image(image, format="rgb8"))
        writer.publish(syncscan.encode_image(mono16, format="mono16"))
        writer.publish(syncscan.encode_pose(pose, quality=0.5))
        writer.publish(syncscan.encode_points(points, origin=(1.0, 2.0, 3.0)))
        writer.publish(pose)  # raw bytes, no wire message
        with reader.next(5.0) as entry:
            view = entry.image()
            assert view.shape == (8, 10, 3) and view.dtype == np.uint8 and not view.flags.writeable
            np.testing.assert_array_equal(view, image)
            assert entry.message()["format"] == "rgb8"
            with pytest.raises(syncscan.MessageTypeError, match="holds a image message, not a pose"):
                entry.pose()
            with pytest.raises(TypeError):  # MessageTypeError is a TypeError too
                entry.range_image()
            del view
        with reader.next(5.0) as entry:
            view = entry.image()
            assert view.shape == (8, 10) and view.dtype == np.uint16
            np.testing.assert_array_equal(view, mono16)
            del view
        with reader.next(5.0) as entry:
            got = entry.pose()
            assert got.shape == (4, 4) and got.dtype == np.float64
            np.testing.assert_array_equal(got, pose)
            msg = entry.message()
            assert msg["quality"] == 0.5 and msg["matrix"].shape == (4, 4)
            with pytest.raises(syncscan.MessageTypeError):
                entry.points()
        with reader.next(5.0) as entry:
            view = entry.points()
            assert view.shape == (7, 3) and view.dtype == np.float32
            np.testing.assert_array_equal(view, points)
            origin = entry.message()["origin"]
            assert origin.shape == (3,) and origin.dtype == np.float64 and list(origin) == [1.0, 2.0, 3.0]
            with pytest.raises(syncscan.MessageTypeError):
                entry.image()
            del view, origin
        with reader.next(5.0) as entry:
            # Raw bytes stay available under explicit names.
            assert entry.array("<f8", (16,))[3] == 1.0
            np.testing.assert_array_equal(entry.array(np.float64, (4, 4)), pose)
            assert bytes(entry.memoryview()) == pose.tobytes() == entry.bytes()
            with pytest.raises(syncscan.DecodeError, match="not a wire message"):
                entry.pose()


@pytest.mark.parametrize("pattern", ["sync", "fifo", "latest"])
def test_kept_array_never_changes(topic, pattern):
    slots = 4
    with syncscan.Writer(topic, slots=slots, capacity=4096) as writer:
        reader = readers(topic)[pattern]
        writer.publish(syncscan.synthetic_fill(4096, 0))
        with get(pattern, reader) as entry:
            kept = entry.array(np.uint8, (4096,))
        snapshot = kept.copy()
        assert syncscan.synthetic_verify(kept) == 0
        # Keep publishing far more entries than there are slots: the kept view's slot stays
        # pinned, so the writer must use the other slots and the view must not change.
        for seq in range(1, 20 * slots):
            writer.publish(syncscan.synthetic_fill(4096, seq))
            if pattern == "fifo":
                with reader.next(5.0):
                    pass
            np.testing.assert_array_equal(kept, snapshot)
        assert writer.busy_slots >= 1
        del kept
        gc.collect()
        assert writer.busy_slots == 0


def test_released_at_block_end_when_nothing_escaped(topic):
    with syncscan.Writer(topic, slots=4, capacity=64) as writer:
        reader = syncscan.LatestReader(topic)
        writer.publish(b"x" * 16)
        with reader.latest() as entry:
            entry.array(np.uint8, (16,)).sum()
            assert writer.busy_slots == 1
        assert entry.released
        assert writer.busy_slots == 0
        with pytest.raises(syncscan.ClosedError):
            entry.array(np.uint8, (16,))


def test_fifo_in_order(topic):
    with syncscan.Writer(topic, slots=8, capacity=64) as writer:
        reader = syncscan.FifoReader(topic)
        for seq in range(5):
            writer.publish(syncscan.synthetic_fill(32, seq))
        got = []
        for _ in range(5):
            with reader.next(5.0) as entry:
                got.append(syncscan.synthetic_verify(entry.memoryview()))
        assert got == list(range(5))
        assert reader.try_next() is None


def test_timeout_returns_none(topic):
    with syncscan.Writer(topic, slots=4, capacity=64):
        assert syncscan.SyncReader(topic).next(0.05) is None
        assert syncscan.FifoReader(topic).next(0.05) is None
        assert syncscan.LatestReader(topic).wait_newer(0.05) is None
        assert syncscan.LatestReader(topic).latest() is None


def test_oversize_entry(topic):
    with syncscan.Writer(topic, slots=4, capacity=64) as writer:
        with pytest.raises(syncscan.PublishError):
            writer.publish(b"x" * 65)


def test_wrong_shapes_and_dtypes(topic):
    with syncscan.Writer(topic, slots=4, capacity=64) as writer:
        reader = syncscan.FifoReader(topic)
        writer.publish(np.zeros(4, dtype=np.float64))
        with reader.next(5.0) as entry:
            with pytest.raises(syncscan.DecodeError, match="truncated"):
                entry.pose()  # 32 raw bytes: no wire message
            with pytest.raises(ValueError):
                entry.array(np.float64, (5,))  # 40 bytes do not fit 32
            with pytest.raises(ValueError):
                entry.array(np.float64, (1,), offset=3)
            with pytest.raises(TypeError):
                entry.array("not-a-dtype", (1,))
        with pytest.raises(ValueError):
            writer.publish(np.zeros((4, 4))[:, ::2])  # not contiguous
        with pytest.raises(TypeError):
            writer.publish(12345)


def test_closed_objects(topic):
    writer = syncscan.Writer(topic, slots=4, capacity=64)
    reader = syncscan.FifoReader(topic)
    writer.close()
    with pytest.raises(syncscan.ClosedError):
        writer.publish(b"x")
    with pytest.raises(syncscan.RecvError):
        reader.next(5.0)
    reader.close()
    with pytest.raises(syncscan.ClosedError):
        reader.try_next()


def test_missing_segment():
    with pytest.raises(syncscan.ReaderOpenError):
        syncscan.FifoReader("pytest-does-not-exist")
    with pytest.raises(syncscan.SegmentOpenError):
        syncscan.wait_for_segment("pytest-does-not-exist", 0.0)


def test_bad_writer_config(topic):
    with pytest.raises(syncscan.WriterOpenError):
        syncscan.Writer(topic, slots=0, capacity=64)


def test_exceptions_share_a_base():
    for cls in (syncscan.SegmentOpenError, syncscan.WriterOpenError, syncscan.ReaderOpenError,
                syncscan.LoanError, syncscan.PublishError, syncscan.RecvError, syncscan.ClosedError):
        assert issubclass(cls, syncscan.SyncscanError)


def test_bad_timeouts(topic):
    with syncscan.Writer(topic, slots=4, capacity=64):
        reader = syncscan.SyncReader(topic)
        for bad in (-1.0, float("nan")):
            with pytest.raises(ValueError):
                reader.next(bad)
            with pytest.raises(ValueError):
                syncscan.wait_for_segment(topic, bad)


def test_named_fifo_reader_resumes_after_its_last_entry(topic):
    with syncscan.Writer(topic, slots=8, capacity=64) as writer:
        reader = syncscan.FifoReader(topic, name="pytest/resume")
        for i in range(5):
            writer.publish(np.full(4, i, dtype=np.float32), stamp_ns=i)
        for want in (1, 2):
            entry = reader.next(5.0)
            assert entry is not None and entry.seq == want
            entry.release()
        reader.close()
        again = syncscan.FifoReader(topic, name="pytest/resume")
        entry = again.next(5.0)
        assert entry is not None and entry.seq == 3, "continues after the last entry returned"
        entry.release()
        assert again.dropped == 0
        again.close()


def test_trust_uids_is_checked(topic):
    with syncscan.Writer(topic, slots=4, capacity=64):
        # Trusting nobody else: the own uid's segment opens.
        syncscan.LatestReader(topic, trust_uids=[]).close()
        with pytest.raises(ValueError, match="at most 8"):
            syncscan.SyncReader(topic, trust_uids=list(range(9)))


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to give a segment to user nobody")
def test_another_users_segment_needs_trust(topic):
    nobody = 65534
    with syncscan.Writer(topic, slots=4, capacity=64):
        os.chown(syncscan.segment_path(topic), nobody, -1)
        with pytest.raises(syncscan.ReaderOpenError, match="uid 65534"):
            syncscan.FifoReader(topic)
        syncscan.FifoReader(topic, trust_uids=[nobody]).close()
