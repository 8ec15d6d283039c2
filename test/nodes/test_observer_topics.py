"""Observer topics (docs/twin.md, "Observer topics"): published on demand by default, every
exchange with ``observer_topics`` = always; the lockstep is the same either way."""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any

import pytest
from rclpy.parameter import Parameter

from lce_car_ros.core.coupling import CoupledRun
from lce_car_ros.core.schema import Node, Parameters
from lce_car_ros.nodes import topics
from lce_car_ros.nodes.sim import SimConfig, TwinResult, run_twin
from test.conftest import REPO
from test.nodes.test_twin import bits

pytestmark = pytest.mark.ros

DT = 0.05
DURATION = 10.0  # τ: exchanges 0..200
SUBSCRIBE_AT = 100  # wheel steps received by the monitor before the late subscriber appears


PER_EXCHANGE = tuple(t for t in topics.TOPICS if t.name not in ("/diagnostics", "/lce_car/parameter_changes"))


def _exchange_of(msg: Any, period_s: float) -> int:
    """k of a twin message: data[0] of an array, else its stamp / (Δ τ)."""
    if hasattr(msg, "data"):
        return int(msg.data[0])
    stamp = msg.clock if hasattr(msg, "clock") else msg.header.stamp
    return round((stamp.sec + stamp.nanosec * 1e-9) / period_s)


def _run_with_late_subscribers(ros_args: tuple[str, ...] = ()) -> tuple[TwinResult, dict[str, list[int]]]:
    """A composed run; once SUBSCRIBE_AT wheel steps are in, every per-exchange topic gets a
    (transient-local) subscriber. Returns the run and, per topic, the k of every message received."""
    received: dict[str, list[int]] = {t.name: [] for t in PER_EXCHANGE}
    state: dict[str, Any] = {}
    period_s = DT * Parameters().time_scale

    def hook(nodes: Any, result: TwinResult) -> None:
        if "subs" not in state and len(result.wheel_steps) >= SUBSCRIBE_AT:
            node = nodes[Node.LIGHT_SOURCE]  # any node on the composed executor
            state["subs"] = [
                node.create_subscription(t.message_class, t.name,
                                         lambda msg, name=t.name: received[name].append(_exchange_of(msg, period_s)),
                                         t.qos())
                for t in PER_EXCHANGE
            ]

    result = run_twin(SimConfig(Parameters(), duration=DURATION, exchange_dt=DT, ros_args=ros_args), during=hook)
    return result, received


def _assert_lockstep_unchanged(result: TwinResult) -> None:
    run = CoupledRun(Parameters(), exchange_dt=DT)
    run.run(round(DURATION / DT))
    assert len(result.wheel_steps) == len(run.wheel_steps)
    assert all(bits(result.wheel_steps[k]) == bits(s.data) for k, s in enumerate(run.wheel_steps))


def test_on_demand_publishes_observer_topics_only_while_subscribed(ros_domain: int) -> None:
    result, received = _run_with_late_subscribers()
    _assert_lockstep_unchanged(result)
    last = round(DURATION / DT)
    tubes = Parameters().tube_count
    for t in PER_EXCHANGE:
        ks = sorted(received[t.name])
        if t.observer or not t.transient_local:
            # nothing was published before anyone listened, or it is volatile (no history to
            # replay; /clock, /diagnostics and the observer topics, as in ROS): when wheel
            # step SUBSCRIBE_AT - 1 had reached the monitor, the engine and the light had not
            # yet started exchange SUBSCRIBE_AT - 1 ...
            assert ks and ks[0] >= SUBSCRIBE_AT - 1, (t.name, ks[:3])
            # ... and from its first message on, every exchange to the end
            first = ks[0]
        else:
            first = 0  # transient-local, published every exchange: the late subscriber gets the whole history
        _assert_every_exchange(t, ks, first, last, tubes)


def test_always_publishes_every_exchange(ros_domain: int) -> None:
    result, received = _run_with_late_subscribers(("-p", "observer_topics:=always"))
    _assert_lockstep_unchanged(result)
    tubes = Parameters().tube_count
    for t in PER_EXCHANGE:
        ks = sorted(received[t.name])
        if t.transient_local:  # depth > exchanges: the whole history
            first = 0
        else:  # volatile: from when the late subscriber matched, then every exchange
            assert ks and ks[0] >= SUBSCRIBE_AT - 1, (t.name, ks[:3])
            first = ks[0]
        _assert_every_exchange(t, ks, first, round(DURATION / DT), tubes)


def _assert_every_exchange(t: topics.Topic, ks: list[int], first: int, last: int, tubes: int) -> None:
    """``ks`` holds every exchange first..end once (n times for the temperatures), no gap; the
    run stops once the monitor has the last exchange, so a late reader may lack only that one."""
    per_k = tubes if t.name == topics.TEMPERATURE.name else 1
    end = ks[-1] if ks else -1
    assert end >= last - 1, (t.name, end)
    assert ks == [k for k in range(first, end + 1) for _ in range(per_k)], (t.name, ks[:3], ks[-3:])


