"""A recorded twin run (a bag) as time series, a core :class:`Trajectory` and a :class:`Summary`.

ROS-free: messages are decoded from the bag's own ``ros2msg`` schemas (mcap_ros2), and the
twin's ``Float64MultiArray`` arrays by a direct CDR read. The run is rebuilt from what the
recording holds:

* the parameters: the start record (revision 1) of each owner on
  ``/lce_car/parameter_changes``; every later record is a change ``(j, {name: value})``
  applying from exchange j (``new_parameters`` ``lce_car.exchange`` / ``lce_car.revision``);
* the trajectory: ``/lce_car/wheel_step`` and ``/lce_car/torque_law`` fed, exchange by
  exchange and with the parameters in force, to the core's
  :class:`~lce_car_ros.core.coupling.TrajectoryBuilder` (the same decoder the twin's monitor
  uses), so zone entries and exits come at their exact times;
* Fig. 3's quantities: ``/lce_car/torques``, ``/lce_car/rope_length``, ``/lce_car/rope_tension``,
  ``/lce_car/ball_displacement``, ``/joint_states``.

A bag without the wheel step of k = 0 (a standalone recorder started after the lockstep
history, ``topics.DEPTH`` exchanges, had moved past it) starts at a snapshot: the earliest
exchange k0 > 0 of the last segment for which it holds the snapshots of all three nodes
(``/lce_car/_snapshot/<node>``, docs/twin.md "Snapshots") and the wheel step and torque law of
k0. The run is rebuilt from k0 on (:attr:`RecordedRun.start`); the change records (keep-all, so
a late recorder has them all) give the parameters from exchange 0, as for any bag.

Series are dimensionless (the paper's units; see docs/recording.md for the columns).

Every lockstep array is checked before it is used (:func:`check_wheel_step`,
:func:`check_torque_law`): an exchange index that is a whole number in [0, 2³¹), counts of
marks and pieces that match the array's length, finite values, the recorded tube count. A
bag with valid CRCs and CDR but a bad payload is refused with one line naming the message.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lce_car_ros.bag.cdr import float64_array
from lce_car_ros.bag.reader import Bag, read_bag
from lce_car_ros.bag.repair import REPAIR_KEY
from lce_car_ros.bag.writer import FOREIGN_KEY, foreign_publishers_line
from lce_car_ros.core.coupling import (
    DEFAULT_SUBSTEP,
    LAW_FIXED,
    MARK_BOUNDARY,
    MARK_START,
    MARK_STOP,
    MARK_WIDTH,
    REV_FIELDS,
    Codec,
    OdometryRole,
    RoleStates,
    TorqueLaw,
    TrajectoryBuilder,
    WheelStep,
    parameters_before,
)
from lce_car_ros.core.errors import BagError, LceCarError, ParameterError, shown
from lce_car_ros.core.metrics import Summary, summarize
from lce_car_ros.core.schema import Node, Parameters
from lce_car_ros.core.solvers.base import Trajectory

# The twin's topic names this module reads (lce_car_ros.nodes.topics; a ROS test checks them).
WHEEL_STEP = "/lce_car/wheel_step"
TORQUE_LAW = "/lce_car/torque_law"
PARAMETER_CHANGES = "/lce_car/parameter_changes"
TORQUES = "/lce_car/torques"
ROPE_LENGTH = "/lce_car/rope_length"
ROPE_TENSION = "/lce_car/rope_tension"
DISPLACEMENT = "/lce_car/ball_displacement"
REQUIRED = {
    WHEEL_STEP: "std_msgs/msg/Float64MultiArray",
    TORQUE_LAW: "std_msgs/msg/Float64MultiArray",
    PARAMETER_CHANGES: "rcl_interfaces/msg/ParameterEvent",
}
OPTIONAL_ARRAYS = (TORQUES, ROPE_LENGTH, ROPE_TENSION, DISPLACEMENT)
OWNERS = ("/light_source", "/lce_engine", "/vehicle_odometry")
EXCHANGE_KEY = "lce_car.exchange"
REVISION_KEY = "lce_car.revision"
REV_V = REV_FIELDS[2]  # array position of vehicle_odometry's revision counter
RESET_KEY = "lce_car.reset"  # a reset record (ResetSimulation): its number e = 1, 2, ... (nodes/_lockstep.py)
RUN_KEY = "lce_car_ros.run"
SNAPSHOT_PREFIX = "/lce_car/_snapshot/"  # + node name: topics.snapshot_topic (recorded by the standalone recorder)
# vehicle_odometry's snapshot: OdometryRole.snapshot, then the node's own sim time and release
# count of wheel step k (nodes/vehicle_odometry.py, snapshot_state)
ODOMETRY_SNAPSHOT_WIDTH = OdometryRole.SNAPSHOT_WIDTH + 2

Change = tuple[int, dict[str, float | int]]
MAX_EXCHANGE = 2**31  # exchange indices are below this (Δ = 1e-4 τ: 2e5 τ)
EXCHANGE_DT_RANGE = (1e-6, 10.0)  # τ; the odometry's descriptor allows [1e-4, 10]
SUBSTEP_RANGE = (1e-6, 1.0)  # τ; the odometry's descriptor range


@dataclass(frozen=True)
class Coverage:
    """How much of the run the bag holds."""

    exchanges: int  # whole exchanges rebuilt (wheel step and torque law both present)
    t_end: float  # τ, sim time of the last rebuilt wheel state
    planned_t_end: float | None  # τ, the duration the run was started with, if recorded
    repaired: dict[str, Any] | None  # the repair record, if the bag came from `lce-car bag repair`
    messages: int

    @property
    def fraction(self) -> float | None:
        if self.planned_t_end is None or self.planned_t_end <= 0:
            return None
        return min(1.0, self.t_end / self.planned_t_end)

    @property
    def complete(self) -> bool:
        frac = self.fraction
        return self.repaired is None and (frac is None or frac >= 1.0 - 1e-9)

    def as_dict(self) -> dict[str, object]:
        return {
            "exchanges": self.exchanges, "t_end": self.t_end, "planned_t_end": self.planned_t_end,
            "fraction": self.fraction, "complete": self.complete, "messages": self.messages,
            "repaired": self.repaired,
        }


@dataclass(frozen=True)
class Foreign:
    """Messages of another participant in or around the recording (docs/faults.md, "Hostile
    neighbours"): ``ignored`` the recorder saw and did not write (another run's id), per topic;
    ``conflicting`` lockstep messages the bag holds twice for one exchange k with different
    contents (a twin replays its own history bit for bit, so a second version is foreign or
    corrupt), as "topic k = K", at most :data:`MAX_CONFLICTS_SHOWN` named of ``conflicts``;
    ``publishers`` the nodes the recorder saw publishing on a topic without a run id (/odom,
    /joint_states, ...) that were not the twin node owning it, per topic: their messages there
    cannot be told from the twin's."""

    ignored: int = 0
    by_topic: Mapping[str, int] = field(default_factory=dict)
    conflicts: int = 0
    conflicting: tuple[str, ...] = ()
    publishers: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def clean(self) -> bool:
        return self.ignored == 0 and self.conflicts == 0 and not self.publishers

    @property
    def summary(self) -> str:
        """A few words for a verdict: "5 foreign messages", "foreign publishers on /odom"."""
        parts = [f"{self.ignored + self.conflicts} foreign messages"] if self.ignored or self.conflicts else []
        if self.publishers:
            parts.append(f"foreign publishers on {', '.join(sorted(self.publishers))}")
        return "; ".join(parts)

    def as_dict(self) -> dict[str, object]:
        return {"clean": self.clean, "ignored": self.ignored, "by_topic": dict(self.by_topic),
                "conflicts": self.conflicts, "conflicting": list(self.conflicting),
                "publishers": {t: list(nodes) for t, nodes in self.publishers.items()}}

    def warning(self) -> str | None:
        """One line for stderr, or None when clean."""
        parts = []
        if self.ignored:
            topics = ", ".join(f"{t} {n}" for t, n in sorted(self.by_topic.items()))
            parts.append(f"its recorder ignored {self.ignored} foreign messages (another run's id on the twin's "
                         f"topics: {topics}); the topics with a run id hold only the recorded run")
        if self.conflicts:
            parts.append(f"it holds {self.conflicts} lockstep messages that contradict the run's own for the same "
                         f"exchange ({', '.join(self.conflicting)}): foreign or corrupt; the results may be wrong")
        if self.publishers:
            parts.append(foreign_publishers_line(self.publishers))
        return "; ".join(parts) if parts else None


MAX_CONFLICTS_SHOWN = 3


@dataclass(frozen=True)
class RecordedRun:
    """A twin run rebuilt from its bag."""

    path: Path
    parameters: Parameters  # in force at exchange 0
    changes: tuple[Change, ...]  # (j, values) for every change after the start
    exchange_dt: float  # Δ in τ
    substep: float  # odometry RK4 substep in τ (recorded run info, else the default)
    run_info: dict[str, Any]
    trajectory: Trajectory
    coverage: Coverage
    series: dict[str, np.ndarray] = field(repr=False)
    gaps: tuple[str, ...] = ()  # lockstep messages missing before later ones (lost messages)
    foreign: Foreign = field(default_factory=Foreign)
    resets: int = 0  # ResetSimulation calls in the bag: the run rebuilt is the segment after the last
    start: RoleStates | None = None  # the snapshot the bag starts at (None: it starts at k = 0)

    @property
    def start_exchange(self) -> int:
        """k0: the exchange of the first rebuilt row (0, or the snapshot's k)."""
        return 0 if self.start is None else self.start.k

    def parameters_at(self, k: int) -> Parameters:
        """The parameters in force during exchange ``k`` (the changes of k included)."""
        return parameters_before(self.parameters, self.changes, k + 1)

    def start_note(self) -> str | None:
        """One line for a bag that starts at a snapshot, else None."""
        if self.start is None:
            return None
        t0 = float(self.trajectory.samples[0, 0])
        return (f"the bag starts at the snapshot of exchange {self.start.k} (t = {t0:g} τ; its recorder started "
                "late): the run is rebuilt from there, with the parameters of its change records")

    def reset_note(self) -> str | None:
        """One line for a bag that holds resets, else None."""
        if not self.resets:
            return None
        return (f"the bag holds {self.resets} reset(s) of the twin (ResetSimulation); analysed: the run after "
                "the last one, from its exchange 0")

    def summary(self) -> Summary:
        return summarize(self.trajectory)


def _arrays(bag: Bag, topic: str) -> list[np.ndarray]:
    msgs = bag.by_topic(topic)
    out: list[np.ndarray] = []
    decode = None
    for m in msgs:
        arr = float64_array(m.data)
        if arr is None:
            decode = decode or bag.decoder()
            arr = np.asarray(decode(m).data, dtype=np.float64)
        out.append(arr)
    return out


def exchange_index(arr: np.ndarray) -> int | None:
    """The exchange k an array starts with, if it is a whole number in [0, 2³¹); else None."""
    if arr.ndim != 1 or arr.shape[0] == 0:
        return None
    k = float(arr[0])
    if not (math.isfinite(k) and 0.0 <= k < MAX_EXCHANGE and k.is_integer()):
        return None
    return int(k)


def _count(arr: np.ndarray, index: int) -> int | None:
    v = float(arr[index])
    return int(v) if math.isfinite(v) and 0.0 <= v < MAX_EXCHANGE and v.is_integer() else None


def check_wheel_step(arr: np.ndarray) -> str | None:  # noqa: PLR0911 - one return per way it can be wrong
    """Why ``arr`` is not a wheel step (layout of :class:`WheelStep`), or None."""
    head = WheelStep.HEAD
    if exchange_index(arr) is None:
        return f"exchange index {shown(float(arr[0])) if arr.size else 'missing'}; allowed: an integer in [0, 2^31)"
    if arr.shape[0] < head:
        return f"{arr.shape[0]} values; allowed: at least {head}"
    m = _count(arr, head - 1)
    if m is None or arr.shape[0] != head + m * MARK_WIDTH:
        return (f"{arr.shape[0]} values for a mark count of {shown(float(arr[head - 1]))}; allowed: "
                f"{head} + {MARK_WIDTH} per mark")
    finite = np.isfinite(arr)
    finite[14] = True  # M_F is NaN at k = 0
    if not finite.all():
        return f"a non-finite value at position {int(np.argmin(finite))}; allowed: finite numbers (M_F may be NaN)"
    kinds = arr[head + 1 :: MARK_WIDTH]
    if not np.isin(kinds, (MARK_BOUNDARY, MARK_STOP, MARK_START)).all():
        return f"mark kinds {shown(sorted(set(kinds.tolist())))}; allowed: -1, 2, 3"
    pieces = arr[head + 2 :: MARK_WIDTH]
    if pieces.size and not (np.all(pieces >= 0) and np.all(pieces == np.floor(pieces)) and pieces.max() < 2**20):
        return "mark piece indices; allowed: integers >= 0"
    return None


def check_torque_law(arr: np.ndarray, tubes: int) -> str | None:
    """Why ``arr`` is not a torque law of ``tubes`` tubes (layout of :class:`TorqueLaw`), or None."""
    head = TorqueLaw.HEAD
    if exchange_index(arr) is None:
        return f"exchange index {shown(float(arr[0])) if arr.size else 'missing'}; allowed: an integer in [0, 2^31)"
    if arr.shape[0] < head:
        return f"{arr.shape[0]} values; allowed: at least {head}"
    if float(arr[6]) != tubes:
        return f"tube count {shown(float(arr[6]))}; allowed: the recorded tube_count {tubes}"
    width = LAW_FIXED + 2 * tubes
    p = _count(arr, 7)
    if p is None or p < 1 or arr.shape[0] != head + p * width:
        return f"{arr.shape[0]} values for a piece count of {shown(float(arr[7]))}; allowed: {head} + {width} per piece"
    if not np.isfinite(arr).all():
        return f"a non-finite value at position {int(np.argmin(np.isfinite(arr)))}; allowed: finite numbers"
    return None


def _checked(where: str, topic: str, arrays: list[np.ndarray], check: Any,
             conflicts: list[str] | None = None) -> dict[int, np.ndarray]:
    """The arrays by exchange k (the last of repeats); each k held twice with different bytes
    is appended to ``conflicts`` as "topic k = K"."""
    out: dict[int, np.ndarray] = {}
    for i, arr in enumerate(arrays):
        reason = check(arr)
        if reason is not None:
            raise BagError(f"{where}: {topic} message {i}: {reason}")
        k = int(arr[0])
        before = out.get(k)
        if conflicts is not None and before is not None and before.tobytes() != arr.tobytes():
            conflicts.append(f"{topic} k = {k}")
        out[k] = arr
    return out


def foreign_counts(bag: Bag) -> tuple[int, dict[str, int], dict[str, tuple[str, ...]]]:
    """(ignored, per topic, foreign publishers per topic) from the bag's :data:`FOREIGN_KEY`
    (metadata.yaml, else the last record synced into the MCAP file); (0, {}, {}) when it has none."""
    text = bag.custom_data.get(FOREIGN_KEY)
    if text is None:
        text = bag.scan.metadata_records.get(FOREIGN_KEY, {}).get(FOREIGN_KEY)
    if text is None:
        return 0, {}, {}
    record = _json(text)
    by_topic = record.get("by_topic") if isinstance(record, dict) else None
    publishers = record.get("publishers", {}) if isinstance(record, dict) else None
    if not isinstance(by_topic, dict) or not all(
            isinstance(t, str) and isinstance(n, int) and not isinstance(n, bool) and 0 < n < 2**63
            for t, n in by_topic.items()) or not isinstance(publishers, dict) or not all(
            isinstance(t, str) and isinstance(nodes, list) and nodes and all(isinstance(n, str) for n in nodes)
            for t, nodes in publishers.items()):
        raise BagError(f"{bag.location.directory}: {FOREIGN_KEY} {shown(text)}; allowed: a JSON object "
                       '{"ignored": N, "by_topic": {topic: n > 0}, optionally "publishers": {topic: [node, ...]}} '
                       "(written by the recorder)")
    return (sum(by_topic.values()), {str(t): int(n) for t, n in sorted(by_topic.items())},
            {str(t): tuple(nodes) for t, nodes in sorted(publishers.items())})


def _first_gap(have: Mapping[int, object], first: int = 0) -> int | None:
    """The smallest k >= ``first`` missing below the largest one held (None: no gap)."""
    for expected, k in enumerate(sorted(j for j in have if j >= first), start=first):
        if k != expected:
            return expected
    return None


def _parameter_value(value: Any) -> object:
    kind = int(value.type)
    if kind == 1:
        return bool(value.bool_value)
    if kind == 2:
        return int(value.integer_value)
    if kind == 3:
        return float(value.double_value)
    if kind == 4:
        return str(value.string_value)
    return None


Record = tuple[str, int, int, dict[str, object], int | None]  # owner, revision, exchange, values, reset number


def parameter_records(bag: Bag) -> list[Record]:
    """(owner, revision, exchange, values, reset number or None) of every change record in the
    bag, in file order."""
    decode = bag.decoder()
    out: list[Record] = []
    for m in bag.by_topic(PARAMETER_CHANGES):
        msg = decode(m)
        meta = {p.name: _parameter_value(p.value) for p in msg.new_parameters}
        revision, exchange, reset = meta.get(REVISION_KEY), meta.get(EXCHANGE_KEY), meta.get(RESET_KEY)
        if msg.node not in OWNERS or not isinstance(revision, int) or not isinstance(exchange, int):
            continue
        values = {p.name: _parameter_value(p.value) for p in msg.changed_parameters}
        out.append((str(msg.node), revision, exchange, values, reset if type(reset) is int else None))
    return out


def last_segment(records: Sequence[Record], where: str) -> tuple[list[Record], int, int]:
    """The change records of the run after the last reset, each owner's reset record as its start
    record (revision 1); the number of resets; and vehicle_odometry's revision at that reset (the
    lockstep arrays of that segment carry at least this rev_V; 0 without a reset)."""
    resets = max((r for o, _, _, _, r in records if r is not None and o == OWNERS[2]), default=0)
    if not resets:
        return list(records), 0, 0
    at: dict[str, int] = {}
    for owner, revision, _, _, reset in records:
        if reset == resets:
            at.setdefault(owner, revision)
    missing = [o for o in OWNERS if o not in at]
    if missing:
        raise BagError(f"{where}: reset {resets} has no reset record of {', '.join(missing)} on {PARAMETER_CHANGES}; "
                       "allowed: a bag that recorded the whole reset")
    segment: list[Record] = [(o, 1 if rev == at[o] else rev, k, values, reset)
                             for o, rev, k, values, reset in records if rev >= at[o]]
    return segment, resets, at[OWNERS[2]]


def rebuild_parameters(records: Sequence[Record], where: str) -> tuple[Parameters, tuple[Change, ...]]:
    """The start parameters and the later changes from the change records."""
    start: dict[str, object] = {}
    owners_started = set()
    later: dict[int, dict[str, float | int]] = {}
    seen: set[tuple[str, int]] = set()
    for owner, revision, exchange, values, _ in records:
        if (owner, revision) in seen:
            continue  # a transient-local record delivered twice
        seen.add((owner, revision))
        numbers: dict[str, float | int] = {
            k: v for k, v in values.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
        }
        if revision == 1:
            start.update(numbers)
            owners_started.add(owner)
        else:
            later.setdefault(exchange, {}).update(numbers)
    missing = [o for o in OWNERS if o not in owners_started]
    if missing:
        raise BagError(f"{where}: no start parameter record of {', '.join(missing)} on {PARAMETER_CHANGES}; "
                       "allowed: a bag recorded from the twin from its start")
    try:
        parameters = Parameters.from_mapping(start)
    except ParameterError as exc:
        raise BagError(f"{where}: recorded start parameters are invalid: {exc}") from None
    return parameters, tuple(sorted(later.items()))


def snapshot_states(bag: Bag, segment: int, tubes: int) -> dict[int, RoleStates]:
    """By exchange k > 0: the three nodes' snapshots of k in reset segment ``segment`` the bag
    holds, as role states; a k that lacks one node's snapshot, or has one that does not fit
    (malformed, the wrong state length), is not there."""
    held = [topic for topic in (SNAPSHOT_PREFIX + o.lstrip("/") for o in OWNERS) if topic in bag.topics]
    if len(held) < len(OWNERS):
        return {}
    # The parser of nodes._lockstep (the layout topics.SNAPSHOT_LAYOUT); rclpy is imported only here.
    from lce_car_ros.nodes._lockstep import Snapshot  # noqa: PLC0415

    states: list[dict[int, tuple[float, ...]]] = []
    for topic, owner in zip(held, (Node.LIGHT_SOURCE, Node.LCE_ENGINE, Node.VEHICLE_ODOMETRY), strict=True):
        width = {Node.LIGHT_SOURCE: 0, Node.LCE_ENGINE: tubes, Node.VEHICLE_ODOMETRY: ODOMETRY_SNAPSHOT_WIDTH}[owner]
        by_k: dict[int, tuple[float, ...]] = {}
        for arr in _arrays(bag, topic):
            snap = Snapshot.from_array(arr.tolist(), owner)
            if snap is not None and snap.k > 0 and snap.segment == segment and len(snap.state) == width:
                by_k.setdefault(snap.k, snap.state)  # sent again (a new change record): the same state
        states.append(by_k)
    light, engine, odometry = states
    return {k: RoleStates(k, light[k], engine[k], odometry[k][:OdometryRole.SNAPSHOT_WIDTH])
            for k in sorted(set(light) & set(engine) & set(odometry))}


def _check_twin(bag: Bag) -> None:
    where = str(bag.location.directory)
    topics = bag.topics
    absent = [name for name in REQUIRED if name not in topics]
    if absent:
        raise BagError(f"{where}: not a recording of the twin (no {', '.join(absent)}); "
                       "allowed: a bag written by the lce_car_ros recorder")
    for name, type_name in REQUIRED.items():
        if topics[name].type != type_name:
            raise BagError(f"{where}: topic {name} has type {topics[name].type}; allowed: {type_name}")
    if not bag.by_topic(WHEEL_STEP):
        raise BagError(f"{where}: no {WHEEL_STEP} message; nothing to analyse")


def load_run(path: str | Path) -> RecordedRun:
    """Read the bag at ``path`` and rebuild the twin run it recorded."""
    bag = read_bag(path)
    _check_twin(bag)
    where = str(bag.location.directory)
    records, resets, rev_v = last_segment(parameter_records(bag), where)
    parameters, changes = rebuild_parameters(records, where)

    def of_segment(arrays: list[np.ndarray]) -> list[np.ndarray]:  # rev_V at or after the last reset
        return [a for a in arrays if not resets or (a.ndim == 1 and a.shape[0] > REV_V and a[REV_V] >= rev_v)]

    custom = bag.custom_data
    run_info = _run_info(where, custom.get(RUN_KEY))
    repaired = _json(custom.get(REPAIR_KEY))

    ignored, by_topic, publishers = foreign_counts(bag)
    conflicts: list[str] = []
    steps = _checked(where, WHEEL_STEP, of_segment(_arrays(bag, WHEEL_STEP)), check_wheel_step, conflicts)
    laws = _checked(where, TORQUE_LAW, of_segment(_arrays(bag, TORQUE_LAW)),
                    lambda arr: check_torque_law(arr, parameters.tube_count), conflicts)
    foreign = Foreign(ignored, by_topic, len(conflicts), tuple(conflicts[:MAX_CONFLICTS_SHOWN]), publishers)
    start: RoleStates | None = None
    if 0 not in steps:
        usable = [s for k, s in snapshot_states(bag, resets, parameters.tube_count).items()
                  if k in steps and k in laws]
        if not usable:
            raise BagError(f"{where}: the first wheel step (k = 0) is missing and no exchange k has the snapshots of "
                           f"all three nodes ({SNAPSHOT_PREFIX}<node>) with its wheel step and torque law; allowed: "
                           "a bag recorded from the start, or one that starts at a snapshot (a recorder started late)")
        start = usable[0]
    k0 = 0 if start is None else start.k
    p = parameters_before(parameters, changes, k0)  # wheel step k0 went out before k0's changes
    codec = Codec.of(p)
    # Δ as configured (run info) when recorded; Δ [s] / τ on the wire is not always exact.
    wire_dt = float(codec.from_seconds(float(steps[k0][5])))
    if not EXCHANGE_DT_RANGE[0] <= wire_dt <= EXCHANGE_DT_RANGE[1]:
        raise BagError(f"{where}: {WHEEL_STEP} k = {k0}: exchange step {shown(wire_dt)} τ; allowed: "
                       f"[{EXCHANGE_DT_RANGE[0]:g}, {EXCHANGE_DT_RANGE[1]:g}] τ")
    recorded_dt = run_info.get("exchange_dt")
    exchange_dt = float(recorded_dt) if isinstance(recorded_dt, (int, float)) and \
        abs(recorded_dt - wire_dt) <= 1e-9 * abs(wire_dt) else float(f"{wire_dt:.12g}")
    substep = run_info.get("substep", DEFAULT_SUBSTEP)
    if isinstance(substep, bool) or not isinstance(substep, (int, float)) or \
            not SUBSTEP_RANGE[0] <= substep <= SUBSTEP_RANGE[1]:
        raise BagError(f"{where}: run info substep {shown(substep)}; allowed: a number in "
                       f"[{SUBSTEP_RANGE[0]:g}, {SUBSTEP_RANGE[1]:g}] τ")
    substep = float(substep)

    builder = TrajectoryBuilder(p, first=k0)
    pending = dict(changes)
    k = k0
    try:
        while k in steps and k in laws:
            if k in pending:
                p = p.replace(**pending[k])
                builder.parameters = p
            builder.add_step(WheelStep(tuple(float(v) for v in steps[k])))
            builder.add_law(TorqueLaw(tuple(float(v) for v in laws[k])))
            k += 1
    except LceCarError as exc:
        raise BagError(f"{where}: exchange {k}: {exc}") from None
    except (IndexError, ValueError) as exc:  # a mark that names a piece the law does not have
        raise BagError(f"{where}: exchange {k}: the wheel step does not fit its torque law ({type(exc).__name__})") \
            from None
    gaps = tuple(
        f"{name} k = {missing}"
        for name, have in ((WHEEL_STEP, steps), (TORQUE_LAW, laws))
        for missing in [_first_gap(have, k0)]
        if missing is not None
    )
    if not builder.rows:
        raise BagError(f"{where}: no whole exchange (wheel step with its torque law) in the bag")
    trajectory = builder.trajectory()
    exchanges = len(builder.rows)
    planned = run_info.get("duration")
    coverage = Coverage(
        exchanges=exchanges,
        t_end=float(trajectory.samples[-1, 0]),
        planned_t_end=None if planned is None else float(planned),
        repaired=repaired if isinstance(repaired, dict) else None,
        messages=len(bag.messages),
    )
    series = _series(bag, trajectory, parameters, changes, exchanges, k0)
    return RecordedRun(Path(where), parameters, changes, exchange_dt, substep, run_info, trajectory, coverage, series,
                       gaps, foreign, resets, start)


def _run_info(where: str, text: str | None) -> dict[str, Any]:
    """The recorder's run info (custom_data ``lce_car_ros.run``), {} when absent; a value that is
    not the JSON object the recorder writes, or whose duration / exchange_dt is not a finite
    number >= 0, is named and refused (it used to drop the planned duration silently)."""
    if text is None:
        return {}
    info = _json(text)
    allowed = "allowed: the JSON object the recorder writes, e.g. {\"duration\": 200.0, \"exchange_dt\": 0.05}"
    if not isinstance(info, dict):
        raise BagError(f"{where}: custom_data {RUN_KEY} {shown(text)}: not a JSON object; {allowed}")
    for key in ("duration", "exchange_dt"):
        value = info.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not math.isfinite(value) or value < 0):
            raise BagError(f"{where}: custom_data {RUN_KEY}: {key} {shown(value)}; allowed: a finite number >= 0 "
                           "(τ), or no such key")
    return info


