"""lce_car_ros/nodes/sim_control.py against a fake twin: the standard's semantics, then over DDS."""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from lce_car_ros.core.errors import LceCarError
from test.interfaces.conftest import missing_interfaces

try:
    from simulation_interfaces.msg import Result, SimulationState, SimulatorFeatures
    from simulation_interfaces.srv import ResetSimulation, SetSimulationState

    from lce_car_ros.nodes.sim_control import FEATURES, SimulationControl, TwinState
    from lce_car_ros.nodes.sim_control import OK as OK_OUTCOME

    STOPPED, PLAYING, PAUSED = (SimulationState.STATE_STOPPED, SimulationState.STATE_PLAYING,
                                SimulationState.STATE_PAUSED)
except ImportError:  # each test then fails with the reason (never skips); CI builds them first
    pass


@pytest.fixture(autouse=True)
def _interfaces_built() -> None:
    missing = missing_interfaces(Path(sys.prefix))
    if missing:
        pytest.fail(f"ROS interfaces not built into {sys.prefix}: {', '.join(missing)}; run `make install` "
                    "(scripts/build_interfaces.py) first", pytrace=False)


class FakeTwin:
    """A twin that counts exchanges; ``step`` takes ``delay`` seconds per exchange."""

    def __init__(self, delay: float = 0.0) -> None:
        self.paused = False
        self.exchange = 0
        self.resets = 0
        self.delay = delay
        self.refuse: str | None = None

    def _check(self) -> None:
        if self.refuse:
            raise LceCarError(self.refuse)

    def pause(self) -> None:
        self._check()
        self.paused = True

    def resume(self) -> None:
        self._check()
        self.paused = False

    def step(self, n: int) -> None:
        self._check()
        if not self.paused:
            raise LceCarError("step while playing")
        for _ in range(n):
            time.sleep(self.delay)
            self.exchange += 1

    def reset(self) -> None:
        self._check()
        self.exchange = 0
        self.resets += 1

    def state(self) -> TwinState:
        return TwinState.PAUSED if self.paused else TwinState.PLAYING


def test_features_name_what_is_served() -> None:
    features = SimulationControl(FakeTwin()).features()
    assert isinstance(features, SimulatorFeatures) and list(features.features) == list(FEATURES)
    assert SimulatorFeatures.STEP_SIMULATION_ACTION in features.features
    assert SimulatorFeatures.SPAWNING not in features.features and not features.spawn_formats


def test_step_needs_a_paused_twin_and_counts_exactly() -> None:
    twin = FakeTwin()
    control = SimulationControl(twin)
    assert control.state() == PLAYING
    refused = control.step(3)
    assert refused.code == Result.RESULT_OPERATION_FAILED and "not paused" in refused.message
    assert twin.exchange == 0
    assert control.set_state(PAUSED).code == Result.RESULT_OK and twin.paused
    assert control.step(3).code == Result.RESULT_OK and twin.exchange == 3
    assert control.step(1).code == Result.RESULT_OK and twin.exchange == 4
    zero = control.step(0)
    assert zero.code == Result.RESULT_OPERATION_FAILED and "at least 1" in zero.message and twin.exchange == 4


def test_state_transitions_follow_the_definitions() -> None:
    twin = FakeTwin()
    control = SimulationControl(twin)
    already = control.set_state(PLAYING)
    assert already.code == SetSimulationState.Response.ALREADY_IN_TARGET_STATE
    twin.exchange = 7
    assert control.set_state(STOPPED).code == Result.RESULT_OK
    assert control.state() == STOPPED and twin.paused and twin.exchange == 0 and twin.resets == 1
    assert control.set_state(STOPPED).code == SetSimulationState.Response.ALREADY_IN_TARGET_STATE
    assert control.set_state(PAUSED).code == Result.RESULT_OK and control.state() == PAUSED and twin.resets == 1
    assert control.set_state(STOPPED).code == Result.RESULT_OK and control.state() == STOPPED
    assert control.step(2).code == Result.RESULT_OK and control.state() == PAUSED and twin.exchange == 2
    assert control.set_state(STOPPED).code == Result.RESULT_OK
    assert control.set_state(PLAYING).code == Result.RESULT_OK and control.state() == PLAYING and not twin.paused
    for state in (SimulationState.STATE_QUITTING, SimulationState.STATE_NO_WORLD,
                  SimulationState.STATE_LOADING_WORLD):
        assert control.set_state(state).code == Result.RESULT_FEATURE_UNSUPPORTED
    unknown = control.set_state(200)
    assert unknown.code == Result.RESULT_OPERATION_FAILED and "200" in unknown.message
    assert control.state() == PLAYING