def test_a_bad_observer_mode_is_refused_with_a_reason(ros_domain: int) -> None:
    replies: list[Any] = []

    def hook(nodes: Any, result: TwinResult) -> None:
        if not replies and len(result.wheel_steps) >= 20:
            replies.extend(nodes[Node.LCE_ENGINE].set_parameters([Parameter("observer_topics", value="sometimes")]))

    result = run_twin(SimConfig(Parameters(), duration=2.0, exchange_dt=DT), during=hook)
    assert len(replies) == 1 and not replies[0].successful
    assert "observer_topics" in replies[0].reason and "'always'" in replies[0].reason, replies[0].reason
    assert len(result.wheel_steps) == round(2.0 / DT) + 1


def test_a_node_started_with_a_bad_observer_mode_exits_with_one_line(ros_domain: int) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "lce_car_ros.nodes.light_source", "--ros-args", "-p", "observer_topics:=sometimes"],
        cwd=REPO, env=dict(os.environ), capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "observer_topics" in lines[0] and "sometimes" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_frames_joints_odom_and_wrench_as_robot_state_publisher_users_expect(ros_domain: int) -> None:
    """/tf_static: the fixed wheel → tube_i once, transient local (a subscriber that comes late
    still gets it); /tf: only the moving joints; /joint_states: every movable joint of the URDF;
    /odom: 0 where the car starts (REP 105); the wrench about the axle (+y)."""
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    from lce_car_ros.scene.frames import REAR_WHEEL, WHEEL, static_transforms, tube_frame

    assert topics.TF is not None and topics.TF_STATIC is not None
    assert (topics.TF_STATIC.transient_local, topics.TF_STATIC.reliable, topics.TF_STATIC.depth) == (True, True, 1)
    watched = {"/tf_static": topics.TF_STATIC, "/tf": topics.TF, "/joint_states": topics.JOINT_STATES,
               "/odom": topics.ODOMETRY, "/lce_car/wrench": topics.WRENCH}
    received: dict[str, list[Any]] = {name: [] for name in watched}
    state: dict[str, Any] = {}

    def hook(nodes: Any, result: TwinResult) -> None:
        if "subs" not in state and len(result.wheel_steps) >= 60:
            node = nodes[Node.LIGHT_SOURCE]
            state["subs"] = [node.create_subscription(t.message_class, name,
                                                      lambda msg, name=name: received[name].append(msg), t.qos())
                             for name, t in watched.items()]

    p = Parameters()
    result = run_twin(SimConfig(p, duration=6.0, exchange_dt=DT), during=hook)
    period_s = DT * p.time_scale
    # /tf_static: sent at the first wheel step, long before the subscription, and still received, once
    (static,) = received["/tf_static"]
    want = static_transforms(p)
    assert [(t.header.frame_id, t.child_frame_id) for t in static.transforms] == \
        [(WHEEL, tube_frame(i)) for i in range(p.tube_count)]
    for got, tf in zip(static.transforms, want, strict=True):
        assert (got.transform.translation.x, got.transform.translation.y, got.transform.translation.z) == \
            tf.translation
        assert (got.transform.rotation.y, got.transform.rotation.w) == (tf.rotation.y, tf.rotation.w)
    assert received["/tf"] and all({t.child_frame_id for t in m.transforms} == {"base_link", WHEEL, REAR_WHEEL}
                                   for m in received["/tf"])
    theta0 = result.wheel_steps[0][6]
    assert theta0 == p.initial_angle
    radius_m = p.wheel_radius * p.length_scale
    joints: list[JointState] = received["/joint_states"]
    odoms: list[Odometry] = received["/odom"]
    assert len(joints) >= 50 and len(odoms) >= 50
    for joint in joints:
        step = result.wheel_steps[_exchange_of(joint, period_s)]
        assert list(joint.name) == [WHEEL, REAR_WHEEL]
        assert list(joint.position) == [step[6], step[6]] and list(joint.velocity) == [step[7], step[7]]
        assert list(joint.effort) == [step[14], 0.0]
    for odom in odoms:
        step = result.wheel_steps[_exchange_of(odom, period_s)]
        assert odom.pose.pose.position.x == radius_m * (step[6] - theta0)
    assert min(o.pose.pose.position.x for o in odoms) > 0.0  # it moved forward from 0
    wrenches: list[WrenchStamped] = received["/lce_car/wrench"]
    assert len(wrenches) >= 50
    effort = {_exchange_of(j, period_s): j.effort[0] for j in joints}
    for wrench in wrenches:
        w = wrench.wrench
        assert (w.torque.x, w.torque.z, w.force.x, w.force.y, w.force.z) == (0.0,) * 5
        k = _exchange_of(wrench, period_s)
        if k in effort:  # M_F at t_k: the engine's law k from its start, the wheel's from law k − 1's end
            assert w.torque.y == pytest.approx(effort[k], rel=1e-9, abs=1e-15)
    assert any(w.wrench.torque.y != 0.0 for w in wrenches)
