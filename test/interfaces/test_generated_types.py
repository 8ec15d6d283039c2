"""The interface packages built from interfaces/: importable by a node, serialisable, usable over DDS."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

# The RIHS01 type hashes of the upstream Jazzy definitions (ros2/geometry2 tf2_msgs 0.36.4,
# ros-simulation/simulation_interfaces jazzy 1.5.1, commit a3c60ff), computed by rosidl from their sources: the
# types built here must be the same types, so that ROS 2 tools and simulators interoperate.
UPSTREAM_HASHES = {
    "simulation_interfaces/msg/Bounds":
        "RIHS01_e8624fe51f0f5548197542697d924c5699ac7198f1e4c68e50c3ca2af73f5b3f",
    "simulation_interfaces/msg/EntityCategory":
        "RIHS01_43bdf7933fddf75f6970f7a8fe7078524355d821d390b3954bb46ac36c03dfe1",
    "simulation_interfaces/msg/EntityFilters":
        "RIHS01_8e7b12e8ea062f14c55de4877221fe1b7cd9749665a7ad8a4ab855fc4b148303",
    "simulation_interfaces/msg/EntityInfo":
        "RIHS01_3b9a2e7fa00f9a59d325b6e47904044c421561a385682027c7fc06c359806319",
    "simulation_interfaces/msg/EntityState":
        "RIHS01_2e0464a85eb80a939025075d6c20761eca6a4cb9d6baf2c0ba373467c8b598d0",
    "simulation_interfaces/msg/TagsFilter":
        "RIHS01_5c3efc51e8ed04c266c09cb4691ec95b964cd410558e01d8c83646b038826b45",
    "simulation_interfaces/srv/GetEntities":
        "RIHS01_cb90004c48cd50f37732fb008e22c34c261dd680a723bf0f85d8437ea4498bf7",
    "simulation_interfaces/srv/GetEntitiesStates":
        "RIHS01_0a76170d0c1c90e1eaf805cfab78ea801d1f82df309a28c1f0fae4b570f19754",
    "simulation_interfaces/srv/GetEntityInfo":
        "RIHS01_953b7ab6bfc35063f5c9a72463c6ce489baa10249a7fa510926d342a34b0d29e",
    "simulation_interfaces/srv/GetEntityState":
        "RIHS01_749c91f2a2353d98367b64f2995a0f5842ce92a08ec1ffb3e185540a91557fb5",
    "simulation_interfaces/srv/SetEntityState":
        "RIHS01_ca210e7d2b66629ae133c8e1edf5246e618106d75c78ed0556c0e7a33c59ee5e",
    "simulation_interfaces/action/SimulateSteps":
        "RIHS01_f0837c898e1219cd73bf4c041feab41e8c533e8e1057e982744dba7b093467eb",
    "simulation_interfaces/msg/Result":
        "RIHS01_cf43a306adff3337a0a47143d8f5689933bc70a30478f13b077dc1fe3bc5ad17",
    "simulation_interfaces/msg/SimulationState":
        "RIHS01_bb9f87ccdd98fba113052a512d9801e84ce732d0a2b3c2b0cb281828de36e415",
    "simulation_interfaces/msg/SimulatorFeatures":
        "RIHS01_8b101c8529bc0ea3dcf056078254768f39832b9ef0adaf93bd5cea96c0de3305",
    "simulation_interfaces/srv/GetSimulationState":
        "RIHS01_3362dcebee4b1afebbf9c4beee5c79c1455385aded62092a892d61fde8644f30",
    "simulation_interfaces/srv/GetSimulatorFeatures":
        "RIHS01_abb9439c8cf196722a469fb6c68b44b484f198c2a1356ac38849a29c2a20a794",
    "simulation_interfaces/srv/ResetSimulation":
        "RIHS01_4ce285d7ff9b8ac70dcc95161f32bf54c05a6f4b13427990e41ab40c36c39646",
    "simulation_interfaces/srv/SetSimulationState":
        "RIHS01_a868b916dce49974f637ba252141258c4b07b0c06858b88af560e3eb6bfbcb30",
    "simulation_interfaces/srv/StepSimulation":
        "RIHS01_913fe0653690ce6bf8f09f316e6a626747012e9fca31e26719910d417aa8565c",
    "tf2_msgs/msg/TF2Error":
        "RIHS01_db2485e7d6a0ec75bf087e058ee45df682acc3a621ca7780503d10aac141809a",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
}

# Run by a fresh interpreter: imports every type, loads its C type support, reads its type hash
# from the package's share directory (found through the ament index), prints them as JSON.
IMPORT_CHILD = """
import importlib, json, sys
from ament_index_python.packages import get_package_share_directory
from rclpy.type_support import check_for_type_support
out = {}
for name in sys.argv[1:]:
    package, kind, type_name = name.split("/")
    cls = getattr(importlib.import_module(f"{package}.{kind}"), type_name)
    check_for_type_support(cls)
    with open(f"{get_package_share_directory(package)}/{kind}/{type_name}.json", encoding="utf-8") as fh:
        out[name] = json.load(fh)["type_hashes"][0]["hash_string"]
