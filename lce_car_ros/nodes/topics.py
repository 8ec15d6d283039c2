"""Every topic the twin publishes: name, ROS type, Python class, QoS, publisher, payload.

This tuple is the single list the nodes, the recorder (issue 4) and ``docs/twin.md`` read.
SI on the wire (REP 103). Array topics (``std_msgs/Float64MultiArray``) have no header:
their ``data`` starts with the exchange index ``k`` (an exact integer in a float64), then
the sim time ``t_k = k Δ τ`` in seconds, then the payload described in :attr:`Topic.layout`.
Stamped messages carry ``header.stamp = t_k`` (sim time). See docs/twin.md for details.
"""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterEvent
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, Temperature
from std_msgs.msg import Float64MultiArray, String

try:
    from tf2_msgs.msg import TFMessage  # type: ignore[import-untyped]
except ImportError:  # built into the venv at install time (scripts/build_interfaces.py)
    TFMessage = None
try:
    from visualization_msgs.msg import MarkerArray  # type: ignore[import-untyped]
except ImportError:  # the same
    MarkerArray = None

# Depth of every keep-last topic. The lockstep keeps at most two exchanges in flight between
# the nodes, but a reader outside the lockstep (sim's monitor, the recorder) gets no flow
# control: a reliable reader loses samples only once it falls more than DEPTH exchanges behind
# (250 τ at Δ = 0.05; a depth of 100 did lose samples with four twins on two busy cores). A
# late-joining reader gets the last DEPTH samples. Memory: ~60 MB per twin at this depth.
DEPTH = 5000

# Topics that stay absolute in a namespace, as elsewhere in ROS (Topic.ros_name). /clock is not
# one of them: each twin is a simulator of its own, so in a namespace its clock moves with it
# (``/car1/clock``) and sim remaps ``/clock`` to it for the twin's nodes (sim.clock_remap); a tool
# that wants the twin's sim time there takes ``--ros-args -r /clock:=/car1/clock``.
GLOBAL_TOPICS = ("/diagnostics",)

# The recorder's node name (nodes/recorder.py; in the twin's namespace): the nodes look for its
# subscriptions before a recording sim starts (TwinNode.unmatched_by_recorder).
RECORDER_NODE = "recorder"


@dataclass(frozen=True)
class Topic:
    """One published topic. ``depth`` None means KEEP_ALL history."""

    name: str
    type_name: str  # "pkg/msg/Type"
    message_class: type
    publisher: str  # node name
    reliable: bool
    depth: int | None
    transient_local: bool
    lockstep: bool  # an input some node waits for before it advances
    layout: str  # payload, units, frames
    observer: bool = False  # derived for people and tools; published per ``observer_topics``

    @property
    def ros_name(self) -> str:
        """The name endpoints are created with: relative (so ``-r __ns:=/car2`` moves the topic to
        ``/car2/lce_car/...``; in the root namespace it is :attr:`name`), except the ROS-global
        ``/diagnostics``. Bags and docs use :attr:`name`."""
        return self.name if self.name in GLOBAL_TOPICS else self.name.lstrip("/")

    def qos(self) -> QoSProfile:
        """The QoS profile this topic is published (and subscribed) with."""
        return QoSProfile(  # type: ignore[no-untyped-call]
            history=HistoryPolicy.KEEP_ALL if self.depth is None else HistoryPolicy.KEEP_LAST,
            depth=self.depth or 1,
            reliability=ReliabilityPolicy.RELIABLE if self.reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if self.transient_local else DurabilityPolicy.VOLATILE,
        )


def _t(name: str, type_name: str, cls: type, publisher: str, layout: str, *, lockstep: bool = False,
       depth: int | None = DEPTH, observer: bool = False, transient_local: bool = True) -> Topic:
    return Topic(name, type_name, cls, publisher, True, depth, transient_local, lockstep, layout, observer)


