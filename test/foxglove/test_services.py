"""Pause, play, step and reset from Foxglove (issue 13): the live view offers the twin's
simulation_interfaces services as Foxglove services (cdr / ros2msg, as foxglove_bridge does), and a
client speaking the protocol (test/foxglove/client.py) drives a running `lce-car sim --foxglove`
with them, watching /clock through the live view itself."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("foxglove")
pytest.importorskip("simulation_interfaces")

from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from simulation_interfaces.msg import Result, SimulationState, SimulatorFeatures
from simulation_interfaces.srv import (
    GetSimulationState,
    GetSimulatorFeatures,
    ResetSimulation,
    SetSimulationState,
    StepSimulation,
)

from lce_car_ros.foxglove.server import bind
from lce_car_ros.foxglove.services import BRIDGED, service_definitions
from test.faults.helpers import child_env
from test.foxglove.client import FoxgloveClient

STEP_NS = 5_000_000  # one exchange of sim time at the defaults (Δ = 0.05 τ, τ = 0.1 s) [ns]
CLOCK = 1  # subscription id
NAMES = {"/sim_control/get_simulator_features": "simulation_interfaces/srv/GetSimulatorFeatures",
         "/sim_control/get_simulation_state": "simulation_interfaces/srv/GetSimulationState",
         "/sim_control/set_simulation_state": "simulation_interfaces/srv/SetSimulationState",
         "/sim_control/step_simulation": "simulation_interfaces/srv/StepSimulation",
         "/sim_control/reset_simulation": "simulation_interfaces/srv/ResetSimulation"}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Caller:
    """Service calls through the client, each with its own call id; answers decoded."""

    def __init__(self, client: FoxgloveClient) -> None:
        self.client = client
        self.next_id = 100

    def send(self, name: str, request: Any) -> int:
        self.next_id += 1
        self.client.call_service(name, self.next_id, bytes(serialize_message(request)))
        return self.next_id

    def call(self, name: str, request: Any, timeout_s: float = 30.0) -> tuple[Any, str | None]:
        """(decoded response, None) or (None, the failure's message)."""
        payload, failure = self.client.answer(self.send(name, request), timeout_s)
        if payload is None:
            return None, failure
        return deserialize_message(payload, _response_of(request)), None

    def ok(self, name: str, request: Any) -> Any:
        response, failure = self.call(name, request)
        assert failure is None, failure
        return response

    def set_state(self, state: int) -> tuple[Any, str | None]:
        return self.call("/sim_control/set_simulation_state", SetSimulationState.Request(
            state=SimulationState(state=state)))

    def state(self) -> int:
        return int(self.ok("/sim_control/get_simulation_state", GetSimulationState.Request()).state.state)


def _response_of(request: Any) -> Any:
    for srv in (GetSimulatorFeatures, GetSimulationState, SetSimulationState, StepSimulation, ResetSimulation):
        if isinstance(request, srv.Request):
            return srv.Response
    raise AssertionError(f"not a simulation_interfaces request: {request!r}")


def clocks(client: FoxgloveClient) -> list[int]:
    """The times /clock went through as relayed, decoded [ns], in arrival order (without the
    repeats of a paused twin, which publishes its held time every 0.2 s)."""
    with client.lock:
        data = list(client.got.data.get(CLOCK, ()))
    out: list[int] = []
    for _, payload in data:
        c = deserialize_message(payload, Clock).clock
        ns = c.sec * 1_000_000_000 + c.nanosec
        if not out or out[-1] != ns:
            out.append(ns)
    return out


def quiet(client: FoxgloveClient, for_s: float, within_s: float = 10.0) -> list[int]:
    """Wait until /clock's time has not moved for ``for_s``; its times then."""
    end = time.monotonic() + within_s
    seen = len(clocks(client))
    since = time.monotonic()
    while time.monotonic() < end:
        time.sleep(0.05)
        now = len(clocks(client))
        if now != seen:
            seen, since = now, time.monotonic()
        elif time.monotonic() - since >= for_s:
            return clocks(client)
    raise AssertionError(f"/clock's time did not stop within {within_s} s")


@pytest.fixture(params=[pytest.param((), id="root"), pytest.param(("--ros-args", "-r", "__ns:=/car3"), id="car3"),
                        pytest.param(("--processes",), id="processes")])
def sim(ros_domain: int, tmp_path: Path, request: pytest.FixtureRequest
        ) -> Iterator[tuple[subprocess.Popen[str], FoxgloveClient]]:
    """``lce-car sim --foxglove`` (in the namespace /car3 too: the services keep their names; and
    with ``--processes``: the twin's services in another process) and
    a client connected to it."""
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--rtf", "5",
                             "--no-record", "--foxglove", str(port), *request.param], cwd=tmp_path, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = None
    try:
        assert proc.stderr is not None
        first = proc.stderr.readline()
        assert f"ws://127.0.0.1:{port}" in first, first
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        yield proc, client
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if client is not None:
            client.close()


