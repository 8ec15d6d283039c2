"""The DDS twin against the in-process CoupledRun: bit-exact, layout-independent, live parameters."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from lce_car_ros.core.coupling import CoupledRun, physical_fields
from lce_car_ros.core.schema import Node, Parameters
from lce_car_ros.nodes.sim import SimConfig, TwinResult, run_twin

pytestmark = pytest.mark.ros

DURATION = 50.0
DT = 0.05
N = round(DURATION / DT)


def bits(data: Sequence[float]) -> bytes:
    """The exact bit pattern of an array's physical fields (NaN == NaN here)."""
    fields = physical_fields(data)
    return struct.pack(f"<{len(fields)}d", *fields)


def _in_process(changes: tuple[tuple[int, dict[str, Any]], ...] = ()) -> CoupledRun:
    run = CoupledRun(Parameters(), exchange_dt=DT, changes=changes)
    run.run(N)
    return run


def _assert_same(result: TwinResult, run: CoupledRun) -> None:
    assert sorted(result.wheel_steps) == list(range(N + 1))
    assert sorted(result.laws) == list(range(N + 1))
    for k in range(N + 1):
        assert bits(result.wheel_steps[k]) == bits(run.wheel_steps[k].data), f"wheel step {k}"
        assert bits(result.schedules[k]) == bits(run.schedules[k].data), f"schedule {k}"
        assert bits(result.laws[k]) == bits(run.laws[k].data), f"law {k}"


@pytest.fixture(scope="module")
def reference_run() -> CoupledRun:
    return _in_process()


def test_composed_twin_equals_in_process_run_bit_for_bit(ros_domain: int, reference_run: CoupledRun) -> None:
    result = run_twin(SimConfig(Parameters(), duration=DURATION, exchange_dt=DT))
    assert not result.interrupted
    _assert_same(result, reference_run)
    # the twin's summary is the core's metrics of its own states
    assert result.summary is not None
    assert result.summary.pattern.value == "self-propulsion"
    # any drift would show: the wheel really moved
    assert result.wheel_steps[N][6] - result.wheel_steps[0][6] > 10.0


def test_three_processes_equal_composed(ros_domain: int, reference_run: CoupledRun) -> None:
    result = run_twin(SimConfig(Parameters(), duration=DURATION, exchange_dt=DT, processes=True))
    _assert_same(result, reference_run)


def _rows_and_events(builder: Any) -> tuple[bytes, bytes]:
    trajectory = builder.trajectory()
    return trajectory.samples.tobytes(), trajectory.events.tobytes()


@pytest.mark.parametrize("processes", [False, True], ids=["composed", "three-processes"])
def test_monitor_batches_give_the_same_trajectory(ros_domain: int, reference_run: CoupledRun,
                                                  processes: bool) -> None:
    """``lce-car sim``'s monitor (keep_arrays off) takes vehicle_odometry's batches instead of
    the lockstep topics: the same trajectory, bit for bit, and only the last arrays kept."""
    result = run_twin(SimConfig(Parameters(), duration=DURATION, exchange_dt=DT, processes=processes,
                                keep_arrays=False))
    assert result.exchanges == N
    assert result.builder is not None
    assert _rows_and_events(result.builder) == _rows_and_events(reference_run.builder)
    assert sorted(result.wheel_steps) == [N - 1, N] and not result.schedules
    assert bits(result.wheel_steps[N]) == bits(reference_run.wheel_steps[N].data)
    assert bits(result.laws[N]) == bits(reference_run.laws[N].data)


