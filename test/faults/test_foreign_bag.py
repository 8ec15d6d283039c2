"""A standalone recorder beside a twin and a participant of another run (issue 11: "analyze and
validate flag a bag that holds foreign messages"). The recorder adopts the run whose start
records are the first complete set, writes that run as before (run id as 0) and counts the
others' messages in the bag instead of writing them; `analyze` and `validate` then say so in one
warning line and their JSON. Beside a lone twin nothing is counted or flagged."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")

import rclpy
from nav_msgs.msg import Odometry
from rclpy.topic_endpoint_info import TopicEndpointInfo

from lce_car_ros.bag.cdr import float64_array
from lce_car_ros.bag.reader import read_bag, scan
from lce_car_ros.bag.writer import FOREIGN_KEY
from lce_car_ros.core.coupling import CoupledRun
from lce_car_ros.core.schema import Node, Parameters
from lce_car_ros.nodes import recorder, topics
from lce_car_ros.nodes._lockstep import RUN_KEY, float_array
from lce_car_ros.nodes._params import ChangeRecord, to_value_msg
from lce_car_ros.nodes.sim import SimConfig, TwinResult, run_twin
from test.faults.helpers import child_env
from test.faults.test_isolation import Intruder

pytestmark = pytest.mark.ros

DURATION = 20.0  # τ: 400 exchanges (a run without a whole cycle is no MATCH: its invariants are undetermined)
EXCHANGES = 400


def _start_recorder(bag: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-m", "lce_car_ros.nodes.recorder", "--ros-args", "-p", f"bag:={bag}"],
                            env=child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not (bag / f"{bag.name}_0.mcap").exists():
        assert time.monotonic() < deadline and proc.poll() is None, "the recorder did not start"
        time.sleep(0.05)
    time.sleep(1.0)  # discovery
    return proc


def _record(bag: Path, during: Any = None) -> tuple[TwinResult, str]:
    """The twin (composed, paced so that the recorder keeps up) with a standalone recorder; the
    recorder's stderr after SIGINT."""
    recorder = _start_recorder(bag)
    try:
        result = run_twin(SimConfig(Parameters(), duration=DURATION, rtf=0.5, quiet=True), during=during)
        mcap = bag / f"{bag.name}_0.mcap"
        deadline = time.monotonic() + 30
        while scan(mcap).topic_counts().get(topics.WHEEL_STEP.name, 0) < EXCHANGES + 1:
            assert time.monotonic() < deadline, scan(mcap).topic_counts()
            time.sleep(0.1)
        recorder.send_signal(signal.SIGINT)
        _out, err = recorder.communicate(timeout=30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
    assert recorder.returncode == 0, err[-2000:]
    return result, err


def _cli(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", *args], env=child_env(),
                          capture_output=True, text=True, timeout=120, check=False)


def test_a_bag_beside_another_run_is_flagged(ros_domain: int, tmp_path: Path) -> None:
    reference = CoupledRun(Parameters(), exchange_dt=0.05)
    reference.run(EXCHANGES)
    intruder = Intruder()
    sent: dict[str, int] = {}

    def send(topic: str, msg: Any) -> None:
        intruder.pubs[topic].publish(msg)
        sent[topic] = sent.get(topic, 0) + 1

    def hook(_nodes: Any, result: TwinResult) -> None:
        intruder.spin()
        if sent or len(result.wheel_steps) < 50:
            return
        other = result.run_id + 1
        k = max(result.wheel_steps) + 1
        for j in range(3):  # another run's wheel steps, wheel turned, ahead of the twin
            fake = list(reference.wheel_steps[k + j].data)
            fake[6] += 1.0
            send(topics.WHEEL_STEP.name, float_array(fake, other))
        send(topics.TORQUE_LAW.name, float_array(reference.laws[k].data, other))
        start = ChangeRecord(Node.LCE_ENGINE, 1, 0, (("gravity", 5.0),)).to_msg(0.0)  # another run's start record
        start.new_parameters.append(type(start.new_parameters[0])(name=RUN_KEY, value=to_value_msg(other)))
        send(topics.PARAMETER_CHANGES.name, start)

    try:
        result, recorder_err = _record(tmp_path / "bag", hook)
    finally:
        intruder.close()
    assert sent and result.exchanges == EXCHANGES
    expected = {topics.WHEEL_STEP.name: 3, topics.TORQUE_LAW.name: 1, topics.PARAMETER_CHANGES.name: 1}
    assert "warning: ignored 5 foreign messages" in recorder_err
    bag = read_bag(tmp_path / "bag")
    assert json.loads(bag.custom_data[FOREIGN_KEY]) == {"ignored": 5, "by_topic": expected}
    steps = [m.data for m in bag.by_topic(topics.WHEEL_STEP.name)]
    assert len(steps) == EXCHANGES + 1  # only the twin's own, each once
    analyze = _cli(["analyze", str(tmp_path / "bag"), "--json"])
    payload = json.loads(analyze.stdout)
    assert analyze.returncode == 0 and payload["foreign_messages"] == 5 and payload["foreign"]["by_topic"] == expected
    warning = analyze.stderr.strip().splitlines()
    assert len(warning) == 1 and "warning" in warning[0] and "ignored 5 foreign messages" in warning[0]
    validate = _cli(["validate", str(tmp_path / "bag")])
    assert validate.returncode == 0, validate.stdout
    assert validate.stdout.splitlines()[-1] == "result     MATCH (NOT CLEAN: 5 foreign messages)"
    assert len(validate.stderr.strip().splitlines()) == 1 and "ignored 5 foreign messages" in validate.stderr
    assert payload["coverage"]["exchanges"] == EXCHANGES + 1  # the replica check above: bit for bit


def test_a_bag_beside_a_lone_twin_is_not_flagged(ros_domain: int, tmp_path: Path) -> None:
    result, recorder_err = _record(tmp_path / "bag")
    assert result.exchanges == EXCHANGES and "foreign" not in recorder_err
    assert FOREIGN_KEY not in read_bag(tmp_path / "bag").custom_data
    analyze = _cli(["analyze", str(tmp_path / "bag"), "--json"])
    assert analyze.returncode == 0 and analyze.stderr == "" and json.loads(analyze.stdout)["foreign_messages"] == 0
    validate = _cli(["validate", str(tmp_path / "bag"), "--json"])
    report = json.loads(validate.stdout)
    assert validate.returncode == 0 and validate.stderr == "" and report["passed"] and report["clean"]


FAKE_VALUE = 12345.0  # in the fake observer messages only


def test_foreign_observer_arrays_are_dropped_and_a_foreign_publisher_is_named(ros_domain: int,
                                                                              tmp_path: Path) -> None:
    """The twin's own observer arrays carry the run id: another run's are counted, not written.
    /odom is a standard message with no room for one: the bag names its foreign publisher."""
    intruder = Intruder()
    torques = intruder.node.create_publisher(topics.TORQUES.message_class, topics.TORQUES.name, topics.TORQUES.qos())
    odom = intruder.node.create_publisher(Odometry, topics.ODOMETRY.name, topics.ODOMETRY.qos())
    sent = []

    def hook(_nodes: Any, result: TwinResult) -> None:
        intruder.spin()
        if len(sent) >= 3 or len(result.wheel_steps) < 50:
            return
        k = float(max(result.wheel_steps) + 1)
        torques.publish(float_array([k, k * 0.05 * 0.1, FAKE_VALUE, FAKE_VALUE, FAKE_VALUE], result.run_id + 1))
        fake = Odometry()
        fake.pose.pose.position.x = FAKE_VALUE
        odom.publish(fake)
        sent.append(k)

    try:
        result, recorder_err = _record(tmp_path / "bag", hook)
    finally:
        intruder.close()
    assert len(sent) == 3 and result.exchanges == EXCHANGES
    bag = read_bag(tmp_path / "bag")
    record = json.loads(bag.custom_data[FOREIGN_KEY])
    assert record["by_topic"] == {topics.TORQUES.name: 3}
    assert record["publishers"] == {topics.ODOMETRY.name: ["/intruder"]}
    assert "/odom by /intruder" in recorder_err
    recorded = [m.data for m in bag.by_topic(topics.TORQUES.name)]
    assert len(recorded) >= EXCHANGES // 2
    assert all(FAKE_VALUE not in _values(data) for data in recorded)
    validate = _cli(["validate", str(tmp_path / "bag")])
    assert validate.returncode == 0, validate.stdout
    assert validate.stdout.splitlines()[-1] == ("result     MATCH (NOT CLEAN: 3 foreign messages; foreign publishers "
                                                "on /odom)")


def _values(data: bytes) -> list[float]:
    values = float64_array(data)
    assert values is not None
    return [float(v) for v in values]


def test_sim_s_own_recorder_names_a_foreign_publisher(ros_domain: int, tmp_path: Path) -> None:
    """The same for the bag of ``run_twin`` (``lce-car sim``): TwinResult.foreign_publishers and the bag."""
    intruder = Intruder()
    joints = intruder.node.create_publisher(topics.JOINT_STATES.message_class, topics.JOINT_STATES.name,
                                            topics.JOINT_STATES.qos())
    sent = []

    def hook(_nodes: Any, result: TwinResult) -> None:
        intruder.spin()
        if len(result.wheel_steps) >= 50 and len(sent) < 3:
            joints.publish(topics.JOINT_STATES.message_class())
            sent.append(1)

    try:
        result = run_twin(SimConfig(Parameters(), duration=DURATION, rtf=0.5, bag=tmp_path / "bag", quiet=True),
                          during=hook)
    finally:
        intruder.close()
    assert len(sent) == 3 and result.foreign_publishers == {topics.JOINT_STATES.name: ["/intruder"]}
    record = json.loads(read_bag(tmp_path / "bag").custom_data[FOREIGN_KEY])
    assert record == {"ignored": 0, "by_topic": {}, "publishers": {topics.JOINT_STATES.name: ["/intruder"]}}


def test_an_endpoint_whose_node_is_not_discovered_yet_is_named_only_after_the_grace(
        ros_domain: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The graph gives an endpoint of a participant whose node names have not come yet rmw's
    "unknown" names (a CI run saw the twin's own /odom so): not foreign then; one that stays so
    past UNNAMED_GRACE_S is a DDS writer with no ROS node, and is named."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = recorder.RecorderNode(tmp_path / "bag", context=context)
    try:
        unnamed = TopicEndpointInfo(node_name="_NODE_NAME_UNKNOWN_", node_namespace="_NODE_NAMESPACE_UNKNOWN_",
                                    endpoint_gid=[7] * 16)
        own = TopicEndpointInfo(node_name="vehicle_odometry", node_namespace="/", endpoint_gid=[8] * 16)
        monkeypatch.setattr(node, "get_publishers_info_by_topic",
                            lambda name: [unnamed, own] if name == topics.ODOMETRY.name else [])
        node.check_publishers()
        assert node.foreign_publishers == {}
        monkeypatch.setattr(recorder, "UNNAMED_GRACE_S", 0.0)
        node.check_publishers()
        assert node.foreign_publishers == {topics.ODOMETRY.name: {f"(no ROS node: endpoint {'07' * 16})"}}
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