@pytest.mark.ros
def test_pause_step_play_reset_from_foxglove(sim: tuple[subprocess.Popen[str], FoxgloveClient]) -> None:
    proc, client = sim
    namespace = "/car3" if "/car3" in " ".join(map(str, proc.args)) else ""
    call = Caller(client)
    assert client.wait(lambda g: len(g.services) == len(NAMES) and "/clock" in g.channels, 30)
    info = client.got.server_info
    assert info is not None and {"parameters", "services", "time"} <= set(info["capabilities"])

    # -- advertised as foxglove_bridge advertises a ROS service
    assert {name: s["type"] for name, s in client.got.services.items()} == NAMES
    for name, s in client.got.services.items():
        request, response = service_definitions(s["type"])
        assert s["request"] == {"encoding": "cdr", "schemaName": f"{s['type']}_Request", "schemaEncoding": "ros2msg",
                                "schema": request}, name
        assert s["response"] == {"encoding": "cdr", "schemaName": f"{s['type']}_Response",
                                 "schemaEncoding": "ros2msg", "schema": response}, name
    assert "MSG: simulation_interfaces/SimulationState\n" in client.got.services[
        "/sim_control/set_simulation_state"]["request"]["schema"]
    client.subscribe({CLOCK: "/clock"})

    end = time.monotonic() + 60  # the server is up before the twin; sim plays the twin once every node is up
    early: set[str] = set()
    while True:
        response, failure = call.call("/sim_control/get_simulation_state", GetSimulationState.Request())
        if failure is not None:
            early.add(failure)
        elif response.state.state == SimulationState.STATE_PLAYING:
            break
        assert time.monotonic() < end, f"the twin did not start playing: {early}"
        time.sleep(0.05)
    assert early <= {"/sim_control/get_simulation_state: the twin has not started yet; try again in a moment",
                     f"/sim_control/get_simulation_state: the twin's {namespace}/sim_control/get_simulation_state "
                     "is not available (yet); try again in a moment"}, early
    features = call.ok("/sim_control/get_simulator_features", GetSimulatorFeatures.Request()).features
    assert SimulatorFeatures.SIMULATION_STATE_PAUSE in features.features
    assert client.wait(lambda g: len(g.data.get(CLOCK, ())) >= 20, 30)

    # -- a refusal comes back as a Service Call Failure with the twin's reason
    response, failure = call.call("/sim_control/step_simulation", StepSimulation.Request(steps=5))
    assert response is None
    assert failure == ("/sim_control/step_simulation: the simulation is not paused; pause it first "
                       "(RESULT_OPERATION_FAILED)")
    response, failure = call.call("/sim_control/reset_simulation", ResetSimulation.Request(
        scope=ResetSimulation.Request.SCOPE_TIME))
    assert failure is not None and failure.startswith("/sim_control/reset_simulation: reset scope 1: ")
    assert failure.endswith("(RESULT_FEATURE_UNSUPPORTED)")

    # -- pause: /clock stops
    response, failure = call.set_state(SimulationState.STATE_PAUSED)
    assert failure is None and response.result.result == Result.RESULT_OK
    held = quiet(client, 0.5)
    time.sleep(1.0)
    assert clocks(client) == held, "the paused twin's clock moved"
    assert call.state() == SimulationState.STATE_PAUSED
    _, failure = call.set_state(SimulationState.STATE_PAUSED)
    assert failure == ("/sim_control/set_simulation_state: the simulation is already paused "
                       "(ALREADY_IN_TARGET_STATE)")

    # -- step 5: exactly five more exchanges, one Δ apart, then held again
    response = call.ok("/sim_control/step_simulation", StepSimulation.Request(steps=5))
    assert response.result.result == Result.RESULT_OK
    after = quiet(client, 0.5)
    assert after[:len(held)] == held
    assert after[len(held):] == [held[-1] + i * STEP_NS for i in range(1, 6)]

    # -- reset: the clock goes back to 0 (and the server's time with it); still paused
    response = call.ok("/sim_control/reset_simulation", ResetSimulation.Request())
    assert response.result.result == Result.RESULT_OK
    reset = quiet(client, 0.5)
    assert reset[len(after):] == [0], reset[len(after):]
    assert client.wait(lambda g: bool(g.times) and g.times[-1] == 0, 5), client.got.times[-3:]
    assert call.state() == SimulationState.STATE_PAUSED

    # -- play: it runs again, from 0
    response, failure = call.set_state(SimulationState.STATE_PLAYING)
    assert failure is None and response.result.result == Result.RESULT_OK
    # like with like: the times /clock went through (raw messages also hold the paused repeats)
    end = time.monotonic() + 30
    while len(clocks(client)) < len(reset) + 20:
        assert time.monotonic() < end, "the twin did not play on"
        time.sleep(0.05)
    played = clocks(client)[len(reset):]
    assert played[:3] == [STEP_NS, 2 * STEP_NS, 3 * STEP_NS]
    assert call.state() == SimulationState.STATE_PLAYING

    # -- a payload that is not the request's CDR
    client.call_service("/sim_control/step_simulation", 7, b"\x00")
    _, failure = client.answer(7)
    assert failure is not None and failure.startswith("/sim_control/step_simulation: cannot read the request")
    assert "allowed: a CDR-encoded simulation_interfaces/srv/StepSimulation_Request" in failure

    # -- a long step still waiting when the run stops: the call fails with its reason, the run ends
    call.set_state(SimulationState.STATE_PAUSED)
    waiting = call.send("/sim_control/step_simulation", StepSimulation.Request(steps=1_000_000))
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    assert client.closed.wait(5)
    assert waiting not in client.got.responses
    assert client.got.failures[waiting]["message"] == ("/sim_control/step_simulation: the live view stopped "
                                                       "before the twin answered")


