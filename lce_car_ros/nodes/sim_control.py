"""The ROS simulator-control standard (``simulation_interfaces``, Jazzy) served for a twin.

:class:`SimulationControl` holds the standard's semantics against a small :class:`ControlledTwin`
protocol (pause, resume, step(n), reset, state) and has no ROS in it; :class:`SimControlServer`
puts it on an rclpy node as the standard's services and action, under the node's private
names, as Gazebo does under ``/gzserver/``:

* ``~/get_simulator_features`` (GetSimulatorFeatures), ``~/get_simulation_state``
  (GetSimulationState), ``~/set_simulation_state`` (SetSimulationState),
  ``~/reset_simulation`` (ResetSimulation), ``~/step_simulation`` (StepSimulation);
* ``~/simulate_steps`` (the SimulateSteps action: feedback after every step, cancellable).

One step is one lockstep exchange of the twin. Semantics, from the definitions' comments:

* Stepping needs a paused (or stopped) simulation; otherwise RESULT_OPERATION_FAILED, as
  StepSimulation.srv and SimulateSteps.action specify. ``steps = 0`` is refused the same way.
* STATE_STOPPED is "paused and reset": setting it pauses and resets the twin. Stepping or
  pausing a stopped twin makes it paused; playing it resumes it.
* One change at a time, never queued: while steps run (StepSimulation or a SimulateSteps goal), a
  reset or a state change is under way, another step, reset, state change or entity-state change
  is answered at once with RESULT_INCORRECT_STATE ("busy: ..."); queries are answered meanwhile.
  So every call is answered: done, or refused with a code, without waiting behind another one
  (issue 20: a storm of 200 calls left 85 unanswered). Each service keeps a request history of
  :data:`REQUEST_DEPTH` (the default 10 dropped requests of a burst before they were taken).
* Setting the state it is in gives ALREADY_IN_TARGET_STATE; QUITTING, NO_WORLD and
  LOADING_WORLD are not offered (RESULT_FEATURE_UNSUPPORTED).
* Entities (GetEntities, GetEntityInfo, GetEntityState, GetEntitiesStates, SetEntityState):
  one entity, the car (:data:`ENTITY`, CATEGORY_ROBOT). Its state is base_link in ``odom``: x =
  R (θ − θ(0)) [m], v = R ω [m/s], a = R dω/dt [m/s²] along x, everything else 0, stamped with the
  last wheel step's sim time (/odom's pose and twist). Filters: the name (a regular expression),
  categories, and bounds of TYPE_EMPTY or TYPE_SPHERE (the car overlaps a sphere within its reach
  of base_link); tags and other bounds are RESULT_FEATURE_UNSUPPORTED, an unknown entity
  RESULT_NOT_FOUND.
* SetEntityState (ENTITY_STATE_SETTING) places the car: the wheel at θ = θ(0) + x / R (x =
  ``pose.position.x`` along odom as GetEntityState reads it, θ(0) and R those of that odom) turning
  at ω = v / R (v = ``twist.linear.x``; R the start's). The twin cannot take a state in the middle
  of a run and stay replayable, so the set is a reset (``EntitySource.place``): time 0 again,
  the light and engine at their start state, the start parameters, and the wheel at (θ, ω), which
  vehicle_odometry's reset record carries as its initial_angle and initial_angular_velocity (θ
  taken modulo 2π into [0, 2π) where it leaves initial_angle's range: the model is 2π-periodic in
  θ). ``lce-car validate`` replays the segment from those records. Odom starts over where the car
  was placed (x = 0, REP 105, as after ResetSimulation); the twin keeps playing or paused.
  Refused: another entity (RESULT_NOT_FOUND); a frame other than "" (world) or "odom"
  (RESULT_OPERATION_FAILED); a non-finite number, position y or z, or a rotation
  (SetEntityState.INVALID_POSE for the pose: the car stays on odom's x axis, upright); twist
  other than linear.x (RESULT_OPERATION_FAILED: the car rolls along x, base_link does not turn);
  an ω outside initial_angular_velocity's range. The acceleration is ignored, as the definition
  allows (it follows from the state); a later ResetSimulation goes back to the run's start.
* ResetSimulation resets time and state together (the twin's start state and parameters);
  SCOPE_DEFAULT, SCOPE_ALL and any scope with both SCOPE_TIME and SCOPE_STATE do that (nothing
  is ever spawned, so SCOPE_SPAWNED has nothing to remove); SCOPE_TIME or SCOPE_STATE alone is
  RESULT_FEATURE_UNSUPPORTED. A reset keeps playing or paused as it was.

In the twin, vehicle_odometry (which owns sim time and paces the lockstep) starts a
:class:`SimControlHost`: a node ``sim_control`` in its namespace and process, spun by its own
multi-threaded executor in a thread of its own, since the callbacks block while the twin steps
or resets and the twin's executor is single-threaded. vehicle_odometry implements
:class:`ControlledTwin` by handing each request to its own executor thread
(nodes/vehicle_odometry.py, ``TwinControl``). So the names are ``/sim_control/step_simulation``
and so on, moved by ``__ns`` as every name of the twin (Gazebo: ``/gzserver/step_simulation``). The
node ignores the process's global ROS arguments and takes over only the namespace: a
``-r __node:=NAME``, as launch_ros passes for ``Node(name=...)``, renames vehicle_odometry only.
"""

