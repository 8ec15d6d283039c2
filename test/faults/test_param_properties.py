"""Bad values through the twin's parameter services, on a running composed twin (hypothesis).

Every out-of-range, non-finite or wrongly typed value, and any value for a read-only
parameter, sent through ``/<node>/set_parameters`` (what ``ros2 param set`` and
``lce-car param set`` call) is refused with a reason naming the parameter; the twin keeps
running, and its recorded trajectory is bit-identical to the in-process run without those
attempts (no change record, no step taken differently)."""

from __future__ import annotations

import math
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")

from lce_car_ros.bag.reader import read_bag
from lce_car_ros.core.coupling import CoupledRun, physical_fields
from lce_car_ros.core.schema import SCHEMA, Kind, Node, Parameters, ParameterSpec
from test.core.test_properties import out_of_range
from test.faults.helpers import REPO, WHEEL_STEP, child_env, start_twin, wait_for_steps
from test.faults.observer import Observer

pytestmark = pytest.mark.ros

DURATION = 100.0  # τ; paced at rtf 1 (10 τ per wall second): about 10 s of running twin
DT = 0.05
EXAMPLES = 25  # each is one service round trip to the running twin


def bad_value(s: ParameterSpec) -> st.SearchStrategy[object]:
    """Values the parameter's owner must refuse: any value at all for a read-only parameter."""
    if s.read_only:
        return st.one_of(st.just(getattr(Parameters(), s.name)), out_of_range(s))
    lo, hi = s.allowed.low, s.allowed.high
    extra: list[st.SearchStrategy[object]] = [
        st.integers(min_value=math.floor(hi) + 1, max_value=2**62),
        st.integers(min_value=-(2**62), max_value=math.ceil(lo) - (0 if s.allowed.low_open else 1)),
    ]
    return st.one_of(out_of_range(s), *extra)


INT64 = range(-(2**63), 2**63)


def _ros_value(value: object) -> object:
    if isinstance(value, list) and not value:
        return [0, 1, 2]  # rclpy cannot type an empty list
    return value


def _sendable(value: object) -> bool:
    """False for integers outside int64, which no ROS client can put in a ParameterValue."""
    values = value if isinstance(value, list) else [value]
    return all(v in INT64 for v in values if isinstance(v, int) and not isinstance(v, bool))


def _refusable(s: ParameterSpec, value: object) -> bool:
    """False for the few draws that are in fact allowed (float rounding at an open bound)."""
    if s.read_only:
        return True
    try:
        s.coerce(value)
    except Exception:
        return True
    return False


def _set(observer: Observer, node: Node, name: str, value: object) -> Any:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = observer.clients.get(node)
    if client is None:
        client = observer.clients[node] = observer.node.create_client(SetParameters, f"/{node.value}/set_parameters")
        assert client.wait_for_service(timeout_sec=10), f"/{node.value}/set_parameters"
    request = SetParameters.Request()
    request.parameters = [Parameter(name, value=value).to_parameter_msg()]
    future = client.call_async(request)
    deadline = time.monotonic() + 10
    while not future.done():
        assert time.monotonic() < deadline, f"no reply from /{node.value}/set_parameters"
        time.sleep(0.002)
    return future.result().results[0]


def _bits(data: Any) -> bytes:
    fields = physical_fields(tuple(data))
    return struct.pack(f"<{len(fields)}d", *fields)


def test_bad_values_are_refused_with_a_reason_and_the_run_is_unchanged(ros_domain: int, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    observer = Observer()
    observer.clients = {}  # type: ignore[attr-defined]
    child = start_twin(bag, DURATION, rtf=1.0)
    tried: list[tuple[str, str, object, str]] = []
    try:
        wait_for_steps(bag / "bag_0.mcap", 20, child)

        @settings(max_examples=EXAMPLES, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow])
        @given(st.data())
        def attempt(data: st.DataObject) -> None:
            s = data.draw(st.sampled_from(SCHEMA), label="parameter")
            value = _ros_value(data.draw(bad_value(s), label="value"))
            if not _refusable(s, value) or not _sendable(value):
                return
            result = _set(observer, s.owner, s.name, value)
            tried.append((s.owner.value, s.name, value, result.reason))
            assert not result.successful, f"{s.owner.value} accepted {s.name} = {value!r}"
            assert s.name in result.reason, f"{s.name} = {value!r}: reason {result.reason!r}"

        attempt()
        # the run controls of vehicle_odometry are guarded too
        for name, value in (("rtf", -1.0), ("rtf", math.nan), ("exchange_dt", 0.1), ("paused", "yes"),
                            ("diagnostics_every", -3)):
            result = _set(observer, Node.VEHICLE_ODOMETRY, name, value)
            assert not result.successful and result.reason, (name, value, result.reason)
            tried.append(("vehicle_odometry", name, value, result.reason))
        # and `lce-car param set` says why, on one line, exit status 1
        cli = subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "param", "set", "lce_engine",
                              "gravity", "2000"], cwd=REPO, env=child_env(), capture_output=True, timeout=60,
                             check=False)
        lines = cli.stderr.decode().strip().splitlines() + cli.stdout.decode().strip().splitlines()
        assert cli.returncode == 1, (cli.returncode, lines)
        assert any("gravity" in line and "range" in line for line in lines), lines
        assert "Traceback" not in cli.stderr.decode()
        assert child.poll() is None, "the twin stopped while bad values were sent"
        observer.wait_for_k(min(observer.max_k() + 20, round(DURATION / DT)), timeout=30)  # it keeps running
        assert child.wait(timeout=120) == 0
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
        observer.close()
    assert len(tried) >= 10, tried
    b = read_bag(bag)
    assert len(b.by_topic("/lce_car/parameter_changes")) == 3  # the start records only
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    steps = {int(d.data[0]): d.data for d in (deserialize_message(m.data, Float64MultiArray)
                                              for m in b.by_topic(WHEEL_STEP))}
    n = round(DURATION / DT)
    assert sorted(steps) == list(range(n + 1))
    run = CoupledRun(Parameters(), exchange_dt=DT)
    run.run(n)
    different = [k for k in range(n + 1) if _bits(steps[k]) != _bits(run.wheel_steps[k].data)]
    assert different == [], f"wheel steps differ from the unchanged run at {different[:5]}"


def test_the_schema_has_something_to_refuse_for_every_parameter() -> None:
    """The strategy draws refusable values for every parameter (guards the test above)."""
    for s in SCHEMA:
        assert s.read_only or s.kind in (Kind.FLOAT, Kind.INT)
        assert _refusable(s, math.nan if s.kind is Kind.FLOAT else 1.5)
