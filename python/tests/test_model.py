"""RangeModel (every variant), CameraModel and SensorInfo: mapping to points, wire round trips,
the companion buffer `<topic>.info`, and bad input."""

import math

import numpy as np
import pytest

import syncscan


def rigid(yaw=0.3, t=(1.0, -2.0, 0.5)):
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:3, 3] = t
    return m


def transform(m, pts):
    return pts @ m[:3, :3].T + m[:3, 3]


def test_pinhole_matches_the_formula():
    fx, fy, cx, cy = 50.0, 40.0, 3.5, 2.0
    rng = np.random.default_rng(3)
    ranges = rng.uniform(0.5, 3.0, (5, 8)).astype(np.float32)
    ranges[1, 2] = np.nan
    ranges[3, 4] = 0.0
    ranges[4, 7] = np.inf
    i, j = np.mgrid[0:5, 0:8]
    ray = np.stack([(j - cx) / fx, (i - cy) / fy, np.ones_like(i, float)], axis=-1)
    valid = np.isfinite(ranges) & (ranges > 0)
    for z_depth in (True, False):
        model = syncscan.RangeModel.pinhole(fx, fy, cx, cy, z_depth=z_depth)
        assert model.kind == "pinhole" and model.z_depth == z_depth
        pts = model.map_to_sensor(ranges)
        assert pts.dtype == np.float32 and pts.shape == (valid.sum(), 3)
        scale = ranges if z_depth else ranges / np.linalg.norm(ray, axis=-1)
        expect = (ray * scale[..., None])[valid]
        np.testing.assert_allclose(pts, expect, rtol=1e-5, atol=1e-5)
        world = model.map_to_world(ranges, rigid())
        np.testing.assert_allclose(world, transform(rigid(), expect), rtol=1e-5, atol=1e-4)


def test_polar_light_plane_and_ray_table():
    polar = syncscan.RangeModel.polar(-0.5, 0.1)
    ranges = np.full((2, 5), 2.0, np.float32)
    pts = polar.map_to_sensor(ranges)
    a = -0.5 + 0.1 * np.arange(10)
    np.testing.assert_allclose(pts, np.stack([2 * np.cos(a), 2 * np.sin(a), 0 * a], -1), atol=1e-5)
    assert polar.params == {"angle0": -0.5, "step": 0.1}

    lp = syncscan.RangeModel.light_plane(100.0, 10.0, [0.0, -1.0, 1.0], 0.3)
    pts = lp.map_to_sensor(np.full((1, 20), 0.4, np.float32))
    assert pts.shape == (20, 3)
    # every point lies on the laser plane and on its column's plane of rays
    np.testing.assert_allclose(pts @ np.array([0.0, -1.0, 1.0]), 0.3, atol=1e-5)
    np.testing.assert_allclose(pts[:, 0], (np.arange(20) - 10.0) / 100.0 * pts[:, 2], atol=1e-5)

    pin = syncscan.RangeModel.pinhole(5.0, 5.0, 1.0, 1.0, z_depth=True)
    table = pin.to_ray_table(3, 3)
    assert table.kind == "ray_table" and table.z_depth
    r = np.linspace(1, 2, 9, dtype=np.float32).reshape(3, 3)
    np.testing.assert_allclose(table.map_to_sensor(r), pin.map_to_sensor(r), atol=1e-5)
    origins = np.zeros((9, 3), np.float32)
    dirs = np.tile(np.array([[0, 0, 1]], np.float32), (9, 1))
    own = syncscan.RangeModel.ray_table(origins + 1.0, dirs)
    np.testing.assert_allclose(own.map_to_sensor(r), np.c_[np.ones(9), np.ones(9), 1 + r.ravel()], atol=1e-6)
    np.testing.assert_array_equal(own.params["dirs"], dirs)
    assert own.ray(0, 0, 3) == ((1.0, 1.0, 1.0), (0.0, 0.0, 1.0)) or own.ray(0, 0, 3) == ([1.0, 1.0, 1.0], [0.0, 0.0, 1.0])


