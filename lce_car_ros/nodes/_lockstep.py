"""The lockstep protocol shared by the three nodes (docs/twin.md, "Lockstep protocol").

A node processes exchange k only when (1) its input array for k has arrived and (2) it holds
every change record that the input's revision counters announce (and, for k = 0, the start
record of every owner). It then applies the records that take effect at k, runs its role
from :mod:`lce_car_ros.core.coupling` and publishes its outputs, stamped with its own record
counts. No wall-clock wait is involved, so the trajectory does not depend on scheduling.

An owner that accepts a change while its last processed exchange is d makes it apply from
exchange d + 2: no node can have processed that exchange yet, and every node's input for it
carries (transitively) the owner's new count.

A reset (ResetSimulation, nodes/sim_control.py) is a change record too, marked with the integer
:data:`RESET_KEY` = e (the e-th reset of the run) in ``new_parameters``: vehicle_odometry, paused
and quiescent, publishes its reset record and the other two owners answer with theirs; each
holds its owner's start values and applies from exchange 0 of the new segment (stamp: the sim
time the last segment reached). Every node then starts over from its start state and start
parameters; the records after an owner's reset record are that segment's changes, and a
lockstep array of the new segment carries all three reset records in its counts, so none is
processed before its node has reset.

A node killed and started again rejoins at any exchange from a :class:`Snapshot` of its previous
life, which its two peers keep and republish for it (docs/twin.md, "Snapshots"); one that cannot
says so in one line (:data:`REJOIN_STATUS`).
"""

from __future__ import annotations

import array
import ctypes
import math
import os
import signal
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.clock import Clock, ClockType  # type: ignore[attr-defined]
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node as RosNode
from rclpy.parameter import Parameter
from rclpy.qos import QoSCompatibility, qos_check_compatible
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import ok as rclpy_ok
from rclpy.utilities import try_shutdown
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from lce_car_ros.core.coupling import OWNERS, exchange_time, revisions_of
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.schema import Node, Parameters, owned_by, spec
from lce_car_ros.nodes import diagnostics, topics
from lce_car_ros.nodes._dds import apply_defaults
from lce_car_ros.nodes._params import (
    ChangeRecord,
    as_float_if_exact,
    changed_values,
    descriptor,
    guard_parameter_services,
    refusal,
    ros_parameter,
    same_value,
    start_values,
    to_value_msg,
)
from lce_car_ros.nodes._peers import PeerWatch
from lce_car_ros.nodes.executor import make_executor

# ``observer_topics``: when a node publishes its observer topics (everything but the lockstep
# carriers, /clock, /diagnostics and the change records; docs/twin.md, "Observer topics").
# The hidden service a recording sim polls before it unpauses (TwinNode.unmatched_by_recorder).
RECORDER_MATCHED_SERVICE = "~/_recorder_matched"
OBSERVERS_ON_DEMAND = "on_demand"  # only while some subscription is matched (the default)
OBSERVERS_ALWAYS = "always"  # every exchange (sim sets this when it records: a complete bag)
OBSERVER_MODES = (OBSERVERS_ON_DEMAND, OBSERVERS_ALWAYS)


class ProtocolError(RuntimeError):
    """The lockstep saw something it cannot have: a change record that arrived too late."""


# Set by ``sim --processes`` to its pid in each child's environment: the child dies with it.
PARENT_ENV = "LCE_CAR_PARENT_PID"

# Isolation (docs/twin.md, "Isolation"): every message a node acts on carries its run's id: the
# lockstep arrays and the monitor batch in ``layout.data_offset`` (uint32; the layout has no
# dims, so no reader gives it a meaning, and ``data`` is untouched), the change records as the
# integer 'lce_car.run' in ``new_parameters``. 0 = a twin started by hand (the default).
RUN_ID_PARAM = "run_id"
RUN_KEY = "lce_car.run"
MAX_RUN_ID = 2**32 - 1
FOREIGN_STATUS = "lce_car/foreign"
RESET_KEY = "lce_car.reset"  # a reset record: the reset's number e = 1, 2, ... in the run
FOREIGN_REPORT_S = 0.1  # a burst of foreign messages is reported (log, /diagnostics) this long after it starts


def float_array(values: Sequence[float], run_id: int = 0) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.data = array.array("d", values)
    msg.layout.data_offset = run_id
    return msg


def array_of_run(msg: Any, run_id: int) -> tuple[float, ...] | None:
    """``msg.data`` of a lockstep array of run ``run_id`` (tagged, empty layout, an exact exchange
    index k >= 0 and the six-value head), else None: a foreign or malformed message."""
    if msg.layout.data_offset != run_id or len(msg.layout.dim) != 0 or len(msg.data) < 6:
        return None
    data = tuple(msg.data)
    k = data[0]
    if not (0.0 <= k < 2.0**53 and k == int(k)):
        return None
    return data


