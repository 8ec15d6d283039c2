"""The simulator-control standard (simulation_interfaces) on a running twin, composed and as
processes, called by rclpy clients from outside as `ros2 service call` / `ros2 action send_goal`
would; and the QoS of /clock, /diagnostics and the observer topics (a late subscriber sees now)."""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("simulation_interfaces")

import rclpy
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from simulation_interfaces.action import SimulateSteps
from simulation_interfaces.msg import Result, SimulationState, SimulatorFeatures
from simulation_interfaces.srv import (
    GetSimulationState,
    GetSimulatorFeatures,
    ResetSimulation,
    SetSimulationState,
    StepSimulation,
)
from std_msgs.msg import Float64MultiArray

from lce_car_ros.bag.reader import read_bag
from lce_car_ros.core.coupling import CoupledRun
from lce_car_ros.core.schema import Parameters
from lce_car_ros.nodes import topics
from lce_car_ros.nodes._lockstep import RESET_KEY, reset_of_record
from lce_car_ros.nodes._params import ChangeRecord, ros_parameter
from test.nodes.test_twin import bits

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
DT_S = 0.05 * 0.1  # one exchange of sim time [s] at the defaults (Δ = 0.05 τ, τ = 0.1 s)
MODES = [pytest.param((), id="composed"), pytest.param(("--processes",), id="processes")]


class Probe:
    """A ROS user outside the twin: its own context, node and executor."""

    def __init__(self) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clocks: list[float] = []
        self._clients: dict[str, Any] = {}

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def wait(self, future: Any, timeout_s: float = 30.0) -> Any:
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        assert future.done(), "no answer in time"
        return future.result()

    def call(self, srv: Any, name: str, request: Any) -> Any:
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(srv, name)
            assert client.wait_for_service(timeout_sec=30.0), name
        return self.wait(client.call_async(request))

    def watch_clock(self, qos: Any = None) -> None:
        self.node.create_subscription(Clock, "/clock", lambda m: self.clocks.append(
            m.clock.sec + m.clock.nanosec * 1e-9), qos or QoSProfile(depth=10_000))  # drops none while busy

    # ------------------------------------------------------------------ the standard
    def set_state(self, state: int) -> Any:
        return self.call(SetSimulationState, "/sim_control/set_simulation_state",
                         SetSimulationState.Request(state=SimulationState(state=state))).result

    def state(self) -> int:
        return int(self.call(GetSimulationState, "/sim_control/get_simulation_state",
                             GetSimulationState.Request()).state.state)

    def wait_playing(self, prefix: str = "") -> None:
        """Until sim has unpaused the twin it started (it starts it paused, then waits for discovery)."""
        end = time.monotonic() + 60.0
        name = f"{prefix}/sim_control/get_simulation_state"
        while self.call(GetSimulationState, name, GetSimulationState.Request()).state.state != \
                SimulationState.STATE_PLAYING:
            assert time.monotonic() < end, "the twin did not start playing"
            self.spin(0.05)

    def step(self, steps: int) -> Any:
        return self.call(StepSimulation, "/sim_control/step_simulation", StepSimulation.Request(steps=steps)).result

    def reset(self) -> Any:
        return self.call(ResetSimulation, "/sim_control/reset_simulation", ResetSimulation.Request()).result

    def param(self, node: str, name: str) -> Any:
        values = self.call(GetParameters, f"/{node}/get_parameters", GetParameters.Request(names=[name])).values
        return values[0]

    def set_param(self, node: str, name: str, value: Any) -> bool:
        request = SetParameters.Request(parameters=[ros_parameter(name, value).to_parameter_msg()])
        return bool(self.call(SetParameters, f"/{node}/set_parameters", request).results[0].successful)

    def settle(self, predicate: Callable[[], bool], timeout_s: float = 10.0) -> None:
        end = time.monotonic() + timeout_s
        while not predicate():
            assert time.monotonic() < end, "condition not reached in time"
            self.executor.spin_once(timeout_sec=0.02)


