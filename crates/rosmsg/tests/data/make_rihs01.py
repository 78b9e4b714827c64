#!/usr/bin/env python3
"""RIHS01 type hashes as the `rosbags` library (PyPI) computes them, for the rosmsg test.

usage: python make_rihs01.py > rihs01_rosbags.json
Types from rosbags' ROS 2 Humble typestore; velodyne_msgs (not in it) registered from the
.msg text of ros-drivers/velodyne (BSD).
"""
import json

from rosbags.typesys import Stores, get_typestore, get_types_from_msg

TYPES = [
    "builtin_interfaces/msg/Time", "std_msgs/msg/Header", "geometry_msgs/msg/Vector3",
    "geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion", "geometry_msgs/msg/Pose",
    "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Transform",
    "geometry_msgs/msg/TransformStamped", "geometry_msgs/msg/PoseWithCovariance",
    "geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistWithCovariance", "nav_msgs/msg/Odometry",
    "tf2_msgs/msg/TFMessage", "sensor_msgs/msg/LaserScan", "sensor_msgs/msg/PointField",
    "sensor_msgs/msg/PointCloud2", "sensor_msgs/msg/Image", "sensor_msgs/msg/RegionOfInterest",
    "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Imu", "sensor_msgs/msg/NavSatStatus",
    "sensor_msgs/msg/NavSatFix", "velodyne_msgs/msg/VelodynePacket", "velodyne_msgs/msg/VelodyneScan",
]

ts = get_typestore(Stores.ROS2_HUMBLE)
extra = {}
extra.update(get_types_from_msg("builtin_interfaces/Time stamp\nuint8[1206] data\n", "velodyne_msgs/msg/VelodynePacket"))
extra.update(get_types_from_msg("std_msgs/Header header\nVelodynePacket[] packets\n", "velodyne_msgs/msg/VelodyneScan"))
ts.register(extra)
print(json.dumps({t: ts.hash_rihs01(t) for t in TYPES}, indent=1))
