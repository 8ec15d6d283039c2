"""``sim``: the whole twin, composed in one process (default) or as three child processes.

:func:`run_twin` is the one entry: it starts the three nodes (or processes) and a monitor
node that assembles the twin's own trajectory from its lockstep topics
(:class:`~lce_car_ros.core.coupling.TrajectoryBuilder`), holds the twin paused until every
participant has discovered the others, then runs it and returns a :class:`TwinResult`.

With ``config.bag`` the run is recorded by :class:`~lce_car_ros.nodes.recorder.SimRecorder`.
``attach`` adds observers of the run (for example a live viewer): each factory
``factory(context, config) -> Attachment`` returns an object offering ``node`` (an rclpy Node
added to the composed executor, or None if it runs elsewhere) and ``close() -> None`` (called
after the run, also on Ctrl-C/SIGTERM or an error).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node as RosNode
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import try_shutdown
from std_msgs.msg import UInt64
from std_srvs.srv import Trigger

from lce_car_ros.core.coupling import (
    DEFAULT_EXCHANGE_DT,
    DEFAULT_SUBSTEP,
    OWNERS,
    TorqueLaw,
    TrajectoryBuilder,
    WheelStep,
    revisions_of,
)
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.metrics import Summary, summarize
from lce_car_ros.core.schema import Node, Parameters, owned_by
from lce_car_ros.nodes import topics
from lce_car_ros.nodes._dds import apply_defaults, require_startable
from lce_car_ros.nodes._lockstep import (
    FOREIGN_STATUS,
    OBSERVERS_ALWAYS,
    PARENT_ENV,
    RECORDER_MATCHED_SERVICE,
    RUN_ID_PARAM,
    ForeignCounter,
    array_of_run,
    record_of_run,
    reset_of_record,
)
from lce_car_ros.nodes._params import ros_parameter
from lce_car_ros.nodes.executor import make_executor
from lce_car_ros.nodes.lce_engine import LceEngine
from lce_car_ros.nodes.light_source import LightSource
from lce_car_ros.nodes.recorder import SimRecorder
from lce_car_ros.nodes.vehicle_odometry import VehicleOdometry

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


class Attachment(Protocol):
    node: Any

    def close(self) -> None: ...


AttachmentFactory = Callable[[Any, "SimConfig"], Attachment]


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
    run_id: int = 0  # 0: a fresh random one (new_run_id)
    # Rows of trajectory the monitor keeps for the summary (WindowedBuilder); 0 = all of them.
    # `lce-car sim` keeps SUMMARY_ROWS, so that memory stays flat on runs of any length.
    summary_rows: int = 0
    namespace: str = "/"  # the nodes' namespace; run_twin sets it from --ros-args (-r __ns:=...)
    # --processes: node processes that died are started again, this many times in all (each logged
    # on stderr); the node rejoins from the newest snapshot its peers hold. 0: a death ends the run.
    respawns: int = 3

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
    builder: WindowedBuilder | None = None
    run_id: int = 0
    # messages ignored as foreign (not of this run), per participant (monitor, node name) and topic
    foreign: dict[str, dict[str, int]] = field(default_factory=dict)
    # nodes the recorder saw publishing on a recorded topic without a run id, not the twin's, per topic
    foreign_publishers: dict[str, list[str]] = field(default_factory=dict)
    # resets of the twin (ResetSimulation): the arrays, trajectory and summary are of the segment
    # since the last one; exchanges counts that segment's
    resets: int = 0
    respawned: list[str] = field(default_factory=list)  # --processes: "<node> rc=<code>" per restart

    @property
    def foreign_total(self) -> int:
        return sum(sum(c.values()) for c in self.foreign.values())

    @property
    def steps_per_s(self) -> float:
        return self.exchanges / self.wall_s if self.wall_s > 0 else math.nan


SUMMARY_ROWS = 2**18  # 262,144 exchanges: 13,107 τ at Δ = 0.05; ~17 MB of rows for two tubes


class RingRows:
    """The rows of a :class:`WindowedBuilder`: RowStore's interface over one float64 buffer of
    ``capacity`` rows, allocated once (a RowStore rebuilt at each trim let the heap grow in
    steps); :meth:`drop_oldest` forgets rows without moving any."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.width = 0
        self._buf: Any = None
        self._start = 0  # ring index of the oldest row
        self._count = 0

    def append(self, row: Sequence[float]) -> None:
        if self._buf is None:
            self.width = len(row)
            self._buf = np.empty((self.capacity, self.width))
        elif len(row) != self.width:
            raise ValueError(f"row of {len(row)} values; allowed: {self.width}")
        if self._count == self.capacity:
            raise IndexError("ring full: drop_oldest first")
        self._buf[(self._start + self._count) % self.capacity] = row
        self._count += 1

    def drop_oldest(self, n: int) -> None:
        n = min(n, self._count)
        self._start = (self._start + n) % self.capacity
        self._count -= n

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, index: int) -> tuple[float, ...]:
        i = range(self._count)[index]
        return tuple(float(v) for v in self._buf[(self._start + i) % self.capacity])

    def as_array(self, width: int) -> Any:
        """Shape (len, width), oldest first; a copy."""
        if self._count == 0:
            return np.empty((0, width))
        idx = (self._start + np.arange(self._count)) % self.capacity
        return self._buf[idx]


