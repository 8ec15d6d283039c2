"""``recorder``: records every twin topic into a rosbag2 MCAP bag through DDS subscriptions.

``ros2 run lce_car_ros recorder --ros-args -p bag:=DIR`` (or started by ``lce-car sim``
through :func:`attach`). One raw subscription per topic of
:data:`lce_car_ros.nodes.topics.TOPICS` (``/clock`` and ``/lce_car/parameter_changes``
included), with the topic's reliability and durability (reliable, transient-local) and a
keep-all history (nothing dropped while the recorder is busy), so the serialized CDR bytes go
to the bag untouched. Log time of a message = its own sim time: header.stamp, the stamp
of Clock/ParameterEvent, or t_k [s] (``data[1]``) of the twin's ``Float64MultiArray`` arrays;
so the same run gives the same bag. Anything else gets the recorder's sim clock.

Scene topics (docs/visualization.md): given the parameters at start (``parameters_json``,
which ``lce-car sim`` passes), the recorder also writes /robot_description, /tf and
/lce_car/markers, built from the wheel steps and torque laws it receives
(:class:`lce_car_ros.scene.live.LiveScene`, the CDR encoders of :mod:`lce_car_ros.scene`), every
``scene_every``-th exchange (0 = none), stamped t_k. It does not subscribe to the twin's live
/tf: built from the lockstep arrays, the scene records are the same bytes in every run.

Snapshots (docs/recording.md, "A recorder that starts late"): the standalone recorder also
records the three nodes' hidden snapshot topics (``/lce_car/_snapshot/<node>``,
:func:`lce_car_ros.nodes.topics.snapshot_topic`; run-id filtered like the lockstep arrays, log
time k Δ), so that a recorder started after the lockstep history (``topics.DEPTH`` exchanges)
has moved past k = 0 makes a bag that ``lce-car validate`` replays from a snapshot. The sim's
recorder (:class:`SimRecorder`, from exchange 0) does not: its bags are as before.

Parameters: ``bag`` (directory, must not exist; default ``runs/<UTC timestamp>``),
``flush_interval`` (s of wall time between fsyncs, default 0.25), ``parameters_json``
(the parameter snapshot at start, stored as custom_data ``lce_car_ros.parameters``).
SIGINT/SIGTERM close the bag completely; after SIGKILL, ``lce-car bag repair`` recovers all
but the last ``flush_interval`` of it.
"""

from __future__ import annotations

import datetime as _dt
import json
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterEvent, ParameterType
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok, try_shutdown
from std_msgs.msg import Float64MultiArray

from lce_car_ros.bag import schemas
from lce_car_ros.bag.cdr import float64_array, leading_stamp_ns
from lce_car_ros.bag.qos import Qos
from lce_car_ros.bag.writer import DEFAULT_FLUSH_INTERVAL_S, FOREIGN_KEY, BagWriter, TopicSpec, foreign_publishers_line
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Node as TwinNode
from lce_car_ros.core.schema import Parameters
from lce_car_ros.nodes._dds import apply_defaults
from lce_car_ros.nodes._lockstep import RUN_KEY as RECORD_RUN_KEY
from lce_car_ros.nodes._lockstep import reset_of_record, run_of_record
from lce_car_ros.nodes._params import EXCHANGE_KEY, REVISION_KEY, ChangeRecord, guard_parameter_services
from lce_car_ros.nodes.executor import make_executor
from lce_car_ros.nodes.topics import RECORDER_NODE, RUN_TAGGED, SHARED_TOPICS, TOPICS, Topic, snapshot_topic
from lce_car_ros.scene.live import LiveScene
from lce_car_ros.scene.messages import SCENE_TOPICS

NODE_NAME = RECORDER_NODE
PARAMETERS_KEY = "lce_car_ros.parameters"
RUN_KEY = "lce_car_ros.run"
TOPICS_KEY = "lce_car_ros.topics"
WHEEL_STEP_TOPIC = "/lce_car/wheel_step"
CLOCK_TOPIC = "/clock"
CHANGES_TOPIC = "/lce_car/parameter_changes"
TORQUE_LAW_TOPIC = "/lce_car/torque_law"
SCENE_KEY = "lce_car_ros.scene"
# The nodes' snapshot topics (hidden: not in TOPICS), recorded by the standalone recorder.
SNAPSHOT_TOPICS: tuple[Topic, ...] = tuple(snapshot_topic(n.value) for n in TwinNode)
SNAPSHOT_NAMES = frozenset(t.name for t in SNAPSHOT_TOPICS)
MAX_HELD = 200_000  # lockstep messages the standalone recorder holds until it knows the run (5000 per topic history)
HOLD_S = 2.0  # s of wall time the standalone recorder waits for a run's start records before recording every run
# ... and once some owner's start record has come (a twin is there): its other owners' writers
# may match seconds later (a late recorder under load discovers a node of many endpoints slowly)
HOLD_PARTIAL_S = 10.0
PUBLISHER_CHECK_S = 1.0  # wall s between two looks for foreign publishers (RecorderNode.check_publishers)
# The graph names an endpoint whose participant's node names have not been discovered yet so (rmw's
# "unknown" names): a fresh-clone CI run saw the twin's own /clock, /odom, ... that way. Such an
# endpoint counts as foreign only once it has stayed unnamed this long (wall s): a DDS writer that
# is no ROS node at all.
UNKNOWN_NODE_NAMES = ("_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_")
UNNAMED_GRACE_S = 10.0
# ... and an unnamed endpoint of a participant already seen as a topic's owner is the owner's own: a
# node stopped (SIGSTOP) past its lease is rediscovered endpoints first, names later, under the same
# participant (issue 20: sim named the engine's own writers "(no ROS node: endpoint 010f…)"). The
# endpoint GID's first 12 bytes are its participant's GUID prefix (DDS's GUID = prefix + entity id).
GUID_PREFIX_BYTES = 12
DEFAULT_SCENE_EVERY = 4  # exchanges between two /tf and /lce_car/markers records: 0.2 τ at Δ = 0.05 (docs/recording.md)


