"""``sim``: the whole twin, composed in one process (default) or as three child processes.

:func:`run_twin` is the one entry: it starts the three nodes (or processes) and a monitor
node that assembles the twin's own trajectory from its lockstep topics
(:class:`~lce_car_ros.core.coupling.TrajectoryBuilder`), holds the twin paused until every
participant has discovered the others, then runs it and returns a :class:`TwinResult`.

Recorder hook (issue 4): call :func:`register_recorder` with a factory
``factory(bag_dir: Path, config: SimConfig) -> Recorder``; the object it returns offers
``node`` (an rclpy Node added to the composed executor, or None if it runs elsewhere),
``ready() -> bool`` (True once its subscriptions have matched; the twin stays paused until
then) and ``close() -> None`` (called after the last exchange, or on Ctrl-C/SIGTERM).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node as RosNode
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import try_shutdown

from lce_car_ros.core.coupling import (
    DEFAULT_EXCHANGE_DT,
    DEFAULT_SUBSTEP,
    OWNERS,
    TorqueLaw,
    TrajectoryBuilder,
    WheelStep,
    revisions_of,
)
from lce_car_ros.core.metrics import Summary, summarize
from lce_car_ros.core.schema import Node, Parameters, owned_by
from lce_car_ros.nodes import topics
from lce_car_ros.nodes._dds import apply_defaults
from lce_car_ros.nodes._lockstep import OBSERVERS_ALWAYS
from lce_car_ros.nodes._params import ChangeRecord, ros_parameter

DEFAULT_DURATION = 200.0  # τ; 1000 τ takes minutes at the twin's speed
NODE_MODULES = {
    Node.LIGHT_SOURCE: "lce_car_ros.nodes.light_source",
    Node.LCE_ENGINE: "lce_car_ros.nodes.lce_engine",
    Node.VEHICLE_ODOMETRY: "lce_car_ros.nodes.vehicle_odometry",
}


class Recorder(Protocol):
    node: Any

    def ready(self) -> bool: ...

    def close(self) -> None: ...


RecorderFactory = Callable[[Path, "SimConfig"], Recorder]
_recorder_factory: RecorderFactory | None = None


def register_recorder(factory: RecorderFactory | None) -> None:
    """Install (or, with None, remove) the recorder used for ``--bag`` (issue 4)."""
    global _recorder_factory  # noqa: PLW0603
    _recorder_factory = factory


def recorder_available() -> bool:
    return _recorder_factory is not None


@dataclass(frozen=True)
class SimConfig:
    """One twin run. ``changes``: (sim time τ, node, name, value) set while it runs (tests)."""

    parameters: Parameters
    duration: float = DEFAULT_DURATION
    exchange_dt: float = DEFAULT_EXCHANGE_DT
    substep: float = DEFAULT_SUBSTEP
    rtf: float = 0.0
    processes: bool = False
    bag: Path | None = None
    ros_args: tuple[str, ...] = ()
    status_every_s: float = 2.0
    quiet: bool = False
    discovery_timeout_s: float = 30.0
    # Keep every received lockstep array in the result (tests compare them bit for bit);
    # `lce-car sim` keeps only the last two so that memory stays flat on long runs.
    keep_arrays: bool = True

    @property
    def exchanges(self) -> int:
        return round(self.duration / self.exchange_dt)


@dataclass
class TwinResult:
    """What a run produced: the twin's arrays as received, its trajectory and summary."""

    wheel_steps: dict[int, tuple[float, ...]] = field(default_factory=dict)
    schedules: dict[int, tuple[float, ...]] = field(default_factory=dict)
    laws: dict[int, tuple[float, ...]] = field(default_factory=dict)
    records: list[Any] = field(default_factory=list)
    summary: Summary | None = None
    exchanges: int = 0
    wall_s: float = 0.0
    interrupted: bool = False
    builder: TrajectoryBuilder | None = None

    @property
    def steps_per_s(self) -> float:
        return self.exchanges / self.wall_s if self.wall_s > 0 else math.nan


