"""``vehicle_odometry``: integrates the wheel through each exchange's torque law; owns sim time.

Input: /lce_car/torque_law. Outputs: /lce_car/wheel_step (lockstep), /clock, /joint_states,
/odom, /diagnostics, and the scene's /tf, /tf_static, /robot_description and /lce_car/markers
(``topics.LIVE_SCENE``, serialized by lce_car_ros.scene). Owns the wheel's parameters and the run controls:

* ``exchange_dt`` (τ, read-only): the communication step Δ;
* ``substep`` (τ, read-only): the RK4 substep target inside a law piece;
* ``duration`` (τ, read-only, 0 = run until stopped): the last wheel step is t = duration;
* ``rtf`` (≥ 0, 0 = as fast as possible): pace sim time at rtf × wall time (of τ in seconds);
* ``paused`` (bool): hold the next wheel step; ``~/step_once`` (std_srvs/srv/Trigger)
  releases one step while paused and returns at once;
* ``diagnostics_every`` (exchanges, 0 = once per τ).

It also serves the ROS simulator-control standard (nodes/sim_control.py) on the node
``sim_control`` beside it: ``paused`` is the one state behind both (SetSimulationState sets the
parameter; setting the parameter changes GetSimulationState), one step is one exchange (the next
wheel step released, and the lockstep settled again: its torque law back and the step after it
computed and held), and a reset starts a new segment of the run at exchange 0 with the start
state and parameters of all three nodes (nodes/_lockstep.py, "reset").
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType  # type: ignore[attr-defined]
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty
from std_srvs.srv import Trigger

from lce_car_ros.core.coupling import (
    DEFAULT_EXCHANGE_DT,
    DEFAULT_SUBSTEP,
    OWNERS,
    OdometryRole,
    TorqueLaw,
    WheelStep,
    compile_kernels,
)
from lce_car_ros.core.errors import LceCarError, ParameterError
from lce_car_ros.core.schema import Node, Parameters, owned_by, spec
from lce_car_ros.nodes import diagnostics, topics
from lce_car_ros.nodes._lockstep import TwinNode, float_array, run_node
from lce_car_ros.nodes._params import ros_parameter, static_types
from lce_car_ros.nodes.sim_control import EntitySnapshot, SimControlHost, TwinState
from lce_car_ros.scene.cdr import tf_message
from lce_car_ros.scene.frames import REAR_WHEEL, WHEEL, moving_transforms, static_transforms
from lce_car_ros.scene.geometry import CarGeometry
from lce_car_ros.scene.live import LiveScene
from lce_car_ros.scene.messages import description_cdr
from lce_car_ros.scene.state import CarState
from lce_car_ros.scene.urdf import robot_description

# How long a new vehicle_odometry waits, once both peers' copy writers of its snapshot are
# matched, for a snapshot of its previous life before it sends its first wheel step [s]
# (_looked_for_snapshot; test/faults/test_restart_late.py saw wheel step 0 sent without it).
SNAPSHOT_LOOK_S = 1.0
PAUSED_CLOCK_S = 0.2  # wall s between the /clock messages of a paused twin (_tick_clock_while_paused)
CONTROLS = ("exchange_dt", "substep", "duration", "rtf", "paused", "diagnostics_every")
EXCHANGE_DT_RANGE = (1e-4, 10.0)  # τ; `lce-car sim --exchange-dt` is checked against the same range
WAKE_TOPIC = "_control_wake"  # hidden, private to vehicle_odometry: sim_control's thread wakes its executor
STALL_S = 10.0  # wall s without an exchange after which a step or reset request gives up


@dataclass
class _Request:
    """A sim_control request for the node's own thread: ``kind`` paused/step/reset/place, ``value``
    (place: ``at``, the wheel's x [m] along the current odom and speed v [m/s])."""

    kind: str
    value: int | bool = 0
    done: threading.Event = field(default_factory=threading.Event)
    error: str | None = None
    goal: int = 0  # step: the count of released wheel steps that completes it
    goal_k: int = -1  # step: k of the wheel step that reached it (its torque law completes the exchange)
    phase: str = "queued"  # reset: queued, waiting (for the peers' reset records), started
    at: tuple[float, float] = (0.0, 0.0)  # place: (x [m], v [m/s])
    start: dict[str, float | int] | None = None  # place: the initial wheel state of its reset record


class TwinControl:
    """The :class:`~lce_car_ros.nodes.sim_control.ControlledTwin` of a vehicle_odometry node: each
    call is queued for the node's executor thread (woken through :data:`WAKE_TOPIC`) and waits
    until the node has done it; no state of the node is touched from the calling thread."""

    def __init__(self, odometry: VehicleOdometry, node: Any) -> None:
        self.odometry = odometry
        self.closing = False
        self._wake = node.create_publisher(Empty, f"{odometry.get_name()}/{WAKE_TOPIC}", QoSProfile(depth=10))  # type: ignore[no-untyped-call]

    def state(self) -> TwinState:
        return TwinState.PAUSED if self.odometry.paused else TwinState.PLAYING

    def pause(self) -> None:
        self._run(_Request("paused", True))

    def resume(self) -> None:
        self._run(_Request("paused", False))

    def step(self, n: int) -> None:
        self._run(_Request("step", n))

    def reset(self) -> None:
        self._run(_Request("reset"))

    def place(self, x_m: float, v_m_s: float) -> None:
        """SetEntityState (sim_control.EntitySource): a reset whose wheel starts at x, v."""
        self._run(_Request("place", at=(x_m, v_m_s)))

    def _run(self, request: _Request) -> None:
        node = self.odometry
        node.post(request)
        progress, last = time.monotonic(), node.released
        while not request.done.wait(0.2):
            self._wake.publish(Empty())  # again: the first may precede the match
            if self.closing:
                raise LceCarError("the twin is shutting down")
            if node.released != last:
                progress, last = time.monotonic(), node.released
            elif time.monotonic() - progress > STALL_S:
                node.withdraw(request)
                raise LceCarError(f"no exchange in {STALL_S:g} s; is a node of the twin missing?")
        if request.error is not None:
            raise LceCarError(request.error)

    def wake(self) -> None:
        self._wake.publish(Empty())

    def entity(self) -> EntitySnapshot | None:
        """The car at the last wheel step published (sim_control.EntitySource); read, not queued:
        :attr:`VehicleOdometry.published_step` is replaced whole by the node's thread."""
        published = self.odometry.published_step
        if published is None:
            return None
        stamp_s, theta, omega, alpha, params = published
        g = CarGeometry.of(params)
        radius_m = g.wheel_radius_m
        reach = math.hypot(g.link_length_m + g.wheel_radius_m, g.axle_height_m + g.reach_m)
        return EntitySnapshot(stamp_s, radius_m * (theta - params.initial_angle), radius_m * omega, radius_m * alpha,
                              reach, theta, omega)


def _float_descriptor(description: str, low: float, high: float, *, read_only: bool) -> ParameterDescriptor:
    return ParameterDescriptor(
        description=description, type=ParameterType.PARAMETER_DOUBLE, read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=high, step=0.0)],
    )


