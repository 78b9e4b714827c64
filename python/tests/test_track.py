"""PoseTrack: interpolated lookup, errors, and reading a TUM trajectory."""

import numpy as np
import pytest

import syncscan


def translation(x):
    m = np.eye(4)
    m[0, 3] = x
    return m


def test_lookup_interpolates():
    track = syncscan.PoseTrack(sensor_id=1)
    track.push(10_000_000, translation(1.0))
    track.push(20_000_000, translation(2.0))
    assert len(track) == 2 and track.oldest_ns == 10_000_000 and track.newest_ns == 20_000_000
    got = track.lookup(15_000_000)
    np.testing.assert_allclose(got["pose"], translation(1.5), atol=1e-12)
    assert (got["before_ns"], got["after_ns"]) == (10_000_000, 20_000_000)


def test_lookup_errors_and_bad_input():
    track = syncscan.PoseTrack(max_gap_ns=5_000_000)
    track.push(10_000_000, translation(1.0))
    track.push(20_000_000, translation(2.0))
    with pytest.raises(syncscan.PoseLookupError):
        track.lookup(15_000_000)  # gap of 10 ms > 5 ms
    with pytest.raises(syncscan.PoseLookupError):
        track.lookup(30_000_000)  # not yet available; no extrapolation
    with pytest.raises(ValueError):
        track.push(1, np.eye(3))
    with pytest.raises(TypeError):
        track.push(1, np.eye(4, dtype=np.float32))
    with pytest.raises(ValueError):
        syncscan.PoseTrack(interpolation="quadratic")
    with pytest.raises(syncscan.ConfigError):
        syncscan.PoseTrack(max_samples=0)


def test_from_tum(tmp_path):
    path = tmp_path / "groundtruth.txt"
    path.write_text(
        "# timestamp tx ty tz qx qy qz qw\n"
        "1.00 0 0 0 0 0 0 1\n"
        "1.02 2 0 0 0 0 0 1\n"
    )
    track = syncscan.PoseTrack.from_tum(str(path), sensor_id=3)
    assert len(track) == 2
    np.testing.assert_allclose(track.lookup(1_010_000_000)["pose"], translation(1.0), atol=1e-9)
    with pytest.raises(syncscan.TumError):
        syncscan.PoseTrack.from_tum(str(tmp_path / "missing.txt"))


def test_from_tum_real_capture(tum):
    """The freiburg1_xyz ground truth (SYNCSCAN_TEST_DATA): a sample's own stamp looks up exactly."""
    path = tum / "groundtruth.txt"
    rows = [l.split() for l in path.read_text().splitlines() if l and not l.startswith("#")]
    track = syncscan.PoseTrack.from_tum(str(path))
    assert len(track) == len(rows)
    stamp, tx, ty, tz = rows[len(rows) // 2][:4]
    got = track.lookup(round(float(stamp) * 1e9))
    np.testing.assert_allclose(got["pose"][:3, 3], [float(tx), float(ty), float(tz)], atol=1e-6)
