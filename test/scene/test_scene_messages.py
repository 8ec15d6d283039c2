"""Scene messages as CDR: decoded back (mcap_ros2 from the bag's own schemas, and rosbags),
scene_records of a recorded run, a bag copy with the scene topics, determinism."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from lce_car_ros.analysis.bag_series import RecordedRun, load_run
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.scene.frames import moving_transforms, static_transforms, transforms
from lce_car_ros.scene.markers import markers
from lce_car_ros.scene.messages import (
    MARKER_ARRAY_TYPE,
    MARKERS,
    ROBOT_DESCRIPTION,
    SCENE_TOPICS,
    STRING_TYPE,
    TF,
    TF_STATIC,
    TF_TYPE,
    markers_cdr,
    markers_object,
    scene_records,
    tf_cdr,
    tf_object,
    write_scene_copy,
)
from lce_car_ros.scene.state import RunLabel, recorded_states
from lce_car_ros.scene.urdf import robot_description
from test.bag.synthetic import STORE


def test_records_of_a_run_decode_to_its_frames_and_markers(twin_run: RecordedRun):
    records = list(scene_records(twin_run, every=10))
    states = list(recorded_states(twin_run))
    assert records[0].topic == ROBOT_DESCRIPTION and records[0].type == STRING_TYPE
    assert STORE.deserialize_cdr(records[0].data, STRING_TYPE).data == robot_description(twin_run.parameters)
    # the fixed joints once, as robot_state_publisher sends them; /tf then has only the moving ones
    assert records[1].topic == TF_STATIC and records[1].stamp_ns == records[0].stamp_ns
    fixed = STORE.deserialize_cdr(records[1].data, TF_TYPE).transforms
    pairs = [(e.parent, e.child) for e in static_transforms(twin_run.parameters)]
    assert [(t.header.frame_id, t.child_frame_id) for t in fixed] == pairs == [("wheel", "tube_0"), ("wheel", "tube_1")]
    rest = records[2:]
    assert [r.topic for r in rest] == [TF, MARKERS] * math.ceil(len(states) / 10)
    assert [r.stamp_ns for r in rest] == sorted(r.stamp_ns for r in rest)
    k = 250
    tf_record, marker_record = rest[2 * (k // 10)], rest[2 * (k // 10) + 1]
    assert tf_record.type == TF_TYPE and marker_record.type == MARKER_ARRAY_TYPE
    tf = STORE.deserialize_cdr(tf_record.data, TF_TYPE)
    expected = moving_transforms(states[k])
    assert [(t.header.frame_id, t.child_frame_id) for t in tf.transforms] == [(e.parent, e.child) for e in expected]
    assert [e.child for e in expected] == ["base_link", "wheel", "rear_wheel"]
    for got, want in zip(tf.transforms, expected, strict=True):
        assert (got.transform.translation.x, got.transform.translation.y, got.transform.translation.z) == \
            want.translation
        assert got.transform.rotation.y == want.rotation.y and got.transform.rotation.w == want.rotation.w
        assert got.header.stamp.sec * 10**9 + got.header.stamp.nanosec == states[k].stamp_ns
    array = STORE.deserialize_cdr(marker_record.data, MARKER_ARRAY_TYPE)
    # the label: the run's pattern and v̄ as lce-car analyze finds them (the attractor from the final
    # state), not the run's average so far (2.41 L_i/τ over these 20 τ, still carrying the transient)
    from lce_car_ros.core.limit_cycle import final_state, find_attractor

    attractor = find_attractor(twin_run.parameters, final_state(twin_run.trajectory))
    assert attractor.converged
    want_markers = markers(states[k], RunLabel(attractor.pattern.value, attractor.mean_speed))
    assert abs(attractor.mean_speed - twin_run.summary().mean_speed) > 0.1
    assert [(m.ns, m.id, m.type) for m in array.markers] == [(w.ns, w.id, int(w.type)) for w in want_markers]
    tube = array.markers[0]
    assert (tube.color.r, tube.color.g, tube.color.b) == pytest.approx(want_markers[0].colour.rgb(), abs=1e-7)
    assert array.markers[-1].text == want_markers[-1].text and "pattern: self-propulsion" in array.markers[-1].text
    assert all(m.frame_locked and m.action == 0 for m in array.markers)


def test_scene_copy_holds_the_bag_and_the_scene_topics(twin_bag: Path, tmp_path: Path):
    copy = write_scene_copy(twin_bag, tmp_path / "scene", every=4)
    original, bag = read_bag(twin_bag), read_bag(copy)
    for name, info in original.topics.items():
        assert bag.topics[name].type == info.type
        assert [m.data for m in bag.by_topic(name)] == [m.data for m in original.by_topic(name)]
    for topic in SCENE_TOPICS:
        assert bag.topics[topic.name].type == topic.type
        assert bag.topics[topic.name].offered_qos == (topic.qos,)
    assert bag.topics[ROBOT_DESCRIPTION].offered_qos[0].durability == "transient_local"
    assert len(bag.by_topic(ROBOT_DESCRIPTION)) == len(bag.by_topic(TF_STATIC)) == 1
    assert bag.topics[TF_STATIC].offered_qos[0].durability == "transient_local"
    assert len(bag.by_topic(TF)) == len(bag.by_topic(MARKERS)) == math.ceil(401 / 4)
    decode = bag.decoder()  # mcap_ros2 from the schema text stored in the copy
    tf = decode(bag.by_topic(TF)[10])
    assert tf.transforms[0].header.frame_id == "odom" and tf.transforms[0].child_frame_id == "base_link"
    array = decode(bag.by_topic(MARKERS)[10])
    assert {m.ns for m in array.markers} == {"tubes", "balls", "ropes", "springs", "zone", "light", "road", "label"}
    assert "<robot name=\"lce_car\">" in decode(bag.by_topic(ROBOT_DESCRIPTION)[0]).data
    assert load_run(copy).summary() == load_run(twin_bag).summary()
    with pytest.raises(LceCarError, match="already holds"):
        write_scene_copy(copy, tmp_path / "again")


def test_scene_records_are_deterministic(twin_run: RecordedRun):
    first = [(r.topic, r.stamp_ns, r.data) for r in scene_records(twin_run, every=50)]
    assert first == [(r.topic, r.stamp_ns, r.data) for r in scene_records(twin_run, every=50)]
    with pytest.raises(LceCarError, match="every"):
        next(scene_records(twin_run, every=0))
    states = list(recorded_states(twin_run, [0, 5]))
    assert [r.topic for r in scene_records(states)] == [ROBOT_DESCRIPTION, TF_STATIC, TF, MARKERS, TF, MARKERS]
    topic, type_name, stamp, data = next(scene_records(states))
    assert (topic, type_name, stamp) == (ROBOT_DESCRIPTION, STRING_TYPE, 0) and isinstance(data, bytes)


def test_direct_cdr_is_byte_for_byte_rosbags_serialization(twin_run: RecordedRun):
    summary = twin_run.summary()
    label = RunLabel(summary.pattern.value, summary.mean_speed)
    for s in recorded_states(twin_run, range(0, 401, 37)):
        stamp = s.stamp_ns
        assert tf_cdr(transforms(s), stamp) == bytes(STORE.serialize_cdr(tf_object(transforms(s), stamp), TF_TYPE))
        specs = markers(s, label)
        reference = bytes(STORE.serialize_cdr(markers_object(specs, stamp), MARKER_ARRAY_TYPE))
        assert markers_cdr(specs, stamp) == reference
    assert markers_cdr((), 7) == bytes(STORE.serialize_cdr(markers_object((), 7), MARKER_ARRAY_TYPE))