def run_of_record(msg: Any) -> int:
    """The run id a ParameterEvent carries (0 if none)."""
    for p in msg.new_parameters:
        if p.name == RUN_KEY:
            return int(p.value.integer_value) if p.value.type == ParameterType.PARAMETER_INTEGER else -1
    return 0


def reset_of_record(msg: Any) -> int | None:
    """The reset number a change record carries (:data:`RESET_KEY`), None for an ordinary one."""
    for p in msg.new_parameters:
        if p.name == RESET_KEY and p.value.type == ParameterType.PARAMETER_INTEGER:
            return int(p.value.integer_value)
    return None


def record_of_run(msg: Any, run_id: int) -> ChangeRecord | None:
    """The twin's change record in ``msg`` if it belongs to run ``run_id``, else None."""
    if run_of_record(msg) != run_id:
        return None
    try:
        return ChangeRecord.from_msg(msg)
    except (ValueError, TypeError, OverflowError):  # an unknown parameter type, say
        return None


_SCHEMA_NAMES = tuple(Parameters.SPECS)
REJOIN_STATUS = "lce_car/rejoin"
REJOIN_WAIT_S = 2.0  # wall s a node waits at a gap in its input (the peers' history) before it says so


@dataclass(frozen=True)
class OwnRecord:
    """One of a node's own change records as its snapshot carries it: with its reset number (None
    for an ordinary record) and the stamp [s] it was published with."""

    record: ChangeRecord
    reset: int | None
    stamp_s: float


@dataclass(frozen=True)
class Snapshot:
    """What another instance of a node needs to go on exactly from exchange ``k`` (docs/twin.md,
    "Snapshots"): the state the node started exchange ``k`` of reset segment ``segment`` with
    (``state``: the role's and the node's float64 values; ``k`` 0: none, change records only),
    the record counts it held then (``counts``), Δ [s] and its own change records."""

    k: int
    segment: int
    counts: tuple[int, int, int]
    exchange_dt_s: float
    state: tuple[float, ...]
    records: tuple[OwnRecord, ...]

    @property
    def key(self) -> tuple[int, int, int]:
        """Newer snapshots have larger keys: a later segment, a later exchange, more records."""
        return self.segment, self.k, len(self.records)

    def to_array(self) -> list[float]:
        out = [float(self.k), float(self.segment), *map(float, self.counts), self.exchange_dt_s,
               float(len(self.state)), *self.state, float(len(self.records))]
        for own in self.records:
            r = own.record
            out += [float(r.revision), float(r.exchange), float(-1 if own.reset is None else own.reset), own.stamp_s,
                    float(len(r.values))]
            for name, value in r.values:
                out += [float(_SCHEMA_NAMES.index(name)), 0.0 if isinstance(value, float) else 1.0, float(value)]
        return out

    @classmethod
    def from_array(cls, data: Sequence[float], owner: Node) -> Snapshot | None:
        """The snapshot of ``owner`` an array holds; None if it is malformed."""
        try:
            ints = [int(v) for v in data[:5]]
            if any(v != d for v, d in zip(ints, data[:5], strict=True)) or min(ints) < 0:
                return None
            at = 7 + int(data[6])
            state = tuple(float(v) for v in data[7:at])
            count = int(data[at])
            at += 1
            records = []
            for _ in range(count):
                revision, exchange, reset, stamp_s, m = data[at : at + 5]
                at += 5
                values: list[tuple[str, float | int]] = []
                for _ in range(int(m)):
                    index, is_int, value = data[at : at + 3]
                    at += 3
                    name = _SCHEMA_NAMES[int(index)]
                    values.append((name, int(value) if is_int else float(value)))
                records.append(OwnRecord(ChangeRecord(owner, int(revision), int(exchange), tuple(values)),
                                         None if reset < 0 else int(reset), float(stamp_s)))
            if at != len(data):
                return None
        except (IndexError, ValueError, OverflowError):
            return None
        return cls(ints[0], ints[1], (ints[2], ints[3], ints[4]), float(data[5]), state, tuple(records))