class _Monitor:
    """Subscribes to the lockstep topics and assembles the twin's trajectory (a plain rclpy node)."""

    def __init__(
        self, parameters: Parameters, context: Any, name: str = "lce_car_monitor", keep_arrays: bool = True
    ) -> None:
        self.node = RosNode(name, context=context)
        self.keep_arrays = keep_arrays
        self.result = TwinResult()
        self.builder = TrajectoryBuilder(parameters)
        self.result.builder = self.builder
        self.counts = dict.fromkeys(OWNERS, 0)
        self.pending: list[tuple[str, tuple[float, ...]]] = []
        self.last_k: dict[str, int] = {}
        self.lost: str | None = None
        self.done: Future | None = None  # completed when ``target`` rows are in (or samples were lost)
        self.target: int | None = None
        if keep_arrays:  # every lockstep array as received on its own topic (tests compare them)
            lockstep = ((topics.WHEEL_STEP, "step"), (topics.SCHEDULE, "schedule"), (topics.TORQUE_LAW, "law"))
            for t, kind in lockstep:
                self.node.create_subscription(t.message_class, t.name, self._on(kind), t.qos())
            self.topics = tuple(t.name for t, _ in lockstep)
        else:  # one message per batch instead of two per exchange (topics.MONITOR_BATCH)
            b = topics.MONITOR_BATCH
            self.node.create_subscription(b.message_class, b.name, self._on_batch, b.qos())
            self.topics = (b.name,)
        pc = topics.PARAMETER_CHANGES
        self.node.create_subscription(pc.message_class, pc.name, self._on_record, pc.qos())

    def _on(self, kind: str) -> Callable[[Any], None]:
        def take(msg: Any) -> None:
            self._take(kind, tuple(msg.data))

        return take

    def _on_batch(self, msg: Any) -> None:
        data = msg.data
        i = 1
        for _ in range(int(data[0])):
            kind = "step" if data[i] == topics.BATCH_STEP else "law"
            length = int(data[i + 1])
            self._take(kind, tuple(data[i + 2 : i + 2 + length]))
            i += 2 + length

    def _take(self, kind: str, data: tuple[float, ...]) -> None:
        k = int(data[0])
        # DDS delivers one writer's samples in order: a gap means the reader fell more
        # than topics.DEPTH samples behind and lost some.
        expected = self.last_k.get(kind, -1) + 1
        if k > expected and self.lost is None:
            self.lost = f"the monitor lost {kind} messages {expected}..{k - 1} (it fell behind the twin)"
        self.last_k[kind] = max(k, self.last_k.get(kind, -1))
        store = {"schedule": self.result.schedules, "step": self.result.wheel_steps}.get(kind, self.result.laws)
        store[k] = data
        if not self.keep_arrays:
            store.pop(k - 2, None)
        if kind == "schedule":
            return
        self.pending.append((kind, data))
        self._feed()

    def _on_record(self, msg: Any) -> None:
        record = ChangeRecord.from_msg(msg)
        if record is None or record.revision != self.counts[record.owner] + 1:
            return
        self.counts[record.owner] += 1
        self.result.records.append(record)
        if record.revision > 1:
            self.builder.changes.setdefault(record.exchange, {}).update(record.values)
        else:
            self.builder.start_values.update(record.values)
        self._feed()

    def _feed(self) -> None:
        while self.pending:
            kind, data = self.pending[0]
            revs = revisions_of(data)
            if any(self.counts[o] < max(r, 1) for o, r in zip(OWNERS, revs, strict=True)):
                return
            self.pending.pop(0)
            if kind == "step":
                self.builder.add_step(WheelStep(data))
            else:
                self.builder.add_law(TorqueLaw(data))
        self._check_done()

    @property
    def taken(self) -> int:
        return len(self.builder.rows)

    def _check_done(self) -> None:
        if self.done is not None and not self.done.done() and (  # type: ignore[no-untyped-call]
                self.lost is not None or (self.target is not None and self.taken >= self.target)):
            self.done.set_result(True)  # type: ignore[no-untyped-call]


def _overrides(node: Node, config: SimConfig, paused: bool) -> list[Any]:
    out = [ros_parameter(s.name, getattr(config.parameters, s.name)) for s in owned_by(node)]
    if config.bag is not None and recorder_available():
        out.append(ros_parameter("observer_topics", OBSERVERS_ALWAYS))  # a complete bag, whatever discovery does
    if node is Node.VEHICLE_ODOMETRY:
        out += [
            ros_parameter("exchange_dt", float(config.exchange_dt)),
            ros_parameter("substep", float(config.substep)),
            ros_parameter("duration", float(config.duration)),
            ros_parameter("rtf", float(config.rtf)),
            ros_parameter("paused", paused),
        ]
    return out


def _ros_arg(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def _spawn(node: Node, config: SimConfig) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", NODE_MODULES[node], "--ros-args"]
    for p in _overrides(node, config, paused=True):
        cmd += ["-p", f"{p.name}:={_ros_arg(p.value)}"]
    cmd += list(config.ros_args)
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=True)