class Sim:
    """``lce-car sim`` in a child process; its output goes to files (a pipe nobody reads would
    fill and block it)."""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        self.out = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - closed in stop()
        self.err = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", *args],
            stdout=self.out, stderr=self.err, text=True, env=env)

    def stop(self) -> str:
        """SIGINT, as Ctrl-C; its summary (stdout)."""
        self.proc.send_signal(signal.SIGINT)
        self.proc.wait(timeout=60)
        self.out.seek(0)
        self.err.seek(0)
        out, err = self.out.read(), self.err.read()
        self.out.close()
        self.err.close()
        assert self.proc.returncode == 0, err
        return out


def start_sim(*args: str) -> Sim:
    return Sim(*args)


def stop_sim(sim: Sim) -> str:
    return sim.stop()


@pytest.fixture
def probe(ros_domain: int) -> Iterator[Probe]:
    p = Probe()
    try:
        yield p
    finally:
        p.close()


def _moves(clocks: list[float]) -> list[float]:
    """The times /clock went through: ``clocks`` without its repeats (a paused twin's)."""
    return [t for i, t in enumerate(clocks) if i == 0 or t != clocks[i - 1]]


@pytest.mark.parametrize("mode", MODES)
def test_features_state_pause_and_exact_steps(probe: Probe, mode: tuple[str, ...]) -> None:
    proc = start_sim("--rtf", "5", "--no-record", *mode)
    try:
        features = probe.call(GetSimulatorFeatures, "/sim_control/get_simulator_features",
                              GetSimulatorFeatures.Request()).features
        assert set(features.features) == {
            SimulatorFeatures.SIMULATION_RESET, SimulatorFeatures.SIMULATION_STATE_GETTING,
            SimulatorFeatures.SIMULATION_STATE_SETTING, SimulatorFeatures.SIMULATION_STATE_PAUSE,
            SimulatorFeatures.STEP_SIMULATION_SINGLE, SimulatorFeatures.STEP_SIMULATION_MULTIPLE,
            SimulatorFeatures.STEP_SIMULATION_ACTION, SimulatorFeatures.ENTITY_CATEGORIES,
            SimulatorFeatures.ENTITY_STATE_GETTING, SimulatorFeatures.ENTITY_STATE_SETTING,
            SimulatorFeatures.ENTITY_INFO_GETTING}
        probe.wait_playing()
        assert probe.step(3).result == Result.RESULT_OPERATION_FAILED  # the standard: pause first
        # one state, two views: SetSimulationState sets `paused`, and `paused` sets the state
        assert probe.set_state(SimulationState.STATE_PAUSED).result == Result.RESULT_OK
        assert probe.param("vehicle_odometry", "paused").bool_value is True
        already = SetSimulationState.Response.ALREADY_IN_TARGET_STATE
        assert probe.set_state(SimulationState.STATE_PAUSED).result == already
        assert probe.set_param("vehicle_odometry", "paused", False)
        assert probe.state() == SimulationState.STATE_PLAYING
        assert probe.set_param("vehicle_odometry", "paused", True)
        assert probe.state() == SimulationState.STATE_PAUSED

        probe.watch_clock()
        probe.spin(0.5)
        # paused: /clock repeats the last wheel step's time every 0.2 s, as a paused Gazebo's does
        # (nothing before the first: a --processes twin may be paused before it), and it does not move
        held = _moves(probe.clocks)
        assert len(held) <= 1 and (not held or len(probe.clocks) >= 2), probe.clocks
        assert probe.step(7).result == Result.RESULT_OK
        probe.spin(0.5)
        times = _moves(probe.clocks)
        assert len(times) == len(held) + 7  # exactly the exchanges asked for, and then held again
        assert [round((b - a) / DT_S, 6) for a, b in itertools.pairwise(times)] == [1.0] * (len(times) - 1)
        assert probe.step(0).result == Result.RESULT_OPERATION_FAILED

        # SimulateSteps: feedback after each step, then a goal cancelled part way
        client = ActionClient(probe.node, SimulateSteps, "/sim_control/simulate_steps")
        assert client.wait_for_server(timeout_sec=10.0)
        # all feedback, read off the action's feedback topic: rclpy's client drops what comes after the result
        feedback: list[tuple[int, int]] = []
        probe.node.create_subscription(
            SimulateSteps.Impl.FeedbackMessage, "/sim_control/simulate_steps/_action/feedback",
            lambda m: feedback.append((m.feedback.completed_steps, m.feedback.remaining_steps)), QoSProfile(depth=100))
        probe.spin(0.3)
        goal = probe.wait(client.send_goal_async(SimulateSteps.Goal(steps=5)))
        done = probe.wait(goal.get_result_async())
        assert done.status == GoalStatus.STATUS_SUCCEEDED and done.result.result.result == Result.RESULT_OK
        probe.spin(0.3)
        assert feedback == [(i, 5 - i) for i in range(1, 6)] and len(_moves(probe.clocks)) == len(held) + 12

        feedback.clear()
        goal = probe.wait(client.send_goal_async(SimulateSteps.Goal(steps=100_000)))
        probe.settle(lambda: len(feedback) >= 3)
        probe.wait(goal.cancel_goal_async())
        done = probe.wait(goal.get_result_async())
        assert done.status == GoalStatus.STATUS_CANCELED
        canceled_after = int(re.search(r"after (\d+) of", done.result.result.error_message).group(1))  # type: ignore[union-attr]
        probe.spin(0.5)
        assert 3 <= canceled_after < 100_000 and len(_moves(probe.clocks)) == len(held) + 12 + canceled_after
        assert feedback == [(i, 100_000 - i) for i in range(1, canceled_after + 1)]

        # stopped = paused and reset: /clock is back at 0; playing again moves it
        assert probe.set_state(SimulationState.STATE_STOPPED).result == Result.RESULT_OK
        assert probe.state() == SimulationState.STATE_STOPPED
        probe.spin(0.3)
        assert probe.clocks[-1] == 0.0
        assert probe.step(2).result == Result.RESULT_OK and probe.state() == SimulationState.STATE_PAUSED
        assert probe.set_state(SimulationState.STATE_PLAYING).result == Result.RESULT_OK
        assert probe.param("vehicle_odometry", "paused").bool_value is False
        count = len(_moves(probe.clocks))
        probe.spin(0.3)
        assert len(_moves(probe.clocks)) > count
    finally:
        stop_sim(proc)