class VehicleOdometry(TwinNode):
    ROLE = Node.VEHICLE_ODOMETRY
    INPUT = topics.TORQUE_LAW
    LIVE_SCENE = True  # publish topics.LIVE_SCENE (per observer_topics); benchmarks/bench_scene.py turns it off

    def declare_controls(self) -> None:
        self.declare_parameter("exchange_dt", DEFAULT_EXCHANGE_DT, _float_descriptor(
            "Δ [τ] communication step of the lockstep (run setting, not physics)", *EXCHANGE_DT_RANGE,
            read_only=True))
        self.declare_parameter("substep", DEFAULT_SUBSTEP, _float_descriptor(
            "[τ] RK4 substep target inside each torque-law piece", 1e-6, 1.0, read_only=True))
        self.declare_parameter("duration", 0.0, _float_descriptor(
            "[τ] sim time of the last wheel step; 0 = run until stopped", 0.0, 1e9, read_only=True))
        self.declare_parameter("rtf", 0.0, _float_descriptor(
            "real-time factor: sim seconds per wall second; 0 = as fast as possible", 0.0, 1e6, read_only=False))
        self.declare_parameter("paused", False, ParameterDescriptor(
            description="hold the twin before the next wheel step (~/step_once releases one)",
            type=ParameterType.PARAMETER_BOOL))
        self.declare_parameter("diagnostics_every", 0, ParameterDescriptor(
            description="publish /diagnostics every this many exchanges; 0 = once per τ",
            type=ParameterType.PARAMETER_INTEGER,
            integer_range=[IntegerRange(from_value=0, to_value=1_000_000, step=1)]))
        static_types(self, (s.name for s in owned_by(self.ROLE)))  # the schema's, declared by now

    def validate_controls(self, changes: list[Parameter]) -> str | None:
        for p in changes:
            if p.name == "use_sim_time" and p.value is not True:
                # this node makes sim time (/clock): its own clock is sim time, as sim sets it at start
                return (f"parameter 'use_sim_time': got {p.value!r}; allowed: true (vehicle_odometry publishes "
                        "/clock, the twin's sim time)")
            if p.name == "rtf" and not (isinstance(p.value, float) and math.isfinite(p.value) and p.value >= 0):
                return f"parameter 'rtf': got {p.value!r}; allowed: a finite number >= 0"
        return None

    def apply_controls(self, changes: list[Parameter]) -> None:
        for p in changes:
            if p.name == "rtf":
                self.rtf = float(p.value)
                self._rebase_pacing()
            elif p.name == "paused":
                self.paused = bool(p.value)
                if not self.paused:
                    self.credits = 0  # steps asked for while paused do not carry over a pause
                self._rebase_pacing()
                self._tick_clock_while_paused()
            elif p.name == "diagnostics_every":
                self.diagnostics_every = self._every(int(p.value))
        self._pump()

    def __init__(self, *, snapshot_look_s: float = SNAPSHOT_LOOK_S, **kwargs: Any) -> None:
        """``snapshot_look_s``: see :meth:`_looked_for_snapshot`; a composed sim, whose nodes
        cannot restart one by one, passes 0."""
        self.snapshot_look_s = snapshot_look_s
        self.outbox: list[tuple[WheelStep, Parameters]] = []
        self.started = False
        self.finished = False
        super().__init__(**kwargs)
        get = self.get_parameter
        self.exchange_dt = float(get("exchange_dt").value)
        self.substep = float(get("substep").value)
        self.duration = float(get("duration").value)
        self.rtf = float(get("rtf").value)
        self.paused = bool(get("paused").value)
        self.diagnostics_every = self._every(int(get("diagnostics_every").value))
        self.last_exchange = round(self.duration / self.exchange_dt) if self.duration > 0 else None
        self.credits = 0
        self._pace_origin: tuple[float, float] | None = None  # (wall s, sim s) of the pacing origin
        self._timer: Any = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.role: OdometryRole | None = None
        qos = {t.name: t for t in (topics.WHEEL_STEP, topics.CLOCK, topics.JOINT_STATES, topics.ODOMETRY,
                                   topics.DIAGNOSTICS)}
        if self.LIVE_SCENE:
            qos.update({t.name: t for t in topics.LIVE_SCENE})
        self.pubs = {name: self.topic_publisher(t) for name, t in qos.items()}
        self._described = False
        self._static_sent: tuple[Any, ...] = ()  # the fixed transforms last sent on /tf_static
        self._static_for: Parameters | None = None  # the parameters they were last computed for
        self._marker_scene: LiveScene | None = None  # while /lce_car/markers has subscribers
        batch = topics.MONITOR_BATCH
        self.batch_pub = self.create_publisher(batch.message_class, batch.ros_name, batch.qos())
        self.batch: list[float] = []
        self.batch_items = 0
        self.create_service(Trigger, "~/step_once", self._step_once)
        self.hold = False  # a reset waits for the lockstep to settle: nothing goes out
        self._snapshot_looked = False  # see _looked_for_snapshot
        self._look_since: float | None = None
        self.published_k = -1  # k of the last wheel step published in this segment
        self.published_t = 0.0  # its sim time [s]
        # (t [s], θ, ω, dω/dt, parameters) of the last wheel step published, for GetEntityState
        self.published_step: tuple[float, float, float, float, Parameters] | None = None
        self.released = 0  # wheel steps published, all segments
        self.awaiting_reset = 0  # the reset whose peer records the next start waits for
        self._requests: deque[_Request] = deque()
        self._requests_lock = threading.Lock()
        self._step_request: _Request | None = None
        self._reset_request: _Request | None = None
        self.create_subscription(Empty, f"~/{WAKE_TOPIC}", lambda _msg: self._serve(), QoSProfile(depth=10))  # type: ignore[no-untyped-call]
        compile_kernels()  # before the first exchange, not inside it
        self.control: TwinControl | None = None
        self.control_host = SimControlHost(self.context, self.get_namespace(), self._make_control)
        self._paused_clock: Any = None
        self._tick_clock_while_paused()
        self.try_advance()

    def _tick_clock_while_paused(self) -> None:
        """While paused, /clock repeats the time of the last wheel step (none before the first) every
        PAUSED_CLOCK_S wall seconds, as a paused Gazebo keeps publishing its clock: a tool that
        starts then (``ros2 topic echo /clock``, a use_sim_time node) gets the twin's time. The
        recorder writes a /clock only when its time differs from the last one it wrote."""
        if self.paused and self._paused_clock is None:
            self._paused_clock = self.create_timer(PAUSED_CLOCK_S, self._publish_paused_clock, clock=self._steady)
        elif not self.paused and self._paused_clock is not None:
            self.destroy_timer(self._paused_clock)
            self._paused_clock = None

    def _publish_paused_clock(self) -> None:
        if self.published_k < 0:
            return  # no wheel step yet in this segment: no time to repeat
        clock = ClockMsg()
        clock.clock = self.stamp_of(self.published_t)
        self.pubs[topics.CLOCK.name].publish(clock)

    def _make_control(self, node: Any) -> TwinControl:
        self.control = TwinControl(self, node)
        return self.control

    def destroy_node(self) -> None:
        if self.control is not None:
            self.control.closing = True
        host = getattr(self, "control_host", None)
        if host is not None:
            host.close()
        super().destroy_node()  # type: ignore[no-untyped-call]

    # ------------------------------------------------------------------ sim_control requests
    def post(self, request: _Request) -> None:
        """Queue ``request`` (any thread); :meth:`_serve` takes it in the node's thread."""
        with self._requests_lock:
            self._requests.append(request)
        if self.control is not None:
            self.control.wake()

    def withdraw(self, request: _Request) -> None:
        """Forget a request its caller gave up on (any thread)."""
        with self._requests_lock:
            if request in self._requests:
                self._requests.remove(request)
        request.error = request.error or "withdrawn"

    def _serve(self) -> None:
        while True:
            with self._requests_lock:
                if not self._requests:
                    break
                request = self._requests.popleft()
            if request.kind == "paused":
                self.set_parameters([ros_parameter("paused", bool(request.value))])
                request.done.set()
            elif request.kind == "step":
                request.goal = self.released + int(request.value)
                self._step_request = request
                self.credits += int(request.value)
                self._pump()
            elif request.kind == "place":
                request.error, request.start = self._placement(*request.at)
                if request.error is not None:
                    request.done.set()
                else:  # a reset whose start is the placed wheel (also before anything has run)
                    self._reset_request = request
                    self.hold = True
            elif not self.started and self.published_k < 0 and self.segment == 0:
                request.done.set()  # nothing has run yet: the twin is at its start
            else:
                self._reset_request = request
                self.hold = True
        self._check_requests()

    def _placement(self, x_m: float, v_m_s: float) -> tuple[str | None, dict[str, float | int] | None]:
        """(None, the initial_angle and initial_angular_velocity of a car placed at x [m] along the
        current odom with speed v [m/s]), or (the reason, None). x is R (θ − θ(0)) with the R and θ(0)
        of the last wheel step published (the segment's start before one); ω = v / R with the start's
        R, the R of the segment the placement starts (sim_control's module docstring)."""
        start = Parameters.from_mapping(self.start_values_known())
        here = self.published_step[4] if self.published_step is not None else start
        theta = here.initial_angle + x_m / (here.wheel_radius * here.length_scale)
        angle = spec("initial_angle")
        if math.isfinite(theta) and theta not in angle.allowed:
            theta %= 2.0 * math.pi  # the model is 2π-periodic in θ; odom starts over at the placed car anyway
        omega = v_m_s / (start.wheel_radius * start.length_scale) * start.time_scale
        try:
            values = {"initial_angle": angle.coerce(theta),
                      "initial_angular_velocity": spec("initial_angular_velocity").coerce(omega)}
        except ParameterError as exc:
            return (f"SetEntityState: pose.position.x {x_m!r} m, twist.linear.x {v_m_s!r} m/s give an initial state "
                    f"outside the schema's: {exc}"), None
        return None, values

    def _settled(self) -> bool:
        """The torque law of every wheel step published in this segment is in: nothing in flight."""
        return self.started and self.last_done >= self.published_k

    def _check_requests(self) -> None:
        step = self._step_request
        if step is not None:
            if step.error is not None:
                self._step_request = None
            elif step.goal_k >= 0 and self.last_done >= step.goal_k:
                self._step_request = None
                step.done.set()
            elif self.finished and self._settled():
                self._step_request = None
                step.error = (f"the run ended at exchange {self.published_k} (its duration) after "
                              f"{step.value - (step.goal - self.released)} of {step.value} steps")
                step.done.set()
        reset = self._reset_request
        if reset is None:
            return
        if reset.error is not None:
            self._reset_request, self.hold = None, False
            self._pump()
        elif reset.phase == "queued" and self._settled():
            reset.phase = "waiting"
            self.awaiting_reset = self.segment + 1
            self.start_segment(self.awaiting_reset, self.published_t, reset.start)
        elif reset.phase == "started" and self.started and self.last_done >= 0:
            self._reset_request = None  # exchange 0 of the new segment is done
            reset.done.set()

    def reset_role(self) -> None:
        self.role = None
        self.started = False
        self.finished = False
        self.outbox.clear()
        self.credits = 0
        self.published_k = -1
        self.published_step = None
        self.batch, self.batch_items = [], 0  # the monitor starts over with the segment
        self._rebase_pacing()

    def snapshot_state(self) -> tuple[float, ...]:
        """The wheel (OdometryRole.snapshot) and the sim time [s] and release count of wheel step k,
        published before its torque law came."""
        assert self.role is not None
        return (*self.role.snapshot(), self.published_t, float(self.released))

    def restore_state(self, k: int, values: tuple[float, ...], parameters: Parameters) -> None:
        width = OdometryRole.SNAPSHOT_WIDTH
        if len(values) != width + 2:
            raise ValueError(f"odometry snapshot of {len(values)} values; allowed: {width + 2}")
        self.role = OdometryRole.restored(parameters, self.exchange_dt, self.substep, values[:width])
        self.published_t, self.released = values[width], int(values[width + 1])
        self.published_k = k  # wheel step k went out before the snapshot: its law is next
        self.started = True
        self.finished = self.last_exchange is not None and k >= self.last_exchange
        self.outbox.clear()  # a wheel step 0 of this life, say
        self.batch, self.batch_items = [], 0

    def exchange_dt_s(self) -> float | None:
        tau = self.known.get("time_scale")
        return None if not hasattr(self, "exchange_dt") else self.exchange_dt * float(tau or 0.1)

    def _every(self, value: int) -> int:
        return value if value > 0 else max(1, round(1.0 / self.exchange_dt))

    # ------------------------------------------------------------------ lockstep
    def try_advance(self) -> None:
        if not hasattr(self, "control_host"):
            return  # still constructing
        self._looked_for_snapshot()  # the look starts as soon as the peers' copy writers match
        if self._pending is not None:
            self._restore()  # a restart: go on from the previous life's snapshot, not from exchange 0
        if not self.started:
            if not self.ready((1, 1, 1)):
                return
            if self.awaiting_reset and any(self.reset_number[o] != self.awaiting_reset for o in OWNERS):
                return  # the peers' reset records are not all in yet
            params = self.enter_exchange(0)
            self.role = OdometryRole(params, self.exchange_dt, self.substep)
            self.started = True
            if self.awaiting_reset:
                self.awaiting_reset = 0
                self.hold = False
                if self._reset_request is not None:
                    self._reset_request.phase = "started"
                if self.paused:
                    self.credits += 1  # a reset shows its start at once: /clock is 0 again
            self._queue(self.role.step_message(0, self.counts()), params)
        super().try_advance()
        self._check_requests()

    def process(self, k: int, data: tuple[float, ...], revs: tuple[int, int, int]) -> None:
        assert self.role is not None
        assert self.in_force is not None
        self._add_to_batch(topics.BATCH_LAW, data)
        if self._marker_scene is not None:
            self._publish_markers(self._marker_scene.add_law(data))
        if self.last_exchange is not None and k >= self.last_exchange:
            self._flush_batch()
            return
        self.role.parameters = self.in_force
        self._queue(self.role.advance(TorqueLaw(data), revs), self.in_force)

    # ------------------------------------------------------------------ release and pacing
    def _queue(self, step: WheelStep, params: Parameters) -> None:
        self.outbox.append((step, params))
        self._pump()

    def _rebase_pacing(self) -> None:
        self._pace_origin = None

    def _due(self, step: WheelStep) -> float:
        """Wall seconds until ``step`` may be published (≤ 0: now)."""
        if self.rtf <= 0.0:
            return 0.0
        now = time.monotonic()
        sim_s = step.data[1]
        if self._pace_origin is None:
            self._pace_origin = (now, sim_s)
        wall0, sim0 = self._pace_origin
        return wall0 + (sim_s - sim0) / self.rtf - now

    def _add_to_batch(self, kind: float, data: tuple[float, ...]) -> None:
        self.batch += (kind, float(len(data)), *data)
        self.batch_items += 1

    def on_stop(self) -> None:
        self._flush_batch()  # the monitor gets every wheel step published before the stop

    def _flush_batch(self) -> None:
        if self.batch_items:
            self.batch_pub.publish(float_array((float(self.batch_items), *self.batch), self.run_id))
            self.batch, self.batch_items = [], 0

    def _looked_for_snapshot(self) -> bool:
        """Whether this life may send its first wheel step of segment 0: a restarted odometry
        must not send the wheel step 0 (and /clock 0) of a fresh start before its previous
        life's snapshot has come in from the peers' copies, nor while one that came waits to be
        restored (its peers' change records still coming). Both peers' copy writers matched
        ``snapshot_look_s`` ago: their transient-local copy, if they hold one, has come (a heuristic:
        DDS gives no "history delivered" event). Later segments and restored lives need no look."""
        if self._snapshot_looked or self.restored_from is not None:
            return True
        if self._pending is not None:  # a snapshot is in, its restore waits for the peers' records
            self._arm(SNAPSHOT_LOOK_S / 10)
            return False
        if self.snapshot_look_s <= 0 or self.segment > 0:
            self._snapshot_looked = True
            return True
        now = time.monotonic()
        if self._look_since is None:
            if self.own_copy_sub.get_publisher_count() < len(OWNERS) - 1:
                self._arm(SNAPSHOT_LOOK_S / 10)
                return False
            self._look_since = now
        if now - self._look_since < self.snapshot_look_s:
            self._arm(self._look_since + self.snapshot_look_s - now)
            return False
        self._snapshot_looked = True
        return True

    def _pump(self) -> None:
        while self.outbox:
            if not self._looked_for_snapshot():  # first, so that the look also runs while paused
                return
            if self.hold or (self.paused and self.credits <= 0):
                self._flush_batch()  # held: let the monitor catch up
                return
            step, params = self.outbox[0]
            wait = self._due(step)
            if wait > 0.0:
                self._flush_batch()
                self._arm(wait)
                return
            self.outbox.pop(0)
            if self.paused:
                self.credits -= 1
            self._publish(step, params)

    def _arm(self, wait: float) -> None:
        if self._timer is not None:
            return

        def fire() -> None:
            if self._timer is not None:
                self._timer.cancel()
                self.destroy_timer(self._timer)
                self._timer = None
            self._pump()

        self._timer = self.create_timer(max(wait, 1e-4), fire, clock=self._steady)

    def _step_once(self, _request: Any, response: Any) -> Any:
        if not self.paused:
            response.success = False
            response.message = "not paused: set the parameter 'paused' to true first"
            return response
        self.credits += 1
        before = len(self.outbox)
        self._pump()
        response.success = True
        released = len(self.outbox) < before
        response.message = "released one wheel step" if released else "the next wheel step goes out when computed"
        return response

    def _publish(self, step: WheelStep, params: Parameters) -> None:
        d = step.data
        k = step.k
        # The lockstep carrier first: light_source can start on it while this node goes on.
        self.pubs[topics.WHEEL_STEP.name].publish(float_array(d, self.run_id))
        self.published_k, self.published_t = k, d[1]
        self.published_step = (d[1], d[6], d[7], d[8], params)
        self.released += 1
        if self._step_request is not None and self.released == self._step_request.goal:
            self._step_request.goal_k = k
        stamp = self.stamp_of(d[1])
        clock = ClockMsg()
        clock.clock = stamp
        self.pubs[topics.CLOCK.name].publish(clock)
        if self.observed(joint_pub := self.pubs[topics.JOINT_STATES.name]):
            joint = JointState()
            joint.header.stamp = stamp
            joint.header.frame_id = "base_link"
            joint.name = [WHEEL, REAR_WHEEL]  # every movable joint of the URDF; they roll together
            joint.position = [d[6], d[6]]
            joint.velocity = [d[7], d[7]]
            joint.effort = [] if math.isnan(d[14]) else [d[14], 0.0]  # the rear wheel is not driven
            joint_pub.publish(joint)
        if self.observed(odom_pub := self.pubs[topics.ODOMETRY.name]):
            odom = Odometry()
            odom.header.stamp = stamp
            odom.header.frame_id = "odom"
            odom.child_frame_id = "base_link"
            radius_m = params.wheel_radius * params.length_scale
            odom.pose.pose.position.x = radius_m * (d[6] - params.initial_angle)  # 0 at the start (REP 105)
            odom.pose.pose.orientation.w = 1.0
            odom.twist.twist.linear.x = radius_m * d[7]
            odom_pub.publish(odom)
        if self.LIVE_SCENE:
            self._publish_scene(d, params)
        self._add_to_batch(topics.BATCH_STEP, d)
        if self.batch_items >= 2 * topics.MONITOR_BATCH_EXCHANGES:
            self._flush_batch()
        final = self.last_exchange is not None and k >= self.last_exchange
        if k % self.diagnostics_every == 0 or final:
            self._diagnostics(step, final)
        if final:
            self.finished = True

    def _publish_scene(self, d: tuple[float, ...], params: Parameters) -> None:
        """/robot_description (once, when first observed), /tf_static (the fixed joints: once, and
        again when they move) and /tf (the moving joints) of the wheel state ``d``, as the CDR bytes
        lce_car_ros.scene gives the recorder (the rope temperatures do not enter /tf)."""
        description = self.pubs[topics.ROBOT_DESCRIPTION.name]
        if not self._described and self.observed(description):
            description.publish(description_cdr(robot_description(params)))
            self._described = True
        static_pub = self.pubs.get("/tf_static")
        if static_pub is not None and params is not self._static_for:
            self._static_for = params
            fixed = static_transforms(params)
            if fixed != self._static_sent:  # once, and again when a change moves a tube
                stamp = self.stamp_of(d[1])
                static_pub.publish(tf_message(fixed, stamp.sec * 1_000_000_000 + stamp.nanosec))
                self._static_sent = fixed
        tf_pub = self.pubs.get("/tf")
        # Only while someone subscribes, also with observer_topics "always" (which a recording sim
        # sets): /tf is volatile, and the recorder writes its own /tf from the lockstep arrays, so
        # publishing to nobody was ~12 % of a recorded run's speed (benchmarks/bench_scene.py).
        if tf_pub is not None and int(tf_pub.get_subscription_count()) > 0:
            tau = params.time_scale
            state = CarState(d[1] / tau, d[6], d[7] * tau, (0.0,) * params.tube_count, params)
            stamp = self.stamp_of(d[1])
            tf_pub.publish(tf_message(moving_transforms(state), stamp.sec * 1_000_000_000 + stamp.nanosec))
        markers_pub = self.pubs.get("/lce_car/markers")
        if markers_pub is None or int(markers_pub.get_subscription_count()) == 0:
            self._marker_scene = None
        else:
            if self._marker_scene is None or self._marker_scene.parameters != params:
                # θ(0) for the label's v̄ so far, R (θ − θ(0)) / t, when the view starts mid-run
                self._marker_scene = LiveScene(params, topics.MARKERS_EVERY, theta0=float(params.initial_angle))
            self._publish_markers(self._marker_scene.add_step(d))

    def _publish_markers(self, records: Any) -> None:
        """The /lce_car/markers records of a LiveScene (its /tf and URDF go out above)."""
        for record in records:
            if record.topic == "/lce_car/markers":
                self.pubs["/lce_car/markers"].publish(record.data)

    def _diagnostics(self, step: WheelStep, final: bool) -> None:
        d = step.data
        status = DiagnosticStatus()
        status.level = DiagnosticStatus.OK
        status.name = "lce_car/twin"
        status.hardware_id = "vehicle_odometry"
        status.message = "finished" if final else ("moving" if d[9] else "at rest")
        status.values = [
            KeyValue(key="exchange", value=str(step.k)),
            KeyValue(key="sim_time_s", value=repr(d[1])),
            KeyValue(key="revisions", value=",".join(str(int(v)) for v in d[2:5])),
            KeyValue(key="theta_rad", value=repr(d[6])),
            KeyValue(key="omega_rad_s", value=repr(d[7])),
            KeyValue(key="moving", value=str(bool(d[9]))),
        ]
        msg = DiagnosticArray()
        msg.header.stamp = self.stamp_of(d[1])
        msg.status = [status]
        diagnostics.publish(self.pubs[topics.DIAGNOSTICS.name], msg)


def main(args: list[str] | None = None) -> int:
    from lce_car_ros.nodes._cli import exit_on_help  # noqa: PLC0415 - shared -h (nodes/_cli.py)

    exit_on_help("vehicle_odometry", __doc__, args)
    return run_node(VehicleOdometry, args)


if __name__ == "__main__":
    sys.exit(main())
