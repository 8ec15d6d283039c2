"""The topics the live view relays, each as a Foxglove channel as foxglove_bridge advertises it:
message encoding ``cdr``, schema encoding ``ros2msg``, schema = the full message definition the
bags carry (:func:`lce_car_ros.bag.schemas.full_definition`), channel topic = the bag's name
(``/odom``, also when the twin runs in a namespace, so the shipped layout finds it).

Every topic of :data:`lce_car_ros.nodes.topics.TOPICS`, the live scene topics
(:data:`~lce_car_ros.nodes.topics.LIVE_SCENE`: /tf where ``tf2_msgs`` is built, /robot_description)
and /lce_car/markers, which the twin does not publish: the live view builds it from the wheel steps
and torque laws as the recorder does (:class:`lce_car_ros.scene.live.LiveScene`).
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lce_car_ros.bag import schemas
from lce_car_ros.nodes import topics
from lce_car_ros.scene.messages import MARKER_ARRAY_TYPE, MARKERS

MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
READER_DEPTH = 100  # samples a relay reader holds while its thread is busy; older ones are dropped
# /clock's reader holds as many as the twin's writer (topics.CLOCK, 5000: 1 s of exchanges at
# rtf 1 is 200): the server's time and the /clock channel lose no exchange while the relay thread
# is starved. With 100, a relay held up 0.12 s at --rtf 5 (1000 /clock a second) drops the
# oldest 14: test_services' play from 0 once saw 75 ms as the first time after play (two busy loops).
CLOCK_READER_DEPTH = topics.DEPTH


@dataclass(frozen=True)
class Relayed:
    """One channel of the live view. ``sources``: the twin topics its ROS subscriptions read
    (the topic itself, or for the markers the wheel steps and torque laws they are built from);
    ``latched``: read transient-local (a message published once, before the client came)."""

    name: str
    type_name: str
    sources: tuple[topics.Topic, ...]
    latched: bool = False
    stamp: str = "clock"  # log time: "stamp" (leading header stamp), "array" (t_k in data[1]) or "clock"

    @property
    def schema(self) -> bytes:
        """The ``ros2msg`` text of the type, as in the bags."""
        return schemas.full_definition(self.type_name).encode("utf-8")


def reader_qos(latched: bool, depth: int = READER_DEPTH) -> QoSProfile:
    """A relay reader: reliable, keep-last ``depth`` (:data:`READER_DEPTH`; /clock's:
    :data:`CLOCK_READER_DEPTH`); volatile (a live view starts at now, not with the publishers'
    5000-sample history) unless ``latched``."""
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _stamp_kind(type_name: str) -> str:
    if type_name == "std_msgs/msg/Float64MultiArray":
        return "array"
    return "stamp" if schemas.first_field_is_stamp(type_name) else "clock"


def relayed() -> tuple[Relayed, ...]:
    """Every channel of the live view, in the order of the registry. The change records and
    /robot_description are read transient-local (published at the start, or once)."""
    latched = (topics.PARAMETER_CHANGES.name, topics.ROBOT_DESCRIPTION.name, "/tf_static")
    out = [Relayed(t.name, t.type_name, (t,), latched=t.name in latched, stamp=_stamp_kind(t.type_name))
           for t in (*topics.TOPICS, *topics.LIVE_SCENE) if t.name != MARKERS]
    # the markers are built here from the lockstep arrays (as the recorder does), not relayed
    out.append(Relayed(MARKERS, MARKER_ARRAY_TYPE, (topics.WHEEL_STEP, topics.TORQUE_LAW), stamp="scene"))
    return tuple(out)