def _wheel_steps_seen(probe: Probe) -> list[tuple[float, ...]]:
    """Every /lce_car/wheel_step array the probe receives from now on, in arrival order."""
    steps: list[tuple[float, ...]] = []
    wheel = topics.WHEEL_STEP
    probe.node.create_subscription(Float64MultiArray, wheel.ros_name, lambda m: steps.append(tuple(m.data)),
                                   wheel.qos())
    return steps


@pytest.mark.parametrize("mode", MODES)
def test_reset_restores_start_state_and_parameters_bit_exact_and_the_bag_marks_it(
        probe: Probe, mode: tuple[str, ...], tmp_path: Path) -> None:
    steps = _wheel_steps_seen(probe)
    proc = start_sim("--rtf", "5", "--json", "--bag", str(tmp_path / "bag"), *mode)
    summary: dict[str, Any] = {}
    try:
        probe.settle(lambda: len(steps) > 50, timeout_s=60.0)
        # changes of two owners, then a reset while playing
        assert probe.set_param("lce_engine", "gravity", 9.0)
        assert probe.set_param("vehicle_odometry", "rolling_resistance", 0.02)
        probe.settle(lambda: len(steps) > 150)
        assert probe.state() == SimulationState.STATE_PLAYING
        assert probe.reset().result == Result.RESULT_OK
        assert probe.state() == SimulationState.STATE_PLAYING  # a reset keeps playing or paused
        assert probe.param("lce_engine", "gravity").double_value == Parameters().gravity
        assert probe.param("vehicle_odometry", "rolling_resistance").double_value == Parameters().rolling_resistance
        # long enough for the validator to find the pattern (an undetermined invariant fails its check)
        probe.settle(lambda: len(steps) - _last_start(steps) > 2000, timeout_s=60.0)
        assert probe.set_state(SimulationState.STATE_PAUSED).result == Result.RESULT_OK
        probe.spin(0.3)
    finally:
        summary = json.loads(stop_sim(proc))
    assert summary["resets"] == 1  # and its exchanges are the segment's
    first = _last_start(steps)
    assert first > 150  # the segment before ran on
    segment = steps[first:]
    assert [int(d[0]) for d in segment] == list(range(len(segment)))
    run = CoupledRun(Parameters(), exchange_dt=0.05)
    run.run(len(segment) - 1)
    assert [bits(d) for d in segment] == [bits(run.wheel_steps[k].data) for k in range(len(segment))]

    bag = read_bag(tmp_path / "bag")
    marks = []
    for m in bag.by_topic(topics.PARAMETER_CHANGES.name):
        msg = deserialize_message(m.data, ParameterEvent)
        if reset_of_record(msg) is not None:
            marks.append((msg.node, reset_of_record(msg), ChangeRecord.from_msg(msg)))
    assert sorted(n for n, _, _ in marks) == ["/lce_engine", "/light_source", "/vehicle_odometry"]
    assert all(number == 1 and record is not None and record.exchange == 0 for _, number, record in marks)
    assert RESET_KEY == "lce_car.reset"
    recorded = [int(deserialize_message(m.data, Float64MultiArray).data[0])
                for m in bag.by_topic(topics.WHEEL_STEP.name)]
    assert recorded.count(0) == 2  # two segments, each from exchange 0 ...
    second = len(recorded) - recorded[::-1].index(0) - 1
    # ... the second complete from 0, and at least as long as the probe's (under load the probe's
    # subscription may still have exchanges in flight when the sim stops; the recorder has them)
    assert recorded[second:] == list(range(len(recorded) - second))
    assert len(recorded) - second >= len(segment)
    # the analysis rebuilds the segment after the reset, from its start parameters, and it validates
    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.analysis.validation import validate

    rebuilt = load_run(tmp_path / "bag")
    assert rebuilt.resets == 1 and rebuilt.changes == () and rebuilt.parameters == Parameters()
    assert rebuilt.coverage.exchanges == len(recorded) - second and rebuilt.foreign.clean  # the bag's, >= the probe's
    outcome = validate(rebuilt)
    assert outcome.passed, [c for c in outcome.checks if not c.passed]


