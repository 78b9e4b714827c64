"""Writes `pushbroom.bag`: a simulated push-broom LaserScan with tf, for the `rosbag` driver
example (`examples/rosbag_laserscan.toml`) and its test.

A robot drives along +x at 0.3 m/s for 10 s (odom -> base_link on /tf at 50 Hz, with a slow
yaw wobble) past a wall and a box. Its scanner (frame `laser`, 0.5 m above base_link on
/tf_static) scans the vertical y-z plane of the base: 181 beams over 270 degrees at 20 Hz,
ranges by exact ray casting against the ground (z = 0), a wall (y = +1.5 m) and a box
(x 1.2..1.8 m, y 0.7..1.1 m, z 0..0.6 m, between the robot and the wall, in the scan's
270-degree field of view), with 5 mm Gaussian noise (seeded), beams beyond
8 m or missing everything reported as +inf. The laser's header stamps lag its record time by
30 ms (a skewed clock, for the clock stamper). Written with `rosbags` (PyPI) as a ROS 1 bag.

    python3 make_pushbroom.py [OUT.bag]
"""
import math
import sys

import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

T0 = 1_700_000_000_000_000_000
SECONDS = 10.0
SPEED = 0.3
LASER_Z = 0.5
N_BEAMS = 181
ANGLE_MIN = -0.75 * math.pi
ANGLE_INC = 1.5 * math.pi / (N_BEAMS - 1)
RANGE_MAX = 8.0
SKEW_NS = 30_000_000


def yaw_of(t):
    return 0.05 * math.sin(2 * math.pi * t / 5.0)


def base_pose(t):
    """odom_T_base: position and yaw at time t (s)."""
    return np.array([SPEED * t, 0.0, 0.0]), yaw_of(t)


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


# Laser axes in base_link: laser x = base +y, laser y = base +z, laser z = base +x.
R_BASE_LASER = np.array([[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0]])


def quat_of(r):
    """(x, y, z, w) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return x, y, z, w


def cast(o, d):
    """Nearest hit distance of the ray o + s d (s > 0) with the scene, or inf."""
    best = math.inf
    if d[2] < -1e-9:  # ground
        best = min(best, -o[2] / d[2])
    if d[1] > 1e-9:  # wall y = 1.5, z in [0, 2]
        s = (1.5 - o[1]) / d[1]
        if 0 <= o[2] + s * d[2] <= 2.0:
            best = min(best, s)
    lo, hi = np.array([1.2, 0.7, 0.0]), np.array([1.8, 1.1, 0.6])  # box, slab method
    t0, t1 = 0.0, math.inf
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if not lo[k] <= o[k] <= hi[k]:
                t0, t1 = 1.0, 0.0
                break
        else:
            a, b = (lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if t0 <= t1 and t0 > 0:
        best = min(best, t0)
    return best


def main(out):
    ts = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    LaserScan = ts.types["sensor_msgs/msg/LaserScan"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    TFMessage = ts.types["tf2_msgs/msg/TFMessage"]
    TS = ts.types["geometry_msgs/msg/TransformStamped"]
    Transform = ts.types["geometry_msgs/msg/Transform"]
    Vec3 = ts.types["geometry_msgs/msg/Vector3"]
    Quat = ts.types["geometry_msgs/msg/Quaternion"]
    rng = np.random.default_rng(18)

    def stamp(ns):
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def tfs(ns, parent, child, p, q):
        return TS(header=Header(seq=0, stamp=stamp(ns), frame_id=parent), child_frame_id=child,
                  transform=Transform(translation=Vec3(x=p[0], y=p[1], z=p[2]),
                                      rotation=Quat(x=q[0], y=q[1], z=q[2], w=q[3])))

    events = []
    q_bl = quat_of(R_BASE_LASER)
    events.append((T0, "/tf_static", TFMessage(transforms=[tfs(T0, "base_link", "laser", (0, 0, LASER_Z), q_bl)])))
    for k in range(int(SECONDS * 50) + 1):
        t = k / 50
        ns = T0 + int(t * 1e9)
        p, yaw = base_pose(t)
        q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        events.append((ns, "/tf", TFMessage(transforms=[tfs(ns, "odom", "base_link", p, q)])))
    for k in range(int(SECONDS * 20)):
        t = k / 20 + 0.01
        ns = T0 + int(t * 1e9)
        p, yaw = base_pose(t)
        r_odom_laser = rot_z(yaw) @ R_BASE_LASER
        o = p + rot_z(yaw) @ np.array([0, 0, LASER_Z])
        ranges = np.empty(N_BEAMS, dtype=np.float32)
        for j in range(N_BEAMS):
            a = ANGLE_MIN + j * ANGLE_INC
            d = r_odom_laser @ np.array([math.cos(a), math.sin(a), 0.0])
            r = cast(o, d)
            r = r + rng.normal(0, 0.005) if r <= RANGE_MAX else math.inf
            ranges[j] = r
        msg = LaserScan(header=Header(seq=k, stamp=stamp(ns - SKEW_NS), frame_id="laser"),
                        angle_min=ANGLE_MIN, angle_max=ANGLE_MIN + (N_BEAMS - 1) * ANGLE_INC,
                        angle_increment=ANGLE_INC, time_increment=0.0, scan_time=0.05,
                        range_min=0.05, range_max=RANGE_MAX, ranges=ranges,
                        intensities=np.zeros(0, dtype=np.float32))
        events.append((ns, "/scan", msg))
    events.sort(key=lambda e: e[0])
    with Writer(out) as w:
        conns = {}
        for topic, ty in [("/tf_static", "tf2_msgs/msg/TFMessage"), ("/tf", "tf2_msgs/msg/TFMessage"),
                          ("/scan", "sensor_msgs/msg/LaserScan")]:
            conns[topic] = w.add_connection(topic, ty, typestore=ts, latching=1 if topic == "/tf_static" else None)
        for ns, topic, msg in events:
            w.write(conns[topic], ns, ts.serialize_ros1(msg, conns[topic].msgtype))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "pushbroom.bag")
