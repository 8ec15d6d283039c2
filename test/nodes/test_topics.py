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