def _last_start(steps: list[tuple[float, ...]]) -> int:
    return max(i for i, d in enumerate(steps) if d[0] == 0.0)


def echo_qos(node: Any, topic: str) -> QoSProfile:
    """The QoS `ros2 topic echo` subscribes with (ros2topic's choose_qos): the 'sensor_data'
    profile (keep-last 5, best effort, volatile), made reliable or transient-local where every
    publisher offers that."""
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    offered = node.get_publishers_info_by_topic(topic)
    if offered and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in offered):
        qos.reliability = ReliabilityPolicy.RELIABLE
    if offered and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in offered):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


def test_a_late_subscriber_gets_the_current_clock_diagnostics_and_odometry(probe: Probe) -> None:
    assert all(not t.transient_local for t in (topics.CLOCK, topics.DIAGNOSTICS, *(
        t for t in topics.TOPICS if t.observer)))
    assert all(t.transient_local for t in topics.TOPICS if t.lockstep)  # the lockstep keeps its history
    early: dict[str, list[float]] = {"/clock": [], "/diagnostics": []}
    probe.node.create_subscription(Clock, "/clock", lambda m: early["/clock"].append(
        m.clock.sec + m.clock.nanosec * 1e-9), QoSProfile(depth=10))
    probe.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: early["/diagnostics"].extend(
        _exchange(m)), QoSProfile(depth=10))
    proc = start_sim("--rtf", "1", "--no-record")
    try:
        probe.settle(lambda: len(early["/clock"]) > 300, timeout_s=60.0)  # 1.5 s of sim time at least
        late: dict[str, list[float]] = {"/clock": [], "/diagnostics": [], "/odom": []}
        now = {"/clock": early["/clock"][-1], "/diagnostics": early["/diagnostics"][-1]}
        probe.node.create_subscription(Clock, "/clock", lambda m: late["/clock"].append(
            m.clock.sec + m.clock.nanosec * 1e-9), echo_qos(probe.node, "/clock"))
        probe.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: late["/diagnostics"].extend(
            _exchange(m)), echo_qos(probe.node, "/diagnostics"))
        probe.node.create_subscription(Odometry, "/odom", lambda m: late["/odom"].append(
            m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), echo_qos(probe.node, "/odom"))
        probe.settle(lambda: all(late.values()))
        assert late["/clock"][0] >= now["/clock"], (late["/clock"][:3], now)  # the next one, not a replay
        assert late["/diagnostics"][0] >= now["/diagnostics"], (late["/diagnostics"][:3], now)
        assert late["/odom"][0] >= now["/clock"], (late["/odom"][:3], now)
    finally:
        stop_sim(proc)