class ForeignCounter:
    """Counts the messages a node ignored as foreign, per topic, and reports each burst once,
    FOREIGN_REPORT_S after it starts: a warning log line and a /diagnostics status
    :data:`FOREIGN_STATUS` (level WARN; keys ``run_id``, ``namespace``, ``ignored`` and one per
    topic). No log line in a node that ``sim`` started (``log`` False): sim reports the counts."""

    def __init__(self, node: Any, publisher: Any, run_id: int) -> None:
        self.node = node
        self.publisher = publisher
        self.run_id = run_id
        self.log = PARENT_ENV not in os.environ
        self.counts: dict[str, int] = {}
        self._timer: Any = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def count(self, topic: str) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self._timer is None and self.publisher is not None:
            self._timer = self.node.create_timer(FOREIGN_REPORT_S, self.report, clock=self._steady)

    def report(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self.node.destroy_timer(self._timer)
            self._timer = None
        if self.log:
            by_topic = ", ".join(f"{t} {n}" for t, n in sorted(self.counts.items()))
            self.node.get_logger().warning(
                f"ignored {self.total} foreign messages (not of run {self.run_id}: another participant publishes "
                f"the twin's topics on this domain and namespace): {by_topic}")
        status = DiagnosticStatus()
        status.level = DiagnosticStatus.WARN
        status.name = FOREIGN_STATUS
        status.hardware_id = self.node.get_name()
        status.message = f"ignored {self.total} foreign messages"
        status.values = [KeyValue(key="run_id", value=str(self.run_id)),
                         KeyValue(key="namespace", value=self.node.get_namespace()),
                         KeyValue(key="ignored", value=str(self.total)),
                         *(KeyValue(key=t, value=str(n)) for t, n in sorted(self.counts.items()))]
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status]
        diagnostics.publish(self.publisher, msg)


