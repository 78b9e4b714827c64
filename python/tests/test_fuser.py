"""The Fuser from Python: arrays, wire messages, entries and readers in; FusedFrames with world
points out; drop counting and bad input."""

import gc

import numpy as np
import pytest

import syncscan

MS = 1_000_000


def translation(x):
    m = np.eye(4)
    m[0, 3] = x
    return m


def model():
    return syncscan.RangeModel.pinhole(4.0, 4.0, 1.0, 1.0, z_depth=True)


def test_frame_waits_for_the_bracketing_pose():
    ranges = np.full((3, 3), 2.0, np.float32)
    local = translation(0.1)
    fuser = syncscan.Fuser(syncscan.FuserConfig(7, model(), 1, local))
    assert fuser.push_pose(10 * MS, translation(1.0)) == "stored"
    fuser.push_range(ranges, 15 * MS, sequence=4)
    assert fuser.poll() is None and fuser.pending == 1
    fuser.push_pose(20 * MS, translation(2.0))
    frame = fuser.poll()
    assert frame is not None and fuser.pending == 0
    assert (frame.sensor_id, frame.sequence, frame.stamp_ns, frame.pose_sensor) == (7, 4, 15 * MS, 1)
    assert frame.method == "linear" and (frame.before_ns, frame.after_ns) == (10 * MS, 20 * MS)
    np.testing.assert_allclose(frame.world_t_local, translation(1.5))
    np.testing.assert_allclose(frame.world_t_sensor, translation(1.6))
    np.testing.assert_allclose(frame.origin, [1.6, 0, 0])
    np.testing.assert_allclose(frame.points, model().map_to_world(ranges, translation(1.6)), atol=1e-6)
    np.testing.assert_array_equal(frame.image, ranges)
    s = fuser.stats
    assert (s["received"], s["fused"], s["waited"], s["poses_stored"]) == (1, 1, 1, 2)
    assert fuser.watermark_ns == 20 * MS


def test_messages_and_fallback_and_drops():
    fuser = syncscan.Fuser(syncscan.FuserConfig(7, model(), pose_sources=[(1, None), (2, translation(0.5))], silence_ns=50 * MS))
    r = np.ones((3, 3), np.float32)
    assert fuser.push_message(syncscan.encode_pose(translation(0.0), sensor_id=2, stamp_ns=0)) == "pose:stored"
    assert fuser.push_message(syncscan.encode_pose(translation(1.0), sensor_id=2, stamp_ns=100 * MS)) == "pose:stored"
    assert fuser.push_message(syncscan.encode_range_image(r, sensor_id=7, stamp_ns=50 * MS)) == "range"
    assert fuser.push_message(syncscan.encode_range_image(r, sensor_id=9, stamp_ns=50 * MS)) == "ignored"
    assert fuser.push_message(syncscan.encode_bytes(b"x")) == "ignored"
    frame = fuser.poll()
    assert frame.pose_sensor == 2 and frame.fell_back
    np.testing.assert_allclose(frame.world_t_sensor, translation(1.0))
    # a frame no pose sample after it will ever bracket is dropped, and counted by reason
    fuser.push_range(r, 150 * MS)
    fuser.finish()
    assert fuser.poll() is None
    s = fuser.stats
    assert s["fell_back"] == 1 and s["received"] == 2 and s["fused"] == 1
    assert sum(s["dropped"].values()) == 1, s


def test_pump_readers_and_entries(topic):
    range_topic, pose_topic = f"{topic}.range", f"{topic}.pose"
    info = syncscan.SensorInfo(7, "tof", "range", model=model(), nu=3, nv=3, local_t_sensor=translation(0.25))
    fuser = syncscan.Fuser.from_info(info, 1, max_delay_ns=500 * MS)
    try:
        with syncscan.Writer(range_topic, slots=8, capacity=4096) as rw, \
                syncscan.Writer(pose_topic, slots=8, capacity=4096) as pw:
            rr, pr = syncscan.FifoReader(range_topic), syncscan.FifoReader(pose_topic)
            sr, lr = syncscan.SyncReader(pose_topic), syncscan.LatestReader(pose_topic)
            for k in range(5):
                pw.publish(syncscan.encode_pose(translation(float(k)), sensor_id=1, stamp_ns=k * 100 * MS))
            for k in range(4):
                ranges = np.full((3, 3), 1.0 + k, np.float32)
                rw.publish(syncscan.encode_range_image(ranges, sensor_id=7, sequence=k, stamp_ns=k * 100 * MS + 50 * MS))
            assert fuser.pump(rr, pr) == 4 + 5  # fifo: every entry
            assert fuser.pump(sr) >= 1  # sync: what is new (skipping what it was too slow for)
            assert fuser.pump(lr) == 1  # latest: the newest, once
            assert fuser.pump(rr, pr, sr, lr) == 0
            frames = fuser.frames()
            assert [f.sequence for f in frames] == [0, 1, 2, 3]
            for k, f in enumerate(frames):
                np.testing.assert_allclose(f.world_t_sensor, translation(k + 0.5 + 0.25), atol=1e-12)
            # an entry is decoded in place
            pw.publish(syncscan.encode_pose(translation(9.0), sensor_id=1, stamp_ns=900 * MS))
            with lr.wait_newer(5.0) as entry:
                assert fuser.push_message(entry) == "pose:stored"
            with pytest.raises(syncscan.ClosedError):
                fuser.push_message(entry)
            rr.close()
            with pytest.raises(syncscan.ClosedError):
                fuser.pump(rr)
            pr.close()
            sr.close()
            lr.close()
            gc.collect()
    finally:
        for t in (range_topic, pose_topic):
            try:
                import os
                os.unlink(syncscan.segment_path(t))
            except FileNotFoundError:
                pass