# /clock, /diagnostics and the observer topics are published as the ecosystem does: reliable and
# volatile, like Gazebo's /clock through ros_gz_bridge (ros_gz_bridge/src/factory.hpp:
# rclcpp::QoS(rclcpp::KeepLast(queue_size)), queue 10), diagnostic_updater's /diagnostics
# (diagnostic_updater.hpp: create_publisher(..., "/diagnostics", 1)) and the joint_states / odom
# publishers of drivers (QoS(10)), so a late subscriber (``ros2 topic echo /clock --once``, which
# asks for the durability every publisher offers) gets the next message, not a replayed history.
# Only the writer's history depth stays DEPTH: it is what a reliable reader may fall behind
# before it loses samples (the recorder under load), and it gives a late joiner nothing.
LIVE = {"transient_local": False}


CLOCK = _t("/clock", "rosgraph_msgs/msg/Clock", Clock, "vehicle_odometry",
           "sim time t_k = k Δ τ [s], once per exchange, right after the exchange's wheel step; back to 0 at a "
           "reset; while paused, the time of the last wheel step (none before the first) again every 0.2 s wall, as "
           "a paused Gazebo keeps publishing its clock (a bag holds each time once: the recorder skips a repeat)",
           **LIVE)
JOINT_STATES = _t("/joint_states", "sensor_msgs/msg/JointState", JointState, "vehicle_odometry",
                  "joints 'wheel' and 'rear_wheel' (the URDF's continuous joints, as robot_state_publisher reads "
                  "them): position θ [rad], velocity ω [rad/s] for both (they roll together), effort = rope torque "
                  "M_F at t_k [N·m] from the previous exchange's torque law on 'wheel' and 0 on the unpowered "
                  "'rear_wheel' (empty at k = 0); header.frame_id 'base_link'",
                  observer=True, **LIVE)
ODOMETRY = _t("/odom", "nav_msgs/msg/Odometry", Odometry, "vehicle_odometry",
              "frame 'odom', child 'base_link': pose.position.x = R (θ − θ(0)) [m] (0 where the car starts, "
              "REP 105; θ(0) = initial_angle, also after a reset), twist.linear.x = v = R ω [m/s], orientation "
              "identity; all else 0", observer=True, **LIVE)
WHEEL_STEP = _t("/lce_car/wheel_step", "std_msgs/msg/Float64MultiArray", Float64MultiArray, "vehicle_odometry",
                "lockstep carrier, see lce_car_ros.core.coupling.WheelStep: k, t_k [s], rev_L, rev_E, rev_V, "
                "Δ [s], θ [rad], ω [rad/s], dω/dt [rad/s²], moving (0/1), direction (±1), W_drive, W_damping, "
                "W_rolling [J], M_F at t_k [N·m] (NaN at k = 0), marks count m, then m marks × (offset from "
                "t_{k-1} [s], kind (-1 piece boundary, 2 stop, 3 start), piece index, θ [rad], ω [rad/s], "
                "W_drive, W_damping, W_rolling [J])",
                lockstep=True)
SCHEDULE = _t("/lce_car/illumination_schedule", "std_msgs/msg/Float64MultiArray", Float64MultiArray,
              "light_source",
              "lockstep carrier, see coupling.Schedule: k, t_k [s], rev_L, rev_E, rev_V, Δ [s], n, T0 as a rise "
              "[K], θ_k [rad], ω_k [rad/s], pieces P, then P × (duration [s], lit_0..lit_{n-1} as 0/1); the "
              "durations sum to Δ",
              lockstep=True)
ILLUMINATION = _t("/lce_car/illumination", "std_msgs/msg/Float64MultiArray", Float64MultiArray, "light_source",
                  "k, t_k [s], then lit_i (1 = in the illumination zone at t_k, 0 = dark) for i = 0..n-1",
                  observer=True, **LIVE)
TORQUE_LAW = _t("/lce_car/torque_law", "std_msgs/msg/Float64MultiArray", Float64MultiArray, "lce_engine",
                "lockstep carrier, see coupling.TorqueLaw: k, t_k [s], rev_L, rev_E, rev_V, Δ [s], n, pieces P, "
                "then P × (duration [s], C0, C1, S0, S1 [N·m], D0, D1, D2 [N·m·s], lit_0..lit_{n-1}, "
                "T_0..T_{n-1} at the piece start [°C])",
                lockstep=True)