class TwinNode(RosNode):
    """Base of light_source, lce_engine and vehicle_odometry: parameters and lockstep."""

    ROLE: Node
    INPUT: topics.Topic | None = None
    # the core role (coupling.LightRole, EngineRole) whose state is the node's whole state: the
    # defaults below snapshot and restore it; vehicle_odometry, with more state, overrides them
    ROLE_CLASS: Any = None
    role: Any
    _state_snapshot: tuple[int, tuple[float, ...]] | None  # (k, state) of the newest snapshot in this segment

    def __init__(self, *, parameter_overrides: Sequence[Parameter] = (), **kwargs: Any) -> None:
        overrides = [ros_parameter("use_sim_time", True), *parameter_overrides]
        super().__init__(self.ROLE.value, parameter_overrides=overrides, **kwargs)
        guard_parameter_services(self)  # a malformed set request is refused, never raised (docs/faults.md)
        self.records: dict[Node, list[ChangeRecord]] = {o: [] for o in OWNERS}
        self.last_done = -1  # last exchange processed
        self.next_k = 0
        self.inbox: dict[int, tuple[float, ...]] = {}
        self.in_force: Parameters | None = None  # the parameters of the exchange being processed
        self.protocol_error: str | None = None
        self.segment = 0  # resets this node has made (RESET_KEY)
        self.reset_revision = dict.fromkeys(OWNERS, 0)  # per owner: revision of its latest reset record
        self.reset_number = dict.fromkeys(OWNERS, 0)  # per owner: the number of that reset
        self._floor = (0, 0, 0)  # reset_revision in OWNERS order: an array with a lower count is stale
        own = {}
        for s in owned_by(self.ROLE):
            value = self.declare_parameter(s.name, s.default, descriptor(s)).value
            try:
                own[s.name] = spec(s.name).coerce(value)
            except ParameterError as exc:
                raise SystemExitError(str(exc)) from None
        self.known: dict[str, float | int] = {**Parameters().as_dict(), **own}
        self.run_id = int(self.declare_parameter(RUN_ID_PARAM, 0, ParameterDescriptor(
            description="the run's id (sim sets it): messages of another run are ignored and counted",
            type=ParameterType.PARAMETER_INTEGER, read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=MAX_RUN_ID, step=1)])).value)
        observers = self.declare_parameter(
            "observer_topics", OBSERVERS_ON_DEMAND, ParameterDescriptor(
                description="when to publish the observer topics: 'on_demand' (while a subscriber is matched) "
                            "or 'always' (every exchange)",
                type=ParameterType.PARAMETER_STRING, additional_constraints=" or ".join(OBSERVER_MODES)),
        ).value
        reason = _observer_refusal([ros_parameter("observer_topics", observers)])
        if reason is not None:
            raise SystemExitError(reason)
        self.observers_always = observers == OBSERVERS_ALWAYS
        self._volatile_publishers: list[tuple[topics.Topic, Any]] = []
        self.create_service(Trigger, RECORDER_MATCHED_SERVICE, self._recorder_matched)
        self.declare_controls()
        self.add_pre_set_parameters_callback(self._exact_ints_as_floats)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._post_set)
        self.change_pub = self.create_publisher(
            topics.PARAMETER_CHANGES.message_class, topics.PARAMETER_CHANGES.ros_name,
            topics.PARAMETER_CHANGES.qos(),
        )
        self.create_subscription(
            topics.PARAMETER_CHANGES.message_class, topics.PARAMETER_CHANGES.ros_name, self._on_record,
            topics.PARAMETER_CHANGES.qos(),
        )
        if self.INPUT is not None:
            self.create_subscription(self.INPUT.message_class, self.INPUT.ros_name, self._on_input, self.INPUT.qos())
        self.foreign = ForeignCounter(self, None, self.run_id)
        self._init_snapshots()
        self._publish_record(ChangeRecord(self.ROLE, 1, 0, start_values(self.ROLE, self._known_parameters())))
        self.peer_watch = PeerWatch(self, lambda: self.next_k)  # names a missing peer (docs/faults.md)
        self.foreign.publisher = self.peer_watch.diag_pub

    def topic_publisher(self, topic: topics.Topic) -> Any:
        """The publisher of one of the twin's topics; a recorded volatile one is remembered for
        :meth:`unmatched_by_recorder`."""
        publisher = self.create_publisher(topic.message_class, topic.ros_name, topic.qos())
        if not topic.transient_local and topic in topics.TOPICS:
            self._volatile_publishers.append((topic, publisher))
        return publisher

    def unmatched_by_recorder(self) -> list[str]:
        """The recorded volatile topics (/clock, /diagnostics, the observer topics) whose writer
        here has not yet matched the subscription of the recorder (node topics.RECORDER_NODE in
        this namespace): its subscription is not in this node's graph yet, or the writer has
        matched fewer readers than the graph holds QoS-compatible subscriptions.

        Discovery is not symmetric: the recorder can see this writer (what its own readiness
        looks at) before the writer sees the recorder, and a volatile writer drops what it writes
        until then. Under load that was exchange 0 of every volatile topic
        (test/faults/test_load.py); a recording sim therefore also waits for this to be empty."""
        namespace = self.get_namespace()
        missing = []
        for topic, publisher in self._volatile_publishers:
            infos = self.get_subscriptions_info_by_topic(publisher.topic_name)
            recorder = any(i.node_name == topics.RECORDER_NODE and i.node_namespace == namespace for i in infos)
            compatible = sum(qos_check_compatible(topic.qos(), i.qos_profile)[0] != QoSCompatibility.ERROR
                             for i in infos)
            if not recorder or int(publisher.get_subscription_count()) < compatible:
                missing.append(topic.name)
        return missing

    def _recorder_matched(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        missing = self.unmatched_by_recorder()
        response.success = not missing
        response.message = ", ".join(missing) if missing else "every recorded volatile topic matched the recorder"
        return response

    def _exact_ints_as_floats(self, parameters: list[Parameter]) -> list[Parameter]:
        """`ros2 param set /node rtf 2`: an exact integer for any double parameter of this node."""
        doubles = {
            p.name for p in parameters
            if self.has_parameter(p.name) and self.get_parameter(p.name).type_ == Parameter.Type.DOUBLE
        }
        return as_float_if_exact(parameters, doubles)

    # ------------------------------------------------------------------ hooks for subclasses
    def declare_controls(self) -> None:
        """Declare non-schema (run control) parameters."""

    def validate_controls(self, changes: list[Parameter]) -> str | None:  # noqa: ARG002
        return None

    def apply_controls(self, changes: list[Parameter]) -> None:
        """React to accepted run-control changes."""

    def process(self, k: int, data: tuple[float, ...], revs: tuple[int, int, int]) -> None:
        raise NotImplementedError

    def on_stop(self) -> None:
        """Called once when a standalone node stops on SIGINT/SIGTERM, before it is destroyed."""

    # ------------------------------------------------------------------ parameters
    def _known_parameters(self) -> Parameters:
        try:
            return Parameters.from_mapping(self.known)
        except ParameterError:
            # A cross-owner rule can fail before the other owners' start records are in.
            return Parameters.from_mapping({s.name: self.known[s.name] for s in owned_by(self.ROLE)})

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        schema_changes = [p for p in changes if p.name in Parameters.SPECS]
        try:
            reason = refusal(schema_changes, self._known_parameters()) if schema_changes else None
        except ParameterError as exc:
            reason = str(exc)
        if reason is None:
            reason = _observer_refusal(changes)
        if reason is None:
            reason = self.validate_controls([p for p in changes if p.name not in Parameters.SPECS])
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, changes: list[Parameter]) -> None:
        schema_changes = changed_values(changes, self.known)
        if schema_changes:
            own = self.records[self.ROLE]
            record = ChangeRecord(self.ROLE, len(own) + 1, self.last_done + 2, schema_changes)
            self._publish_record(record)
            self.get_logger().info(  # type: ignore[no-untyped-call]
                f"accepted {', '.join(f'{n}={v!r}' for n, v in schema_changes)}: applies from exchange "
                f"{record.exchange}"
            )
        for p in changes:
            if p.name == "observer_topics":
                self.observers_always = p.value == OBSERVERS_ALWAYS
        self.apply_controls([p for p in changes if p.name not in Parameters.SPECS])

    def observed(self, publisher: Any) -> bool:
        """Whether to publish an observer message on ``publisher`` now (``observer_topics``)."""
        return self.observers_always or int(publisher.get_subscription_count()) > 0

    def _publish_record(self, record: ChangeRecord, reset: int | None = None, stamp_s: float | None = None) -> None:
        self._store(record, reset)
        dt = self.exchange_dt_s()
        if stamp_s is None:
            stamp_s = record.exchange * dt if dt is not None else 0.0
        msg = record.to_msg(stamp_s)
        msg.new_parameters.append(ParameterMsg(name=RUN_KEY, value=to_value_msg(self.run_id)))
        if reset is not None:
            msg.new_parameters.append(ParameterMsg(name=RESET_KEY, value=to_value_msg(reset)))
        self.change_pub.publish(msg)
        if len(self.own_records) < len(self.records[self.ROLE]):
            self.own_records.append(OwnRecord(record, reset, stamp_s))
            self._send_snapshot()  # the peers hold this record for a restart, with the newest state

    def exchange_dt_s(self) -> float | None:
        """Δ in seconds, for record stamps (None until known)."""
        return getattr(self, "_exchange_dt_s", None)

    def _store(self, record: ChangeRecord, reset: int | None = None) -> bool:
        """Hold ``record`` (``reset``: its reset number); False for a repeat or a protocol error."""
        held = self.records[record.owner]
        if record.revision <= len(held):
            return False  # a repeat (transient-local replay)
        if record.revision != len(held) + 1:
            self._fail(f"change record {record.revision} of {record.owner.value} arrived before {len(held) + 1}")
            return False
        later_segment = reset is not None or self.reset_number[record.owner] > self.segment
        if record.exchange < self.next_k and record.revision > 1 and not later_segment:
            self._fail(f"change record {record.revision} of {record.owner.value} for exchange {record.exchange} "
                       f"arrived after this node processed it")
            return False
        held.append(record)
        if reset is not None:
            self.reset_revision[record.owner] = record.revision
            self.reset_number[record.owner] = reset
            self._floor = (self.reset_revision[OWNERS[0]], self.reset_revision[OWNERS[1]],
                           self.reset_revision[OWNERS[2]])
        self.known.update(record.values)
        return True

    def _on_record(self, msg: Any) -> None:
        record = record_of_run(msg, self.run_id)
        if record is None:
            self.foreign.count(topics.PARAMETER_CHANGES.name)
        elif record.owner is not self.ROLE:
            reset = reset_of_record(msg)
            stamp_s = msg.stamp.sec + msg.stamp.nanosec * 1e-9
            if self._store(record, reset) and reset is not None and record.owner is Node.VEHICLE_ODOMETRY \
                    and reset > self.segment:
                self.start_segment(reset, stamp_s)  # vehicle_odometry asks for a reset: answer with ours
            self.try_advance()

    # ------------------------------------------------------------------ reset
    def start_values_known(self) -> dict[str, float | int]:
        """Every owner's start values of this segment over the schema defaults: its latest reset
        record (the segment's start), else its revision-1 record. A reset record holds the owner's
        start values; vehicle_odometry's of a SetEntityState holds another initial wheel state."""
        known: dict[str, float | int] = Parameters().as_dict()
        for o in OWNERS:
            if self.records[o]:
                known.update(self.records[o][max(1, self.reset_revision[o]) - 1].values)
        return known

    def start_segment(self, number: int, stamp_s: float, start: dict[str, float | int] | None = None) -> None:
        """Reset number ``number``: back to the start state and start parameters, exchange 0 next;
        this node's own reset record (its start values, ``start`` replacing some of them: a
        SetEntityState's initial wheel state) goes out, stamped ``stamp_s``."""
        self._enter_segment(number)
        own = self.records[self.ROLE]
        values = own[0].values if own else start_values(self.ROLE, self._known_parameters())
        if start:
            values = tuple((name, start.get(name, value)) for name, value in values)
        self._publish_record(ChangeRecord(self.ROLE, len(own) + 1, 0, values), reset=number, stamp_s=stamp_s)
        self._drop_stale()
        self.get_logger().info(f"reset {number}: back to the start state and parameters")  # type: ignore[no-untyped-call]

    def _enter_segment(self, number: int) -> None:
        """The node's side of reset ``number``, before its own reset record is held."""
        self.segment = number
        self._state_snapshot = None  # the last segment's state is no start for this one
        self.last_done = -1
        self.next_k = 0
        self.in_force = None
        self.known = self.start_values_known()
        restore = [ros_parameter(s.name, self.known[s.name]) for s in owned_by(self.ROLE)
                   if not same_value(self.get_parameter(s.name).value, self.known[s.name])]
        if restore:  # `ros2 param get` shows the start values again; equal to `known`: no change record
            self.set_parameters(restore)
        self.reset_role()

    def _drop_stale(self) -> None:
        """Forget the inputs of an earlier segment (their counts are below a reset record's)."""
        self.inbox = {j: d for j, d in self.inbox.items() if not self._stale(d)}

    def _stale(self, data: Sequence[float]) -> bool:
        """Whether a lockstep array is of an earlier segment: an array of a segment carries at least
        every owner's reset record of that segment in its counts."""
        f = self._floor
        return data[2] < f[0] or data[3] < f[1] or data[4] < f[2]

    def reset_role(self) -> None:
        """Drop the role's state: the next exchange 0 starts it afresh."""
        self.role = None

    def _fail(self, message: str) -> None:
        self.protocol_error = message
        self.get_logger().error(message)  # type: ignore[no-untyped-call]

    # ------------------------------------------------------------------ snapshots
    def _init_snapshots(self) -> None:
        """Endpoints of the snapshot protocol (docs/twin.md, "Snapshots"): this node's own
        snapshots out, its peers' in (each kept and republished on their copy topic) and the
        copies of its own (a restart reads its previous life's newest there)."""
        self.own_records: list[OwnRecord] = []  # this node's records as published, for its snapshots
        self._state_snapshot = None
        self._pending: Snapshot | None = None  # the newest copy of its own snapshot not yet used
        self._held: dict[Node, Snapshot] = {}  # per peer: the newest snapshot held (and republished)
        self._rejoin_timer: Any = None
        self.rejoin_problem: str | None = None  # the line a node that cannot rejoin said
        self.restored_from: int | None = None  # k of the snapshot this node restored from
        own = topics.snapshot_topic(self.ROLE.value)
        self.snapshot_pub = self.create_publisher(own.message_class, own.ros_name, own.qos())
        self.copy_pubs: dict[Node, Any] = {}
        for peer in OWNERS:
            if peer is self.ROLE:
                continue
            t, c = topics.snapshot_topic(peer.value), topics.snapshot_copy_topic(peer.value)
            self.copy_pubs[peer] = self.create_publisher(c.message_class, c.ros_name, c.qos())
            self.create_subscription(t.message_class, t.ros_name, self._peer_snapshot_callback(peer), t.qos())
        mine = topics.snapshot_copy_topic(self.ROLE.value)
        self.own_copy_sub = self.create_subscription(mine.message_class, mine.ros_name, self._on_own_copy, mine.qos())

    def _peer_snapshot_callback(self, peer: Node) -> Any:
        return lambda msg: self._on_peer_snapshot(peer, msg)

    def snapshot_state(self) -> tuple[float, ...]:
        """The role's (and the node's) state at the start of the exchange about to be processed."""
        assert self.role is not None
        return self.role.snapshot()  # type: ignore[no-any-return]

    def restore_state(self, k: int, values: tuple[float, ...], parameters: Parameters) -> None:  # noqa: ARG002
        """Take ``values`` (:meth:`snapshot_state` of a previous life at exchange ``k``; ``parameters``:
        those in force before exchange ``k``'s records); ValueError, before any change, if they do
        not fit."""
        self.role = self.ROLE_CLASS.restored(parameters, values)

    def _send_snapshot(self) -> None:
        k, state = self._state_snapshot or (0, ())
        dt = self.exchange_dt_s()
        snap = Snapshot(k, self.segment, self.counts(), math.nan if dt is None else dt, state,
                        tuple(self.own_records))
        self.snapshot_pub.publish(float_array(snap.to_array(), self.run_id))

    def _on_peer_snapshot(self, peer: Node, msg: Float64MultiArray) -> None:
        if msg.layout.data_offset != self.run_id:
            self.foreign.count(topics.snapshot_topic(peer.value).name)
            return
        snap = Snapshot.from_array(msg.data, peer)
        held = self._held.get(peer)
        if snap is not None and (held is None or snap.key > held.key):
            self._held[peer] = snap  # the peer's previous life's is not overwritten by a fresh start
            self.copy_pubs[peer].publish(msg)

    def _on_own_copy(self, msg: Float64MultiArray) -> None:
        if msg.layout.data_offset != self.run_id:
            self.foreign.count(topics.snapshot_copy_topic(self.ROLE.value).name)
            return
        snap = Snapshot.from_array(msg.data, self.ROLE)
        if snap is None or (self._pending is not None and snap.key <= self._pending.key):
            return
        if snap.key[:2] > (self.segment, self.next_k) or len(snap.records) > len(self.records[self.ROLE]):
            self._pending = snap  # ahead of this node (it has restarted): restore from it
            self.try_advance()

    def _restore(self) -> None:
        """Go on from the pending snapshot of this node's previous life, if it can be used now:
        its segment is this node's and every peer record it counted is held."""
        snap = self._pending
        if snap is None:
            return
        if snap.segment < self.segment:
            self._pending = None
            return
        have = self.counts()
        if any(have[i] < snap.counts[i] for i, o in enumerate(OWNERS) if o is not self.ROLE):
            return  # the peers' change records it counted (resets among them) are still coming
        own = self.records[self.ROLE]
        mine = [r.record for r in snap.records]
        if len(mine) < len(own) or mine[: len(own)] != own:
            self._pending = None
            self._cannot_rejoin(f"its previous life's snapshot of exchange {snap.k} holds other change records "
                                f"of {self.ROLE.value} than this node (started with other values?)", stop=True)
            return
        self._pending = None
        for extra in snap.records[len(own):]:  # the previous life's changes and resets
            if extra.reset is not None and extra.reset > self.segment:
                self._enter_segment(extra.reset)
            self._publish_record(extra.record, extra.reset, extra.stamp_s)
            if extra.reset is not None:
                self._drop_stale()
        if snap.segment != self.segment or snap.k <= self.next_k:
            return  # records only, or behind this node (it replays from its peers' history)
        params = self._in_force_before(snap.k)
        try:
            self.restore_state(snap.k, snap.state, params)
        except ValueError as exc:
            self._cannot_rejoin(f"its previous life's snapshot of exchange {snap.k} does not fit this node: {exc}",
                                stop=True)
            return
        self.inbox = {j: d for j, d in self.inbox.items() if j >= snap.k}
        self.next_k = snap.k
        self.last_done = snap.k - 1
        self.in_force = params
        if math.isfinite(snap.exchange_dt_s):
            self._exchange_dt_s = snap.exchange_dt_s
        self._state_snapshot = (snap.k, snap.state)
        restore = [ros_parameter(s.name, self.known[s.name]) for s in owned_by(self.ROLE)
                   if not same_value(self.get_parameter(s.name).value, self.known[s.name])]
        if restore:  # `ros2 param get` shows the previous life's values; equal to `known`: no record
            self.set_parameters(restore)
        self.restored_from = snap.k
        self.rejoin_problem = None
        self.get_logger().info(f"restored from the snapshot of exchange {snap.k}")  # type: ignore[no-untyped-call]

    def _in_force_before(self, k: int) -> Parameters:
        """The parameters in force before exchange ``k`` applies its records: the start values with
        every record of this segment for an exchange before ``k``, applied as :meth:`enter_exchange`
        applied them, exchange by exchange."""
        segment = {o: self.records[o][max(1, self.reset_revision[o]):] for o in OWNERS}
        params = Parameters.from_mapping(self.start_values_known())
        for j in sorted({r.exchange for rs in segment.values() for r in rs if r.exchange < k}):
            changes: dict[str, float | int] = {}
            for o in OWNERS:
                for r in segment[o]:
                    if r.exchange == j:
                        changes.update(r.values)
            params = params.replace(**changes)
        return params

    def _check_gap(self) -> None:
        """The input for ``next_k`` can no longer come once a later one has (one writer's samples
        arrive in order): a restart after the peers' history. A snapshot restores it; without one,
        after REJOIN_WAIT_S, the node says so (log line, /diagnostics) and waits on."""
        if self._rejoin_timer is None and self.rejoin_problem is None and self.inbox \
                and self.next_k not in self.inbox and min(self.inbox) > self.next_k:
            self._rejoin_timer = self.create_timer(REJOIN_WAIT_S, self._rejoin_check,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _rejoin_check(self) -> None:
        if self._rejoin_timer is not None:
            self._rejoin_timer.cancel()
            self.destroy_timer(self._rejoin_timer)
            self._rejoin_timer = None
        if self.inbox and min(self.inbox) > self.next_k and self.rejoin_problem is None:
            assert self.INPUT is not None
            if self._pending is not None:
                why = (f"its snapshot of exchange {self._pending.k} waits for the peers' change records "
                       f"{self._pending.counts} (held: {self.counts()})")
            else:
                why = f"no peer holds a snapshot of {self.ROLE.value} of this run"
            self._cannot_rejoin(f"the peers' history of {self.INPUT.name} starts at exchange {min(self.inbox)} "
                                f"and {why}")

    def _cannot_rejoin(self, why: str, *, stop: bool = False) -> None:
        """Say once, in the log and on /diagnostics (status REJOIN_STATUS, ERROR), why this node
        cannot go on; ``stop``: it must not (a protocol error), else it waits for a snapshot."""
        self.rejoin_problem = f"cannot rejoin the run at exchange {self.next_k}: {why}; " + (
            "stopped" if stop else "waiting")
        if stop:
            self.protocol_error = self.rejoin_problem
        self.get_logger().error(self.rejoin_problem)  # type: ignore[no-untyped-call]
        status = DiagnosticStatus()
        status.level = DiagnosticStatus.ERROR
        status.name = REJOIN_STATUS
        status.hardware_id = self.get_name()
        status.message = self.rejoin_problem
        status.values = [KeyValue(key="waiting_for_exchange", value=str(self.next_k))]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        diagnostics.publish(self.peer_watch.diag_pub, msg)

    # ------------------------------------------------------------------ lockstep
    def counts(self) -> tuple[int, int, int]:
        return len(self.records[OWNERS[0]]), len(self.records[OWNERS[1]]), len(self.records[OWNERS[2]])

    def _on_input(self, msg: Float64MultiArray) -> None:
        data = array_of_run(msg, self.run_id)
        if data is None:
            assert self.INPUT is not None
            self.foreign.count(self.INPUT.name)
            return
        k = int(data[0])
        if k < self.next_k or self._stale(data):
            return  # done, or of an earlier segment
        if k in self.inbox and sum(data[2:5]) <= sum(self.inbox[k][2:5]):
            return  # a repeat (a restarted peer replays its history): the first one counts ...
        self.inbox[k] = data  # ... unless this one is of a later segment (a restart's history holds both)
        self.try_advance()

    def ready(self, revs: Sequence[int]) -> bool:
        have = self.counts()
        return all(h >= max(r, 1) for h, r in zip(have, revs, strict=True))

    def enter_exchange(self, k: int) -> Parameters:
        """Apply every record of this segment that takes effect at exchange ``k``; the parameters
        in force. A segment's records are those after each owner's reset record (or its start)."""
        if self.in_force is None:
            self.in_force = Parameters.from_mapping(self.start_values_known())
        changes: dict[str, float | int] = {}
        for o in OWNERS:
            for r in self.records[o][max(1, self.reset_revision[o]):]:
                if r.exchange == k:
                    changes.update(r.values)
        if changes:
            self.in_force = self.in_force.replace(**changes)
        return self.in_force

    def try_advance(self) -> None:
        if self._pending is not None:
            self._restore()
        while self.protocol_error is None and self.next_k in self.inbox:
            data = self.inbox[self.next_k]
            if self._stale(data):  # a reset record came after it
                del self.inbox[self.next_k]
                break
            if not self.ready(revisions_of(data)):
                return
            del self.inbox[self.next_k]
            k = self.next_k
            if k % topics.SNAPSHOT_EVERY == 0 and k > 0:
                self._state_snapshot = (k, self.snapshot_state())
                self._send_snapshot()
            self.enter_exchange(k)
            self.process(k, data, self.counts())
            self.last_done = k
            self.next_k = k + 1
        self._check_gap()

    def stamp_of(self, t_s: float) -> Any:
        sec = int(t_s // 1)
        return Time(sec=sec, nanosec=min(999_999_999, round((t_s - sec) * 1e9)))


def _observer_refusal(changes: list[Parameter]) -> str | None:
    for p in changes:
        if p.name == "observer_topics" and p.value not in OBSERVER_MODES:
            return f"parameter 'observer_topics': got {p.value!r}; allowed: {' or '.join(map(repr, OBSERVER_MODES))}"
    return None


class SystemExitError(Exception):
    """A node cannot start (bad initial parameter); reported as one line."""


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent() -> bool:
    """If started by ``sim`` (:data:`PARENT_ENV`), ask the kernel for SIGKILL when the parent
    dies (PR_SET_PDEATHSIG, Linux), then exit at once if it is already gone; False where the
    variable is unset or prctl is unavailable. (The kernel means the parent *thread* that
    forked: ``sim`` spawns its children from its main thread, which lives as long as it does.)"""
    parent = os.environ.get(PARENT_ENV, "")
    if not parent.isdigit():
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if os.getppid() != int(parent):  # the parent died before prctl: nobody would stop us
        os._exit(0)
    return True


class _Stopper:
    """SIGINT/SIGTERM of a standalone node: stop after the callback in progress, not inside it
    (rclpy's own handler shut the context down under a running callback: a FATAL log line)."""

    def __init__(self) -> None:
        self.requested = False
        self.turn: Future | None = None

    def __call__(self, *_: object) -> None:
        self.requested = True
        if self.turn is not None and not self.turn.done():  # type: ignore[no-untyped-call]
            self.turn.set_result(False)  # type: ignore[no-untyped-call]


def run_node(factory: type[TwinNode], args: list[str] | None = None) -> int:
    """``main`` of a standalone node (``ros2 run lce_car_ros <node>``)."""
    die_with_parent()
    apply_defaults()  # loopback unless the user chose
    stopper = _Stopper()
    old = {s: signal.signal(s, stopper) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = factory()
    except SystemExitError as exc:
        print(f"{factory.ROLE.value}: error: {exc}", file=sys.stderr)
        try_shutdown()
        return 2
    except Exception as exc:  # rclpy raises its own types for bad overrides
        print(f"{factory.ROLE.value}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        try_shutdown()
        return 2
    executor = make_executor(node.context)
    executor.add_node(node)
    try:
        # Turns of up to 0.2 s in the C++ executor (not one event a turn), in a loop:
        # EventsExecutor.spin() ignores the context's shutdown here. A signal ends the turn.
        while not stopper.requested and rclpy_ok(context=node.context):
            stopper.turn = Future()  # type: ignore[no-untyped-call]
            executor.spin_until_future_complete(stopper.turn, timeout_sec=0.2)
        node.on_stop()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


__all__ = ["RESET_KEY", "ProtocolError", "TwinNode", "exchange_time", "float_array", "reset_of_record", "run_node"]