def default_bag_directory(root: str | Path = "runs") -> Path:
    """``runs/<UTC timestamp>`` (microseconds, so two runs never share one)."""
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S_%fZ")
    return Path(root) / stamp


def qos_record(profile: QoSProfile) -> Qos:
    """The rosbag2 record of an rclpy QoS profile."""
    def duration(d: Any) -> tuple[int, int]:
        ns = int(d.nanoseconds)
        return ns // 1_000_000_000, ns % 1_000_000_000

    history = {HistoryPolicy.KEEP_LAST: "keep_last", HistoryPolicy.KEEP_ALL: "keep_all"}.get(
        profile.history, "system_default")
    reliability = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best_effort"}.get(
        profile.reliability, "system_default")
    durability = {DurabilityPolicy.TRANSIENT_LOCAL: "transient_local", DurabilityPolicy.VOLATILE: "volatile"}.get(
        profile.durability, "system_default")
    return Qos(
        history=history,
        depth=int(profile.depth),
        reliability=reliability,
        durability=durability,
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness="automatic",
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def reader_qos(offered: QoSProfile) -> QoSProfile:
    """The recorder's reader: the topic's reliability and durability, but KEEP_ALL history.

    A keep-last reader drops its oldest sample when the recorder's Python thread falls that
    many messages behind (a busy machine); a keep-all reader holds them in the DDS cache,
    which acknowledges them, so the writer may drop them from its own keep-last history."""
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_ALL,
        depth=max(1, int(offered.depth)),
        reliability=offered.reliability,
        durability=offered.durability,
    )


def publishing_nodes(t: Topic) -> set[str]:
    """The twin nodes that publish ``t`` (``Topic.publisher``: one name, or several comma-separated)."""
    return {p.strip() for p in t.publisher.split(",") if p.strip()}


def expected_publishers(t: Topic) -> int:
    return len(publishing_nodes(t))


def stamp_ns(data: bytes) -> int | None:
    """The leading stamp of a CDR message whose first field is a Header or Time, in ns."""
    return leading_stamp_ns(data)


def array_values(data: bytes) -> np.ndarray:
    """The values of a serialized Float64MultiArray: read in place when its layout is empty
    (:func:`~lce_car_ros.bag.cdr.float64_array`), else deserialized."""
    values = float64_array(data)
    if values is None:
        values = np.asarray(deserialize_message(data, Float64MultiArray).data, dtype=np.float64)
    return values


def is_run_tagged(topic: str) -> bool:
    """Whether messages on ``topic`` carry the run id: the arrays of topics.RUN_TAGGED, the
    snapshots and the change records; the others are recorded from any publisher."""
    return topic in RUN_TAGGED or topic in SNAPSHOT_NAMES or topic == CHANGES_TOPIC


def snapshot_time_ns(data: bytes) -> int | None:
    """t_k = k Δ of a snapshot (``data[0]`` k, ``data[5]`` Δ [s]; topics.SNAPSHOT_LAYOUT) in ns;
    None if Δ is unknown (NaN) or the array is too short."""
    values = array_values(data)
    if len(values) < 6 or not (values[0] >= 0.0 and values[5] >= 0.0 and np.isfinite(values[0] * values[5])):
        return None
    return round(float(values[0]) * float(values[5]) * 1e9)


def array_time_ns(data: bytes) -> int | None:
    """t_k of a twin array message (``data[1]``, seconds) in ns; None if it has no such entry."""
    values = array_values(data)
    if len(values) < 2 or not values[1] >= 0.0:
        return None
    return round(float(values[1]) * 1e9)