from __future__ import annotations

import enum
import math
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from rclpy.action.server import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node as RosNode
from rclpy.qos import QoSProfile
from simulation_interfaces.action import SimulateSteps  # type: ignore[import-untyped]
from simulation_interfaces.msg import Result, SimulationState, SimulatorFeatures  # type: ignore[import-untyped]
from simulation_interfaces.srv import (  # type: ignore[import-untyped]
    GetSimulationState,
    GetSimulatorFeatures,
    ResetSimulation,
    SetSimulationState,
    StepSimulation,
)

from lce_car_ros.core.errors import LceCarError, shown

try:  # the entity services (written from the standard, built with the others at install)
    from simulation_interfaces.msg import EntityCategory, EntityInfo, EntityState
    from simulation_interfaces.srv import (
        GetEntities,
        GetEntitiesStates,
        GetEntityInfo,
        GetEntityState,
        SetEntityState,
    )

    INVALID_POSE = SetEntityState.Response.INVALID_POSE
except ImportError:  # an older build of interfaces/: served without entities
    GetEntities = None
    INVALID_POSE = 101


class TwinState(enum.Enum):
    """Whether the twin advances on its own (``PLAYING``) or only when stepped (``PAUSED``)."""

    PLAYING = "playing"
    PAUSED = "paused"


class ControlledTwin(Protocol):
    """What the server needs of a twin. Every call may raise :class:`LceCarError` to refuse.

    ``step(n)`` advances a paused twin by exactly ``n`` exchanges (n ≥ 1) and returns when they
    are done. ``reset()`` returns it to its start state and parameters (time 0) and keeps it
    playing or paused. ``state()`` is the current :class:`TwinState`.
    """

    def pause(self) -> None: ...

    def resume(self) -> None: ...

    def step(self, n: int) -> None: ...

    def reset(self) -> None: ...

    def state(self) -> TwinState: ...


@dataclass(frozen=True)
class EntitySnapshot:
    """The car at its last wheel step, SI: base_link in odom along x (see the module docstring)."""

    stamp_s: float  # sim time of the wheel step
    x_m: float  # R (θ − θ(0))
    v_m_s: float  # R ω
    a_m_s2: float  # R dω/dt
    reach_m: float  # radius of a sphere about base_link that holds the car
    theta_rad: float
    omega_rad_s: float