TEMPERATURE = _t("/lce_car/rope_temperature", "sensor_msgs/msg/Temperature", Temperature, "lce_engine",
                 "one message per tube per exchange, header.frame_id 'tube_<i>' (i = 0..n-1), "
                 "temperature [°C] at t_k, variance 0", observer=True, **LIVE)
WRENCH = _t("/lce_car/wrench", "geometry_msgs/msg/WrenchStamped", WrenchStamped, "lce_engine",
            "frame 'base_link': torque.y = M_F, the ropes' torque on the wheel about its axle (+y, the sense in "
            "which θ grows and the car rolls forward) at t_k [N·m] (eq. 3); all else 0",
            observer=True, **LIVE)
TORQUES = _t("/lce_car/torques", "std_msgs/msg/Float64MultiArray", Float64MultiArray, "lce_engine",
             "k, t_k [s], driving (gravity) torque [N·m], damping torque [N·m] (the part −β Σ(x_i+L0)² ω), "
             "M_F = their sum [N·m], all at t_k", observer=True, **LIVE)
DISPLACEMENT = _t("/lce_car/ball_displacement", "std_msgs/msg/Float64MultiArray", Float64MultiArray, "lce_engine",
                  "k, t_k [s], then x_i [m] for i = 0..n-1 (eq. 6)", observer=True, **LIVE)
ROPE_LENGTH = _t("/lce_car/rope_length", "std_msgs/msg/Float64MultiArray", Float64MultiArray, "lce_engine",
                 "k, t_k [s], then L_i (1 − x̄_i) [m] for i = 0..n-1", observer=True, **LIVE)
ROPE_TENSION = _t("/lce_car/rope_tension", "std_msgs/msg/Float64MultiArray", Float64MultiArray, "lce_engine",
                  "k, t_k [s], then F_i = k_s x_i [N] for i = 0..n-1", observer=True, **LIVE)
DIAGNOSTICS = _t("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DiagnosticArray,
                 "vehicle_odometry (two writers); light_source, lce_engine",
                 "four writers. vehicle_odometry's twin status: one status 'lce_car/twin' every exchange k with k mod "
                 "diagnostics_every == 0 and at the end: exchange, sim_time_s, revisions, theta_rad, omega_rad_s, "
                 "moving; sim-derived only (deterministic). Each of the three nodes' watch (stamped wall time, only "
                 "when something is wrong): 'lce_car/peers' (ERROR, a peer missing; OK when it is back), "
                 "'lce_car/foreign' (WARN, messages of another run), 'lce_car/rejoin' (ERROR, cannot rejoin); "
                 "hardware_id names the node",
                 **LIVE)
PARAMETER_CHANGES = _t("/lce_car/parameter_changes", "rcl_interfaces/msg/ParameterEvent", ParameterEvent,
                       "light_source, lce_engine, vehicle_odometry",
                       "one record per accepted change (and one with every owned value at start): node = owner, "
                       "stamp = sim time t_j of the exchange j from which it applies, changed_parameters = the "
                       "new values (schema names); new_parameters holds 'lce_car.exchange' (int j) and "
                       "'lce_car.revision' (int, per owner, 1 = the start values); a reset record also holds "
                       "'lce_car.reset' (int e, the run's e-th reset), applies from exchange 0 of the new segment "
                       "with the owner's start values (vehicle_odometry's after a SetEntityState: the placed "
                       "initial_angle and initial_angular_velocity) and is stamped with the sim time the old "
                       "segment reached",
                       lockstep=True, depth=None)

TOPICS: tuple[Topic, ...] = (
    CLOCK, JOINT_STATES, ODOMETRY, WHEEL_STEP, SCHEDULE, ILLUMINATION, TORQUE_LAW, TEMPERATURE,
    WRENCH, TORQUES, DISPLACEMENT, ROPE_LENGTH, ROPE_TENSION, DIAGNOSTICS, PARAMETER_CHANGES,
)