class RecorderNode(Node):
    """Subscribes to ``topics`` and writes every message to a new bag."""

    def __init__(
        self,
        bag: str | Path | None = None,
        *,
        topics: Sequence[Topic] = TOPICS,
        parameters: Mapping[str, object] | None = None,
        run_info: Mapping[str, object] | None = None,
        flush_interval_s: float | None = None,
        node_name: str = NODE_NAME,
        run_id: int | None = None,
        scene_every: int | None = None,
        snapshots: bool = True,
        **node_kwargs: Any,
    ) -> None:
        node_kwargs.setdefault("parameter_overrides", [Parameter("use_sim_time", value=True)])  # type: ignore[no-untyped-call]
        super().__init__(node_name, **node_kwargs)
        guard_parameter_services(self)
        dynamic = ParameterDescriptor(dynamic_typing=True)
        bag_param = self.declare_parameter("bag", "" if bag is None else str(bag), dynamic).value
        flush = self.declare_parameter(
            "flush_interval", DEFAULT_FLUSH_INTERVAL_S if flush_interval_s is None else float(flush_interval_s),
            dynamic,
        ).value
        snapshot = self.declare_parameter("parameters_json", "" if parameters is None else json.dumps(
            dict(parameters), sort_keys=True), dynamic).value
        every = self.declare_parameter(
            "scene_every", DEFAULT_SCENE_EVERY if scene_every is None else scene_every, dynamic).value
        if not isinstance(bag_param, str):
            raise LceCarError(f"parameter 'bag': got {bag_param!r}; allowed: a directory path")
        if isinstance(flush, bool) or not isinstance(flush, (int, float)) or not 0 < flush < 3600:
            raise LceCarError(f"parameter 'flush_interval': got {flush!r}; allowed: seconds in (0, 3600)")
        if not isinstance(snapshot, str):
            raise LceCarError("parameter 'parameters_json': allowed: a JSON object as a string")
        if isinstance(every, bool) or not isinstance(every, int) or not 0 <= every <= 1_000_000:
            raise LceCarError(f"parameter 'scene_every': got {str(every)[:20]!r}; allowed: an integer in "
                              f"[0, 1000000] (0 = no scene topics)")
        self.scene = _live_scene(snapshot, every) if snapshot and every else None
        directory = Path(bag_param) if bag_param else default_bag_directory()
        if snapshots:
            topics = (*topics, *(t for t in SNAPSHOT_TOPICS if t not in topics))
        custom = {TOPICS_KEY: json.dumps([t.name for t in topics])}
        if snapshot:
            custom[PARAMETERS_KEY] = str(snapshot)
        if run_info:
            custom[RUN_KEY] = json.dumps(dict(run_info), sort_keys=True)
        if self.scene is not None:
            custom[SCENE_KEY] = json.dumps({"every": every, "source": "recorder"})
        # run id of the twin recorded (sim's recorder): messages of other runs are counted in
        # ``foreign``, not written. None (the standalone recorder): the run of the first complete
        # set of start records is adopted (_hold_until_adopted), the others are counted.
        self.run_id = run_id
        self.foreign: dict[str, int] = {}
        # topic -> nodes (namespace/name) that published on a topic without a run id, not its owner
        self.foreign_publishers: dict[str, set[str]] = {}
        self._foreign_dirty = False
        self._foreign_written = 0.0
        self._hold_lock = threading.Lock()
        self._held: list[tuple[str, bytes]] = []
        self._held_since = 0.0
        self._starts: dict[int, set[str]] = {}  # run id -> owners whose start record arrived
        self.failed: str | None = None  # one line, once a write failed (RecorderNode._fail)
        self._lock = threading.Lock()
        self.writer = BagWriter(directory, custom_data=custom, flush_interval_s=float(flush))
        self.writer_flush_s = float(flush)
        self.directory = self.writer.directory
        self.topics = tuple(topics)
        self._stamped: dict[str, str] = {}
        self._recorded_subs: dict[str, Any] = {}
        self._callbacks: dict[str, Callable[[bytes], None]] = {}
        self._start_records: list[bytes] = []
        # the schema values in force at the end, for the scene's closing label: the parameters at
        # start, then every change record of the recorded run in arrival order (a reset record
        # carries its owner's start values again, a SetEntityState's the placed wheel)
        self._end_values: dict[str, float | int] = {} if self.scene is None else self.scene.parameters.as_dict()
        self._last_clock_ns: int | None = None  # the time of the last /clock written
        self._start_expected = next((expected_publishers(t) for t in topics if t.name == CHANGES_TOPIC), 0)
        self._adopting = run_id is None and self._start_expected > 0
        for t in self.topics:
            self.writer.add_topic(TopicSpec(t.name, t.type_name, (qos_record(t.qos()),)))
            self._stamped[t.name] = (
                "stamp" if schemas.first_field_is_stamp(t.type_name)
                else "snapshot" if t.name in SNAPSHOT_NAMES
                else "array" if t.type_name == "std_msgs/msg/Float64MultiArray" else "clock"
            )
            self._callbacks[t.name] = self._callback_for(t.name)
            self._recorded_subs[t.name] = self.create_subscription(  # recorded under t.name in any namespace
                t.message_class, t.ros_name, self._callbacks[t.name], reader_qos(t.qos()), raw=True
            )
        if self.scene is not None:
            for scene_topic in SCENE_TOPICS:
                self.writer.add_topic(TopicSpec(scene_topic.name, scene_topic.type, (scene_topic.qos,)))
        # Wall-clock timers: flushes during quiet periods too (the writer also checks on each write).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(0.05, self._flush_due, clock=steady)
        # (name, resolved name, owner nodes) of each recorded topic without a run id (check_publishers)
        self._untagged = tuple((t.name, self.resolve_topic_name(t.ros_name), publishing_nodes(t))
                               for t in self.topics if not is_run_tagged(t.name) and t.name not in SHARED_TOPICS)
        self._unnamed_since: dict[bytes, float] = {}  # endpoint GID -> monotonic s it was first seen unnamed
        self._own_participants: set[bytes] = set()  # GUID prefixes of participants seen as the topics' owners
        self._publisher_timer = self.create_timer(PUBLISHER_CHECK_S, self.check_publishers, clock=steady)
        self.closed = False
        self.on_message: Callable[[str, int, bytes], None] | None = None
        self.get_logger().info(  # type: ignore[no-untyped-call]
            f"recording {len(self.topics)} topics into {self.directory}")

    def _callback_for(self, topic: str) -> Callable[[bytes], None]:
        tagged = is_run_tagged(topic)

        def callback(data: bytes) -> None:
            data = bytes(data)
            if tagged and self._adopting:
                self._hold_until_adopted(topic, data)
            else:
                self._admit(topic, data, tagged)

        return callback

    def _admit(self, topic: str, data: bytes, tagged: bool) -> None:
        """Write one received message: a lockstep array or change record only if it is of the
        recorded run (its run id then written as 0), else counted in ``foreign``."""
        if tagged:
            untagged = self._untag_record(data) if topic == CHANGES_TOPIC else self._untag_array(data)
            if untagged is None:
                self._count_foreign(topic)
                return
            data = untagged
        self._record(topic, data)

    def _count_foreign(self, topic: str) -> None:
        with self._lock:
            self.foreign[topic] = self.foreign.get(topic, 0) + 1
            self._foreign_dirty = True

    def _hold_until_adopted(self, topic: str, data: bytes) -> None:
        """The standalone recorder (no ``run_id`` given) records the run whose start records (one
        per owner: revision 1 on /lce_car/parameter_changes) are the first to be complete; until
        then the lockstep arrays and change records wait here (at most :data:`MAX_HELD`; beyond,
        they count as foreign). Then they go through :meth:`_admit` in the order received. No
        start record within :data:`HOLD_S` of the first held message (not a twin's recording), or
        no complete set within :data:`HOLD_PARTIAL_S`: every run is recorded, as without a run id
        (:meth:`_give_up_adopting`)."""
        with self._hold_lock:
            if not self._adopting:  # adopted or given up meanwhile by another thread (drain, timer)
                held: list[tuple[str, bytes]] = [(topic, data)]
            else:
                if len(self._held) >= MAX_HELD:
                    self._count_foreign(topic)
                    return
                if not self._held:
                    self._held_since = time.monotonic()
                self._held.append((topic, data))
                run = _start_record_run(data) if topic == CHANGES_TOPIC else None
                if run is None:
                    return
                run_id, owner = run
                owners = self._starts.setdefault(run_id, set())
                owners.add(owner)
                if len(owners) < self._start_expected:
                    return
                self.run_id = run_id
                self._adopting = False
                held, self._held, self._starts = self._held, [], {}
            for t, d in held:
                self._admit(t, d, tagged=True)

    def _give_up_adopting(self, *, now: bool = False) -> None:
        """Stop waiting for start records (at close, or :data:`HOLD_S` after the first held
        message, :data:`HOLD_PARTIAL_S` once some start record is in): what is held, and all that
        follows, is recorded with its run id as 0."""
        with self._hold_lock:
            wait = HOLD_PARTIAL_S if self._starts else HOLD_S
            if not self._adopting or not (now or (self._held and time.monotonic() - self._held_since >= wait)):
                return
            held, self._held, self._adopting = self._held, [], False
            for topic, data in held:
                self._admit(topic, data, tagged=True)

    def _record(self, topic: str, data: bytes) -> None:
        how = self._stamped[topic]
        log_time = stamp_ns(data) if how == "stamp" else array_time_ns(data) if how == "array" else \
            snapshot_time_ns(data) if how == "snapshot" else None
        if log_time is None:
            log_time = max(self.get_clock().now().nanoseconds, 0)
        with self._lock:
            if self.closed or self.failed is not None:
                return
            if topic == CLOCK_TOPIC:
                if log_time == self._last_clock_ns:
                    return  # a paused twin repeating its time (vehicle_odometry._tick_clock_while_paused)
                self._last_clock_ns = log_time
            try:
                if topic == CHANGES_TOPIC and log_time == 0:
                    self._hold_start_record(data)
                else:
                    if topic == CHANGES_TOPIC:
                        self._write_start_records()  # a later record: keep the start ones first
                    self.writer.write(topic, data, log_time)
                if topic == CHANGES_TOPIC and self.scene is not None:
                    self._note_values(data)
                if self.scene is not None and topic in (WHEEL_STEP_TOPIC, TORQUE_LAW_TOPIC):
                    self._write_scene(topic, data)
            except OSError as exc:
                self._fail(exc)
                return
        if self.on_message is not None:
            self.on_message(topic, log_time, data)

    def check_publishers(self) -> None:
        """Note every publisher on a recorded topic without a run id (/clock, /odom, /joint_states,
        the rope temperatures, the wrench) that is not the twin node owning the topic in the
        recorder's namespace: its messages there cannot be told from the twin's, so the bag names
        it (``publishers`` in :data:`~lce_car_ros.bag.writer.FOREIGN_KEY`). Looked at every
        :data:`PUBLISHER_CHECK_S` and at close; a publisher that comes and goes between two looks
        is missed, and one under the owner's own node name (a restarted node's previous life, or
        an impostor) is not told apart. An endpoint whose node is not known yet is the owner's when
        its participant was seen as the owner's before (a node stopped past its lease, rediscovered);
        else it is named only once it has stayed unnamed for :data:`UNNAMED_GRACE_S` in a row (then:
        not a ROS node)."""
        namespace = self.get_namespace()
        now = time.monotonic()
        unnamed_now: set[bytes] = set()
        for name, resolved, owned_by in self._untagged:
            try:
                infos = self.get_publishers_info_by_topic(resolved)
            except Exception:  # the context is shutting down: nothing to note
                return
            for info in infos:
                gid = bytes(info.endpoint_gid)
                if info.node_namespace == namespace and info.node_name in owned_by:
                    self._own_participants.add(gid[:GUID_PREFIX_BYTES])
                    continue
                if info.node_name in UNKNOWN_NODE_NAMES or info.node_namespace in UNKNOWN_NODE_NAMES:
                    if gid[:GUID_PREFIX_BYTES] in self._own_participants:
                        continue  # an owner's participant seen again (a lease ran out: SIGSTOP), names to come
                    unnamed_now.add(gid)
                    if now - self._unnamed_since.setdefault(gid, now) < UNNAMED_GRACE_S:
                        continue  # discovery has not brought its node's names yet
                    node = f"(no ROS node: endpoint {gid.hex()})"
                else:
                    node = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                with self._lock:
                    seen = self.foreign_publishers.setdefault(name, set())
                    if node not in seen:
                        seen.add(node)
                        self._foreign_dirty = True
        for gone in set(self._unnamed_since) - unnamed_now:  # named since, or gone: its grace starts afresh
            del self._unnamed_since[gone]

    @property
    def foreign_record(self) -> dict[str, object] | None:
        """What :data:`~lce_car_ros.bag.writer.FOREIGN_KEY` holds: the count of messages of
        another run not written, per topic, and the foreign publishers on the topics without a
        run id (:meth:`check_publishers`), if any; None when there were neither."""
        if not self.foreign and not self.foreign_publishers:
            return None
        record: dict[str, object] = {"ignored": sum(self.foreign.values()),
                                     "by_topic": dict(sorted(self.foreign.items()))}
        if self.foreign_publishers:
            record["publishers"] = {t: sorted(nodes) for t, nodes in sorted(self.foreign_publishers.items())}
        return record

    def _write_foreign_record(self) -> None:
        """Sync the foreign counts into the bag (caller holds the lock)."""
        record = self.foreign_record
        if record is None or not self._foreign_dirty:
            return
        text = json.dumps(record, sort_keys=True)
        self.writer.add_metadata(FOREIGN_KEY, {FOREIGN_KEY: text})
        self.writer.custom_data[FOREIGN_KEY] = text  # metadata.yaml, at close
        self._foreign_dirty = False
        self._foreign_written = time.monotonic()

    def _note_values(self, data: bytes) -> None:
        """Take a change record's values into :attr:`_end_values` (a malformed one is skipped)."""
        try:
            record = ChangeRecord.from_msg(deserialize_message(data, ParameterEvent))
        except Exception:  # it is in the bag as received; the label ignores it
            return
        if record is not None:
            self._end_values.update((name, value) for name, value in record.values if name in Parameters.SPECS)

    def end_parameters(self) -> Parameters | None:
        """The parameters in force at the end of the recording (None if they are not valid)."""
        try:
            return Parameters.from_mapping(self._end_values)
        except LceCarError:
            return None

    def _write_closing_scene(self) -> None:
        """The final label (caller holds the lock): the last scene exchange's markers again with
        the run's pattern and v̄, as ``lce-car analyze`` finds them (LiveScene.closing_records)."""
        if self.scene is None:
            return
        try:
            records = list(self.scene.closing_records(self.end_parameters()))
        except (LceCarError, ValueError, ArithmeticError) as exc:
            self.get_logger().warning(f"no final scene label: {exc}")  # type: ignore[no-untyped-call]
            return
        for record in records:
            self.writer.write(record.topic, record.data, record.stamp_ns)

    def _write_scene(self, topic: str, data: bytes) -> None:
        """The scene records that this wheel step or torque law completes (caller holds the lock)."""
        assert self.scene is not None
        values = array_values(data)
        if len(values) < 8:
            return
        try:
            if not self.scene.wanted(int(values[0])):
                return
            row: list[float] = values.tolist()
            records = list(self.scene.add_step(row) if topic == WHEEL_STEP_TOPIC else self.scene.add_law(row))
        except (LceCarError, IndexError, ValueError, OverflowError):
            return  # a malformed array: it is in the bag as received; the scene skips it
        for record in records:
            self.writer.write(record.topic, record.data, record.stamp_ns)

    def _untag_array(self, data: bytes) -> bytes | None:
        """A lockstep array (or snapshot) with its run id (nodes._lockstep, "Isolation") written as 0, so that
        the same configuration records the same bytes; None for one of another run (``run_id``).
        The id is the uint32 layout.data_offset at bytes 8..12 of the CDR (after the
        encapsulation header and the empty dim sequence)."""
        if len(data) < 12:
            return None if self.run_id is not None else data
        run = int.from_bytes(data[8:12], "little" if data[1] == 1 else "big")
        if self.run_id is not None and run != self.run_id:
            return None
        return data[:8] + b"\0\0\0\0" + data[12:]

    def _untag_record(self, data: bytes) -> bytes | None:
        """A change record with its 'lce_car.run' value written as 0 in place (the int64 after
        the name; re-serializing would not do: the serializer leaves its padding bytes
        uninitialized); None for a record of another run, or one that does not deserialize."""
        try:
            run = run_of_record(deserialize_message(data, ParameterEvent))
        except Exception:
            return None
        if self.run_id is not None and run != self.run_id:
            return None
        if run == 0:
            return data
        name = data.find(RECORD_RUN_KEY.encode() + b"\0")
        value = run.to_bytes(8, "little" if data[1] == 1 else "big", signed=True)
        at = data.find(value, name)
        if name < 0 or at < 0:
            return None
        patched = data[:at] + bytes(8) + data[at + 8:]
        return patched if run_of_record(deserialize_message(patched, ParameterEvent)) == 0 else None

    def _flush_due(self) -> None:
        if self._adopting:
            self._give_up_adopting()
        with self._lock:
            if not self.closed and self.failed is None:
                try:
                    if self._foreign_dirty and time.monotonic() - self._foreign_written >= self.writer_flush_s:
                        self._write_foreign_record()
                    self.writer.flush_if_due()
                except OSError as exc:
                    self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """Writing failed (a full disk, say): record nothing more. What the file holds up to the
        last synced chunk is recoverable with ``lce-car bag repair``."""
        reason = exc.strerror or type(exc).__name__
        self.failed = (f"{self.directory}: writing the bag failed: {reason} (errno {exc.errno}); it holds every "
                       f"chunk synced before (recover them with lce-car bag repair)")

    def matched(self) -> bool:
        """True when every subscription sees all of its topic's publishers."""
        return all(
            self._recorded_subs[t.name].get_publisher_count() >= expected_publishers(t) for t in self.topics
        )

    def unmatched(self) -> list[str]:
        return [t.name for t in self.topics
                if self._recorded_subs[t.name].get_publisher_count() < expected_publishers(t)]

    @property
    def counts(self) -> dict[str, int]:
        with self._lock:
            return self.writer.message_counts

    def _hold_start_record(self, data: bytes) -> None:
        """The owners' start records (all at sim time 0) arrive in an order scheduling decides;
        hold them until all are in and write them sorted, so the same run gives the same bag."""
        self._start_records.append(bytes(data))
        if len(self._start_records) >= self._start_expected:
            self._write_start_records()

    def _write_start_records(self) -> None:
        for record in sorted(self._start_records):
            self.writer.write(CHANGES_TOPIC, record, 0)
        self._start_records = []

    def close(self) -> Path:
        """Finish the bag (idempotent); returns its directory. After a failed write it tries to
        finish it all the same and leaves the file as it is if that fails too."""
        self._give_up_adopting(now=True)  # no run was adopted: recorded as before (every run, ids as 0)
        if not self.closed:
            self.check_publishers()
        with self._lock:
            if not self.closed:
                self.closed = True
                try:
                    self._write_start_records()
                    if self.failed is None:
                        self._write_closing_scene()
                    self._write_foreign_record()
                    self.writer.close()
                except OSError as exc:
                    if self.failed is None:
                        self._fail(exc)
        return self.directory