def test_reset_scopes() -> None:
    twin = FakeTwin()
    control = SimulationControl(twin)
    request = ResetSimulation.Request
    for scope in (request.SCOPE_DEFAULT, request.SCOPE_ALL, request.SCOPE_TIME | request.SCOPE_STATE,
                  request.SCOPE_TIME | request.SCOPE_STATE | request.SCOPE_SPAWNED):
        twin.exchange = 5
        assert control.reset(scope).code == Result.RESULT_OK and twin.exchange == 0
    for scope in (request.SCOPE_TIME, request.SCOPE_STATE, request.SCOPE_SPAWNED):
        twin.exchange = 5
        outcome = control.reset(scope)
        assert outcome.code == Result.RESULT_FEATURE_UNSUPPORTED and twin.exchange == 5, scope
    assert control.state() == PLAYING  # a reset keeps playing


def test_a_twins_refusal_is_reported_not_raised() -> None:
    twin = FakeTwin()
    control = SimulationControl(twin)
    twin.refuse = "peer lce_engine missing"
    outcome = control.set_state(PAUSED)
    assert outcome.code == SetSimulationState.Response.STATE_TRANSITION_ERROR and "lce_engine" in outcome.message
    assert control.reset(0).code == Result.RESULT_OPERATION_FAILED


def test_nothing_else_changes_the_twin_while_steps_run() -> None:
    twin = FakeTwin(delay=0.01)
    control = SimulationControl(twin)
    control.set_state(PAUSED)
    worker = threading.Thread(target=control.step, args=(40,))
    worker.start()
    time.sleep(0.1)
    try:
        assert control.state() == PAUSED  # queries are answered meanwhile
        for outcome in (control.step(1), control.reset(0), control.set_state(PLAYING)):
            assert outcome.code == Result.RESULT_INCORRECT_STATE
    finally:
        worker.join()
    assert twin.exchange == 40 and twin.resets == 0 and twin.paused


class SlowResetTwin(FakeTwin):
    """A FakeTwin whose reset takes ``hold`` seconds."""

    def __init__(self, hold: float) -> None:
        super().__init__()
        self.hold = hold

    def reset(self) -> None:
        time.sleep(self.hold)
        super().reset()


def test_a_change_under_way_makes_every_other_change_busy_at_once() -> None:
    """Never queued behind another change: refused with RESULT_INCORRECT_STATE ("busy: ...") at once."""
    twin = SlowResetTwin(hold=1.0)
    control = SimulationControl(twin)
    worker = threading.Thread(target=control.reset, args=(0,))
    worker.start()
    time.sleep(0.2)
    try:
        assert control.state() == PLAYING  # queries are answered meanwhile
        started = time.monotonic()
        for outcome in (control.reset(0), control.set_state(PAUSED), control.step(1), control.begin_steps(3)):
            assert outcome.code == Result.RESULT_INCORRECT_STATE and outcome.message.startswith("busy: a reset")
        assert time.monotonic() - started < 0.5 < twin.hold  # answered, not waited (a hang bound, 0.5 s)
    finally:
        worker.join()
    assert twin.resets == 1
    assert control.set_state(PAUSED).code == Result.RESULT_OK  # free again