def _exchange(msg: Any) -> list[float]:
    return [float(kv.value) for s in msg.status if s.name == "lce_car/twin" for kv in s.values if kv.key == "exchange"]


@pytest.mark.parametrize("mode", MODES)
def test_the_services_move_with_the_namespace(probe: Probe, mode: tuple[str, ...]) -> None:
    sim = Sim("--rtf", "5", "--no-record", *mode, "--ros-args", "-r", "__ns:=/car1")
    try:
        probe.wait_playing("/car1")
        paused = probe.call(SetSimulationState, "/car1/sim_control/set_simulation_state",
                            SetSimulationState.Request(state=SimulationState(state=SimulationState.STATE_PAUSED)))
        assert paused.result.result == Result.RESULT_OK
        assert probe.param("car1/vehicle_odometry", "paused").bool_value is True
        step = probe.call(StepSimulation, "/car1/sim_control/step_simulation", StepSimulation.Request(steps=3))
        assert step.result.result == Result.RESULT_OK
        names = {(n, ns) for n, ns in probe.node.get_node_names_and_namespaces()}
        assert ("sim_control", "/car1") in names and ("sim_control", "/") not in names
    finally:
        sim.stop()


@pytest.mark.parametrize("keep_arrays", [True, False], ids=["arrays", "batches"])
def test_sims_monitor_summarises_the_segment_after_a_reset(ros_domain: int, keep_arrays: bool) -> None:
    """In-process: a change of the engine, a reset through vehicle_odometry's own queue (as the
    server does), and the run then goes to its duration again: the monitor's trajectory and
    summary are those of a fresh run, whatever arrived out of order around the reset."""
    from lce_car_ros.core.metrics import summarize
    from lce_car_ros.core.schema import Node
    from lce_car_ros.nodes.sim import SimConfig, TwinResult, run_twin
    from lce_car_ros.nodes.vehicle_odometry import _Request

    state: dict[str, Any] = {}

    def hook(nodes: Any, result: TwinResult) -> None:
        taken = result.builder.taken if result.builder is not None else 0
        if "gravity" not in state and taken >= 30:
            state["gravity"] = nodes[Node.LCE_ENGINE].set_parameters([ros_parameter("gravity", 9.0)])
        elif "reset" not in state and taken >= 120:
            state["reset"] = _Request("reset")
            nodes[Node.VEHICLE_ODOMETRY].post(state["reset"])

    duration, dt = 10.0, 0.05
    result = run_twin(SimConfig(Parameters(), duration=duration, exchange_dt=dt, keep_arrays=keep_arrays), during=hook)
    assert state["gravity"][0].successful and state["reset"].done.is_set() and state["reset"].error is None
    assert result.resets == 1 and result.exchanges == round(duration / dt)
    run = CoupledRun(Parameters(), exchange_dt=dt)
    run.run(round(duration / dt))
    assert result.builder is not None and result.summary is not None
    got, want = result.builder.trajectory(), run.builder.trajectory()
    assert (got.samples.tobytes(), got.events.tobytes()) == (want.samples.tobytes(), want.events.tobytes())
    assert repr(result.summary) == repr(summarize(want))  # repr: NaN fields of a short run
    n = round(duration / dt)
    last = sorted(result.wheel_steps)[-1]
    assert last == n and bits(result.wheel_steps[n]) == bits(run.wheel_steps[n].data)