def _start_record_run(data: bytes) -> tuple[int, str] | None:
    """(run id, owner node) of a twin's start record (revision 1, exchange 0), else None."""
    try:
        msg = deserialize_message(data, ParameterEvent)
    except Exception:  # any undecodable record is not a start record
        return None
    meta = {p.name: p.value for p in msg.new_parameters}
    revision, exchange = meta.get(REVISION_KEY), meta.get(EXCHANGE_KEY)
    if revision is None or exchange is None or revision.type != ParameterType.PARAMETER_INTEGER or \
            exchange.type != ParameterType.PARAMETER_INTEGER:
        return None
    if revision.integer_value != 1 or exchange.integer_value != 0:
        return None
    run = run_of_record(msg)
    return (run, str(msg.node)) if run >= 0 else None


def _live_scene(snapshot: str, every: int) -> LiveScene | None:
    """The scene of the parameters ``snapshot`` (JSON); None if it names no valid parameters."""
    try:
        values = json.loads(snapshot)
        return LiveScene(Parameters.from_mapping(values), every) if isinstance(values, dict) else None
    except (ValueError, LceCarError):
        return None


def attach(
    executor: Any,
    *,
    bag: str | Path | None,
    parameters: Mapping[str, object] | None = None,
    run_info: Mapping[str, object] | None = None,
    topics: Iterable[Topic] = TOPICS,
    context: Any = None,
) -> RecorderNode:
    """The hook for ``sim``: a recorder node added to ``executor``; call :meth:`RecorderNode.matched`
    before stepping and :meth:`RecorderNode.close` at the end (also on SIGINT/SIGTERM). Like the
    sim's own recorder, it records no snapshots (the bag starts at exchange 0)."""
    kwargs: dict[str, Any] = {}
    if context is not None:
        kwargs["context"] = context
    node = RecorderNode(bag, topics=tuple(topics), parameters=parameters, run_info=run_info, snapshots=False,
                        **kwargs)
    executor.add_node(node)
    return node