def test_fuser_bad_input():
    with pytest.raises(syncscan.ConfigError):
        syncscan.FuserConfig(7, model(), 1, max_pending=0)
    with pytest.raises(syncscan.ConfigError):
        syncscan.FuserConfig(7, model(), pose_sources=[(1, None), (1, None)])
    with pytest.raises(syncscan.ConfigError):
        syncscan.FuserConfig(7, model(), pose_sources=[])
    with pytest.raises(ValueError, match="either"):
        syncscan.FuserConfig(7, model())
    with pytest.raises(ValueError, match="interpolation"):
        syncscan.FuserConfig(7, model(), 1, interpolation="quadratic")
    with pytest.raises(TypeError):
        syncscan.FuserConfig(7, "pinhole", 1)
    with pytest.raises(ValueError, match="no range model"):
        syncscan.Fuser.from_info(syncscan.SensorInfo(1, "t", "pose"), 1)
    fuser = syncscan.Fuser(syncscan.FuserConfig(7, model(), 1))
    with pytest.raises(TypeError, match="float32"):
        fuser.push_range(np.ones((3, 3)), 0)
    with pytest.raises(ValueError, match="2-D"):
        fuser.push_range(np.ones(9, np.float32), 0)
    with pytest.raises(ValueError, match="4x4"):
        fuser.push_pose(0, np.eye(3))
    with pytest.raises(syncscan.DecodeError):
        fuser.push_message(b"\x00" * 80)
    msg = syncscan.encode_pose(np.eye(4), sensor_id=1)
    with pytest.raises(syncscan.DecodeError):
        fuser.push_message(msg[:-8])
    with pytest.raises(TypeError, match="bytes"):
        fuser.push_message(12)
    with pytest.raises(TypeError, match="pump takes"):
        fuser.pump(object())
    # a ray table of another size than the image: the frame is dropped as bad_image
    table = syncscan.RangeModel.ray_table(np.zeros((4, 3), np.float32), np.ones((4, 3), np.float32))
    f = syncscan.Fuser(syncscan.FuserConfig(7, table, 1))
    f.push_pose(0, np.eye(4))
    f.push_pose(10, np.eye(4))
    f.push_range(np.ones((3, 3), np.float32), 5)
    assert f.poll() is None and f.stats["dropped"]["bad_image"] == 1


def test_config_object_and_end_of_stream(topic):
    range_topic, pose_topic = f"{topic}.range", f"{topic}.pose"
    config = syncscan.FuserConfig(7, model(), 1, translation(0.25), max_delay_ns=500 * MS, interpolation="cubic")
    assert config.range_sensor == 7 and config.interpolation == "cubic" and config.max_delay_ns == 500 * MS
    [(pose_id, local)] = config.pose_sources
    assert pose_id == 1 and local.shape == (4, 4) and local.dtype == np.float64
    assert repr(config).startswith("FuserConfig(range_sensor=7, model=RangeModel.pinhole(fx=4")
    fuser = syncscan.Fuser(config)
    assert fuser.config.range_sensor == 7 and not fuser.ended
    rw = syncscan.Writer(range_topic, slots=8, capacity=4096)
    pw = syncscan.Writer(pose_topic, slots=8, capacity=4096)
    rr, pr = syncscan.FifoReader(range_topic), syncscan.FifoReader(pose_topic)
    try:
        for k in range(2):
            pw.publish(syncscan.encode_pose(translation(float(k)), sensor_id=1, stamp_ns=k * 100 * MS))
        # a frame after the last pose: it waits for a bracketing pose that never comes
        rw.publish(syncscan.encode_range_image(np.ones((3, 3), np.float32), sensor_id=7, stamp_ns=150 * MS))
        assert fuser.pump(rr, pr) == 3 and not fuser.ended and fuser.pending == 1
        rw.close()
        assert fuser.pump(rr, pr) == 0 and not fuser.ended  # the pose writer is still alive
        pw.close()
        assert fuser.pump(rr, pr) == 0 and fuser.ended
        assert fuser.pending == 0 and fuser.stats["dropped"]["end_of_stream"] == 1
    finally:
        rr.close()
        pr.close()
        rw.close()
        pw.close()