@dataclass
class WindowedBuilder(TrajectoryBuilder):
    """A TrajectoryBuilder that keeps at most ``max_rows`` rows (0: all): past that it drops the
    older half of its rows, with the events and switch errors before the first row it keeps.
    Its trajectory, and so the summary, then covers the last ``max_rows / 2`` to ``max_rows``
    exchanges (``window_start`` τ on); a run shorter than that is summarised whole, exactly as
    before. ``taken`` counts every exchange taken, ``first_row`` is the run's first row."""

    max_rows: int = 0
    taken: int = 0
    first_row: tuple[float, ...] | None = None
    _errors_at_trim: int = 0  # len(switch_errors) after the last trim: those since belong to the rows kept next time

    def __post_init__(self) -> None:
        if self.max_rows:
            self.rows = RingRows(self.max_rows)  # type: ignore[assignment]

    def _flush(self) -> None:
        k = self.taken
        while k in self.steps and k in self.laws and (k == 0 or k - 1 in self.laws):
            self._take(k)
            k = self.taken = k + 1
            if self.first_row is None:
                self.first_row = self.rows[0]
            if self.max_rows and len(self.rows) >= self.max_rows:
                self._trim()

    @property
    def window_start(self) -> float:
        """Time [τ] of the first row kept."""
        return self.rows[0][0] if len(self.rows) else 0.0

    def _trim(self) -> None:
        self.rows.drop_oldest(len(self.rows) - self.max_rows // 2)  # type: ignore[attr-defined]
        t0 = self.window_start
        self.events = [e for e in self.events if e[0] >= t0]
        # The rows kept are those taken since the previous trim: keep the switch errors of the same
        # exchanges (keeping the last max_rows / 2 errors let the list grow for ~5 M exchanges).
        del self.switch_errors[: self._errors_at_trim]
        self._errors_at_trim = len(self.switch_errors)


class _Monitor:
    """Subscribes to the lockstep topics and assembles the twin's trajectory (a plain rclpy node)."""

    def __init__(
        self, parameters: Parameters, context: Any, name: str = "lce_car_monitor", keep_arrays: bool = True,
        summary_rows: int = 0,
    ) -> None:
        self.node = RosNode(name, context=context)
        self.run_id = 0  # set by run_twin once the namespace is known, before any twin node exists
        self.foreign = ForeignCounter(self.node, None, 0)
        self.reported: dict[str, dict[str, int]] = {}  # the nodes' FOREIGN_STATUS, by node
        self.foreign_runs: set[int] = set()  # run ids of the foreign lockstep messages seen
        self.keep_arrays = keep_arrays
        self.result = TwinResult()
        self.parameters = parameters
        self.summary_rows = summary_rows
        self.builder = WindowedBuilder(parameters, max_rows=summary_rows)
        self.result.builder = self.builder
        self.counts = dict.fromkeys(OWNERS, 0)
        self.by_owner: dict[Node, list[Any]] = {o: [] for o in OWNERS}  # every record, by revision
        self.reset_revisions: dict[Node, list[int]] = {o: [] for o in OWNERS}  # of each owner's reset records
        self.segment = 0  # resets taken: arrays of an earlier segment are dropped
        self.early: list[tuple[str, tuple[float, ...]]] = []  # arrays whose records are not all in yet
        self.pending: list[tuple[str, tuple[float, ...]]] = []
        self.last_k: dict[str, int] = {}
        self.lost: str | None = None
        self.done: Future | None = None  # completed when ``target`` rows are in (or samples were lost)
        self.target: int | None = None
        self.turn_ends = math.inf  # monotonic s: ``done`` is completed at the first take after it
        if keep_arrays:  # every lockstep array as received on its own topic (tests compare them)
            lockstep = ((topics.WHEEL_STEP, "step"), (topics.SCHEDULE, "schedule"), (topics.TORQUE_LAW, "law"))
            for t, kind in lockstep:
                self.node.create_subscription(t.message_class, t.ros_name, self._on(kind), t.qos())
            self.topics = tuple(t.ros_name for t, _ in lockstep)
        else:  # one message per batch instead of two per exchange (topics.MONITOR_BATCH)
            b = topics.MONITOR_BATCH
            self.node.create_subscription(b.message_class, b.ros_name, self._on_batch, b.qos())
            self.topics = (b.ros_name,)
        pc = topics.PARAMETER_CHANGES
        self.node.create_subscription(pc.message_class, pc.ros_name, self._on_record, pc.qos())
        d = topics.DIAGNOSTICS
        self.node.create_subscription(d.message_class, d.ros_name, self._on_diagnostics, d.qos())
        # Every sim announces its run id in its namespace, so that of two starting at once the
        # younger knows it is the younger before either has taken an exchange.
        self.announced: set[int] = set()  # run ids of other sims in this namespace
        self.unknown_since: float | None = None  # monotonic s: other twin nodes seen, no run known
        self._run_pub = self.node.create_publisher(UInt64, RUN_TOPIC, _announce_qos())
        self.node.create_subscription(UInt64, RUN_TOPIC, self._on_run, _announce_qos())

    def announce(self, run_id: int) -> None:
        self.run_id = run_id
        self._run_pub.publish(UInt64(data=run_id))

    def _on_run(self, msg: Any) -> None:
        if int(msg.data) != self.run_id:
            self.announced.add(int(msg.data))

    def _on(self, kind: str) -> Callable[[Any], None]:
        topic = {"step": topics.WHEEL_STEP, "schedule": topics.SCHEDULE}.get(kind, topics.TORQUE_LAW).name

        def take(msg: Any) -> None:
            data = array_of_run(msg, self.run_id)
            if data is None:
                self.foreign.count(topic)
                if msg.layout.data_offset:
                    self.foreign_runs.add(int(msg.layout.data_offset))
            else:
                self._take(kind, data)

        return take

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name != FOREIGN_STATUS:
                continue
            values = {kv.key: kv.value for kv in status.values}
            if values.get("run_id") != str(self.run_id) or values.get("namespace") != self.node.get_namespace():
                continue
            skip = ("run_id", "namespace", "ignored")
            self.reported[status.hardware_id] = {k: int(v) for k, v in values.items()
                                                 if k not in skip and v.isdigit()}

    def _on_batch(self, msg: Any) -> None:
        if msg.layout.data_offset != self.run_id or len(msg.layout.dim) != 0 or len(msg.data) < 1:
            self.foreign.count(topics.MONITOR_BATCH.name)
            if msg.layout.data_offset:
                self.foreign_runs.add(int(msg.layout.data_offset))
            return
        data = msg.data
        i = 1
        for _ in range(int(data[0])):
            kind = "step" if data[i] == topics.BATCH_STEP else "law"
            length = int(data[i + 1])
            self._take(kind, tuple(data[i + 2 : i + 2 + length]))
            i += 2 + length

    def _take(self, kind: str, data: tuple[float, ...]) -> None:
        revs = revisions_of(data)
        if any(self.counts[o] < max(r, 1) for o, r in zip(OWNERS, revs, strict=True)):
            self.early.append((kind, data))  # its segment is known once its records are in
            return
        segment = sum(1 for r in self.reset_revisions[Node.VEHICLE_ODOMETRY] if r <= revs[OWNERS.index(
            Node.VEHICLE_ODOMETRY)])
        if segment < self.segment:
            return  # the rest of a segment a reset ended
        if segment > self.segment:
            self._new_segment(segment)
        k = int(data[0])
        # DDS delivers one writer's samples in order: a gap means the reader fell more
        # than topics.DEPTH samples behind and lost some.
        expected = self.last_k.get(kind, -1) + 1
        if k < expected:
            return  # a repeat (a restarted node replays its history)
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
        record = record_of_run(msg, self.run_id)
        if record is None:
            self.foreign.count(topics.PARAMETER_CHANGES.name)
            return
        if record.revision != self.counts[record.owner] + 1:
            return
        self.counts[record.owner] += 1
        self.result.records.append(record)
        self.by_owner[record.owner].append(record)
        reset = reset_of_record(msg)
        if reset is not None:
            self.reset_revisions[record.owner].append(record.revision)
        elif record.revision == 1:
            self.builder.start_values.update(record.values)
        elif len(self.reset_revisions[record.owner]) == self.segment:  # a change of this segment
            self.builder.changes.setdefault(record.exchange, {}).update(record.values)
        early, self.early = self.early, []
        for kind, data in early:
            self._take(kind, data)
        self._feed()

    def _new_segment(self, segment: int) -> None:
        """The twin was reset: start the trajectory over from the start values, with the changes
        each owner made after its reset record (all held: a segment's arrays count them)."""
        self.segment = self.result.resets = segment
        self.builder = WindowedBuilder(self.parameters, max_rows=self.summary_rows)
        self.result.builder = self.builder
        for o in OWNERS:
            held = self.by_owner[o]
            after = self.reset_revisions[o][segment - 1] if len(self.reset_revisions[o]) >= segment else len(held)
            if held:  # the segment's start: its reset record (a SetEntityState's holds another wheel state)
                start = after - 1 if len(self.reset_revisions[o]) >= segment else 0
                self.builder.start_values.update(held[start].values)
            for r in held[after:]:
                if r.revision not in self.reset_revisions[o]:
                    self.builder.changes.setdefault(r.exchange, {}).update(r.values)
        self.result.wheel_steps, self.result.schedules, self.result.laws = {}, {}, {}
        self.pending.clear()
        self.last_k.clear()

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
        return self.builder.taken

    def _check_done(self) -> None:
        if self.done is not None and not self.done.done() and (  # type: ignore[no-untyped-call]
                self.lost is not None or (self.target is not None and self.taken >= self.target)
                or time.monotonic() >= self.turn_ends):
            self.done.set_result(True)  # type: ignore[no-untyped-call]


RUN_ID_RANDOM_BITS = 10


def new_run_id() -> int:
    """A fresh run id in [1, MAX_RUN_ID]: the start time in 0.1 s (22 bits, wrapping every 4.85
    days) above 10 random bits, so two twins do not share one whatever their configuration (a
    hash of the configuration did: two runs of one configuration took each other's messages as
    their own) and the older of two is known from the ids alone (run_started). The recorder
    writes it as 0 (recorder.RecorderNode), so the same configuration still records the same bag."""
    stamp = int(time.time() * 10) % (1 << (32 - RUN_ID_RANDOM_BITS))
    run = stamp << RUN_ID_RANDOM_BITS | int.from_bytes(os.urandom(2), "big") % (1 << RUN_ID_RANDOM_BITS)
    return run or 1


def run_started(run_id: int) -> int:
    """The start stamp (0.1 s units, wrapping) of a run id from new_run_id."""
    return run_id >> RUN_ID_RANDOM_BITS


def _overrides(node: Node, config: SimConfig, paused: bool) -> list[Any]:
    out = [ros_parameter(s.name, getattr(config.parameters, s.name)) for s in owned_by(node)]
    out.append(ros_parameter(RUN_ID_PARAM, int(config.run_id)))
    if config.bag is not None:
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


def clock_remap(namespace: str) -> list[str]:
    """ROS arguments that point a node's sim time (rclpy's TimeSource reads ``/clock``) at the twin's
    own clock: in a namespace it is ``<ns>/clock`` (topics.CLOCK is relative), so two twins on one
    domain keep two clocks. Nothing in the root namespace."""
    return [] if namespace in ("", "/") else ["-r", f"/clock:={namespace.rstrip('/')}/clock"]


def _spawn(node: Node, config: SimConfig, paused: bool = True) -> subprocess.Popen[bytes]:
    # The user's ROS arguments first: a later value wins, and a params file (a dump of an
    # earlier run, say) must not give the node that run's id or undo the start pause.
    # paused=False: a respawn into a running twin (the run is not unpaused again).
    cmd = [sys.executable, "-m", NODE_MODULES[node], "--ros-args", *config.ros_args, *clock_remap(config.namespace)]
    for p in _overrides(node, config, paused=paused):
        cmd += ["-p", f"{p.name}:={_ros_arg(p.value)}"]
    # Own session: a terminal's Ctrl-C reaches only sim, which stops the children in order.
    # PARENT_ENV: the child dies with this process, SIGKILL included (run_node, PR_SET_PDEATHSIG).
    env = {**os.environ, PARENT_ENV: str(os.getpid())}
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=True, env=env)


