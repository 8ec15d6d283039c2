"""The scene as ROS messages, serialized to CDR without ROS (rosbags' Jazzy type store).

* :func:`tf_cdr`: ``tf2_msgs/msg/TFMessage`` of a state's transforms (/tf: the moving joints;
  /tf_static: the fixed ones, once, transient-local, as robot_state_publisher), packed directly
  (:mod:`lce_car_ros.scene.cdr`; the same bytes as rosbags' serializer of :func:`tf_object`);
* :func:`description_cdr`: ``std_msgs/msg/String`` holding the URDF (/robot_description,
  transient-local as robot_state_publisher publishes it);
* :func:`markers_cdr`: ``visualization_msgs/msg/MarkerArray`` of a state's markers, likewise;
* :func:`scene_records`: every scene message of a recorded run or of states, in time order,
  as :class:`SceneRecord` (topic, type, stamp [ns], CDR bytes), for a recorder or a bag copy;
* :func:`write_scene_copy`: a new bag holding everything a bag holds plus its scene topics.

The type store has tf2_msgs and visualization_msgs even where their ``.msg`` files are not
installed; the bag writer then takes their definitions from it (lce_car_ros.bag.schemas).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lce_car_ros.bag.qos import Qos
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.scene import cdr, outcome
from lce_car_ros.scene.frames import Transform, moving_transforms, static_transforms
from lce_car_ros.scene.markers import MarkerSpec, markers
from lce_car_ros.scene.state import CarState, RunLabel, recorded_states
from lce_car_ros.scene.urdf import robot_description

TF = "/tf"
TF_STATIC = "/tf_static"
ROBOT_DESCRIPTION = "/robot_description"
MARKERS = "/lce_car/markers"
TF_TYPE = "tf2_msgs/msg/TFMessage"
STRING_TYPE = "std_msgs/msg/String"
MARKER_ARRAY_TYPE = "visualization_msgs/msg/MarkerArray"


@dataclass(frozen=True)
class SceneTopic:
    """A scene topic: name, type, the QoS it is published with."""

    name: str
    type: str
    qos: Qos


SCENE_TOPICS: tuple[SceneTopic, ...] = (
    SceneTopic(TF, TF_TYPE, Qos(depth=100)),  # as tf2_ros' TransformBroadcaster
    SceneTopic(TF_STATIC, TF_TYPE, Qos(depth=1, durability="transient_local")),  # StaticTransformBroadcaster
    SceneTopic(ROBOT_DESCRIPTION, STRING_TYPE, Qos(depth=1, durability="transient_local")),  # robot_state_publisher
    SceneTopic(MARKERS, MARKER_ARRAY_TYPE, Qos(depth=100)),
)


@dataclass(frozen=True)
class SceneRecord:
    """One serialized scene message; unpacks as ``topic, type, stamp_ns, data``."""

    topic: str
    type: str
    stamp_ns: int
    data: bytes

    def __iter__(self) -> Iterator[str | int | bytes]:
        return iter((self.topic, self.type, self.stamp_ns, self.data))


@functools.cache
def _store() -> Any:
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415 - loaded on first use

    return get_typestore(Stores.ROS2_JAZZY)


def _c(name: str) -> Any:
    return _store().types[name]


def _time(stamp_ns: int) -> Any:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return _c("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame: str) -> Any:
    return _c("std_msgs/msg/Header")(stamp=_time(stamp_ns), frame_id=frame)


def _point(p: Sequence[float]) -> Any:
    return _c("geometry_msgs/msg/Point")(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _serialize(message: Any, type_name: str) -> bytes:
    return bytes(_store().serialize_cdr(message, type_name))


def tf_object(tfs: Iterable[Transform], stamp_ns: int) -> Any:
    """The ``tf2_msgs/msg/TFMessage`` of ``tfs`` as a rosbags message object (the reference for :func:`tf_cdr`)."""
    g = "geometry_msgs/msg/"
    items = [
        _c(g + "TransformStamped")(
            header=_header(stamp_ns, tf.parent), child_frame_id=tf.child,
            transform=_c(g + "Transform")(
                translation=_c(g + "Vector3")(x=tf.translation[0], y=tf.translation[1], z=tf.translation[2]),
                rotation=_c(g + "Quaternion")(x=tf.rotation.x, y=tf.rotation.y, z=tf.rotation.z, w=tf.rotation.w)))
        for tf in tfs
    ]
    return _c(TF_TYPE)(transforms=items)


def tf_cdr(tfs: Iterable[Transform], stamp_ns: int) -> bytes:
    """CDR of a ``tf2_msgs/msg/TFMessage`` holding ``tfs``, all stamped ``stamp_ns``."""
    return cdr.tf_message(tfs, stamp_ns)


def description_cdr(urdf: str) -> bytes:
    """CDR of a ``std_msgs/msg/String`` holding ``urdf``."""
    return _serialize(_c(STRING_TYPE)(data=urdf), STRING_TYPE)


def _marker(spec: MarkerSpec, stamp_ns: int) -> Any:
    g = "geometry_msgs/msg/"
    q = spec.orientation
    colour = _c("std_msgs/msg/ColorRGBA")
    return _c("visualization_msgs/msg/Marker")(
        header=_header(stamp_ns, spec.frame_id), ns=spec.ns, id=spec.id, type=int(spec.type), action=0,
        pose=_c(g + "Pose")(position=_point(spec.position),
                             orientation=_c(g + "Quaternion")(x=q.x, y=q.y, z=q.z, w=q.w)),
        scale=_c(g + "Vector3")(x=spec.scale[0], y=spec.scale[1], z=spec.scale[2]),
        color=colour(r=spec.colour.r, g=spec.colour.g, b=spec.colour.b, a=spec.colour.a),
        lifetime=_c("builtin_interfaces/msg/Duration")(sec=0, nanosec=0), frame_locked=True,
        points=[_point(p) for p in spec.points], colors=[], texture_resource="",
        texture=_c("sensor_msgs/msg/CompressedImage")(header=_header(0, ""), format="",
                                                       data=np.zeros(0, dtype=np.uint8)),
        uv_coordinates=[], text=spec.text, mesh_resource="",
        mesh_file=_c("visualization_msgs/msg/MeshFile")(filename="", data=np.zeros(0, dtype=np.uint8)),
        mesh_use_embedded_materials=False,
    )


def markers_object(specs: Iterable[MarkerSpec], stamp_ns: int) -> Any:
    """The ``visualization_msgs/msg/MarkerArray`` as a rosbags message object (the reference for
    :func:`markers_cdr`)."""
    return _c(MARKER_ARRAY_TYPE)(markers=[_marker(s, stamp_ns) for s in specs])


def markers_cdr(specs: Iterable[MarkerSpec], stamp_ns: int) -> bytes:
    """CDR of a ``visualization_msgs/msg/MarkerArray`` of ``specs``, stamped ``stamp_ns``."""
    return cdr.marker_array(specs, stamp_ns)


def scene_records(source: object, every: int = 1, label: RunLabel | None = None) -> Iterator[SceneRecord]:
    """The scene messages of ``source``: a RecordedRun (from ``load_run``) or a sequence of
    :class:`CarState`. First /robot_description and /tf_static (the fixed joints of the first
    state's parameters; once, stamped like the first state), then for every ``every``-th state its
    /tf (the moving joints) and /lce_car/markers. A recorded run's label carries the
    run's pattern and v̄ as ``lce-car analyze`` finds them (:func:`~lce_car_ros.scene.outcome.run_label`)
    unless ``label`` is given."""
    if every < 1:
        raise LceCarError(f"scene_records: every = {every}; allowed: an integer >= 1")
    if isinstance(source, Sequence):
        states: Iterable[CarState] = source
        run_label = label or RunLabel()
    else:
        states = recorded_states(source)
        run_label = label or outcome.run_label(source)
    described = False
    for j, state in enumerate(states):
        if not isinstance(state, CarState):
            raise LceCarError(f"scene_records: item {j} is a {type(state).__name__}; allowed: CarState")
        stamp = state.stamp_ns
        if not described:
            urdf = robot_description(state.parameters)
            yield SceneRecord(ROBOT_DESCRIPTION, STRING_TYPE, stamp, description_cdr(urdf))
            yield SceneRecord(TF_STATIC, TF_TYPE, stamp, tf_cdr(static_transforms(state.parameters), stamp))
            described = True
        if j % every:
            continue
        yield SceneRecord(TF, TF_TYPE, stamp, tf_cdr(moving_transforms(state), stamp))
        yield SceneRecord(MARKERS, MARKER_ARRAY_TYPE, stamp, markers_cdr(markers(state, run_label), stamp))


def write_scene_copy(source: str | Path, target: str | Path, every: int = 1) -> Path:
    """Write a new bag at ``target``: every message of the twin bag ``source``, its custom data,
    and the scene topics of its run (:func:`scene_records`), merged in log-time order."""
    import json  # noqa: PLC0415

    from lce_car_ros.analysis.bag_series import load_run  # noqa: PLC0415
    from lce_car_ros.bag.reader import read_bag  # noqa: PLC0415
    from lce_car_ros.bag.writer import BagWriter, TopicSpec  # noqa: PLC0415

    bag = read_bag(source)
    run = load_run(source)
    clash = [t.name for t in SCENE_TOPICS if t.name in bag.topics]
    if clash:
        raise LceCarError(f"{source}: already holds {', '.join(clash)}; allowed: a bag without scene topics")
    scene = list(scene_records(run, every=every))
    custom = dict(bag.custom_data)
    custom["lce_car_ros.scene"] = json.dumps({"from": str(source), "every": every})
    with BagWriter(target, custom_data=custom) as writer:
        for info in bag.topics.values():
            writer.add_topic(TopicSpec(info.name, info.type, info.offered_qos or (Qos(),)))
        for topic in SCENE_TOPICS:
            writer.add_topic(TopicSpec(topic.name, topic.type, (topic.qos,)))
        originals = iter(bag.messages)
        pending = next(originals, None)
        for record in scene:
            while pending is not None and pending.log_time <= record.stamp_ns:
                writer.write(pending.topic, pending.data, pending.log_time, pending.publish_time)
                pending = next(originals, None)
            writer.write(record.topic, record.data, record.stamp_ns)
        while pending is not None:
            writer.write(pending.topic, pending.data, pending.log_time, pending.publish_time)
            pending = next(originals, None)
    return Path(target)