def _set_once(target: str, name: str, value: Any, at_exchange: int, replies: list[Any]):  # type: ignore[no-untyped-def]
    """A `during` hook that sends one SetParameters request through the standard service."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    state: dict[str, Any] = {}

    def hook(handle: Any, result: TwinResult) -> None:
        monitor_node = handle if not isinstance(handle, dict) else None
        if "future" in state:
            if state["future"].done() and not replies:
                replies.append(state["future"].result().results[0])
            return
        if result.builder is None or len(result.builder.rows) < at_exchange:
            return
        node = monitor_node if monitor_node is not None else handle[Node.VEHICLE_ODOMETRY]
        client = node.create_client(SetParameters, f"/{target}/set_parameters")
        request = SetParameters.Request()
        if isinstance(value, str) and value == "nan":
            request.parameters = [Parameter(name, value=math.nan).to_parameter_msg()]
        else:
            request.parameters = [Parameter(name, value=value).to_parameter_msg()]
        state["client"] = client
        state["future"] = client.call_async(request)

    return hook


@pytest.mark.parametrize("processes", [False, True], ids=["composed", "processes"])
def test_parameter_change_takes_effect_at_the_recorded_exchange(ros_domain: int, processes: bool) -> None:
    replies: list[Any] = []
    hook = _set_once("lce_engine", "damping", 0.02, at_exchange=300, replies=replies)
    result = run_twin(SimConfig(Parameters(), duration=DURATION, exchange_dt=DT, processes=processes), during=hook)
    assert replies and replies[0].successful, replies
    changed = [r for r in result.records if r.revision > 1]
    assert len(changed) == 1
    record = changed[0]
    assert record.owner is Node.LCE_ENGINE and record.values == (("damping", 0.02),)
    assert 300 <= record.exchange < N
    rebuilt = _in_process(((record.exchange, {"damping": 0.02}),))
    _assert_same(result, rebuilt)
    # and it did change the run: from that exchange on the laws differ from the unchanged run
    unchanged = _in_process()
    j = record.exchange
    assert bits(result.laws[j - 1]) == bits(unchanged.laws[j - 1].data)
    assert bits(result.laws[j]) != bits(unchanged.laws[j].data)


@pytest.mark.parametrize(
    ("target", "name", "value", "words"),
    [
        ("lce_engine", "gravity", 2000.0, "range"),
        ("lce_engine", "gravity", 0.0, "(0, 1000]"),
        ("light_source", "limit_temperature", "nan", "range"),
        ("vehicle_odometry", "wheel_radius", "big", "allowed: a finite number"),
        ("lce_engine", "tube_count", 3, "read-only"),
        ("vehicle_odometry", "initial_angle", 1.0, "read-only"),
        ("lce_engine", "thermal_contraction", 0.9, "limit_temperature"),  # α T0 < 1 needs the light's T0
    ],
)
def test_rejected_change_gives_a_reason_and_leaves_the_run_unchanged(
    ros_domain: int, reference_run: CoupledRun, target: str, name: str, value: Any, words: str
) -> None:
    replies: list[Any] = []
    hook = _set_once(target, name, value, at_exchange=100, replies=replies)
    config = SimConfig(Parameters().replace(limit_temperature=1.2) if words == "limit_temperature" else Parameters(),
                       duration=DURATION, exchange_dt=DT)
    result = run_twin(config, during=hook)
    assert replies, "no reply"
    assert not replies[0].successful
    assert words in replies[0].reason, replies[0].reason
    assert [r for r in result.records if r.revision > 1] == []
    if words != "limit_temperature":
        _assert_same(result, reference_run)


def test_integer_for_float_parameter_is_accepted(ros_domain: int) -> None:
    replies: list[Any] = []
    hook = _set_once("lce_engine", "gravity", 9, at_exchange=100, replies=replies)
    result = run_twin(SimConfig(Parameters(), duration=10.0, exchange_dt=DT), during=hook)
    assert replies and replies[0].successful, replies
    (record,) = [r for r in result.records if r.revision > 1]
    assert record.values == (("gravity", 9.0),) and isinstance(record.values[0][1], float)


def _tx_packets() -> dict[str, int]:
    counters = {}
    for line in Path("/proc/net/dev").read_text().splitlines()[2:]:
        name, _, rest = line.partition(":")
        name = name.strip()
        if name != "lo":
            counters[name] = int(rest.split()[9])
    return counters


def test_no_traffic_leaves_loopback(ros_domain: int) -> None:
    before = _tx_packets()
    if not before:
        pytest.skip("no non-loopback interface to watch")
    run_twin(SimConfig(Parameters(), duration=10.0, exchange_dt=DT))
    after = _tx_packets()
    assert {k: after[k] - before.get(k, 0) for k in after} == dict.fromkeys(after, 0)