class _Stop:
    """SIGINT/SIGTERM handler: marks the stop and ends the executor turn in progress (rclpy's
    EventsExecutor honours neither the turn's timeout nor a signal while events keep coming)."""

    def __init__(self) -> None:
        self.requested = False
        self.turn: Future | None = None

    def __call__(self, *_: object) -> None:
        self.requested = True
        self.end_turn()

    def end_turn(self) -> None:
        turn = self.turn
        if turn is not None and not turn.done():  # type: ignore[no-untyped-call]
            turn.set_result(False)  # type: ignore[no-untyped-call]


def _discovered(node: Any, monitored: Sequence[str]) -> bool:
    need_pub = (topics.WHEEL_STEP.ros_name, topics.SCHEDULE.ros_name, topics.TORQUE_LAW.ros_name)
    if any(node.count_publishers(t) < 1 for t in need_pub):
        return False
    if node.count_publishers(topics.PARAMETER_CHANGES.ros_name) < 3:
        return False
    if any(node.count_publishers(t) < 1 for t in monitored):
        return False
    # light, engine and odometry each subscribe to one lockstep topic, the monitor to ``monitored``
    return all(node.count_subscribers(t) >= 1 + (t in monitored) for t in need_pub)


def _set_paused(node: Any, value: bool, timeout_s: float) -> tuple[Any, Any] | None:
    """Ask vehicle_odometry (another process) to set ``paused``; (future, client) or None."""
    client = node.create_client(SetParameters, "vehicle_odometry/set_parameters")  # in the monitor's namespace
    if not client.wait_for_service(timeout_sec=timeout_s):
        return None
    return client.call_async(_paused_request(value)), client