class EntitySource(Protocol):
    """What the entity services need of a twin: the car's latest state (None before its first
    step), and ``place(x_m, v_m_s)`` (SetEntityState): a reset with the wheel at x [m] along the
    current odom and the speed v [m/s] (the module docstring), refused by :class:`LceCarError`."""

    def entity(self) -> EntitySnapshot | None: ...

    def place(self, x_m: float, v_m_s: float) -> None: ...


@dataclass(frozen=True)
class Outcome:
    """A call's result: a ``Result.RESULT_*`` (or service-specific) code and a message."""

    code: int
    message: str = ""

    def to_msg(self) -> Result:
        return Result(result=self.code, error_message=self.message)


OK = Outcome(Result.RESULT_OK)
BUSY = Outcome(Result.RESULT_INCORRECT_STATE, "busy: steps are running; wait for them or cancel the SimulateSteps goal")
REQUEST_DEPTH = 1000  # requests each service holds before it takes them (a burst of calls)
ENTITY = "lce_car"  # the one entity: the car (the URDF's robot name)
ENTITY_DESCRIPTION = ("the LCE-engined car: base_link in odom, x = R (θ − θ(0)), v = R ω; the wheel angle θ and "
                      "ω are on /joint_states")
ENTITY_TAGS = ("lce_car_ros", "car")
ENTITY_FEATURES = (
    SimulatorFeatures.ENTITY_CATEGORIES,
    SimulatorFeatures.ENTITY_STATE_GETTING,
    SimulatorFeatures.ENTITY_STATE_SETTING,
    SimulatorFeatures.ENTITY_INFO_GETTING,
)
ENTITY_FRAMES = ("", "odom")  # the frames a SetEntityState may name: the world (empty), which is odom
FEATURES = (
    SimulatorFeatures.SIMULATION_RESET,
    SimulatorFeatures.SIMULATION_STATE_GETTING,
    SimulatorFeatures.SIMULATION_STATE_SETTING,
    SimulatorFeatures.SIMULATION_STATE_PAUSE,
    SimulatorFeatures.STEP_SIMULATION_SINGLE,
    SimulatorFeatures.STEP_SIMULATION_MULTIPLE,
    SimulatorFeatures.STEP_SIMULATION_ACTION,
)
FULL_RESET = ResetSimulation.Request.SCOPE_TIME | ResetSimulation.Request.SCOPE_STATE
CUSTOM_INFO = ("lce_car_ros: the LCE-engined car's digital twin; one step is one lockstep exchange; "
               "reset restores the start state and parameters (time and state together)")
STATE_NAMES = {SimulationState.STATE_STOPPED: "stopped", SimulationState.STATE_PLAYING: "playing",
               SimulationState.STATE_PAUSED: "paused", SimulationState.STATE_QUITTING: "quitting",
               SimulationState.STATE_NO_WORLD: "no world", SimulationState.STATE_LOADING_WORLD: "loading world"}


def _filter_refusal(filters: Any) -> Outcome | None:
    """Why an ``EntityFilters`` cannot be applied here, else None (the module docstring)."""
    if list(filters.tags.tags):
        return Outcome(Result.RESULT_FEATURE_UNSUPPORTED, "tag filters are not supported (no ENTITY_TAGS); "
                       "allowed: empty tags")
    bounds = filters.bounds
    if bounds.type not in (bounds.TYPE_EMPTY, bounds.TYPE_SPHERE):
        return Outcome(Result.RESULT_FEATURE_UNSUPPORTED,
                       f"bounds type {shown(bounds.type)}; allowed: TYPE_EMPTY (0) or TYPE_SPHERE (3)")
    if bounds.type == bounds.TYPE_SPHERE and (
            len(bounds.points) != 2 or not math.isfinite(bounds.points[1].x) or bounds.points[1].x < 0
            or not all(math.isfinite(v) for v in (bounds.points[0].x, bounds.points[0].y, bounds.points[0].z))):
        return Outcome(Result.RESULT_OPERATION_FAILED, "a TYPE_SPHERE bounds needs two points: the centre (finite) "
                       "and, as the second point's x, the radius (finite, >= 0)")
    try:
        re.compile(filters.filter)
    except re.error as exc:
        return Outcome(Result.RESULT_OPERATION_FAILED,
                       f"filter {shown(filters.filter)} is no regular expression: {exc}")
    return None