class EntityTwin(FakeTwin):
    """A FakeTwin that is an EntitySource: the car at x = 0.4 m, 0.05 m/s."""

    def __init__(self) -> None:
        super().__init__()
        self.started = True

    def entity(self) -> Any:
        from lce_car_ros.nodes.sim_control import EntitySnapshot

        return EntitySnapshot(1.25, 0.4, 0.05, -0.01, 0.2, 7.0, 1.0) if self.started else None

    def place(self, x_m: float, v_m_s: float) -> None:
        self._check()
        self.placed = (x_m, v_m_s)


def test_entities_the_car_its_filters_and_refusals() -> None:
    from geometry_msgs.msg import Vector3
    from simulation_interfaces.msg import Bounds, EntityCategory, EntityFilters, TagsFilter

    twin = EntityTwin()
    control = SimulationControl(twin)
    assert control.filter_entities(EntityFilters())[0].code == Result.RESULT_FEATURE_UNSUPPORTED  # not served
    assert SimulatorFeatures.ENTITY_STATE_GETTING not in control.features().features
    control.entities = twin
    assert {SimulatorFeatures.ENTITY_STATE_GETTING, SimulatorFeatures.ENTITY_INFO_GETTING,
            SimulatorFeatures.ENTITY_CATEGORIES} <= set(control.features().features)
    assert SimulatorFeatures.ENTITY_STATE_SETTING in control.features().features
    ok, names = control.filter_entities(EntityFilters())
    assert (ok.code, names) == (Result.RESULT_OK, ["lce_car"])
    assert control.filter_entities(EntityFilters(filter="car$"))[1] == ["lce_car"]
    assert control.filter_entities(EntityFilters(filter="^car"))[1] == []
    static = EntityCategory(category=EntityCategory.CATEGORY_STATIC_OBJECT)
    assert control.filter_entities(EntityFilters(categories=[static]))[1] == []
    assert control.filter_entities(EntityFilters(tags=TagsFilter(tags=["x"])))[0].code == \
        Result.RESULT_FEATURE_UNSUPPORTED
    hull = Bounds(type=Bounds.TYPE_CONVEX_HULL, points=[Vector3(), Vector3(x=1.0), Vector3(y=1.0)])
    assert control.filter_entities(EntityFilters(bounds=hull))[0].code == Result.RESULT_FEATURE_UNSUPPORTED
    sphere = Bounds(type=Bounds.TYPE_SPHERE, points=[Vector3(x=0.7), Vector3(x=0.1)])  # 0.3 from the car: 0.1 + 0.2
    assert control.filter_entities(EntityFilters(bounds=sphere))[1] == ["lce_car"]
    sphere.points[0].x = 0.71
    assert control.filter_entities(EntityFilters(bounds=sphere))[1] == []
    negative = Bounds(type=Bounds.TYPE_SPHERE, points=[Vector3(), Vector3(x=-1.0)])
    assert control.filter_entities(EntityFilters(bounds=negative))[0].code == Result.RESULT_OPERATION_FAILED
    assert control.filter_entities(EntityFilters(filter="[a-"))[0].code == Result.RESULT_OPERATION_FAILED

    ok, info = control.entity_info("lce_car")
    assert ok.code == Result.RESULT_OK and info.category.category == EntityCategory.CATEGORY_ROBOT
    assert control.entity_info("other")[0].code == Result.RESULT_NOT_FOUND
    ok, state = control.entity_state("lce_car")
    assert ok.code == Result.RESULT_OK and state.header.frame_id == "odom"
    assert (state.header.stamp.sec, state.header.stamp.nanosec) == (1, 250_000_000)
    assert (state.pose.position.x, state.twist.linear.x, state.acceleration.linear.x) == (0.4, 0.05, -0.01)
    assert state.pose.orientation.w == 1.0 and state.twist.angular.y == 0.0
    assert control.entity_state("other")[0].code == Result.RESULT_NOT_FOUND
    twin.started = False
    assert control.entity_state("lce_car")[0].code == Result.RESULT_OPERATION_FAILED