class FakeControl:
    """A stand-in for the twin's sim_control node, in its own context: a step that never ends
    (until released) and a state query that the twin refuses."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.executors import MultiThreadedExecutor

        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("sim_control", context=self.context)
        self.release = threading.Event()
        self.steps_asked: list[int] = []
        group = ReentrantCallbackGroup()
        self.node.create_service(StepSimulation, "sim_control/step_simulation", self._step, callback_group=group)
        self.node.create_service(GetSimulationState, "sim_control/get_simulation_state", self._state,
                                 callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _step(self, request: Any, response: Any) -> Any:
        self.steps_asked.append(int(request.steps))
        self.release.wait(30)
        response.result = Result(result=Result.RESULT_OK)
        return response

    @staticmethod
    def _state(_request: Any, response: Any) -> Any:
        response.result = Result(result=Result.RESULT_NOT_FOUND, error_message="a reason of the twin's")
        return response

    def close(self) -> None:
        import rclpy

        self.release.set()
        self.executor.shutdown(timeout_sec=2)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.ros
def test_a_waiting_call_does_not_hold_up_the_views_close(ros_domain: int) -> None:
    import rclpy

    from lce_car_ros.core.schema import Parameters

    fake = FakeControl()
    context = rclpy.context.Context()
    rclpy.init(context=context)
    view = bind("127.0.0.1", 0)
    client = FoxgloveClient(view.url)
    try:
        view.attach(context, SimpleNamespace(namespace="/", parameters=Parameters()))
        assert client.wait(lambda g: len(g.services) == len(BRIDGED), 10)
        call = Caller(client)
        end = time.monotonic() + 30  # until the relay's client has discovered the fake
        while True:
            _, failure = call.call("/sim_control/get_simulation_state", GetSimulationState.Request())
            if failure is None or "not available" not in failure:
                break
            assert time.monotonic() < end, failure
            time.sleep(0.05)
        # any result but RESULT_OK is a failure, with the twin's message and the code's name
        assert failure == "/sim_control/get_simulation_state: a reason of the twin's (RESULT_NOT_FOUND)"
        waiting = call.send("/sim_control/step_simulation", StepSimulation.Request(steps=3))
        end = time.monotonic() + 10
        while fake.steps_asked != [3]:  # the step has reached the twin, which holds it
            assert time.monotonic() < end, fake.steps_asked
            time.sleep(0.02)
        time.sleep(0.2)
        assert waiting not in client.got.responses and waiting not in client.got.failures
        t0 = time.monotonic()
        view.close()
        took = time.monotonic() - t0
        assert took < 15.0, f"close took {took:.2f} s with a call waiting"  # a hang bound (issue 20)
        assert client.closed.wait(5)
        assert client.got.failures[waiting]["message"] == ("/sim_control/step_simulation: the live view stopped "
                                                           "before the twin answered")
    finally:
        client.close()
        view.close()
        rclpy.try_shutdown(context=context)
        fake.close()


def test_a_call_before_the_twin_starts_fails_with_a_reason() -> None:
    view = bind("127.0.0.1", 0)
    client = FoxgloveClient(view.url)
    try:
        assert client.wait(lambda g: len(g.services) == len(BRIDGED), 10)
        client.call_service("/sim_control/get_simulation_state", 1, bytes(serialize_message(
            GetSimulationState.Request())))
        payload, failure = client.answer(1, 10)
        assert payload is None
        assert failure == "/sim_control/get_simulation_state: the twin has not started yet; try again in a moment"
    finally:
        client.close()
        view.close()


def test_service_definitions_split_the_srv_and_append_what_it_uses() -> None:
    from lce_car_ros.core.errors import BagError
    from lce_car_ros.foxglove.services import code_name

    request, response = service_definitions("simulation_interfaces/srv/GetSimulationState")
    assert "---" not in request and "MSG:" not in request  # an empty request: its comment only
    uses = [line for line in response.splitlines() if line.startswith("MSG: ")]
    assert uses == ["MSG: simulation_interfaces/Result", "MSG: simulation_interfaces/SimulationState"]
    assert response.startswith("SimulationState state\nResult result\n")
    request, _ = service_definitions("simulation_interfaces/srv/StepSimulation")
    assert request.splitlines()[-1] == "uint64 steps 1"
    assert code_name(SetSimulationState, SetSimulationState.Response.ALREADY_IN_TARGET_STATE) == \
        "ALREADY_IN_TARGET_STATE"
    assert code_name(StepSimulation, Result.RESULT_OPERATION_FAILED) == "RESULT_OPERATION_FAILED"
    assert code_name(StepSimulation, 77) == "result 77"
    with pytest.raises(BagError, match="allowed: 'package/srv/Type'"):
        service_definitions("simulation_interfaces/msg/Result")
    with pytest.raises(BagError, match=r"no \.srv file"):
        service_definitions("no_such_pkg/srv/Nothing")


NODE_MODULES = os.environ.get("LCE_FOXGLOVE_NODE_MODULES", "")


@pytest.mark.skipif(not (shutil.which("node") and NODE_MODULES and (
    Path(NODE_MODULES) / "@foxglove" / "rosmsg2-serialization").is_dir()),
    reason="needs node and LCE_FOXGLOVE_NODE_MODULES (a node_modules with @foxglove/rosmsg@5.0.5 and "
           "@foxglove/rosmsg2-serialization@3.1.0)")
def test_foxglove_libraries_read_and_write_the_advertised_schemas(tmp_path: Path) -> None:
    """As the Service Call panel does for a cdr service: the JSON request written as CDR from the
    advertised request schema reads back in rclpy as that request; the twin's CDR response reads
    in Foxglove's reader as the response."""
    import base64
    import json

    from lce_car_ros.foxglove.services import schema_of

    (tmp_path / "node_modules").symlink_to(Path(NODE_MODULES).resolve())
    script = tmp_path / "check.mjs"
    script.write_text((Path(__file__).parent / "foxglove_service_check.mjs").read_text(encoding="utf-8"))
    cases = [  # (service, JSON request, the request rclpy must read, a response of the twin)
        ("step_simulation", {"steps": 5}, StepSimulation.Request(steps=5), StepSimulation.Response(
            result=Result(result=Result.RESULT_OPERATION_FAILED, error_message="the simulation is not paused"))),
        ("set_simulation_state", {"state": {"state": 2}}, SetSimulationState.Request(
            state=SimulationState(state=2)), SetSimulationState.Response(result=Result(result=Result.RESULT_OK))),
        ("get_simulation_state", {}, GetSimulationState.Request(), GetSimulationState.Response(
            state=SimulationState(state=1), result=Result(result=Result.RESULT_OK))),
        ("reset_simulation", {"scope": 255}, ResetSimulation.Request(scope=255), ResetSimulation.Response(
            result=Result(result=Result.RESULT_OK))),
        ("get_simulator_features", {}, GetSimulatorFeatures.Request(), GetSimulatorFeatures.Response(
            features=SimulatorFeatures(features=[20, 31], custom_info="lce"))),
    ]
    schemas = {b.service: schema_of(b) for b in BRIDGED}
    jobs: list[dict[str, Any]] = []
    for service, request_json, _, response in cases:
        schema = schemas[service]
        assert schema.request is not None and schema.response is not None
        jobs.append({"schema": schema.request.schema.data.decode(), "encode": request_json})
        jobs.append({"schema": schema.response.schema.data.decode(),
                     "decode": base64.b64encode(bytes(serialize_message(response))).decode()})
    done = subprocess.run(["node", str(script)], input=json.dumps(jobs), capture_output=True, text=True,
                          check=True, timeout=60)
    results = json.loads(done.stdout)
    for i, (service, _, request, response) in enumerate(cases):
        written = base64.b64decode(results[2 * i]["cdr"])
        assert deserialize_message(written, type(request)) == request, service
        read = results[2 * i + 1]["message"]
        if hasattr(response, "result"):
            assert read["result"] == {"result": response.result.result,
                                      "error_message": response.result.error_message}, service
        if service == "get_simulation_state":
            assert read["state"] == {"state": 1}
        if service == "get_simulator_features":
            assert list(read["features"]["features"].values()) == [20, 31]  # a typed array, as JSON
            assert read["features"]["custom_info"] == "lce"