def _placement(state: Any) -> tuple[Outcome, float, float]:
    """(OK, x [m], v [m/s]) of a SetEntityState's ``state``, or the refusal (the module docstring)."""
    frame = state.header.frame_id
    if frame not in ENTITY_FRAMES:
        return Outcome(Result.RESULT_OPERATION_FAILED, f"header.frame_id {shown(frame)}; allowed: '' (the world) "
                       "or 'odom', the frame GetEntityState reads"), 0.0, 0.0
    p, q, t, a = state.pose.position, state.pose.orientation, state.twist, state.acceleration
    numbers = {"pose.position.x": p.x, "pose.position.y": p.y, "pose.position.z": p.z, "pose.orientation.x": q.x,
               "pose.orientation.y": q.y, "pose.orientation.z": q.z, "pose.orientation.w": q.w}
    for part, vector in (("twist.linear", t.linear), ("twist.angular", t.angular), ("acceleration.linear", a.linear),
                         ("acceleration.angular", a.angular)):
        numbers.update({f"{part}.{axis}": getattr(vector, axis) for axis in "xyz"})
    bad = next((name for name, value in numbers.items() if not math.isfinite(value)), None)
    if bad is not None:
        code = INVALID_POSE if bad.startswith("pose") else Result.RESULT_OPERATION_FAILED
        return Outcome(code, f"{bad} = {shown(numbers[bad])}; allowed: a finite number"), 0.0, 0.0
    off_axis = [name for name in ("pose.position.y", "pose.position.z") if numbers[name] != 0.0]
    if off_axis:
        return Outcome(INVALID_POSE, f"{off_axis[0]} = {shown(numbers[off_axis[0]])}; allowed: 0 (the car rolls "
                       "along odom's x axis; pose.position.x places the wheel)"), 0.0, 0.0
    if (q.x, q.y, q.z) != (0.0, 0.0, 0.0) or abs(q.w) != 1.0:
        return Outcome(INVALID_POSE, f"pose.orientation ({q.x!r}, {q.y!r}, {q.z!r}, {q.w!r}); allowed: the identity "
                       "(0, 0, 0, 1): base_link stays upright and along x"), 0.0, 0.0
    turning = [f"twist.{part}.{axis}" for part, axis in (("linear", "y"), ("linear", "z"), ("angular", "x"),
                                                         ("angular", "y"), ("angular", "z"))
               if numbers[f"twist.{part}.{axis}"] != 0.0]
    if turning:
        return Outcome(Result.RESULT_OPERATION_FAILED, f"{turning[0]} = {shown(numbers[turning[0]])}; allowed: 0 "
                       "(only twist.linear.x, the speed R ω, can be set)"), 0.0, 0.0
    return OK, float(p.x), float(t.linear.x)


def _fields(answer: tuple[Outcome, Any], name: str) -> tuple[Outcome, dict[str, Any]]:
    """A query's (outcome, value) as the outcome and the response field ``name``."""
    return answer[0], {name: answer[1]}