def _json(text: str | None) -> Any:
    if text is None:
        return None
    try:
        return json.loads(text)
    except (ValueError, RecursionError):  # not JSON; nested too deep for the parser
        return None


def _series(
    bag: Bag, trajectory: Trajectory, start: Parameters, changes: Sequence[Change], exchanges: int, first: int = 0
) -> dict[str, np.ndarray]:
    """Columns keyed by name, one row per rebuilt exchange k = ``first``.. (dimensionless)."""
    s = trajectory.samples[:exchanges]
    n = start.tube_count
    out: dict[str, np.ndarray] = {
        "t": s[:, 0], "theta": s[:, 1], "omega": s[:, 2],
        "work_drive": s[:, 3], "work_damping": s[:, 4], "work_rolling": s[:, 5],
    }
    params_at = parameters_by_exchange(start, changes, exchanges, first)
    out["speed"] = s[:, 2] * np.array([p.wheel_radius for p in params_at])
    for i in range(n):
        out[f"temperature_{i}"] = s[:, 6 + i]
    wanted = {TORQUES: ("drive_torque", "damping_torque", "total_torque"),
              DISPLACEMENT: tuple(f"displacement_{i}" for i in range(n)),
              ROPE_LENGTH: tuple(f"rope_length_{i}" for i in range(n)),
              ROPE_TENSION: tuple(f"tension_{i}" for i in range(n))}
    for topic, names in wanted.items():
        columns = np.full((exchanges, len(names)), math.nan)
        for arr in _arrays(bag, topic) if topic in bag.topics else []:
            k = exchange_index(arr)
            if k is not None and first <= k < first + exchanges and arr.shape[0] >= 2 + len(names):
                row = k - first
                codec = Codec.of(params_at[row])
                values = arr[2: 2 + len(names)]
                if topic == TORQUES:
                    columns[row] = [codec.from_newton_metres(v) for v in values]
                elif topic == ROPE_TENSION:
                    columns[row] = [v / codec.force_n for v in values]
                else:
                    columns[row] = [v / codec.length_m for v in values]
        for j, name in enumerate(names):
            out[name] = columns[:, j]
    return out


def parameters_by_exchange(start: Parameters, changes: Sequence[Change], exchanges: int,
                           first: int = 0) -> list[Parameters]:
    """The parameters in force during each exchange k = ``first``.. ``first`` + ``exchanges`` − 1
    (the changes of k included), ``start`` being those of exchange 0."""
    pending = dict(changes)
    p = start
    out = []
    for k in range(first + exchanges):
        if k in pending:
            p = p.replace(**pending[k])
        if k >= first:
            out.append(p)
    return out

