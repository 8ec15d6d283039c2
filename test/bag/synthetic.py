"""Synthetic messages of the twin's standard types, serialized to CDR without ROS (rosbags)."""

from __future__ import annotations

from typing import Any

from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_JAZZY)

# Every type the twin publishes (lce_car_ros.nodes.topics.TOPICS; a ROS test checks the match).
TYPES = (
    "rosgraph_msgs/msg/Clock",
    "sensor_msgs/msg/JointState",
    "nav_msgs/msg/Odometry",
    "std_msgs/msg/Float64MultiArray",
    "sensor_msgs/msg/Temperature",
    "geometry_msgs/msg/WrenchStamped",
    "diagnostic_msgs/msg/DiagnosticArray",
    "rcl_interfaces/msg/ParameterEvent",
)


def _cls(name: str) -> Any:
    return STORE.types[name]


def stamp(k: int) -> Any:
    return _cls("builtin_interfaces/msg/Time")(sec=k // 10, nanosec=(k % 10) * 100_000_000)


def header(k: int, frame: str = "base_link") -> Any:
    return _cls("std_msgs/msg/Header")(stamp=stamp(k), frame_id=frame)


def make(type_name: str, k: int) -> Any:  # noqa: PLR0911 - one branch per type
    """A message of ``type_name`` whose content depends on ``k`` (stamp k × 0.1 s)."""
    import numpy as np

    c = _cls
    if type_name == "rosgraph_msgs/msg/Clock":
        return c(type_name)(clock=stamp(k))
    if type_name == "sensor_msgs/msg/JointState":
        return c(type_name)(header=header(k), name=["wheel"], position=np.array([0.1 * k]),
                            velocity=np.array([1.0 + k]), effort=np.array([-0.5 * k]))
    if type_name == "nav_msgs/msg/Odometry":
        g = "geometry_msgs/msg/"
        pose = c(g + "PoseWithCovariance")(
            pose=c(g + "Pose")(position=c(g + "Point")(x=0.01 * k, y=0.0, z=0.0),
                               orientation=c(g + "Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36))
        v3 = c(g + "Vector3")
        twist = c(g + "TwistWithCovariance")(twist=c(g + "Twist")(linear=v3(x=0.2 * k, y=0.0, z=0.0),
                                                                  angular=v3(x=0.0, y=float(k), z=0.0)),
                                              covariance=np.zeros(36))
        return c(type_name)(header=header(k, "odom"), child_frame_id="base_link", pose=pose, twist=twist)
    if type_name == "std_msgs/msg/Float64MultiArray":
        layout = c("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0)
        return c(type_name)(layout=layout, data=np.array([float(k), 0.1 * k, 3.0 * k, -1.5]))
    if type_name == "sensor_msgs/msg/Temperature":
        return c(type_name)(header=header(k, f"tube_{k % 2}"), temperature=20.0 + k, variance=0.0)
    if type_name == "geometry_msgs/msg/WrenchStamped":
        g = "geometry_msgs/msg/"
        v3 = c(g + "Vector3")
        return c(type_name)(header=header(k), wrench=c(g + "Wrench")(force=v3(x=0.0, y=0.0, z=0.0),
                                                                      torque=v3(x=0.0, y=0.0, z=1e-4 * k)))
    if type_name == "diagnostic_msgs/msg/DiagnosticArray":
        d = "diagnostic_msgs/msg/"
        status = c(d + "DiagnosticStatus")(level=b"\x00"[0], name="lce_car/twin", message=f"step {k}",
                                            hardware_id="", values=[c(d + "KeyValue")(key="k", value=str(k))])
        return c(type_name)(header=header(k), status=[status])
    if type_name == "rcl_interfaces/msg/ParameterEvent":
        r = "rcl_interfaces/msg/"
        value = c(r + "ParameterValue")(
            type=3, bool_value=False, integer_value=0, double_value=float(k), string_value="",
            byte_array_value=np.zeros(0, dtype=np.uint8), bool_array_value=np.zeros(0, dtype=bool),
            integer_array_value=np.zeros(0, dtype=np.int64), double_array_value=np.zeros(0),
            string_array_value=[])
        return c(type_name)(stamp=stamp(k), node="/lce_engine", new_parameters=[],
                            changed_parameters=[c(r + "Parameter")(name="damping", value=value)],
                            deleted_parameters=[])
    raise KeyError(type_name)


def cdr(type_name: str, k: int) -> bytes:
    return bytes(STORE.serialize_cdr(make(type_name, k), type_name))


def stamp_ns(k: int) -> int:
    return k * 100_000_000