class SimulationControl:
    """The standard's state machine over a :class:`ControlledTwin`; thread-safe, no ROS.

    Tracks STATE_STOPPED itself (a twin only knows playing and paused).
    """

    def __init__(self, twin: ControlledTwin) -> None:
        self._twin = twin
        self._lock = threading.RLock()
        self._stopped = False
        self._busy: str | None = None  # the change under way: "steps", "a reset", "a state change"
        self.entities: EntitySource | None = None  # set where the twin serves the entity services

    @property
    def _stepping(self) -> bool:
        return self._busy == "steps"

    def _claim(self, what: str) -> Outcome | None:
        """Take the twin for one change (``what``); the BUSY outcome if another one is under way."""
        with self._lock:
            if self._busy == "steps":
                return BUSY
            if self._busy is not None:
                return Outcome(Result.RESULT_INCORRECT_STATE, f"busy: {self._busy} is under way; try again")
            self._busy = what
            return None

    def _release(self) -> None:
        with self._lock:
            self._busy = None

    def features(self) -> SimulatorFeatures:
        served = FEATURES + (ENTITY_FEATURES if self.entities is not None else ())
        return SimulatorFeatures(features=list(served), spawn_formats=[], custom_info=CUSTOM_INFO)

    def state(self) -> int:
        """The current ``SimulationState.STATE_*``. The twin's own view (``paused``, which a
        parameter set may change too) decides playing or paused; stopped is paused since a stop."""
        with self._lock:
            if self._twin.state() is TwinState.PLAYING:
                self._stopped = False  # resumed by other means (the `paused` parameter)
                return int(SimulationState.STATE_PLAYING)
            return int(SimulationState.STATE_STOPPED if self._stopped else SimulationState.STATE_PAUSED)

    def set_state(self, target: int) -> Outcome:
        """SetSimulationState: move to ``target``, a ``SimulationState.STATE_*``."""
        if target not in STATE_NAMES:
            return Outcome(Result.RESULT_OPERATION_FAILED, f"unknown simulation state {shown(target)}; "
                           "allowed: STATE_STOPPED (0), STATE_PLAYING (1), STATE_PAUSED (2)")
        if target not in (SimulationState.STATE_STOPPED, SimulationState.STATE_PLAYING,
                          SimulationState.STATE_PAUSED):
            return Outcome(Result.RESULT_FEATURE_UNSUPPORTED,
                           f"the twin cannot be set to '{STATE_NAMES[target]}'; it offers stopped, playing, paused")
        busy = self._claim("a state change")
        if busy is not None:
            return busy
        try:
            current = self.state()
            if current == target:
                return Outcome(SetSimulationState.Response.ALREADY_IN_TARGET_STATE,
                               f"the simulation is already {STATE_NAMES[target]}")
            try:
                if target == SimulationState.STATE_PLAYING:
                    self._twin.resume()
                elif target == SimulationState.STATE_PAUSED:
                    if current == SimulationState.STATE_PLAYING:
                        self._twin.pause()
                else:
                    if current == SimulationState.STATE_PLAYING:
                        self._twin.pause()
                    self._twin.reset()
            except LceCarError as exc:
                return Outcome(SetSimulationState.Response.STATE_TRANSITION_ERROR, str(exc))
            with self._lock:
                self._stopped = target == SimulationState.STATE_STOPPED
            return OK
        finally:
            self._release()

    def reset(self, scope: int) -> Outcome:
        """ResetSimulation with a ``SCOPE_*`` bit field."""
        full = scope in (ResetSimulation.Request.SCOPE_DEFAULT, ResetSimulation.Request.SCOPE_ALL) or (
            scope & FULL_RESET == FULL_RESET)
        if not full:
            return Outcome(Result.RESULT_FEATURE_UNSUPPORTED,
                           f"reset scope {shown(scope)}: the twin resets time and state together; "
                           "allowed: SCOPE_DEFAULT, SCOPE_ALL or SCOPE_TIME|SCOPE_STATE")
        busy = self._claim("a reset")
        if busy is not None:
            return busy
        try:
            self._twin.reset()
        except LceCarError as exc:
            return Outcome(Result.RESULT_OPERATION_FAILED, str(exc))
        finally:
            self._release()
        return OK

    def begin_steps(self, steps: int) -> Outcome:
        """Claim the stepper for ``steps`` steps (paused or stopped, none running, steps ≥ 1).

        On OK the caller steps with :meth:`step_once` or :meth:`run_steps`, then :meth:`end_steps`.
        """
        if steps < 1:
            return Outcome(Result.RESULT_OPERATION_FAILED, f"steps: got {shown(steps)}; allowed: at least 1")
        busy = self._claim("steps")
        if busy is not None:
            return busy
        if self._twin.state() is not TwinState.PAUSED:
            self._release()
            return Outcome(Result.RESULT_OPERATION_FAILED, "the simulation is not paused; pause it first")
        return OK

    def run_steps(self, steps: int) -> Outcome:
        """``steps`` exchanges of the claimed, paused twin; the lock is not held meanwhile."""
        with self._lock:
            if self._twin.state() is not TwinState.PAUSED:
                return Outcome(Result.RESULT_OPERATION_FAILED, "the simulation was resumed while stepping")
        try:
            self._twin.step(steps)
        except LceCarError as exc:
            return Outcome(Result.RESULT_OPERATION_FAILED, str(exc))
        with self._lock:
            self._stopped = False
        return OK

    def step_once(self) -> Outcome:
        """One step of a claimed stepper (a SimulateSteps goal)."""
        return self.run_steps(1)

    def end_steps(self) -> None:
        self._release()

    def step(self, steps: int) -> Outcome:
        """StepSimulation: ``steps`` exchanges of a paused twin, returning when they are done."""
        outcome = self.begin_steps(steps)
        if outcome != OK:
            return outcome
        try:
            return self.run_steps(steps)
        finally:
            self.end_steps()

    # ------------------------------------------------------------------ entities
    def _no_entities(self) -> Outcome | None:
        if self.entities is None:
            return Outcome(Result.RESULT_FEATURE_UNSUPPORTED, "this twin serves no entities")
        return None

    def _entity_refusal(self, name: str) -> Outcome | None:
        """Why a request about entity ``name`` cannot be answered: no entities served, or not the car."""
        refused = self._no_entities()
        if refused is None and name != ENTITY:
            refused = Outcome(Result.RESULT_NOT_FOUND, f"no entity {shown(name)}; allowed: {ENTITY!r} (GetEntities)")
        return refused

    def _snapshot(self) -> tuple[Outcome, EntitySnapshot | None]:
        assert self.entities is not None
        snapshot = self.entities.entity()
        if snapshot is None:
            return Outcome(Result.RESULT_OPERATION_FAILED, "the car has no state yet: no wheel step has gone out"), None
        return OK, snapshot

    def filter_entities(self, filters: Any) -> tuple[Outcome, list[str]]:
        """GetEntities (and GetEntitiesStates' selection): the names matching ``filters``."""
        refused = self._no_entities() or _filter_refusal(filters)
        if refused is not None:
            return refused, []
        categories = [c.category for c in filters.categories]
        if (filters.filter and re.search(filters.filter, ENTITY) is None) or (
                categories and EntityCategory.CATEGORY_ROBOT not in categories):
            return OK, []
        bounds = filters.bounds
        if bounds.type == bounds.TYPE_SPHERE:
            outcome, snapshot = self._snapshot()
            if snapshot is None:
                return outcome, []
            c = bounds.points[0]
            if math.dist((c.x, c.y, c.z), (snapshot.x_m, 0.0, 0.0)) > bounds.points[1].x + snapshot.reach_m:
                return OK, []
        return OK, [ENTITY]

    def entity_info(self, name: str) -> tuple[Outcome, Any]:
        """GetEntityInfo."""
        refused = self._entity_refusal(name)
        if refused is not None:
            return refused, EntityInfo()
        return OK, EntityInfo(category=EntityCategory(category=EntityCategory.CATEGORY_ROBOT),
                              description=ENTITY_DESCRIPTION, tags=list(ENTITY_TAGS))

    def entity_state(self, name: str) -> tuple[Outcome, Any]:
        """GetEntityState: the car at its last wheel step (the module docstring)."""
        refused = self._entity_refusal(name)
        if refused is not None:
            return refused, EntityState()
        outcome, snapshot = self._snapshot()
        if snapshot is None:
            return outcome, EntityState()
        state = EntityState()
        sec = math.floor(snapshot.stamp_s)
        state.header.stamp.sec = int(sec)
        state.header.stamp.nanosec = min(999_999_999, round((snapshot.stamp_s - sec) * 1e9))
        state.header.frame_id = "odom"
        state.pose.position.x = snapshot.x_m
        state.pose.orientation.w = 1.0
        state.twist.linear.x = snapshot.v_m_s
        state.acceleration.linear.x = snapshot.a_m_s2
        return OK, state

    def entities_states(self, filters: Any) -> tuple[Outcome, dict[str, Any]]:
        """GetEntitiesStates: the names matching ``filters`` and their states (none on a refusal)."""
        outcome, names = self.filter_entities(filters)
        states: list[Any] = []
        for name in names:
            outcome, state = self.entity_state(name)
            if outcome != OK:
                names, states = [], []
                break
            states.append(state)
        return outcome, {"entities": names, "states": states}

    def set_entity_state(self, name: str, state: Any) -> Outcome:
        """SetEntityState: place the car, a reset to the requested wheel state (the module docstring)."""
        refused = self._entity_refusal(name)
        if refused is not None:
            return refused
        outcome, x_m, v_m_s = _placement(state)
        if outcome != OK:
            return outcome
        busy = self._claim("an entity-state change")
        if busy is not None:
            return busy
        try:
            assert self.entities is not None
            self.entities.place(x_m, v_m_s)
        except LceCarError as exc:
            return Outcome(Result.RESULT_OPERATION_FAILED, str(exc))
        finally:
            self._release()
        with self._lock:
            self._stopped = False  # placed: no longer "paused and reset" to the run's start
        return OK


