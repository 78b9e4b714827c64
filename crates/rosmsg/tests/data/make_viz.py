"""Makes `viz_rosbags.json`: what the `rosbags` library (ROS 2 Jazzy type store) gives for the
visualization types of `syncscan_rosmsg::viz`: RIHS01 hashes, and the CDR bytes of one
`visualization_msgs/msg/Marker` (the values are those built in `tests/viz.rs`).

Run: `pip install rosbags numpy && python make_viz.py > viz_rosbags.json`.
"""
import json

import numpy as np
from rosbags.typesys import Stores, get_typestore

ts = get_typestore(Stores.ROS2_JAZZY)
TYPES = [
    "std_msgs/msg/ColorRGBA",
    "sensor_msgs/msg/CompressedImage",
    "visualization_msgs/msg/UVCoordinate",
    "visualization_msgs/msg/MeshFile",
    "visualization_msgs/msg/Marker",
]
T = ts.types
Header, Time, Duration = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"], T["builtin_interfaces/msg/Duration"]
Pose, Point, Quat, Vec3 = (T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"],
                           T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"])
Color, Marker = T["std_msgs/msg/ColorRGBA"], T["visualization_msgs/msg/Marker"]
marker = Marker(
    header=Header(stamp=Time(sec=1700000000, nanosec=123456789), frame_id="world"),
    ns="mesh", id=1049601, type=11, action=0,
    pose=Pose(position=Point(x=0.0, y=0.0, z=0.0), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
    scale=Vec3(x=1.0, y=1.0, z=1.0), color=Color(r=1.0, g=1.0, b=1.0, a=1.0),
    lifetime=Duration(sec=0, nanosec=0), frame_locked=False,
    points=[Point(x=0.5, y=-1.25, z=2.0), Point(x=1.0, y=0.0, z=0.0), Point(x=0.0, y=1.0, z=0.0)],
    colors=[Color(r=1.0, g=0.5, b=0.25, a=1.0)] * 3,
    texture_resource="", texture=T["sensor_msgs/msg/CompressedImage"](
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id=""), format="", data=np.zeros(0, np.uint8)),
    uv_coordinates=[], text="", mesh_resource="",
    mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
    mesh_use_embedded_materials=False,
)
print(json.dumps({
    "rihs01": {t: ts.hash_rihs01(t) for t in TYPES},
    "marker_cdr_hex": bytes(ts.serialize_cdr(marker, "visualization_msgs/msg/Marker")).hex(),
}, indent=1, sort_keys=True))