def _paused_request(value: bool) -> Any:
    """The SetParameters request that sets vehicle_odometry's ``paused`` to ``value``."""
    request = SetParameters.Request()
    request.parameters = [ros_parameter("paused", value).to_parameter_msg()]
    return request


def run_twin(
    config: SimConfig,
    on_status: Callable[[TwinResult, float], None] | None = None,
    during: Callable[[Any, TwinResult], None] | None = None,
    attach: Sequence[AttachmentFactory] = (),
) -> TwinResult:
    """Run the twin to ``config.duration`` (or until SIGINT/SIGTERM) and summarise it.

    ``during(handle, result)`` is called once per executor turn (tests use it to change
    parameters mid-run); ``handle`` is the dict of node objects (composed) or the monitor node.
    """
    apply_defaults()  # loopback unless the user chose otherwise (docs/twin.md, its opening section)
    require_startable()  # a domain id or profile DDS cannot start with: one line, before anything starts
    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    context = rclpy.context.Context()
    rclpy.init(args=["lce_car_sim", "--ros-args", *config.ros_args] if config.ros_args else None,
               context=context, signal_handler_options=SignalHandlerOptions.NO)
    children: list[subprocess.Popen[bytes]] = []
    nodes: dict[Node, Any] = {}
    recorder: Recorder | None = None
    attached: list[Attachment] = []
    executor = make_executor(context)
    monitor: _Monitor | None = None
    try:
        monitor = _Monitor(config.parameters, context, name="lce_car_monitor", keep_arrays=config.keep_arrays,
                           summary_rows=config.summary_rows)
        looked_from = time.monotonic()
        executor.add_node(monitor.node)
        namespace = monitor.node.get_namespace()
        if config.run_id == 0:
            config = replace(config, run_id=new_run_id())
        config = replace(config, namespace=namespace)
        monitor.foreign.run_id = monitor.result.run_id = config.run_id
        monitor.announce(config.run_id)
        if config.bag is not None:
            recorder = SimRecorder(config.bag, config)
            if recorder.node is not None:
                executor.add_node(recorder.node)
        for factory in attach:
            attached.append(factory(context, config))
            if attached[-1].node is not None:
                executor.add_node(attached[-1].node)
        _refuse_a_second_twin(monitor, executor, looked_from, stop, own=set())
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
            _refuse_a_second_twin(monitor, None, looked_from, stop, own={n.value for n in OWNERS})
            if time.monotonic() > deadline:
                raise TimeoutError("the twin's nodes did not discover each other in time")
        if recorder is not None and not stop.requested:
            _await_recorder_matched(config, nodes, monitor.node, executor, deadline, stop)
        if not stop.requested:
            _unpause(config, nodes, monitor.node, executor, deadline)
        started = last_status = last_look = time.monotonic()
        printed_first = False  # the first status line comes at the first exchange, then every status_every_s
        target = config.exchanges + 1 if config.duration > 0 else None
        monitor.target = target
        while not stop.requested and (target is None or monitor.taken < target
                                      or (config.keep_arrays and target - 1 not in result.schedules)):
            if recorder is not None and not config.processes:
                _hold_for_recorder(recorder, monitor, stop)
            if during is None and (recorder is None or config.processes):
                # Many events per Python turn (the C++ executor loops); the monitor ends the turn
                # at once when the last exchange is in, or after TURN_S (the executor's own timeout
                # holds only while no event comes), and a signal ends it too. A fresh future each
                # turn: a done one would not spin at all while a kept array is still on its way.
                monitor.done = stop.turn = Future()  # type: ignore[no-untyped-call]
                monitor.turn_ends = time.monotonic() + TURN_S
                executor.spin_until_future_complete(monitor.done, timeout_sec=TURN_S)
            else:
                executor.spin_once(timeout_sec=0.1)
            if during is not None:
                during(nodes if not config.processes else monitor.node, result)
            now = time.monotonic()
            if now - started < WATCH_S and now - last_look >= 0.1:
                last_look = now
                _refuse_a_second_twin(monitor, None, looked_from, stop, own={n.value for n in OWNERS})
            first_status = printed_first is False and monitor.taken >= 2
            if on_status is not None and (first_status or now - last_status >= config.status_every_s):
                last_status, printed_first = now, True
                on_status(result, now - started)
            if monitor.lost is not None:
                raise RuntimeError(monitor.lost)
            _check_recorder(recorder)
            if config.processes and any(c.poll() is not None for c in children):
                _respawn(children, config, result, stop)
        result.wall_s = time.monotonic() - started
        if stop.requested:
            _freeze(config, nodes, monitor, executor)
        result.exchanges = max(0, monitor.taken - 1)
        result.interrupted = stop.requested
        result.foreign = _foreign_counts(monitor, nodes)
        if recorder is not None and getattr(recorder, "foreign", None):
            result.foreign["recorder"] = dict(recorder.foreign)  # type: ignore[attr-defined]
        if recorder is not None:
            result.foreign_publishers = getattr(recorder, "foreign_publishers", {})
        if monitor.taken >= 2:
            result.summary = summarize(monitor.builder.trajectory())
        return result
    finally:
        if recorder is not None and monitor is not None and hasattr(recorder, "expect"):
            recorder.expect(monitor.taken - 1, monitor.result.resets)  # every topic must reach what the monitor took
            if hasattr(recorder, "wait_caught_up"):
                recorder.wait_caught_up()  # (the node processes must live until then: DDS resends)
        for c in children:  # the twin is finished or frozen: stop its processes while the bag closes
            if c.poll() is None:
                c.send_signal(signal.SIGINT)
        if recorder is not None:
            recorder.close()
        for attachment in attached:
            attachment.close()
        _reap(children)
        executor.shutdown()
        for n in nodes.values():
            n.destroy_node()
        if monitor is not None:
            monitor.node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown(context=context)
        for s, h in old.items():
            signal.signal(s, h)