class SimControlServer:
    """The standard's services and the SimulateSteps action on ``node``, for ``control``.

    Every service answers the same way: one call of ``control`` gives the Outcome (the response's
    ``result``) and the response's other fields (:meth:`_answer`), so each check lives once, in
    :class:`SimulationControl`."""

    def __init__(self, node: Any, control: SimulationControl) -> None:
        self.node = node
        self.control = control
        group = ReentrantCallbackGroup()
        deep = QoSProfile(depth=REQUEST_DEPTH)  # type: ignore[no-untyped-call]  # reliable, volatile; deeper
        c = control
        served: list[tuple[Any, str, Callable[[Any], tuple[Outcome | None, dict[str, Any]]]]] = [
            (GetSimulatorFeatures, "get_simulator_features", lambda _r: (None, {"features": c.features()})),
            (GetSimulationState, "get_simulation_state",
             lambda _r: (OK, {"state": SimulationState(state=c.state())})),
            (SetSimulationState, "set_simulation_state", lambda r: (c.set_state(r.state.state), {})),
            (ResetSimulation, "reset_simulation", lambda r: (c.reset(r.scope), {})),
            (StepSimulation, "step_simulation", lambda r: (c.step(r.steps), {})),
        ]
        if GetEntities is not None and control.entities is not None:
            served += [
                (GetEntities, "get_entities", lambda r: _fields(c.filter_entities(r.filters), "entities")),
                (GetEntityInfo, "get_entity_info", lambda r: _fields(c.entity_info(r.entity), "info")),
                (GetEntityState, "get_entity_state", lambda r: _fields(c.entity_state(r.entity), "state")),
                (SetEntityState, "set_entity_state", lambda r: (c.set_entity_state(r.entity, r.state), {})),
                (GetEntitiesStates, "get_entities_states", lambda r: c.entities_states(r.filters)),
            ]
        self._services = [node.create_service(srv, f"~/{name}", self._answer(call), callback_group=group,
                                              qos_profile=deep) for srv, name, call in served]
        self._action = ActionServer(  # type: ignore[no-untyped-call]
            node, SimulateSteps, "~/simulate_steps", self._execute, goal_callback=self._accept_goal,
            cancel_callback=self._accept_cancel, callback_group=group)

    @staticmethod
    def _answer(call: Callable[[Any], tuple[Outcome | None, dict[str, Any]]]) -> Callable[[Any, Any], Any]:
        """A service callback: ``call(request)`` gives the outcome (None: the response has no
        ``result``, GetSimulatorFeatures) and the response's other fields."""

        def answer(request: Any, response: Any) -> Any:
            outcome, fields = call(request)
            for name, value in fields.items():
                setattr(response, name, value)
            if outcome is not None:
                response.result = outcome.to_msg()
            return response

        return answer

    def destroy(self) -> None:
        self._action.destroy()  # type: ignore[no-untyped-call]
        for service in self._services:
            self.node.destroy_service(service)

    @staticmethod
    def _accept_goal(_goal: Any) -> GoalResponse:
        return GoalResponse.ACCEPT  # refusals are told in the result, as the definition says

    @staticmethod
    def _accept_cancel(_goal_handle: Any) -> CancelResponse:
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle: Any) -> Any:
        steps = goal_handle.request.steps
        result = SimulateSteps.Result()
        outcome = self.control.begin_steps(steps)
        if outcome != OK:
            result.result = outcome.to_msg()
            goal_handle.abort()
            return result
        try:
            for done in range(1, steps + 1):
                if goal_handle.is_cancel_requested:
                    result.result = Outcome(Result.RESULT_OK, f"canceled after {done - 1} of {steps} steps").to_msg()
                    goal_handle.canceled()
                    return result
                outcome = self.control.step_once()
                if outcome != OK:
                    result.result = Outcome(outcome.code, f"{outcome.message} (after {done - 1} of {steps} steps)"
                                            ).to_msg()
                    goal_handle.abort()
                    return result
                goal_handle.publish_feedback(SimulateSteps.Feedback(completed_steps=done, remaining_steps=steps - done))
        finally:
            self.control.end_steps()
        result.result = OK.to_msg()
        goal_handle.succeed()
        return result


