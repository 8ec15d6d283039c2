"""The twin's three nodes with the package's parameter file, for machines with ROS 2.

    ros2 launch lce_car_ros twin.launch.py
    ros2 launch lce_car_ros twin.launch.py params_file:=/path/to/params.yaml
    ros2 launch lce_car_ros twin.launch.py namespace:=car1
    ros2 launch lce_car_ros twin.launch.py record:=true bag:=runs/launched
    ros2 launch lce_car_ros twin.launch.py respawn:=false

Arguments: ``params_file`` (a ROS 2 parameter file for the nodes; default the package's
``config/default.yaml``), ``namespace`` (moves every name of the twin: ``car1`` gives
``/car1/odom``, ``/car1/vehicle_odometry``, ``/car1/sim_control/step_simulation``; default none),
``record`` (``true`` also starts the recorder; default ``false``), ``bag`` (the recorder's bag
directory, which must not exist; default ``runs/<UTC time>``) and ``respawn`` (``true``: a twin node
whose process dies is started again after 1 s, at most ``RESPAWN_MAX_RETRIES`` times, as
``lce-car sim --processes`` does; it rejoins from its peers' snapshot; default ``true``).
The launched recorder writes every twin topic; the scene topics (/tf, /lce_car/markers), which need the run's parameters
(``parameters_json``), are recorded by ``lce-car sim --processes --bag DIR``.

Each node runs as its own process (``ros2 run lce_car_ros <executable>``) and they step in
lockstep over DDS, as ``lce-car sim --processes`` does, but without sim's status line. The
simulator-control services are served by the node ``sim_control`` in vehicle_odometry's process
(``/sim_control/step_simulation`` and so on, under the namespace): it ignores the process's
global remaps, so the ``-r __node:=vehicle_odometry`` that launch_ros passes renames
vehicle_odometry only. ``launch`` is not installable from PyPI, so this file is checked for
structure here (test/test_launch.py), and each executable is run there with the exact arguments
launch_ros builds for it (``--ros-args -r __node:=NAME [-r __ns:=/NS] --params-file FILE``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

PACKAGE = "lce_car_ros"
TWIN_NODES = ("light_source", "lce_engine", "vehicle_odometry")
RECORDER = "recorder"
RESPAWN_DELAY_S = 1.0
RESPAWN_MAX_RETRIES = 3


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory(PACKAGE), "config", "default.yaml")
    params_file = LaunchConfiguration("params_file")
    namespace = LaunchConfiguration("namespace")
    record = LaunchConfiguration("record")
    bag = LaunchConfiguration("bag")
    respawn = LaunchConfiguration("respawn")
    arguments = [
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS 2 parameter file for the three nodes"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of every node, topic and service of the twin (e.g. car1)"),
        DeclareLaunchArgument("record", default_value="false", choices=["true", "false"],
                              description="also start the recorder (an MCAP bag of every twin topic)"),
        DeclareLaunchArgument("bag", default_value="",
                              description="the recorder's bag directory (must not exist); empty: runs/<UTC time>"),
        DeclareLaunchArgument("respawn", default_value="true", choices=["true", "false"],
                              description="start a twin node again if its process dies (it rejoins from a snapshot)"),
    ]
    twin = [
        Node(package=PACKAGE, executable=name, name=name, namespace=namespace,
             parameters=[params_file], output="screen",
             respawn=respawn, respawn_delay=RESPAWN_DELAY_S, respawn_max_retries=RESPAWN_MAX_RETRIES)
        for name in TWIN_NODES
    ]
    recorder = Node(package=PACKAGE, executable=RECORDER, name=RECORDER, namespace=namespace,
                    parameters=[{"bag": ParameterValue(bag, value_type=str)}], output="screen",
                    condition=IfCondition(record))
    return LaunchDescription([*arguments, *twin, recorder])