def test_a_storm_of_control_calls_is_answered_every_one(probe: Probe, tmp_path: Path) -> None:
    """200 random pause, play, step (1 to 50) and reset calls in 8 s, not waiting for answers, to a
    recording twin (issue 20: 85 of 201 went unanswered): every one is answered, done or refused
    with a code (busy is RESULT_INCORRECT_STATE). The 1 s goal per answer is measured by
    benchmarks/bench_control_storm.py; here only a hang is bounded."""
    from benchmarks.bench_control_storm import storm, summary

    sim = Sim("--rtf", "5", "--bag", str(tmp_path / "bag"))
    try:
        probe.wait_playing()
        calls = storm(calls=200, seconds=8.0, wait_s=30.0)
        print(summary(calls))
        assert [c for c in calls if c.answered is None] == []
        allowed = {Result.RESULT_OK, Result.RESULT_INCORRECT_STATE, Result.RESULT_OPERATION_FAILED,
                   SetSimulationState.Response.ALREADY_IN_TARGET_STATE}
        assert {c.code for c in calls} <= allowed, {(c.kind, c.code, c.message) for c in calls if c.code not in allowed}
        refused = [c for c in calls if c.code == Result.RESULT_OPERATION_FAILED]
        assert all(c.kind == "step" and "not paused" in c.message for c in refused), refused
        busy = [c for c in calls if c.code == Result.RESULT_INCORRECT_STATE]
        assert all(c.message.startswith("busy: ") for c in busy), busy
        for kind in ("pause", "play", "step", "reset"):
            assert any(c.kind == kind and c.code == Result.RESULT_OK for c in calls), kind
        # the twin still answers and still runs
        assert probe.set_state(SimulationState.STATE_PLAYING).result in (
            Result.RESULT_OK, SetSimulationState.Response.ALREADY_IN_TARGET_STATE)
    finally:
        sim.stop()
    assert (tmp_path / "bag" / "metadata.yaml").is_file()


def test_use_sim_time_false_at_run_time_is_refused(probe: Probe) -> None:
    sim = Sim("--rtf", "5", "--no-record")
    try:
        probe.wait_playing()
        request = SetParameters.Request(parameters=[ros_parameter("use_sim_time", False).to_parameter_msg()])
        result = probe.call(SetParameters, "/vehicle_odometry/set_parameters", request).results[0]
        assert not result.successful
        assert result.reason == ("parameter 'use_sim_time': got False; allowed: true (vehicle_odometry publishes "
                                 "/clock, the twin's sim time)")
        assert probe.param("vehicle_odometry", "use_sim_time").bool_value is True
    finally:
        sim.stop()