def test_set_entity_state_places_the_car_along_x_and_refuses_the_rest() -> None:
    from simulation_interfaces.msg import EntityState
    from simulation_interfaces.srv import SetEntityState

    twin = EntityTwin()
    control = SimulationControl(twin)
    assert control.set_entity_state("lce_car", EntityState()).code == Result.RESULT_FEATURE_UNSUPPORTED  # not served
    control.entities = twin

    def state(frame: str = "odom", **parts: float) -> Any:
        s = EntityState()
        s.header.frame_id = frame
        for path, value in parts.items():
            obj = s
            *head, last = path.split("__")
            for name in head:
                obj = getattr(obj, name)
            setattr(obj, last, value)
        return s

    assert control.set_entity_state("lce_car", state(pose__position__x=0.1, twist__linear__x=0.3)) == OK_OUTCOME
    assert twin.placed == (0.1, 0.3)
    assert control.set_entity_state("lce_car", state("", twist__linear__x=-0.2)) == OK_OUTCOME  # "" is the world
    assert twin.placed == (0.0, -0.2)
    assert control.set_entity_state("lce_car", state(pose__orientation__w=-1.0)) == OK_OUTCOME  # the same rotation
    del twin.placed
    invalid = SetEntityState.Response.INVALID_POSE
    refusals = {
        "other": (Result.RESULT_NOT_FOUND, "'lce_car'"),
        "map": (Result.RESULT_OPERATION_FAILED, "header.frame_id 'map'"),
        "pose__position__y": (invalid, "pose.position.y = 0.5"),
        "pose__position__z": (invalid, "pose.position.z = 0.5"),
        "pose__orientation__z": (invalid, "allowed: the identity"),
        "twist__linear__y": (Result.RESULT_OPERATION_FAILED, "twist.linear.y = 0.5"),
        "twist__angular__y": (Result.RESULT_OPERATION_FAILED, "twist.angular.y = 0.5"),
    }
    for what, (code, words) in refusals.items():
        if what == "other":
            outcome = control.set_entity_state("other", state())
        elif what == "map":
            outcome = control.set_entity_state("lce_car", state("map"))
        else:
            outcome = control.set_entity_state("lce_car", state(**{what: 0.5}))
        assert (outcome.code, words in outcome.message) == (code, True), (what, outcome)
    for what in ("pose__position__x", "twist__linear__x", "acceleration__linear__x"):
        for bad in (math.nan, math.inf):
            outcome = control.set_entity_state("lce_car", state(**{what: bad}))
            code = invalid if what.startswith("pose") else Result.RESULT_OPERATION_FAILED
            assert outcome.code == code and "allowed: a finite number" in outcome.message, (what, outcome)
    assert not hasattr(twin, "placed")  # none of them reached the twin
    twin.refuse = "initial_angular_velocity out of range"
    refused = control.set_entity_state("lce_car", state(twist__linear__x=1e9))
    assert (refused.code, refused.message) == (Result.RESULT_OPERATION_FAILED, "initial_angular_velocity out of range")
    twin.refuse = None
    # one change at a time: a set while steps run is busy, and a set frees the twin again
    assert control.set_state(PAUSED) == OK_OUTCOME and control.begin_steps(1) == OK_OUTCOME
    assert control.set_entity_state("lce_car", state()).message.startswith("busy")
    control.end_steps()
    assert control.set_entity_state("lce_car", state()) == OK_OUTCOME and control.set_state(PLAYING) == OK_OUTCOME


# --- over DDS -------------------------------------------------------------------------------