class _Stop:
    def __init__(self) -> None:
        self.requested = False

    def __call__(self, *_: object) -> None:
        self.requested = True


def _discovered(node: Any, monitored: Sequence[str]) -> bool:
    need_pub = (topics.WHEEL_STEP.name, topics.SCHEDULE.name, topics.TORQUE_LAW.name)
    if any(node.count_publishers(t) < 1 for t in need_pub):
        return False
    if node.count_publishers(topics.PARAMETER_CHANGES.name) < 3:
        return False
    if any(node.count_publishers(t) < 1 for t in monitored):
        return False
    # light, engine and odometry each subscribe to one lockstep topic, the monitor to ``monitored``
    return all(node.count_subscribers(t) >= 1 + (t in monitored) for t in need_pub)


def _set_paused(node: Any, value: bool, timeout_s: float) -> tuple[Any, Any] | None:
    """Ask vehicle_odometry (another process) to set ``paused``; (future, client) or None."""
    client = node.create_client(SetParameters, "/vehicle_odometry/set_parameters")
    if not client.wait_for_service(timeout_sec=timeout_s):
        return None
    request = SetParameters.Request()
    request.parameters = [ros_parameter("paused", value).to_parameter_msg()]
    return client.call_async(request), client


def run_twin(
    config: SimConfig,
    on_status: Callable[[TwinResult, float], None] | None = None,
    during: Callable[[Any, TwinResult], None] | None = None,
) -> TwinResult:
    """Run the twin to ``config.duration`` (or until SIGINT/SIGTERM) and summarise it.

    ``during(handle, result)`` is called once per executor turn (tests use it to change
    parameters mid-run); ``handle`` is the dict of node objects (composed) or the monitor node.
    """
    apply_defaults()  # loopback unless the user chose otherwise (docs/twin.md, "DDS hygiene")
    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.context.Context()
    rclpy.init(args=["lce_car_sim", "--ros-args", *config.ros_args] if config.ros_args else None,
               context=context, signal_handler_options=SignalHandlerOptions.NO)
    children: list[subprocess.Popen[bytes]] = []
    nodes: dict[Node, Any] = {}
    recorder: Recorder | None = None
    executor = make_executor(context)
    monitor: _Monitor | None = None
    try:
        monitor = _Monitor(config.parameters, context, name="lce_car_monitor", keep_arrays=config.keep_arrays)
        executor.add_node(monitor.node)
        if config.bag is not None and _recorder_factory is not None:
            recorder = _recorder_factory(config.bag, config)
            if recorder.node is not None:
                executor.add_node(recorder.node)
        if config.processes:
            children = [_spawn(n, config) for n in OWNERS]
        else:
            nodes = _composed_nodes(config, context)
            for n in nodes.values():
                executor.add_node(n)
        result = monitor.result
        deadline = time.monotonic() + config.discovery_timeout_s
        while not stop.requested and not (_discovered(monitor.node, monitor.topics)
                                           and (recorder is None or recorder.ready())):
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise TimeoutError("the twin's nodes did not discover each other in time")
        if not stop.requested:
            _unpause(config, nodes, monitor.node, executor, deadline)
        started = last_status = time.monotonic()
        target = config.exchanges + 1 if config.duration > 0 else None
        monitor.target = target
        while not stop.requested and (target is None or monitor.taken < target
                                      or (config.keep_arrays and target - 1 not in result.schedules)):
            if recorder is not None and not config.processes:
                _hold_for_recorder(recorder, monitor, stop)
            if during is None and (recorder is None or config.processes):
                # Many events per Python turn (the C++ executor loops); the monitor ends the turn
                # at once when the last exchange is in. A fresh future each turn: a done one would
                # not spin at all while a kept array (the last schedule) is still on its way.
                monitor.done = Future()  # type: ignore[no-untyped-call]
                executor.spin_until_future_complete(monitor.done, timeout_sec=0.05)
            else:
                executor.spin_once(timeout_sec=0.1)
            if during is not None:
                during(nodes if not config.processes else monitor.node, result)
            now = time.monotonic()
            if on_status is not None and now - last_status >= config.status_every_s:
                last_status = now
                on_status(result, now - started)
            if monitor.lost is not None:
                raise RuntimeError(monitor.lost)
            if config.processes and any(c.poll() is not None for c in children):
                raise RuntimeError("a node process exited early: " + ", ".join(
                    f"{n.value} rc={c.returncode}" for n, c in zip(OWNERS, children, strict=True)
                    if c.returncode is not None))
        result.wall_s = time.monotonic() - started
        result.exchanges = max(0, monitor.taken - 1)
        result.interrupted = stop.requested
        if monitor.taken >= 2:
            result.summary = summarize(monitor.builder.trajectory())
        return result
    finally:
        if recorder is not None:
            if monitor is not None and hasattr(recorder, "expect"):
                recorder.expect(monitor.taken - 1)  # wait for every topic to reach what the monitor took
            recorder.close()
        for c in children:
            if c.poll() is None:
                c.send_signal(signal.SIGINT)
        for c in children:
            try:
                c.wait(timeout=10)
            except subprocess.TimeoutExpired:
                c.kill()
                c.wait()
        executor.shutdown()
        for n in nodes.values():
            n.destroy_node()
        if monitor is not None:
            monitor.node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown(context=context)
        for s, h in old.items():
            signal.signal(s, h)