def test_the_car_is_the_one_entity_listed_described_and_read(probe: Probe) -> None:
    from geometry_msgs.msg import Vector3
    from simulation_interfaces.msg import Bounds, EntityCategory, EntityFilters, TagsFilter
    from simulation_interfaces.srv import (
        GetEntities,
        GetEntitiesStates,
        GetEntityInfo,
        GetEntityState,
        SetEntityState,
    )

    sim = Sim("--rtf", "5", "--no-record")
    try:
        probe.wait_playing()
        features = set(probe.call(GetSimulatorFeatures, "/sim_control/get_simulator_features",
                                  GetSimulatorFeatures.Request()).features.features)
        assert {SimulatorFeatures.ENTITY_STATE_GETTING, SimulatorFeatures.ENTITY_INFO_GETTING,
                SimulatorFeatures.ENTITY_CATEGORIES, SimulatorFeatures.ENTITY_STATE_SETTING} <= features
        assert SimulatorFeatures.ENTITY_TAGS not in features

        def entities(**filters: Any) -> Any:
            return probe.call(GetEntities, "/sim_control/get_entities",
                              GetEntities.Request(filters=EntityFilters(**filters)))

        listed = entities()
        assert (listed.result.result, list(listed.entities)) == (Result.RESULT_OK, ["lce_car"])
        assert list(entities(filter="^lce_").entities) == ["lce_car"]
        assert list(entities(filter="^gz").entities) == []
        robot = EntityCategory(category=EntityCategory.CATEGORY_ROBOT)
        human = EntityCategory(category=EntityCategory.CATEGORY_HUMAN)
        assert list(entities(categories=[human]).entities) == []
        assert list(entities(categories=[human, robot]).entities) == ["lce_car"]
        assert entities(filter="(").result.result == Result.RESULT_OPERATION_FAILED
        tagged = entities(tags=TagsFilter(tags=["car"]))
        assert tagged.result.result == Result.RESULT_FEATURE_UNSUPPORTED
        assert "ENTITY_TAGS" in tagged.result.error_message
        box = entities(bounds=Bounds(type=Bounds.TYPE_BOX, points=[Vector3(), Vector3(x=1.0, y=1.0, z=1.0)]))
        assert box.result.result == Result.RESULT_FEATURE_UNSUPPORTED

        info = probe.call(GetEntityInfo, "/sim_control/get_entity_info", GetEntityInfo.Request(entity="lce_car"))
        assert info.result.result == Result.RESULT_OK and info.info.category.category == EntityCategory.CATEGORY_ROBOT
        missing = probe.call(GetEntityInfo, "/sim_control/get_entity_info", GetEntityInfo.Request(entity="robot"))
        assert missing.result.result == Result.RESULT_NOT_FOUND and "'lce_car'" in missing.result.error_message

        # paused, the state is /odom's at the held step, in odom, and it does not move
        assert probe.set_state(SimulationState.STATE_PAUSED).result == Result.RESULT_OK
        odoms: list[Odometry] = []
        probe.node.create_subscription(Odometry, "/odom", odoms.append, QoSProfile(depth=100))
        probe.spin(0.3)
        assert probe.step(4).result == Result.RESULT_OK
        probe.settle(lambda: bool(odoms))
        probe.spin(0.3)
        got = probe.call(GetEntityState, "/sim_control/get_entity_state", GetEntityState.Request(entity="lce_car"))
        assert got.result.result == Result.RESULT_OK and got.state.header.frame_id == "odom"
        last = odoms[-1]
        assert got.state.header.stamp == last.header.stamp
        assert got.state.pose.position.x == last.pose.pose.position.x > 0.0
        assert got.state.twist.linear.x == last.twist.twist.linear.x
        assert (got.state.pose.position.y, got.state.pose.position.z, got.state.pose.orientation.w) == (0.0, 0.0, 1.0)
        assert math.isfinite(got.state.acceleration.linear.x) and got.state.acceleration.angular.y == 0.0
        again = probe.call(GetEntityState, "/sim_control/get_entity_state", GetEntityState.Request(entity="lce_car"))
        assert again.state == got.state
        both = probe.call(GetEntitiesStates, "/sim_control/get_entities_states",
                          GetEntitiesStates.Request(filters=EntityFilters()))
        assert list(both.entities) == ["lce_car"] and list(both.states) == [got.state]
        x = got.state.pose.position.x
        near = Bounds(type=Bounds.TYPE_SPHERE, points=[Vector3(x=x + 0.05), Vector3(x=0.01)])
        far = Bounds(type=Bounds.TYPE_SPHERE, points=[Vector3(x=x + 10.0), Vector3(x=0.01)])
        assert list(entities(bounds=near).entities) == ["lce_car"] and list(entities(bounds=far).entities) == []
        bad = Bounds(type=Bounds.TYPE_SPHERE, points=[Vector3()])
        assert entities(bounds=bad).result.result == Result.RESULT_OPERATION_FAILED

        sideways = SetEntityState.Request(entity="lce_car")
        sideways.state.pose.position.y = 0.1
        refused = probe.call(SetEntityState, "/sim_control/set_entity_state", sideways)
        assert refused.result.result == SetEntityState.Response.INVALID_POSE
        assert "pose.position.y = 0.1" in refused.result.error_message
        unknown = probe.call(SetEntityState, "/sim_control/set_entity_state", SetEntityState.Request(entity="x"))
        assert unknown.result.result == Result.RESULT_NOT_FOUND
        assert probe.call(GetEntityState, "/sim_control/get_entity_state",
                          GetEntityState.Request(entity="lce_car")).state == got.state  # neither moved the car
    finally:
        sim.stop()