CHILD_EXIT_S = 1.0  # wall s the node processes get to exit after SIGINT before SIGKILL


def _respawn(children: list[subprocess.Popen[bytes]], config: SimConfig, result: TwinResult, stop: _Stop) -> None:
    """Start each node process that died (a signal, or a crash: exit status 1) again (playing: its
    peers hold the run; exit status 0 or 2, a stop or a refused start value, is not retried), up to
    ``config.respawns`` restarts in all, one stderr line each; past them (or with 0: --no-respawn)
    RuntimeError, as before. The node restores the newest snapshot its peers hold and redoes the
    exchanges since from their history (docs/faults.md), so the run goes on bit for bit."""
    dead = [(i, n, c.returncode) for i, (n, c) in enumerate(zip(OWNERS, children, strict=True))
            if c.returncode is not None]
    refused = any(rc in (0, 2) for _, _, rc in dead)  # it stopped on purpose or refused its input: would again
    if stop.requested or refused or len(result.respawned) + len(dead) > config.respawns:
        limit = f" (respawned {len(result.respawned)} of at most {config.respawns})" if config.respawns else ""
        raise RuntimeError("a node process exited early: " + ", ".join(f"{n.value} rc={rc}" for _, n, rc in dead)
                           + limit)
    for i, n, rc in dead:
        result.respawned.append(f"{n.value} rc={rc}")
        print(f"lce-car sim: the {n.value} process exited (rc={rc}); starting it again (restart "
              f"{len(result.respawned)} of at most {config.respawns})", file=sys.stderr, flush=True)
        children[i] = _spawn(n, config, paused=False)