# The arrays that carry the run id in layout.data_offset (docs/twin.md, "Isolation"): the lockstep
# carriers and the twin's own observer arrays. A recorder writes only its run's, the id as 0. The
# other recorded topics are standard messages with no room for it; a recorder notes any publisher
# on them that is not the node owning the topic (nodes/recorder.py, RecorderNode.check_publishers).
RUN_TAGGED = frozenset(t.name for t in (WHEEL_STEP, SCHEDULE, TORQUE_LAW, ILLUMINATION, TORQUES, DISPLACEMENT,
                                        ROPE_LENGTH, ROPE_TENSION))
# Topics many nodes publish by design (one ROS-wide aggregate each): another publisher there is no sign
# of a foreign twin.
SHARED_TOPICS = frozenset(("/diagnostics", "/tf"))

# The scene topics (docs/visualization.md) vehicle_odometry publishes live, per `observer_topics`,
# as serialized CDR from lce_car_ros.scene (the bytes the recorder writes into the bag): /tf as
# tf2_ros' TransformBroadcaster (reliable, volatile, keep-last 100), /tf_static as its
# StaticTransformBroadcaster (reliable, transient-local, keep-last 1; sent whoever subscribes),
# /robot_description as robot_state_publisher (reliable, transient-local, keep-last 1), /lce_car/markers as RViz marker
# publishers do (reliable, volatile), every MARKERS_EVERY-th exchange as in a bag. Not in TOPICS:
# the recorder builds the scene topics from the lockstep arrays instead of subscribing
# (nodes/recorder.py). /tf and the markers are built only while someone subscribes.
TF: Topic | None = None if TFMessage is None else Topic(
    "/tf", "tf2_msgs/msg/TFMessage", TFMessage, "vehicle_odometry", True, 100, False, False,
    "odom → base_link (x = R (θ − θ(0)) [m]), base_link → wheel (rotation θ about +y), base_link → rear_wheel, "
    "all stamped t_k (REP 105; lce_car_ros.scene.frames); the fixed wheel → tube_i are on /tf_static", observer=True)
TF_STATIC: Topic | None = None if TFMessage is None else Topic(
    "/tf_static", "tf2_msgs/msg/TFMessage", TFMessage, "vehicle_odometry", True, 1, True, False,
    "wheel → tube_i (the URDF's fixed joints), as robot_state_publisher and tf2_ros' StaticTransformBroadcaster "
    "send them (reliable, transient-local, keep-last 1): once, at the first wheel step, and again whenever a "
    "parameter change moves a tube (θ0, R, L0), each time with every tube; stamped t_k of that step", observer=False)
ROBOT_DESCRIPTION = Topic(
    "/robot_description", "std_msgs/msg/String", String, "vehicle_odometry", True, 1, True, False,
    "the URDF of the car (lce_car_ros.scene.urdf), sizes in metres from the scale parameters; once, at the "
    "first wheel step observed", observer=True)
MARKERS_EVERY = 4  # exchanges between live marker arrays (nodes.recorder.DEFAULT_SCENE_EVERY in a bag)
MARKERS: Topic | None = None if MarkerArray is None else Topic(
    "/lce_car/markers", "visualization_msgs/msg/MarkerArray", MarkerArray, "vehicle_odometry", True, 100, False,
    False, "each tube coloured by its temperature, each ball at its displacement, the ropes, the lit zone, a "
    "label (lce_car_ros.scene.markers), sizes in metres, stamped t_k; every MARKERS_EVERY-th exchange",
    observer=True)
LIVE_SCENE: tuple[Topic, ...] = tuple(t for t in (TF, TF_STATIC, ROBOT_DESCRIPTION, MARKERS) if t is not None)