class SimRecorder:
    """The recorder ``lce-car sim`` uses for ``--bag`` (:func:`lce_car_ros.nodes.sim.run_twin`).

    It runs in its own rclpy context and executor thread (its own DDS participant), so
    ``node`` is None for the sim's executor. ``ready()`` is True once every subscription has
    matched all publishers of its topic; the twin stays paused until then and until every
    recorded volatile writer has matched the recorder as well (sim._await_recorder_matched), so
    with every topic reliable nothing published after that is missed.
    ``close()`` first waits until every topic has reached what :meth:`expect` announced (the
    sim calls it with the last exchange its monitor took; without it: the last exchange's
    wheel step, or for an interrupted run 1 s of quiet) and the topics have been quiet for
    ``quiet_s``, at most ``drain_timeout_s`` in all; then it closes the bag.
    """

    node: Any = None
    scene_every = DEFAULT_SCENE_EVERY  # /tf and /lce_car/markers every this many exchanges; 0 = none

    def __init__(self, bag: Path, config: Any, *, quiet_s: float = 0.3, drain_timeout_s: float = 20.0) -> None:
        self._quiet_s = quiet_s
        self._drain_timeout_s = drain_timeout_s
        self._last_k = int(config.exchanges) if getattr(config, "duration", 0) > 0 else None
        run_info = {
            "duration": float(config.duration), "exchange_dt": float(config.exchange_dt),
            "substep": float(config.substep), "rtf": float(config.rtf),
            "mode": "processes" if config.processes else "composed",
            "namespace": str(getattr(config, "namespace", "/")),
        }
        self._context = Context()
        rclpy.init(context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.recorder = RecorderNode(bag, parameters=config.parameters.as_dict(), run_info=run_info,
                                         context=self._context, namespace=str(getattr(config, "namespace", "/")),
                                         run_id=int(getattr(config, "run_id", 0)) or None,
                                         scene_every=self.scene_every, snapshots=False)
        except BaseException:
            try_shutdown(context=self._context)
            raise
        self.directory = self.recorder.directory
        self._last_message = time.monotonic()
        self._max_wheel_k = -1
        self._latest: dict[str, int] = {}  # topic -> largest log time recorded [ns]
        self._exchange_ns = float(config.exchange_dt) * float(config.parameters.time_scale) * 1e9
        self._expected: dict[str, int] | None = None  # topic -> log time it must reach before close
        self._expected_segment = 0  # ... in the segment after this many resets
        self._reset_seen = 0  # the largest reset number among the change records received
        self._armed: set[str] = set()  # topics whose exchange 0 of segment _reset_seen has not come yet
        self._segment_of: dict[str, int] = {}  # topic -> the segment its _latest is of
        self.recorder.on_message = self._seen
        self._executor = make_executor(self._context)
        self._executor.add_node(self.recorder)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="lce_car_recorder", daemon=True)
        self._thread.start()

    def _seen(self, topic: str, log_time: int, data: bytes) -> None:
        self._last_message = time.monotonic()
        if topic == CHANGES_TOPIC:
            self._note_reset(data)
        elif topic in self._armed:
            # after a reset record: this topic's old-segment stragglers are not the new segment;
            # its exchange 0 (every per-exchange topic's first message of a segment is at t = 0) is
            if log_time != 0:
                return
            self._armed.discard(topic)
            self._segment_of[topic] = self._reset_seen
            self._latest[topic] = 0
            return
        if log_time > self._latest.get(topic, -1):
            self._latest[topic] = log_time
        if topic == WHEEL_STEP_TOPIC:
            values = array_values(data)
            if len(values):
                self._max_wheel_k = max(self._max_wheel_k, int(values[0]))

    def _note_reset(self, data: bytes) -> None:
        """A reset record (ResetSimulation) of a later segment: the sim time starts over, so a
        topic's latest log time counts again from its exchange 0 of that segment (:meth:`_seen`)."""
        try:
            number = reset_of_record(deserialize_message(data, ParameterEvent))
        except Exception:  # a malformed record: the recorder's own checks deal with it
            return
        if number is not None and number > self._reset_seen:
            self._reset_seen = number
            self._armed = {t.name for t in self.recorder.topics if t.name != CHANGES_TOPIC}

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except (ExternalShutdownException, RuntimeError):
                return

    def ready(self) -> bool:
        return self.recorder.matched()

    @property
    def failed(self) -> str | None:
        """Why writing the bag failed (one line), or None."""
        return self.recorder.failed

    @property
    def foreign(self) -> dict[str, int]:
        """Messages of another run the recorder did not write, per topic."""
        return dict(self.recorder.foreign)

    @property
    def foreign_publishers(self) -> dict[str, list[str]]:
        """Nodes seen publishing on a recorded topic without a run id, not the twin's, per topic."""
        self.recorder.check_publishers()
        return {t: sorted(nodes) for t, nodes in sorted(self.recorder.foreign_publishers.items())}

    @property
    def recorded_k(self) -> int:
        """The largest exchange k whose wheel step is in the bag (-1 before the first); ``sim``
        holds a composed twin while it runs more than a few exchanges ahead of this."""
        return self._max_wheel_k

    def expect(self, last_k: int, resets: int = 0) -> None:
        """The sim's monitor took wheel steps up to ``last_k`` of the segment after ``resets``
        ResetSimulation calls: before closing, wait (at most
        ``drain_timeout_s``) until every per-exchange topic has reached it (the odometry's
        topics k = last_k, the light's and engine's last_k − 1, published before that wheel
        step). A reliable reader that lost a sample stalls until the writer resends it, after
        its next heartbeat (seconds); closing after 1 s of quiet then cut those topics short
        (test/faults/test_load.py: 7 topics stopped at k = 103 of 400 under load). After a
        reset the log times start over: a topic counts only once its messages are of the last
        segment (a bag closed on the old segment's times lacked 76 of the new one's wheel steps,
        test/nodes/test_sim_control_twin.py)."""
        self._expected_segment = resets
        odometry = {"/clock", "/joint_states", "/odom", WHEEL_STEP_TOPIC}
        skip = {CHANGES_TOPIC, "/diagnostics"}
        expected = {
            t.name: round((last_k - (0.5 if t.name in odometry else 1.5)) * self._exchange_ns)  # ± rounding
            for t in self.recorder.topics if t.name not in skip
        }
        # below exchange 0 (the light's and engine's topics when the segment's wheel step 0 was the
        # last one taken): nothing of this segment is due there
        self._expected = {t: n for t, n in expected.items() if n >= -self._exchange_ns}

    def _caught_up(self) -> bool:
        if self._expected is not None:
            return all(self._segment_of.get(t, 0) == self._expected_segment and self._latest.get(t, -1) >= n
                       for t, n in self._expected.items())
        return self._last_k is None or self._max_wheel_k >= self._last_k

    def wait_caught_up(self) -> bool:
        """Wait (at most ``drain_timeout_s``) until every topic has reached what :meth:`expect`
        announced; whether it did. ``sim`` stops the twin's processes after this, before close."""
        deadline = time.monotonic() + self._drain_timeout_s
        while not self._caught_up() and self.failed is None:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def close(self) -> None:
        deadline = time.monotonic() + self._drain_timeout_s
        while time.monotonic() < deadline and self.failed is None:
            caught_up = self._caught_up()
            quiet = time.monotonic() - self._last_message
            if (caught_up and quiet >= self._quiet_s) or (self._expected is None and quiet >= 1.0):
                break
            time.sleep(0.02)
        self._stop.set()
        self._thread.join(timeout=5)
        self.recorder.close()
        self._executor.shutdown()
        self.recorder.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown(context=self._context)


