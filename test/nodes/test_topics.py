"""The topic list (lce_car_ros/nodes/topics.py) and its table in docs/twin.md."""

from __future__ import annotations

from lce_car_ros.nodes import topics
from test.conftest import REPO


def test_docs_table_is_the_generated_one() -> None:
    assert topics.markdown_table() in (REPO / "docs" / "twin.md").read_text(encoding="utf-8")


def test_lockstep_carriers_are_never_observer_topics() -> None:
    assert not any(t.lockstep and t.observer for t in topics.TOPICS)
    assert {t.name for t in topics.TOPICS if t.observer} == {
        "/joint_states", "/odom", "/lce_car/illumination", "/lce_car/rope_temperature", "/lce_car/wrench",
        "/lce_car/torques", "/lce_car/ball_displacement", "/lce_car/rope_length", "/lce_car/rope_tension"}


def test_topic_lookup() -> None:
    assert topics.topic("/odom") is topics.ODOMETRY


def test_the_monitor_batch_history_holds_as_many_exchanges_as_the_lockstep_ones() -> None:
    """Not DEPTH batches (32 × DEPTH exchanges, ~100 MB of ~10 kB payloads of varying size):
    those fragmented glibc's heap for as long as a run ran (docs/faults.md, defect 12)."""
    batch = topics.MONITOR_BATCH
    assert batch.depth is not None and topics.WHEEL_STEP.depth == topics.DEPTH
    per_batch = topics.MONITOR_BATCH_EXCHANGES
    assert (batch.depth - 1) * per_batch < topics.DEPTH <= batch.depth * per_batch


def test_the_twin_s_own_arrays_carry_the_run_id_and_the_rest_are_standard_messages() -> None:
    arrays = {t.name for t in topics.TOPICS if t.type_name == "std_msgs/msg/Float64MultiArray"}
    assert arrays == topics.RUN_TAGGED
    assert topics.SHARED_TOPICS.isdisjoint(topics.RUN_TAGGED)