def _reap(children: Sequence[subprocess.Popen[bytes]]) -> None:
    """Wait for the node processes, SIGINTed, at most CHILD_EXIT_S in all, then SIGKILL the rest:
    they are frozen or finished and hold nothing the run still needs (one in ~10 stopped runs on
    this busy machine did not exit within 5 s of SIGINT; cause not found)."""
    deadline = time.monotonic() + CHILD_EXIT_S
    for c in children:
        try:
            c.wait(timeout=max(0.01, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.kill()
            c.wait()


TWIN_NAMES = (*(n.value for n in OWNERS), "lce_car_monitor")
RUN_TOPIC = "lce_car/run"  # relative: each sim's run id (std_msgs/UInt64, transient-local), see _refuse_a_second_twin
ANNOUNCE_WAIT_S = 1.0  # wall s a sim seen in the graph gets for its run announcement to arrive
LOOK_S = 0.5  # wall s a starting sim looks for a running twin in its namespace before it starts its own
# ... and it keeps looking this long into its run: discovery of a running participant took up
# to 2.5 s here (16 tries on a busy machine: 0.01-0.56 s in twelve, 1.9-2.5 s in four; Fast DDS
# re-announces a participant every 3 s once its first announcements are missed), and matching
# the endpoints after that longer still. LOOK_S is not lengthened for that (issue 20, item 3; the
# validator's replay looks 3 s because it has no later look): a miss here is caught while the
# sim discovers its own nodes and in WATCH_S, before or soon after its first exchange, and a
# longer look would delay every start. Measured at load 16-18 on 2 cores (2026-12-22): a fresh
# participant saw a running twin's nodes 0.000-0.025 s after its node existed (15 tries), and 4
# of 4 second sims were refused before their first status line.
WATCH_S = 10.0


class SecondTwinError(LceCarError):
    """Another twin runs on this ROS domain in this namespace."""


def _refuse_a_second_twin(monitor: _Monitor, executor: Any, since: float, stop: _Stop, own: set[str]) -> None:
    """Raise SecondTwinError if a twin node (or another sim's monitor) of this namespace is in the
    graph, other than this run's own (each name of ``own`` may appear once), and this run is the
    younger: an older run id (run_started) was announced on RUN_TOPIC or came on a foreign lockstep
    message; or, before this run has taken an exchange, no other sim announced a run at all (twin
    nodes without a sim). So of two twins the younger stops and the older runs on, also when both
    start at once. A sim seen in the graph before its announcement has come is given
    ANNOUNCE_WAIT_S for it. With ``executor``, spin until LOOK_S after ``since`` first (discovery
    takes a moment)."""
    while executor is not None and not stop.requested and time.monotonic() < since + LOOK_S:
        executor.spin_once(timeout_sec=0.02)
    others = _twin_nodes_besides(monitor.node, own)
    if not others:
        monitor.unknown_since = None
        return
    if executor is not None:  # the look before starting: wait here for an announcement
        until = time.monotonic() + ANNOUNCE_WAIT_S
        while not stop.requested and not monitor.announced and time.monotonic() < until:
            executor.spin_once(timeout_sec=0.02)
    if not _an_older_run(monitor):
        if monitor.taken > 0 or monitor.announced:
            return  # the others are younger: they stop
        now = time.monotonic()
        monitor.unknown_since = monitor.unknown_since or now
        if executor is None and now - monitor.unknown_since < ANNOUNCE_WAIT_S:
            return  # their announcement may be on its way
    namespace = monitor.node.get_namespace()
    domain = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    where = "/" if namespace == "/" else namespace + "/"
    raise SecondTwinError(
        f"another twin is running on ROS_DOMAIN_ID={domain} in namespace {namespace} "
        f"({', '.join(where + n for n in others)}); stop it, or run this one apart with "
        f"--ros-args -r __ns:=/<name> or another ROS_DOMAIN_ID")


def _twin_nodes_besides(node: Any, own: set[str]) -> list[str]:
    """Twin node names in ``node``'s namespace beyond this run's own (each of ``own`` and the
    monitor itself may appear once)."""
    namespace = node.get_namespace()
    seen: dict[str, int] = {}
    for name, ns in node.get_node_names_and_namespaces():
        if ns == namespace and name in TWIN_NAMES:
            seen[name] = seen.get(name, 0) + 1
    ours = {node.get_name(), *own}
    return sorted(n for n, c in seen.items() if c > (1 if n in ours else 0))


def _an_older_run(monitor: _Monitor) -> bool:
    return any(_older(r, monitor.run_id) for r in monitor.foreign_runs | monitor.announced)


def _older(run: int, than: int) -> bool:
    """Whether run id ``run`` started before ``than`` (ties: the smaller id counts as older)."""
    return (run_started(run), run) < (run_started(than), than)


def _announce_qos() -> QoSProfile:
    return QoSProfile(  # type: ignore[no-untyped-call]
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _foreign_counts(monitor: _Monitor, nodes: dict[Node, Any]) -> dict[str, dict[str, int]]:
    """What the monitor and each node ignored as foreign: composed, read from the nodes; as
    processes, the counts they last reported on /diagnostics (FOREIGN_STATUS)."""
    out = dict(monitor.reported)
    for n, node in nodes.items():
        if node.foreign.counts:
            out[n.value] = dict(node.foreign.counts)
    if monitor.foreign.counts:
        out[monitor.node.get_name()] = dict(monitor.foreign.counts)
    return out


TURN_S = 0.05  # wall s of one executor turn of the run loop
UNPAUSE_RETRY_S = 1.0  # wall s without an answer after which the unpause request is sent again
FREEZE_S = 1.0  # at most this long to hold the twin and take what it published, after a signal


def _freeze(config: SimConfig, nodes: dict[Node, Any], monitor: _Monitor, executor: Any) -> None:
    """After SIGINT/SIGTERM: hold the twin (``paused``, which also sends the monitor the unfinished
    batch) and take what it published until it is quiet, so the summary covers every wheel step
    the twin published and a bag holds no more than that. Bounded by FREEZE_S: a twin that does
    not answer is summarised as far as the monitor got."""
    deadline = time.monotonic() + FREEZE_S
    pending = None
    if config.processes:
        pending = _set_paused(monitor.node, True, 0.3)
    elif Node.VEHICLE_ODOMETRY in nodes:
        nodes[Node.VEHICLE_ODOMETRY].set_parameters([ros_parameter("paused", True)])
    last, quiet_since = monitor.taken, time.monotonic()
    while time.monotonic() < deadline:
        monitor.done = Future()  # type: ignore[no-untyped-call]
        monitor.turn_ends = time.monotonic() + 0.02
        executor.spin_until_future_complete(monitor.done, timeout_sec=0.02)
        if monitor.taken != last:
            last, quiet_since = monitor.taken, time.monotonic()
        answered = pending is None or pending[0].done()
        if answered and time.monotonic() - quiet_since >= 0.15:
            return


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
        _check_recorder(recorder)
        time.sleep(0.001)
        if recorder.recorded_k != last:  # type: ignore[attr-defined]
            last, deadline = recorder.recorded_k, time.monotonic() + timeout_s  # type: ignore[attr-defined]
        elif time.monotonic() > deadline:
            raise RuntimeError(f"the recorder recorded nothing for {timeout_s:g} s")


class RecordingError(LceCarError):
    """The recorder could not write the bag (a full disk, say): the run stops."""


def _check_recorder(recorder: Recorder | None) -> None:
    failed = getattr(recorder, "failed", None)
    if failed:
        raise RecordingError(f"recording stopped: {failed}")


def _composed_nodes(config: SimConfig, context: Any) -> dict[Node, Any]:
    classes = {Node.LIGHT_SOURCE: LightSource, Node.LCE_ENGINE: LceEngine, Node.VEHICLE_ODOMETRY: VehicleOdometry}
    # one process: no node restarts alone, so vehicle_odometry need not look for a previous life
    extra: dict[Node, dict[str, Any]] = {Node.VEHICLE_ODOMETRY: {"snapshot_look_s": 0.0}}
    nodes = {n: classes[n](parameter_overrides=_overrides(n, config, paused=True), context=context,
                           cli_args=["--ros-args", *clock_remap(config.namespace)], **extra.get(n, {}))
             for n in OWNERS}
    for node in nodes.values():
        node.foreign.log = False  # the summary reports what they ignored
    return nodes


def _await_recorder_matched(config: SimConfig, nodes: dict[Node, Any], monitor_node: Any, executor: Any,
                            deadline: float, stop: _Stop) -> None:
    """Hold the start until every node's recorded volatile writers have matched the recorder
    (TwinNode.unmatched_by_recorder): the recorder seeing a writer does not mean the writer sees
    the recorder, and exchange 0 of a volatile topic written before then is lost."""
    if not config.processes:
        missing = {n: nodes[n].unmatched_by_recorder() for n in OWNERS}
        while any(missing.values()) and not stop.requested:
            if time.monotonic() > deadline:
                raise TimeoutError(_unmatched_reason(missing))
            executor.spin_once(timeout_sec=0.01)
            missing = {n: nodes[n].unmatched_by_recorder() for n in OWNERS}
        return
    service = RECORDER_MATCHED_SERVICE.removeprefix("~/")
    clients = {n: monitor_node.create_client(Trigger, f"{n.value}/{service}") for n in OWNERS}
    try:
        missing = {n: ["(no answer yet)"] for n in OWNERS}
        while any(missing.values()) and not stop.requested:
            calls = {n: clients[n].call_async(Trigger.Request()) for n in OWNERS
                     if missing[n] and clients[n].service_is_ready()}
            while not all(f.done() for f in calls.values()) and not stop.requested:
                if time.monotonic() > deadline:
                    raise TimeoutError(_unmatched_reason(missing))
                executor.spin_once(timeout_sec=0.01)
            for n, f in calls.items():
                answer = f.result()
                missing[n] = [] if answer.success else answer.message.split(", ")
            if any(missing.values()):
                if time.monotonic() > deadline:
                    raise TimeoutError(_unmatched_reason(missing))
                executor.spin_once(timeout_sec=0.01)
    finally:
        for client in clients.values():
            monitor_node.destroy_client(client)


def _unmatched_reason(missing: dict[Node, list[str]]) -> str:
    where = "; ".join(f"{n.value}: {', '.join(m)}" for n, m in missing.items() if m)
    return f"the recorder's subscriptions were not matched by the twin's writers in time ({where})"


def _unpause(config: SimConfig, nodes: dict[Node, Any], monitor_node: Any, executor: Any, deadline: float) -> None:
    if not config.processes:
        nodes[Node.VEHICLE_ODOMETRY].set_parameters([ros_parameter("paused", False)])
        return
    pending = _set_paused(monitor_node, False, max(0.1, deadline - time.monotonic()))
    if pending is None:
        raise TimeoutError("vehicle_odometry's parameter service did not appear in time")
    future, client = pending
    futures, asked = [future], time.monotonic()
    while not any(f.done() for f in futures):
        executor.spin_once(timeout_sec=0.01)
        if time.monotonic() > deadline:
            raise TimeoutError("vehicle_odometry did not accept 'paused' = false in time")
        if time.monotonic() - asked >= UNPAUSE_RETRY_S:
            # Fast DDS drops a service response it cannot send before the client's reader has
            # matched ("failed to send response (timeout)", seen in CI); the set is idempotent
            futures.append(client.call_async(_paused_request(False)))
            asked = time.monotonic()