@pytest.mark.parametrize("mode", MODES)
def test_set_entity_state_starts_a_segment_from_the_placed_wheel_and_the_bag_replays_it(
        probe: Probe, mode: tuple[str, ...], tmp_path: Path) -> None:
    from simulation_interfaces.srv import GetEntityState, SetEntityState

    steps = _wheel_steps_seen(probe)
    proc = start_sim("--rtf", "5", "--json", "--bag", str(tmp_path / "bag"), *mode)
    p = Parameters()
    radius_m = p.wheel_radius * p.length_scale
    try:
        probe.wait_playing()
        probe.settle(lambda: len(steps) > 100, timeout_s=60.0)
        assert probe.set_state(SimulationState.STATE_PAUSED).result == Result.RESULT_OK
        probe.spin(0.3)
        here = probe.call(GetEntityState, "/sim_control/get_entity_state", GetEntityState.Request(entity="lce_car"))
        assert here.state.pose.position.x > 0.0
        # place the car half a wheel turn from odom's origin (not where it is now), at 0.4 m/s
        x = radius_m * math.pi
        request = SetEntityState.Request(entity="lce_car")
        request.state.header.frame_id = "odom"
        request.state.pose.position.x = x
        request.state.twist.linear.x = 0.4
        request.state.acceleration.linear.x = 5.0  # ignored, as the definition allows
        placed = probe.call(SetEntityState, "/sim_control/set_entity_state", request)
        assert placed.result.result == Result.RESULT_OK, placed.result.error_message
        assert probe.state() == SimulationState.STATE_PAUSED  # a set keeps paused (or playing)
        probe.spin(0.3)
        # θ = θ(0) + x / R, taken into [0, 2π) where it leaves initial_angle's range; ω = v / R
        theta = p.initial_angle + x / radius_m
        if not -2 * math.pi <= theta <= 2 * math.pi:
            theta %= 2 * math.pi
        assert theta == pytest.approx(0.75 * math.pi, abs=1e-12)  # 2.75 π, taken into [0, 2π)
        omega = 0.4 / radius_m * p.time_scale
        first = _last_start(steps)
        assert first > 100 and (steps[first][6], steps[first][7]) == (theta, omega / p.time_scale)
        now = probe.call(GetEntityState, "/sim_control/get_entity_state", GetEntityState.Request(entity="lce_car"))
        assert now.state.pose.position.x == 0.0  # odom starts over where the car was placed
        assert now.state.twist.linear.x == pytest.approx(0.4, rel=1e-12)
        huge = SetEntityState.Request(entity="lce_car")
        huge.state.twist.linear.x = 1e6  # ω far outside initial_angular_velocity's range
        refused = probe.call(SetEntityState, "/sim_control/set_entity_state", huge)
        assert refused.result.result == Result.RESULT_OPERATION_FAILED
        assert "initial_angular_velocity" in refused.result.error_message
        assert probe.set_state(SimulationState.STATE_PLAYING).result == Result.RESULT_OK
        # long enough for the validator to find the pattern (an undetermined invariant fails its check)
        probe.settle(lambda: len(steps) - _last_start(steps) > 2000, timeout_s=60.0)
        assert probe.set_state(SimulationState.STATE_PAUSED).result == Result.RESULT_OK
        probe.spin(0.3)
    finally:
        summary = json.loads(stop_sim(proc))
    assert summary["resets"] == 1
    start = p.replace(initial_angle=theta, initial_angular_velocity=omega)
    segment = steps[_last_start(steps):]
    assert [int(d[0]) for d in segment] == list(range(len(segment)))
    run = CoupledRun(start, exchange_dt=0.05)
    run.run(len(segment) - 1)
    assert [bits(d) for d in segment] == [bits(run.wheel_steps[k].data) for k in range(len(segment))]

    bag = read_bag(tmp_path / "bag")
    marks = {}
    for m in bag.by_topic(topics.PARAMETER_CHANGES.name):
        msg = deserialize_message(m.data, ParameterEvent)
        if reset_of_record(msg) == 1:
            marks[msg.node] = dict(ChangeRecord.from_msg(msg).values)
    assert sorted(marks) == ["/lce_engine", "/light_source", "/vehicle_odometry"]
    odometry = marks["/vehicle_odometry"]
    assert (odometry["initial_angle"], odometry["initial_angular_velocity"]) == (theta, omega)
    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.analysis.validation import validate

    rebuilt = load_run(tmp_path / "bag")
    assert rebuilt.resets == 1 and rebuilt.changes == () and rebuilt.parameters == start
    assert rebuilt.coverage.exchanges >= len(segment) and rebuilt.foreign.clean
    outcome = validate(rebuilt)
    assert outcome.passed, [c for c in outcome.checks if not c.passed]