# The monitor batch: vehicle_odometry passes on, every MONITOR_BATCH_EXCHANGES exchanges (and
# whenever it holds the next wheel step: paused, paced, or at the last exchange), the wheel
# steps it published and the torque laws it received, so that sim's monitor takes one message
# per batch instead of two per exchange. A hidden topic (a name token starting with "_"): not
# in TOPICS, not recorded (everything in it is on the lockstep topics). Layout: item count m,
# then m × (kind: 0 wheel step, 1 torque law; length L; the L values of the array as published).
# Its history holds DEPTH exchanges, as the lockstep topics do (157 batches, not DEPTH batches):
# the same slack for a reader that falls behind. At DEPTH batches (~10 kB each, their sizes varying
# by a few hundred bytes) the two histories held ~100 MB, and their payloads, freed oldest first and
# never quite the size of the next, fragmented glibc's heap: a --no-record run grew 5.7 B per
# exchange, ~60 MB/h, for as long as it ran (benchmarks/soak.py; docs/faults.md, "Soak").
MONITOR_BATCH_EXCHANGES = 32
MONITOR_BATCH_DEPTH = -(-DEPTH // MONITOR_BATCH_EXCHANGES)
BATCH_STEP, BATCH_LAW = 0.0, 1.0
MONITOR_BATCH = Topic("/lce_car/_monitor_batch", "std_msgs/msg/Float64MultiArray", Float64MultiArray,
                      "vehicle_odometry", True, MONITOR_BATCH_DEPTH, True, False,
                      "m, then m × (kind 0 wheel step / 1 torque law, length L, L values): the lockstep arrays "
                      "vehicle_odometry published and received since the last batch")


# State snapshots (docs/twin.md, "Snapshots"): every SNAPSHOT_EVERY exchanges (and whenever its own
# change records change) each node publishes on ``snapshot_topic(<node>)`` the state it starts the
# exchange k with; each of its two peers keeps the newest and republishes it on
# ``snapshot_copy_topic(<node>)``, where a restarted <node> finds it (its own writer died with its
# previous life). Hidden (a name token starting with "_"), not in TOPICS; the standalone recorder
# records the snapshot topics (a late recorder's bag starts at one: docs/recording.md). Reliable,
# transient-local, keep-last 1: a late subscriber gets the newest. SNAPSHOT_EVERY is far below
# DEPTH: the exchanges between a snapshot and a kill are redone from the peers' lockstep history.
SNAPSHOT_EVERY = 200
SNAPSHOT_LAYOUT = (
    "k (the exchange the state starts; 0 = change records only), reset segment e, the record counts "
    "held (light, engine, odometry), Δ [s] (NaN unknown), S, the S state values (float64, exact), R, then R "
    "own change records × (revision, exchange, reset number (-1 none), stamp [s], m, m × (schema index, "
    "1 if int, value))")


def snapshot_topic(node: str) -> Topic:
    """Where ``node`` publishes its own snapshots."""
    return Topic(f"/lce_car/_snapshot/{node}", "std_msgs/msg/Float64MultiArray", Float64MultiArray, node,
                 True, 1, True, False, SNAPSHOT_LAYOUT)


def snapshot_copy_topic(node: str) -> Topic:
    """Where the peers of ``node`` republish its newest snapshot (read by a restarted ``node``)."""
    return Topic(f"/lce_car/_snapshot_copy/{node}", "std_msgs/msg/Float64MultiArray", Float64MultiArray,
                 "the two peers of " + node, True, 1, True, False, SNAPSHOT_LAYOUT)


def markdown_table() -> str:
    """The topic table of docs/twin.md ("Topics"), generated from :data:`TOPICS`."""
    lines = ["| topic | type | publisher | history | published | payload, units, frames |",
             "|---|---|---|---|---|---|"]
    for t in TOPICS:
        history = "keep-all" if t.depth is None else f"keep-last {t.depth}"
        history += ", transient-local" if t.transient_local else ", volatile"
        if t.lockstep:
            history += " (lockstep)"
        published = "per `observer_topics`" if t.observer else "always"
        lines.append(f"| `{t.name}` | `{t.type_name}` | {t.publisher} | {history} | {published} | {t.layout} |")
    return "\n".join(lines) + "\n"


def topic(name: str) -> Topic:
    """The :class:`Topic` called ``name``; KeyError if the twin does not publish it."""
    for t in TOPICS:
        if t.name == name:
            return t
    raise KeyError(name)