NODE_NAME = "sim_control"
SPIN_S = 0.1  # wall s of one turn of the host's executor (how soon close() is noticed)


class SimControlHost:
    """The node ``sim_control`` serving the standard for ``make_twin(node)`` (a
    :class:`ControlledTwin`, built with the node before it spins) in a thread of its own."""

    def __init__(self, context: Any, namespace: str, make_twin: Callable[[Any], ControlledTwin]) -> None:
        # use_global_arguments=False: the process's global remaps are vehicle_odometry's. launch_ros
        # starts it with `-r __node:=vehicle_odometry`, which rcl applies to every node of the
        # process: this node would be a second /vehicle_odometry, and its services would move to
        # /vehicle_odometry/step_simulation (issue 21). The namespace (`-r __ns:=/NS`) is passed on
        # explicitly instead, so every name still moves with it.
        self.node = RosNode(NODE_NAME, context=context, namespace=namespace, use_global_arguments=False)
        self.twin = make_twin(self.node)
        control = SimulationControl(self.twin)
        if hasattr(self.twin, "entity"):
            control.entities = self.twin  # type: ignore[assignment]
        self.server = SimControlServer(self.node, control)
        self._executor = MultiThreadedExecutor(num_threads=4, context=context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name="lce_car_sim_control", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running:
            try:
                self._executor.spin_once(timeout_sec=SPIN_S)
            except (ExternalShutdownException, RuntimeError):
                return

    def close(self) -> None:
        """Stop serving (idempotent); a call still waiting is answered with an error."""
        if not self._running:
            return
        self._running = False
        self._thread.join(timeout=2.0)
        self.server.destroy()
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()  # type: ignore[no-untyped-call]
