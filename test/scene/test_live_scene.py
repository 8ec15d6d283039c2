"""The scene topics of the running twin: LiveScene (ROS-free), the recorder's bag, the live /tf."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from lce_car_ros.analysis.bag_series import RecordedRun
from lce_car_ros.core.coupling import CoupledRun
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.scene.frames import Quaternion, moving_transforms
from lce_car_ros.scene.live import RUNNING, LiveScene
from lce_car_ros.scene.messages import MARKERS, ROBOT_DESCRIPTION, TF, TF_STATIC, scene_records
from lce_car_ros.scene.state import CarState, recorded_states


def _decoder() -> Any:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    return store.deserialize_cdr


def test_live_scene_gives_the_bag_readers_states_and_tf_bytes_in_any_arrival_order(twin_run: RecordedRun):
    run = CoupledRun(Parameters())
    run.run(60)
    live = LiveScene(Parameters(), every=3)
    records = []
    for step, law in zip(reversed(run.wheel_steps[:60]), reversed(run.laws[:60]), strict=True):  # laws first
        records += list(live.add_law(law.data))
        records += list(live.add_step(step.data))
    assert live.exchanges == 20  # k = 0, 3, ..., 57: the others are dropped unread
    ordered = LiveScene(Parameters(), every=3)
    labelled = [r for step, law in zip(run.wheel_steps[:60], run.laws[:60], strict=True)
                for r in [*ordered.add_step(step.data), *ordered.add_law(law.data)] if r.topic == MARKERS]
    assert [r.topic for r in records].count(ROBOT_DESCRIPTION) == 1
    by_topic: dict[str, dict[int, bytes]] = {TF: {}, MARKERS: {}}
    for r in records:
        if r.topic in by_topic:
            by_topic[r.topic][r.stamp_ns] = r.data
    reference = {r.stamp_ns: r.data for r in scene_records(twin_run) if r.topic == TF}
    states = list(recorded_states(twin_run, range(60)))
    wanted = {s.stamp_ns for s in states if s.exchange % 3 == 0}
    assert set(by_topic[TF]) == set(by_topic[MARKERS]) == wanted and len(wanted) == 20
    # the bag of the same coupled run (test/bag/twin_bag.py) rebuilds the same states: same /tf bytes
    assert all(by_topic[TF][stamp] == reference[stamp] for stamp in wanted)
    decode = _decoder()
    for state in states:
        if state.exchange % 3 or state.exchange == 0:
            continue
        in_order = next(r.data for r in labelled if r.stamp_ns == state.stamp_ns)
        reversed_label = decode(by_topic[MARKERS][state.stamp_ns], "visualization_msgs/msg/MarkerArray").markers[-1]
        assert "v̄ = -" in reversed_label.text  # before k = 0 has arrived, v̄ is not known
        markers = decode(in_order, "visualization_msgs/msg/MarkerArray").markers
        label = next(m for m in markers if m.ns == "label").text
        mean = Parameters().wheel_radius * (state.theta - states[0].theta) / state.t
        assert f"v̄ = {mean:.4g} L_i/τ (so far)" in label and f"pattern: {RUNNING}" in label


def test_closing_records_label_the_last_scene_exchange_with_the_runs_answer():
    from lce_car_ros.core.limit_cycle import final_state, find_attractor

    p = Parameters()
    run = CoupledRun(p)
    trajectory = run.run(403)
    live = LiveScene(p, every=4)
    assert list(live.closing_records()) == []  # no scene exchange yet: nothing to label
    last = None
    for step, law in zip(run.wheel_steps, run.laws, strict=True):
        for r in [*live.add_step(step.data), *live.add_law(law.data)]:
            if r.topic == MARKERS:
                last = r
    assert last is not None
    (closing,) = live.closing_records()
    assert closing.topic == MARKERS and closing.stamp_ns == last.stamp_ns  # exchange 400, stamped as it was
    decode = _decoder()
    before = decode(last.data, "visualization_msgs/msg/MarkerArray").markers
    after = decode(closing.data, "visualization_msgs/msg/MarkerArray").markers
    assert [(m.ns, m.id, list(m.points)) for m in before[:-1]] == [(m.ns, m.id, list(m.points)) for m in after[:-1]]
    assert "(so far)" in before[-1].text and RUNNING in before[-1].text
    # what lce-car analyze reports: the attractor from the final state (here 0.15 τ later: the same cycle)
    attractor = find_attractor(p, final_state(trajectory))
    assert attractor.converged and attractor.pattern.value == "self-propulsion"
    assert f"v̄ = {attractor.mean_speed:.4g} L_i/τ   pattern: self-propulsion" in after[-1].text
    assert "so far" not in after[-1].text


def test_live_scene_refuses_a_bad_every():
    with pytest.raises(LceCarError, match=r"every = 0; allowed: an integer >= 1"):
        LiveScene(Parameters(), every=0)


@pytest.mark.ros
def test_a_recorded_bag_holds_the_scene_topics_equal_to_the_offline_scene(ros_domain: int, tmp_path: Path):
    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.bag.reader import read_bag
    from lce_car_ros.nodes import recorder, sim

    result = sim.run_twin(sim.SimConfig(parameters=Parameters(), duration=3.0, bag=tmp_path / "twin", quiet=True))
    bag = read_bag(tmp_path / "twin")
    counts = bag.scan.topic_counts()
    steps = len(result.wheel_steps)
    every = recorder.DEFAULT_SCENE_EVERY
    assert steps == 61 and every == 4
    assert counts[TF] == 16 and counts[MARKERS] == 16 + 1 and counts[ROBOT_DESCRIPTION] == 1  # + the closing label
    assert bag.topics[TF].type == "tf2_msgs/msg/TFMessage"
    assert bag.topics[MARKERS].type == "visualization_msgs/msg/MarkerArray"
    assert bag.topics[ROBOT_DESCRIPTION].offered_qos[0].durability == "transient_local"
    run = load_run(tmp_path / "twin")
    offline = list(scene_records(run, every=every))
    for name in (TF, TF_STATIC):  # the moving joints every 4th exchange; the fixed ones once, at k = 0
        assert [(m.log_time, m.data) for m in bag.by_topic(name)] == \
            [(r.stamp_ns, r.data) for r in offline if r.topic == name], name
    assert counts[TF_STATIC] == 1 and bag.topics[TF_STATIC].offered_qos[0].durability == "transient_local"
    described = [r.data for r in offline if r.topic == ROBOT_DESCRIPTION]
    assert [m.data for m in bag.by_topic(ROBOT_DESCRIPTION)] == described
    decode = _decoder()
    unlabelled = [[m for m in decode(r.data, r.type).markers if m.ns != "label"] for r in offline if r.topic == MARKERS]
    arrays = [decode(m.data, "visualization_msgs/msg/MarkerArray").markers for m in bag.by_topic(MARKERS)]
    recorded = [[m for m in markers if m.ns != "label"] for markers in arrays]
    assert len(recorded) == len(unlabelled) + 1 == 17
    def key(ms: list[Any]) -> list[tuple[Any, ...]]:
        return [(m.ns, m.id, m.pose.position.x, m.color.r, m.color.b, len(m.points)) for m in ms]

    assert key(recorded[-1]) == key(recorded[-2])  # the closing record: the last scene exchange again ...
    closing = next(m.text for m in arrays[-1] if m.ns == "label")
    offline_label = next(m.text for m in decode([r for r in offline if r.topic == MARKERS][-1].data,
                                                "visualization_msgs/msg/MarkerArray").markers if m.ns == "label")
    assert closing == offline_label and "so far" not in closing  # ... labelled with the run's answer, as offline
    for got, want in zip(recorded[:-1], unlabelled, strict=True):
        assert [(m.ns, m.id, m.pose.position.x, m.color.r, m.color.b, len(m.points)) for m in got] == \
            [(m.ns, m.id, m.pose.position.x, m.color.r, m.color.b, len(m.points)) for m in want]


@pytest.mark.ros
def test_live_tf_and_robot_description_follow_observer_topics(ros_domain: int):
    from lce_car_ros.core.schema import Node
    from lce_car_ros.nodes import topics
    from lce_car_ros.nodes.sim import SimConfig, TwinResult, run_twin
    from lce_car_ros.scene.frames import BASE_LINK, WHEEL

    assert topics.TF is not None and topics.MARKERS is not None  # built into the venv (scripts/build_interfaces.py)
    received: dict[str, list[Any]] = {t.name: [] for t in topics.LIVE_SCENE}
    state: dict[str, Any] = {}
    subscribe_at = 60

    def hook(nodes: Any, result: TwinResult) -> None:
        if "subs" not in state and len(result.wheel_steps) >= subscribe_at:
            node = nodes[Node.LIGHT_SOURCE]
            state["subs"] = [node.create_subscription(t.message_class, t.name,
                                                      lambda msg, name=t.name: received[name].append(msg), t.qos())
                             for t in topics.LIVE_SCENE]

    result = run_twin(SimConfig(Parameters(), duration=6.0, exchange_dt=0.05), during=hook)
    p = Parameters()
    period_s = 0.05 * p.time_scale
    assert len(received["/robot_description"]) == 1
    assert '<link name="tube_0">' in received["/robot_description"][0].data
    ks = [round((m.transforms[0].header.stamp.sec + m.transforms[0].header.stamp.nanosec * 1e-9) / period_s)
          for m in received["/tf"]]
    assert ks and ks[0] >= subscribe_at - 1  # on demand: nothing before anyone listened ...
    assert ks == list(range(ks[0], 121))  # ... then every exchange to the end
    for k, msg in zip(ks, received["/tf"], strict=True):
        theta = result.wheel_steps[k][6]
        by_child = {t.child_frame_id: t for t in msg.transforms}
        assert by_child[BASE_LINK].header.frame_id == "odom"
        assert by_child[BASE_LINK].transform.translation.x == pytest.approx(
            p.wheel_radius * p.length_scale * (theta - p.initial_angle))  # odom's origin: the start (REP 105)
        wheel = by_child[WHEEL]
        assert wheel.header.frame_id == BASE_LINK
        assert wheel.transform.rotation.y == pytest.approx(Quaternion.about_y(theta).y, abs=1e-12)
    expected = {t.child for t in moving_transforms(CarState(0.0, 0.0, 0.0, (0.0,) * p.tube_count, p))}
    assert {t.child_frame_id for t in received["/tf"][-1].transforms} == expected  # the fixed ones: /tf_static
    # the markers: every MARKERS_EVERY-th exchange from when someone listened, each the message the
    # recorder writes for that exchange (its LiveScene, fed the same wheel steps and torque laws)
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    from lce_car_ros.scene.live import LiveScene

    every = topics.MARKERS_EVERY
    marker_ks = [round((m.markers[0].header.stamp.sec + m.markers[0].header.stamp.nanosec * 1e-9) / period_s)
                 for m in received["/lce_car/markers"]]
    assert marker_ks and marker_ks[0] >= subscribe_at - 1 and marker_ks[-1] >= 120 - every
    assert marker_ks == list(range(marker_ks[0], marker_ks[-1] + 1, every)) and marker_ks[0] % every == 0
    offline = LiveScene(p, every)
    want = {}
    for k in range(121):
        for r in [*offline.add_step(result.wheel_steps[k]), *offline.add_law(result.laws[k])]:
            if r.topic == "/lce_car/markers":
                want[round(r.stamp_ns * 1e-9 / period_s)] = deserialize_message(r.data, MarkerArray)
    assert all(msg == want[k] for k, msg in zip(marker_ks, received["/lce_car/markers"], strict=True))


def test_a_placed_segment_starts_the_scenes_odom_at_the_placed_wheel():
    """After a SetEntityState the twin runs a segment from another θ(0) (its exchange 0): the
    scene built with the start parameters puts base_link at odom x = 0 there, as /odom does."""
    start = Parameters()
    placed = start.replace(initial_angle=0.75 * math.pi, initial_angular_velocity=0.8)
    first, then = CoupledRun(start), CoupledRun(placed)
    first.run(8)
    then.run(8)
    live = LiveScene(start, every=4)
    records = []
    for run in (first, then):  # a segment, then the placed one from exchange 0
        for step, law in zip(run.wheel_steps[:9], run.laws[:9], strict=True):
            records += [r for r in (*live.add_step(step.data), *live.add_law(law.data)) if r.topic == TF]
    decode = _decoder()
    xs = [decode(r.data, "tf2_msgs/msg/TFMessage").transforms[0].transform.translation.x for r in records]
    assert len(xs) == 6 and xs[0] == 0.0 and xs[3] == 0.0  # k = 0 of each segment
    radius_m = start.wheel_radius * start.length_scale
    state = CarState(0.0, then.wheel_steps[8].data[6], 0.0, (0.0, 0.0), placed)
    theta = then.wheel_steps[8].data[6]
    assert xs[5] == moving_transforms(state)[0].translation[0] == radius_m * (theta - 0.75 * math.pi) > 0.0
