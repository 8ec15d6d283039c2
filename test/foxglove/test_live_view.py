"""`lce-car sim --foxglove`: a real WebSocket client against the running twin (issue 13, live view).

The client (test/foxglove/client.py) speaks the Foxglove WebSocket protocol; what it decodes is
compared with the twin's in-process replica (`CoupledRun`), value for value, as
test/nodes/test_twin.py compares the lockstep arrays.
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import struct
import time
from collections.abc import Sequence
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("foxglove")

from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from lce_car_ros.bag.schemas import full_definition
from lce_car_ros.core.coupling import CoupledRun, physical_fields
from lce_car_ros.core.schema import Node, Parameters
from lce_car_ros.foxglove.server import bind
from lce_car_ros.nodes import topics
from lce_car_ros.nodes.sim import SimConfig, TwinResult, run_twin
from test.faults.helpers import sockets_of
from test.foxglove.client import FoxgloveClient, Received

pytestmark = pytest.mark.ros

DT = 0.05
ODOM, TEMPS = 1, 2  # subscription ids
STATUS_ERROR = 2
TCP_LISTEN = 0x0A


def bits(data: Sequence[float]) -> bytes:
    fields = physical_fields(data)
    return struct.pack(f"<{len(fields)}d", *fields)


class Script:
    """The client's part, run from run_twin's ``during`` hook (the main thread, once per executor
    turn). It never waits: the twin's nodes answer the parameter services on this very thread."""

    def __init__(self, client: FoxgloveClient, limit_s: float = 90.0) -> None:
        self.client = client
        self.stage = 0
        self.change_seen_at: int | None = None
        self.deadline = time.monotonic() + limit_s
        self.stopped = False

    def _has(self, condition: Any) -> bool:
        with self.client.lock:
            return bool(condition(self.client.got))

    def __call__(self, handle: Any, result: TwinResult) -> None:
        c = self.client
        taken = len(result.builder.rows) if result.builder is not None else 0
        if self.stage == 0 and self._has(lambda g: len(g.data.get(ODOM, ())) >= 20
                                         and len(g.data.get(TEMPS, ())) >= 40):
            c.get_parameters([], "all")
            c.get_parameters(["/lce_engine.damping", "/vehicle_odometry.no_such", "/nobody.x"], "some")
            c.set_parameters([{"name": "/lce_engine.damping", "value": 0.02, "type": "float64"}], "set")
            self.stage = 1
        elif self.stage == 1 and self._has(lambda g: "set" in g.parameter_values and "all" in g.parameter_values):
            c.set_parameters([{"name": "/lce_engine.damping", "value": "nan"}], "nan")
            c.set_parameters([{"name": "/lce_engine.damping", "value": -1.0}], "negative")
            c.set_parameters([{"name": "/lce_engine.damping", "value": {"a": 1.0}}], "dict")
            self.stage = 2
        elif self.stage == 2 and self._has(lambda g: {"nan", "negative", "dict"} <= g.parameter_values.keys()
                                           and len(g.statuses) >= 3):
            self.change_seen_at = taken
            # a change made outside Foxglove (the node's own set, as `lce-car param set` would ask
            # for): pushed to the client that subscribed to it; rtf paces, it does not change the run
            handle[Node.VEHICLE_ODOMETRY].set_parameters([Parameter("rtf", value=2.5)])
            self.stage = 3
        stop = (self.stage == 3 and self.change_seen_at is not None and taken > self.change_seen_at + 60) or \
            time.monotonic() > self.deadline
        if stop and not self.stopped:
            self.stopped = True
            os.kill(os.getpid(), signal.SIGINT)  # run_twin's handler: the run stops, summarised


def _decoded(got: Received, sid: int, cls: type) -> list[tuple[int, Any]]:
    return [(stamp, deserialize_message(payload, cls)) for stamp, payload in got.data.get(sid, [])]