def test_map_to_world_via_and_entry_views(topic):
    model = syncscan.RangeModel.pinhole(10.0, 10.0, 2.0, 2.0, z_depth=True)
    ranges = np.full((4, 4), 1.5, np.float32)
    wl, ls = rigid(0.2, (1, 0, 0)), rigid(-0.4, (0, 0.1, 0.2))
    np.testing.assert_allclose(
        model.map_to_world_via(ranges, wl, ls), model.map_to_world(ranges, wl @ ls), atol=1e-5
    )
    # a zero-copy entry view (read-only, shared memory) maps directly
    with syncscan.Writer(topic, slots=2, capacity=1024) as w:
        r = syncscan.LatestReader(topic)
        w.publish(syncscan.encode_range_image(ranges, sensor_id=4))
        with r.wait_newer(5.0) as entry:
            msg = entry.message()
            assert not msg["array"].flags.writeable
            np.testing.assert_array_equal(model.map_to_sensor(msg["array"]), model.map_to_sensor(ranges))
            del msg


def test_mapping_bad_input():
    model = syncscan.RangeModel.pinhole(10.0, 10.0, 2.0, 2.0)
    with pytest.raises(TypeError, match="float32"):
        model.map_to_sensor(np.ones((3, 3)))
    with pytest.raises(ValueError, match="2-D"):
        model.map_to_sensor(np.ones(9, np.float32))
    with pytest.raises(ValueError, match="contiguous"):
        model.map_to_sensor(np.ones((4, 4), np.float32)[:, ::2])
    with pytest.raises(ValueError, match="4x4"):
        model.map_to_world(np.ones((3, 3), np.float32), np.eye(3))
    with pytest.raises(ValueError):
        model.map_to_world(np.ones((3, 3), np.float32), np.eye(4) * 2.0)  # not rigid
    with pytest.raises(TypeError):
        model.map_to_world(np.ones((3, 3), np.float32), np.eye(4, dtype=np.float32))
    with pytest.raises(ValueError, match="focal"):
        syncscan.RangeModel.pinhole(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        syncscan.RangeModel.polar(float("nan"), 0.1)
    with pytest.raises(ValueError, match="normal"):
        syncscan.RangeModel.light_plane(100.0, 10.0, [0.0, 0.0, 0.0], 0.3)
    with pytest.raises(ValueError, match="3 values"):
        syncscan.RangeModel.light_plane(100.0, 10.0, [0.0, 1.0], 0.3)
    table = syncscan.RangeModel.ray_table(np.zeros((4, 3), np.float32), np.ones((4, 3), np.float32))
    with pytest.raises(ValueError, match="ray table"):
        table.map_to_sensor(np.ones((3, 3), np.float32))
    with pytest.raises(ValueError, match="origins"):
        syncscan.RangeModel.ray_table(np.zeros((4, 3), np.float32), np.ones((5, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        syncscan.RangeModel.ray_table(np.zeros((4, 2), np.float32), np.ones((4, 2), np.float32))


def infos():
    pin = syncscan.RangeModel.pinhole(5.0, 5.0, 1.0, 1.0, z_depth=True)
    return [
        syncscan.SensorInfo(1, "tof", "range", sync="unsynced", latency_ns=1200, local_t_sensor=rigid(),
                            model=pin, nu=3, nv=3),
        syncscan.SensorInfo(2, "lrs", "range", model=syncscan.RangeModel.polar(0.0, 0.01), nu=1, nv=181),
        syncscan.SensorInfo(3, "lsp", "range", sync="s_synced",
                            model=syncscan.RangeModel.light_plane(800.0, 320.0, [0, -1, 1], 0.2), nu=1, nv=640),
        syncscan.SensorInfo(4, "table", "range", model=pin.to_ray_table(3, 3), nu=3, nv=3),
        syncscan.SensorInfo(5, "rgb", "image", model=syncscan.CameraModel(320, 240, 260.0, 260.0, 160.0, 120.0)),
        syncscan.SensorInfo(6, "tracker", "pose"),
    ]


def test_sensor_info_round_trips():
    for info in infos():
        msg = info.encode(sequence=3, stamp_ns=9)
        back = syncscan.SensorInfo.decode(msg)
        assert back == info, (back, info)
        d = syncscan.decode_message(msg)
        assert d["type"] == "sensor_info" and d["sensor_id"] == info.id and d["sequence"] == 3
    tof = infos()[0]
    assert (tof.name, tof.kind, tof.sync, tof.latency_ns, tof.nu, tof.nv) == ("tof", "range", "unsynced", 1200, 3, 3)
    np.testing.assert_allclose(tof.local_t_sensor, rigid())
    assert tof.model == syncscan.RangeModel.pinhole(5.0, 5.0, 1.0, 1.0, z_depth=True)
    cam = infos()[4].model
    assert isinstance(cam, syncscan.CameraModel) and cam.width == 320 and cam.project([0, 0, 1]) == (160.0, 120.0)
    assert infos()[5].model is None and infos()[5].nu is None
    # mapping through the info uses its model and local_T_sensor
    r = np.full((3, 3), 1.0, np.float32)
    wl = rigid(0.5, (0, 0, 1))
    np.testing.assert_allclose(tof.map_to_world(r, wl), tof.model.map_to_world(r, wl @ rigid()), atol=1e-5)
    np.testing.assert_allclose(tof.map_to_sensor(r), tof.model.map_to_sensor(r))


def test_sensor_info_bad_input():
    pin = syncscan.RangeModel.pinhole(5.0, 5.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="255"):
        syncscan.SensorInfo(1, "x" * 256, "range")
    with pytest.raises(ValueError, match="kind"):
        syncscan.SensorInfo(1, "x", "lidar")
    with pytest.raises(ValueError, match="sync"):
        syncscan.SensorInfo(1, "x", "pose", sync="gps")
    with pytest.raises(ValueError, match="nu and nv"):
        syncscan.SensorInfo(1, "x", "range", model=pin)
    with pytest.raises(TypeError, match="RangeModel"):
        syncscan.SensorInfo(1, "x", "range", model={"fx": 1})
    with pytest.raises(ValueError, match="ray table"):
        syncscan.SensorInfo(1, "x", "range", model=pin.to_ray_table(2, 2), nu=3, nv=3)
    with pytest.raises(ValueError):
        syncscan.SensorInfo(1, "x", "pose", local_t_sensor=np.ones((4, 4)))
    with pytest.raises(syncscan.DecodeError, match="sensor_info"):
        syncscan.SensorInfo.decode(syncscan.encode_pose(np.eye(4)))
    msg = infos()[0].encode()
    with pytest.raises(syncscan.DecodeError):
        syncscan.SensorInfo.decode(msg[: len(msg) - 10])
    with pytest.raises(syncscan.DecodeError):
        syncscan.SensorInfo.decode(b"\x00" * 64)
    with pytest.raises(ValueError, match="no range model"):
        infos()[5].map_to_sensor(np.ones((3, 3), np.float32))
    with pytest.raises(ValueError, match="grid"):
        infos()[0].map_to_sensor(np.ones((4, 3), np.float32))
    with pytest.raises(ValueError, match="camera"):
        syncscan.CameraModel(10, 10, 0.0, 1.0, 0.0, 0.0)


def test_sensor_info_read_from_companion_buffer(topic):
    info = infos()[0]
    with syncscan.Writer(f"{topic}.info", slots=2, capacity=4096) as w:
        w.publish(info.encode())
        assert syncscan.SensorInfo.read(topic, timeout=2.0) == info
        assert syncscan.SensorInfo.read(f"{topic}.info", timeout=2.0) == info
    try:
        import os
        os.unlink(syncscan.segment_path(f"{topic}.info"))
    except FileNotFoundError:
        pass
    with pytest.raises(syncscan.SegmentOpenError):
        syncscan.SensorInfo.read(f"{topic}-missing", timeout=0.2)
    with pytest.raises(ValueError, match="timeout"):
        syncscan.SensorInfo.read(topic, timeout=-1.0)


def test_sensor_info_read_empty_and_wrong(topic):
    with syncscan.Writer(f"{topic}.info", slots=2, capacity=4096) as w:
        with pytest.raises(syncscan.SegmentOpenError, match="no sensor info"):
            syncscan.SensorInfo.read(topic, timeout=0.3)
        w.publish(syncscan.encode_bytes(b"not an info"))
        with pytest.raises(syncscan.DecodeError, match="sensor_info"):
            syncscan.SensorInfo.read(topic, timeout=1.0)


def test_sensor_info_read_releases_the_gil(topic):
    import threading

    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(1)
            stop.wait(0.01)

    t = threading.Thread(target=count)
    t.start()
    try:
        with pytest.raises(syncscan.SegmentOpenError):
            syncscan.SensorInfo.read(f"{topic}-never", timeout=0.5)
        during = len(ticks)
    finally:
        stop.set()
        t.join()
    assert during >= 10, f"the other thread ran only {during} times during a 0.5 s wait"