print(json.dumps(out))
"""

LISTENER_CHILD = """
import json, sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage
rclpy.init()
node = Node("tf_listener")
got = []
reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(TFMessage, "tf_probe", got.append, reliable)
print("ready", flush=True)
while not got and rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
msg = got[0]
print(json.dumps([[t.header.frame_id, t.child_frame_id, t.header.stamp.sec, t.header.stamp.nanosec,
                   t.transform.translation.x, t.transform.rotation.z, t.transform.rotation.w]
                  for t in msg.transforms]), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


def node_environment(prefix: Path) -> dict[str, str]:
    """The environment ``ros2 run`` gives a node of this prefix: the user's, with the ament index set,
    and the library path left to the wheels' bootstrapper."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE", "PYTHONPATH")}
    env["AMENT_PREFIX_PATH"] = str(prefix)
    return env


def test_generated_types_import_in_a_nodes_environment(interfaces: Path, tmp_path: Path) -> None:
    done = subprocess.run([str(interfaces / "bin" / "python3"), "-c", IMPORT_CHILD, *UPSTREAM_HASHES],
                          env=node_environment(interfaces), cwd=tmp_path, capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout) == UPSTREAM_HASHES


def _transforms() -> object:
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    msg = TFMessage()
    for i, child in enumerate(("base_link", "front_wheel", "tube_0")):
        t = TransformStamped()
        t.header.frame_id = "odom" if i == 0 else "base_link"
        t.header.stamp.sec, t.header.stamp.nanosec = 12, 500_000_000 + i
        t.child_frame_id = child
        t.transform.translation.x = 0.1 * (i + 1) + 1e-17
        t.transform.rotation.z, t.transform.rotation.w = 0.6, 0.8
        msg.transforms.append(t)
    return msg


def test_messages_round_trip_through_rclpy_serialization(interfaces: Path) -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from simulation_interfaces.action import SimulateSteps
    from simulation_interfaces.msg import Result, SimulationState
    from simulation_interfaces.srv import ResetSimulation, SetSimulationState, StepSimulation
    from tf2_msgs.msg import TFMessage

    assert StepSimulation.Request().steps == 1  # the definition's default
    cases = [
        (_transforms(), TFMessage),
        (SimulateSteps.Goal(steps=2**63 + 5), SimulateSteps.Goal),
        (SimulateSteps.Feedback(completed_steps=3, remaining_steps=7), SimulateSteps.Feedback),
        (SimulateSteps.Result(result=Result(result=Result.RESULT_INCORRECT_STATE, error_message="not paused")),
         SimulateSteps.Result),
        (StepSimulation.Request(steps=40_000), StepSimulation.Request),
        (StepSimulation.Response(result=Result(result=Result.RESULT_OK)), StepSimulation.Response),
        (ResetSimulation.Request(scope=ResetSimulation.Request.SCOPE_STATE), ResetSimulation.Request),
        (SetSimulationState.Request(state=SimulationState(state=SimulationState.STATE_PAUSED)),
         SetSimulationState.Request),
    ]
    for message, cls in cases:
        data = serialize_message(message)
        assert isinstance(data, bytes) and data
        assert deserialize_message(data, cls) == message, cls
    tf = deserialize_message(serialize_message(cases[0][0]), TFMessage)
    assert [t.child_frame_id for t in tf.transforms] == ["base_link", "front_wheel", "tube_0"]
    assert [t.transform.translation.x for t in tf.transforms] == [0.1 * (i + 1) + 1e-17 for i in range(3)]
    assert SetSimulationState.Response.INCORRECT_TRANSITION == 103


@pytest.mark.ros
def test_tf_message_crosses_processes_over_dds(interfaces: Path, ros_domain: int, tmp_path: Path) -> None:
    """A subscriber in another process (loopback, the test's own domain) receives a published TFMessage."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from tf2_msgs.msg import TFMessage

    listener = subprocess.Popen([str(interfaces / "bin" / "python3"), "-c", LISTENER_CHILD],
                                env=node_environment(interfaces), cwd=tmp_path, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Node("tf_talker", context=context)
        pub = node.create_publisher(TFMessage, "tf_probe", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        assert listener.stdout is not None and listener.stdout.readline().strip() == "ready"
        sent = _transforms()
        deadline = time.monotonic() + 30.0
        while listener.poll() is None and time.monotonic() < deadline:
            if pub.get_subscription_count() > 0:
                pub.publish(sent)
            time.sleep(0.1)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        if listener.poll() is None:
            listener.kill()
    out, err = listener.communicate(timeout=20)
    assert listener.returncode == 0, err[-2000:]
    assert json.loads(out.strip().splitlines()[-1]) == [
        ["odom" if i == 0 else "base_link", child, 12, 500_000_000 + i, 0.1 * (i + 1) + 1e-17, 0.6, 0.8]
        for i, child in enumerate(("base_link", "front_wheel", "tube_0"))
    ]