def _by_name(values: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {p["name"]: p for p in values}


def test_live_view_relays_the_twin_and_maps_its_parameters(ros_domain: int) -> None:
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Temperature

    params = Parameters()
    view = bind("127.0.0.1", 0)
    client = FoxgloveClient(view.url)
    try:
        assert client.subprotocol == "foxglove.sdk.v1"
        assert client.wait(lambda g: g.server_info is not None and "/odom" in g.channels, 10)
        info = client.got.server_info
        assert info is not None and {"parameters", "time"} <= set(info["capabilities"])
        for name, t in ((topics.ODOMETRY.name, "nav_msgs/msg/Odometry"),
                        (topics.TEMPERATURE.name, "sensor_msgs/msg/Temperature")):
            c = client.got.channels[name]
            assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == ("cdr", "ros2msg", t)
            assert c["schema"] == full_definition(t)
        relayed = set(client.got.channels)
        assert {t.name for t in (*topics.TOPICS, *topics.LIVE_SCENE)} | {"/lce_car/markers"} == relayed
        client.subscribe({ODOM: topics.ODOMETRY.name, TEMPS: topics.TEMPERATURE.name})
        client.send({"op": "subscribeParameterUpdates", "parameterNames": ["/vehicle_odometry.rtf"]})
        script = Script(client)
        result = run_twin(SimConfig(params, duration=0.0, exchange_dt=DT, rtf=2.0, quiet=True),
                          during=script, attach=[view.attach])
        assert script.stage == 3, f"the client's script stopped at stage {script.stage}"
        assert client.closed.wait(5), "the server did not stop with the run"
        got = client.got  # the reader has ended: nothing more comes
    finally:
        client.close()
        view.close()
    assert result.interrupted and result.exchanges > 60

    # -- parameters: get, set (accepted), NaN and out of range (refused, with the node's reason)
    everything = _by_name(got.parameter_values["all"])
    assert everything["/lce_engine.damping"] == {"name": "/lce_engine.damping", "type": "float64",
                                                 "value": params.damping}
    assert everything["/vehicle_odometry.wheel_radius"]["value"] == params.wheel_radius
    assert everything["/lce_engine.tube_count"]["value"] == params.tube_count  # an integer, untyped
    assert {"/light_source.limit_temperature", "/vehicle_odometry.paused"} <= set(everything)
    assert _by_name(got.parameter_values["some"]).keys() == {"/lce_engine.damping"}
    assert got.parameter_values["set"] == [{"name": "/lce_engine.damping", "type": "float64", "value": 0.02}]
    for rid in ("nan", "negative", "dict"):  # refused: the value in force is the one set before
        assert got.parameter_values[rid] == [{"name": "/lce_engine.damping", "type": "float64", "value": 0.02}]
    errors = [s["message"] for s in got.statuses if s["level"] == STATUS_ERROR]
    assert len(errors) == 3, got.statuses
    assert all(m.startswith("/lce_engine.damping: ") for m in errors)
    assert any("value: nan" in m for m in errors) and any("value: -1.0" in m for m in errors), errors
    assert any("not_set" in m and "allowed: a value" in m for m in errors), errors  # the node's request guard
    # pushed, without a request id: the change made outside Foxglove
    assert {"name": "/vehicle_odometry.rtf", "type": "float64", "value": 2.5} in got.pushed, got.pushed
    assert {p["name"] for p in got.pushed} == {"/vehicle_odometry.rtf"}  # only what it subscribed to

    # -- the accepted change is recorded once and the run follows it, bit for bit
    changed = [r for r in result.records if r.revision > 1]
    assert [(r.owner, r.values) for r in changed] == [(Node.LCE_ENGINE, (("damping", 0.02),))]
    j = changed[0].exchange
    n = result.exchanges
    replica = CoupledRun(params, exchange_dt=DT, changes=((j, {"damping": 0.02}),))
    replica.run(n)
    unchanged = CoupledRun(params, exchange_dt=DT)
    unchanged.run(n)
    for k in range(n + 1):
        assert bits(result.laws[k]) == bits(replica.laws[k].data), f"law {k}"
    assert bits(result.laws[j]) != bits(unchanged.laws[j].data)

    # -- odometry and tube temperatures as relayed, decoded from CDR, against the replica
    step_ns = DT * params.time_scale * 1e9
    radius_m = params.wheel_radius * params.length_scale
    odom = _decoded(got, ODOM, Odometry)
    temps = _decoded(got, TEMPS, Temperature)
    assert len(odom) >= 60 and len(temps) >= 120
    for stamp, msg in odom:
        header_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert stamp == header_ns  # the Message Data timestamp is the message's sim time
        k = round(header_ns / step_ns)
        assert abs(header_ns - k * step_ns) <= 1.0 and k <= n
        step = replica.wheel_steps[k].data
        assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
        assert msg.pose.pose.position.x == radius_m * (step[6] - params.initial_angle), f"odom x at k = {k}"
        assert msg.twist.twist.linear.x == radius_m * step[7], f"odom v at k = {k}"
    assert max(m.pose.pose.position.x for _, m in odom) > min(m.pose.pose.position.x for _, m in odom)
    seen_tubes = set()
    for stamp, msg in temps:
        header_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert stamp == header_ns
        k = round(header_ns / step_ns)
        tube = int(msg.header.frame_id.removeprefix("tube_"))
        seen_tubes.add(tube)
        assert msg.temperature == replica.outputs[k].celsius[tube], f"T_{tube} at k = {k}"
    assert seen_tubes == set(range(params.tube_count))

    # -- sim time as the server's time: whole exchanges, never going back
    assert len(got.times) >= 60
    assert all(b >= a for a, b in itertools.pairwise(got.times))
    assert all(abs(t - round(t / step_ns) * step_ns) <= 1.0 for t in got.times)
    assert max(got.times) <= n * step_ns + 1.0


def _outward_address() -> str | None:
    """An address of this host other than loopback (the one a default route would use), if any."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: a UDP connect sends nothing
            address = str(s.getsockname()[0])
        except OSError:
            return None
    return None if address.startswith("127.") or address == "0.0.0.0" else address


def _connects(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=2.0):
            return True
    except OSError:
        return False


@pytest.mark.parametrize("host", ["default", "0.0.0.0"])
def test_listens_on_loopback_only_unless_told(host: str) -> None:
    view = bind(port=0) if host == "default" else bind(host, 0)
    try:
        port = view.address.port
        listening = [s for s in sockets_of([os.getpid()]) if s.proto.startswith("tcp") and s.port == port
                     and s.state == TCP_LISTEN]
        assert [s.local for s in listening] == (["127.0.0.1"] if host == "default" else ["0.0.0.0"])
        assert _connects("127.0.0.1", port)
        outward = _outward_address()
        if outward is None:
            pytest.skip("this host has no address besides loopback to try")
        assert _connects(outward, port) is (host != "default")
    finally:
        view.close()


def test_close_is_prompt_and_frees_the_port() -> None:
    view = bind("127.0.0.1", 0)
    port = view.address.port
    client = FoxgloveClient(view.url)
    assert client.wait(lambda g: g.server_info is not None, 10)
    t0 = time.monotonic()
    view.close()
    took = time.monotonic() - t0
    assert client.closed.wait(5)
    client.close()
    assert took < 15.0, f"close took {took:.2f} s"  # a hang bound (issue 20), not a speed claim
    again = bind("127.0.0.1", port)  # the port is free again
    again.close()


def test_the_relays_label_knows_v_so_far_when_the_view_starts_mid_run() -> None:
    """A client that subscribes after the lockstep history has moved past k = 0 (topics.DEPTH
    exchanges) gets the arrays from some k0 > 0 on: the label's v̄ so far is R (θ − θ(0)) / t
    with the run's θ(0), not "-" (issue 21)."""
    from rosbags.typesys import Stores, get_typestore

    from lce_car_ros.foxglove.server import relay_scene
    from lce_car_ros.scene.messages import MARKERS

    params = Parameters()
    run = CoupledRun(params, exchange_dt=DT)
    run.run(80)
    scene = relay_scene(params, every=4)
    records = [r for k in range(40, 81) for r in (*scene.add_step(run.wheel_steps[k].data),
                                                  *scene.add_law(run.laws[k].data)) if r.topic == MARKERS]
    assert len(records) == 11  # k = 40, 44, ..., 80
    decode = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr
    for k, record in zip(range(40, 81, 4), records, strict=True):
        label = next(m.text for m in decode(record.data, "visualization_msgs/msg/MarkerArray").markers
                     if m.ns == "label")
        step = run.wheel_steps[k].data
        t = step[1] / params.time_scale
        mean = params.wheel_radius * (step[6] - params.initial_angle) / t
        assert f"v̄ = {mean:.4g} L_i/τ (so far)" in label, (k, label)