MAX_RECORDER_LAG = 100  # exchanges a composed twin may run ahead of its recorder


def _hold_for_recorder(recorder: Recorder, monitor: _Monitor, stop: _Stop, timeout_s: float = 30.0) -> None:
    """Backpressure: hold a composed twin (do not spin its executor) while the recorder is more
    than MAX_RECORDER_LAG exchanges behind the monitor. The recorder is no lockstep peer and
    shares the GIL; unheld it fell seconds behind on a busy machine, and SIGKILL lost all of that
    (test/faults/test_recorder_kill.py). Pausing never changes the trajectory."""
    recorded = getattr(recorder, "recorded_k", None)
    if recorded is None:
        return
    deadline = time.monotonic() + timeout_s
    last = recorded
    while not stop.requested and monitor.taken - 1 - recorder.recorded_k > MAX_RECORDER_LAG:  # type: ignore[attr-defined]
        time.sleep(0.001)
        if recorder.recorded_k != last:  # type: ignore[attr-defined]
            last, deadline = recorder.recorded_k, time.monotonic() + timeout_s  # type: ignore[attr-defined]
        elif time.monotonic() > deadline:
            raise RuntimeError(f"the recorder recorded nothing for {timeout_s:g} s")


def make_executor(context: Any) -> Any:
    """The composed twin's executor: rclpy's EventsExecutor (C++, single-threaded, several times
    faster than SingleThreadedExecutor here) where available, else SingleThreadedExecutor.
    Either gives the same trajectory: the lockstep makes the result independent of callback order."""
    if os.environ.get("LCE_CAR_EXECUTOR", "events") == "events":
        try:
            from rclpy.experimental import EventsExecutor  # type: ignore[attr-defined]  # noqa: PLC0415

            return EventsExecutor(context=context)
        except ImportError:
            pass
    return SingleThreadedExecutor(context=context)


def _composed_nodes(config: SimConfig, context: Any) -> dict[Node, Any]:
    from lce_car_ros.nodes.lce_engine import LceEngine  # noqa: PLC0415 - they import this module
    from lce_car_ros.nodes.light_source import LightSource  # noqa: PLC0415
    from lce_car_ros.nodes.vehicle_odometry import VehicleOdometry  # noqa: PLC0415

    classes = {Node.LIGHT_SOURCE: LightSource, Node.LCE_ENGINE: LceEngine, Node.VEHICLE_ODOMETRY: VehicleOdometry}
    return {n: classes[n](parameter_overrides=_overrides(n, config, paused=True), context=context) for n in OWNERS}


def _unpause(config: SimConfig, nodes: dict[Node, Any], monitor_node: Any, executor: Any, deadline: float) -> None:
    if not config.processes:
        nodes[Node.VEHICLE_ODOMETRY].set_parameters([ros_parameter("paused", False)])
        return
    pending = _set_paused(monitor_node, False, max(0.1, deadline - time.monotonic()))
    if pending is None:
        raise TimeoutError("vehicle_odometry's parameter service did not appear in time")
    future, _client = pending
    while not future.done():
        executor.spin_once(timeout_sec=0.01)
        if time.monotonic() > deadline:
            raise TimeoutError("vehicle_odometry did not accept 'paused' = false in time")


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run lce_car_ros sim [lce-car sim options] [--ros-args ...]``."""
    from lce_car_ros.cli.main import main as cli_main  # noqa: PLC0415 - the CLI imports this module

    argv = list(sys.argv[1:] if args is None else args)
    return cli_main(["sim", *argv])


if __name__ == "__main__":
    sys.exit(main())
