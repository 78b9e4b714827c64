"""Map a range image to 3D points with every RangeModel, in the sensor and the world frame.

    python python/examples/map_points.py
"""

import numpy as np

import syncscan


def main() -> None:
    world_t_sensor = np.eye(4)
    world_t_sensor[:3, 3] = [0.5, 0.0, 1.0]
    models = {
        "pinhole (ToF, z-depth)": (syncscan.RangeModel.pinhole(60.0, 60.0, 31.5, 23.5, z_depth=True), (48, 64)),
        "polar (laser scanner)": (syncscan.RangeModel.polar(-np.pi / 2, np.pi / 180), (1, 181)),
        "light plane (stripe profiler)": (syncscan.RangeModel.light_plane(800.0, 320.0, [0.0, -1.0, 1.0], 0.2), (1, 640)),
    }
    pin, shape = models["pinhole (ToF, z-depth)"]
    models["ray table (generic)"] = (pin.to_ray_table(*shape), shape)
    for name, (model, (nu, nv)) in models.items():
        ranges = np.full((nu, nv), 1.5, np.float32)
        ranges[0, 0] = np.nan                                   # no return: left out
        local = model.map_to_sensor(ranges)
        world = model.map_to_world(ranges, world_t_sensor)
        print(f"{name:32s} {nu}x{nv} cells -> {len(local)} points; first world point {world[0]}")
    # A stream's SensorInfo carries the model and local_T_sensor, and maps with both:
    info = syncscan.SensorInfo(1, "tof", "range", model=pin, nu=48, nv=64)
    decoded = syncscan.SensorInfo.decode(info.encode())
    print(decoded, decoded.map_to_world(np.ones((48, 64), np.float32), world_t_sensor).shape)


if __name__ == "__main__":
    main()