def drain(node: RecorderNode, passes: int = 3, limit_s: float = 10.0) -> int:
    """Record what the DDS readers already hold before closing on SIGINT/SIGTERM; the count.

    Takes from every subscription directly (the executor no longer spins), each until it is
    empty, in up to ``passes`` passes (fewer when one takes nothing), at most ``limit_s``.
    Without it a recorder that had fallen behind a running twin dropped its backlog on SIGINT
    (up to 950 exchanges on a busy machine, found by benchmarks/faults_report.py); messages
    published after the signal may be taken too."""
    deadline = time.monotonic() + limit_s
    taken = 0
    for _ in range(passes):
        before = taken
        for topic, sub in node._recorded_subs.items():
            callback = node._callbacks[topic]
            while time.monotonic() < deadline:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    break
                callback(got[0])
                taken += 1
        if taken == before:
            break
    return taken


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run lce_car_ros recorder --ros-args -p bag:=DIR``: record until SIGINT/SIGTERM."""
    from lce_car_ros.nodes._cli import exit_on_help  # noqa: PLC0415 - shared -h (nodes/_cli.py)

    exit_on_help("recorder", __doc__, args)
    apply_defaults()
    rclpy.init(args=None if args is None else list(args), signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        del signum
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = RecorderNode()
    except LceCarError as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        try_shutdown()
        return 2
    executor = make_executor(node.context)
    executor.add_node(node)
    try:
        while not stop.is_set() and ok():
            executor.spin_once(timeout_sec=0.05)
        drain(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        directory = node.close()
        counts = node.writer.message_counts
        executor.remove_node(node)
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    print(f"recorder: wrote {directory} ({sum(counts.values())} messages)", file=sys.stderr)
    if node.foreign:
        by_topic = ", ".join(f"{t} {n}" for t, n in sorted(node.foreign.items()))
        print(f"recorder: warning: ignored {sum(node.foreign.values())} foreign messages (not of the recorded run "
              f"{node.run_id}; counted in the bag as {FOREIGN_KEY}): {by_topic}", file=sys.stderr)
    if node.foreign_publishers:
        print(f"recorder: warning: {foreign_publishers_line(node.foreign_publishers)}; named in the bag as "
              f"{FOREIGN_KEY}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