@pytest.fixture
def served(ros_domain: int) -> Iterator[tuple[Any, FakeTwin, Any]]:
    """A SimControlServer on node ``/car1/twin`` with a fake twin, and a client node; both spun."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.node import Node

    from lce_car_ros.nodes.sim_control import SimControlServer

    context = rclpy.Context()
    rclpy.init(context=context)
    twin = FakeTwin(delay=0.002)
    server_node = Node("twin", namespace="/car1", context=context)
    server = SimControlServer(server_node, SimulationControl(twin))
    client_node = Node("sim_client", context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(server_node)
    executor.add_node(client_node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        yield client_node, twin, executor
    finally:
        executor.shutdown()
        spinner.join(timeout=10)
        server.destroy()
        server_node.destroy_node()
        client_node.destroy_node()
        rclpy.shutdown(context=context)


def _call(node: Any, srv_type: Any, name: str, request: Any) -> Any:
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=10.0), name
    future = client.call_async(request)
    deadline = time.monotonic() + 10.0
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert future.done(), name
    node.destroy_client(client)
    return future.result()


def _wait(future: Any, seconds: float = 20.0) -> Any:
    deadline = time.monotonic() + seconds
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert future.done()
    return future.result()


@pytest.mark.ros
def test_services_under_the_serving_nodes_private_names(served: tuple[Any, FakeTwin, Any]) -> None:
    from simulation_interfaces.srv import GetSimulationState, GetSimulatorFeatures, StepSimulation

    client, twin, _ = served
    features = _call(client, GetSimulatorFeatures, "/car1/twin/get_simulator_features",
                     GetSimulatorFeatures.Request())
    assert list(features.features.features) == list(FEATURES)
    step = _call(client, StepSimulation, "/car1/twin/step_simulation", StepSimulation.Request(steps=5))
    assert step.result.result == Result.RESULT_OPERATION_FAILED and twin.exchange == 0
    paused = _call(client, SetSimulationState, "/car1/twin/set_simulation_state",
                   SetSimulationState.Request(state=SimulationState(state=PAUSED)))
    assert paused.result.result == Result.RESULT_OK
    step = _call(client, StepSimulation, "/car1/twin/step_simulation", StepSimulation.Request(steps=5))
    assert step.result.result == Result.RESULT_OK and twin.exchange == 5
    state = _call(client, GetSimulationState, "/car1/twin/get_simulation_state", GetSimulationState.Request())
    assert state.state.state == PAUSED and state.result.result == Result.RESULT_OK
    reset = _call(client, ResetSimulation, "/car1/twin/reset_simulation", ResetSimulation.Request())
    assert reset.result.result == Result.RESULT_OK and twin.exchange == 0 and twin.paused


@pytest.mark.ros
def test_simulate_steps_gives_feedback_every_step_and_can_be_canceled(served: tuple[Any, FakeTwin, Any]) -> None:
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from simulation_interfaces.action import SimulateSteps

    client, twin, _ = served
    action = ActionClient(client, SimulateSteps, "/car1/twin/simulate_steps")
    assert action.wait_for_server(timeout_sec=10.0)

    refused = _wait(_wait(action.send_goal_async(SimulateSteps.Goal(steps=3))).get_result_async())
    assert refused.status == GoalStatus.STATUS_ABORTED
    assert refused.result.result.result == Result.RESULT_OPERATION_FAILED and twin.exchange == 0

    twin.paused = True
    # read off the action's feedback topic: rclpy's ActionClient drops feedback that arrives after
    # the result (seen on a loaded machine: the 25th missing)
    feedback: list[tuple[int, int]] = []
    sub = client.create_subscription(
        SimulateSteps.Impl.FeedbackMessage, "/car1/twin/simulate_steps/_action/feedback",
        lambda m: feedback.append((m.feedback.completed_steps, m.feedback.remaining_steps)), 100)
    deadline = time.monotonic() + 5.0
    while sub.get_publisher_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    handle = _wait(action.send_goal_async(SimulateSteps.Goal(steps=25)))
    done = _wait(handle.get_result_async())
    assert done.status == GoalStatus.STATUS_SUCCEEDED and done.result.result.result == Result.RESULT_OK
    assert twin.exchange == 25
    deadline = time.monotonic() + 5.0
    while len(feedback) < 25 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert feedback == [(k, 25 - k) for k in range(1, 26)]

    twin.delay = 0.01
    handle = _wait(action.send_goal_async(SimulateSteps.Goal(steps=100_000)))
    time.sleep(0.3)
    _wait(handle.cancel_goal_async())
    canceled = _wait(handle.get_result_async())
    assert canceled.status == GoalStatus.STATUS_CANCELED
    assert 25 < twin.exchange < 25 + 100_000
    assert f"canceled after {twin.exchange - 25} of 100000 steps" == canceled.result.result.error_message
    action.destroy()
