"""The recorder's look for foreign publishers, on a made-up graph (issue 20, item 4): a twin
node stopped (SIGSTOP) past its lease is rediscovered endpoints first and names later, under
the same participant. Before, an endpoint seen unnamed once at the start kept that first time,
so its rediscovery, unnamed again 30 s later, was past the 10 s grace at once: sim named the
engine's own writers "(no ROS node: endpoint …)" and validate said NOT CLEAN."""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import pytest

pytest.importorskip("rclpy")

from lce_car_ros.nodes import recorder

TOPIC = "/lce_car/rope_temperature"
UNKNOWN = "_NODE_NAME_UNKNOWN_"
ENGINE = bytes(range(12)) + b"\x00\x00\x01\x03"  # participant prefix 00..0b, a writer's entity id
STRANGER = bytes(range(100, 112)) + b"\x00\x00\x01\x03"


def _info(name: str, gid: bytes) -> Any:
    namespace = "/" if name != UNKNOWN else "_NODE_NAMESPACE_UNKNOWN_"
    return SimpleNamespace(node_name=name, node_namespace=namespace, endpoint_gid=list(gid))


class Graph:
    """What check_publishers needs of a RecorderNode, with a graph the test sets."""

    def __init__(self) -> None:
        self.infos: list[Any] = []
        self._untagged = ((TOPIC, TOPIC, frozenset({"lce_engine"})),)
        self._lock = threading.Lock()
        self.foreign_publishers: dict[str, set[str]] = {}
        self._foreign_dirty = False
        self._unnamed_since: dict[bytes, float] = {}
        self._own_participants: set[bytes] = set()

    def get_namespace(self) -> str:
        return "/"

    def get_publishers_info_by_topic(self, _topic: str) -> list[Any]:
        return self.infos

    def look(self, at: float, monkeypatch: pytest.MonkeyPatch, *infos: Any) -> dict[str, set[str]]:
        self.infos = list(infos)
        monkeypatch.setattr(recorder.time, "monotonic", lambda: at)
        recorder.RecorderNode.check_publishers(self)  # type: ignore[arg-type]
        return self.foreign_publishers


def test_an_owner_rediscovered_after_its_lease_is_not_foreign(monkeypatch: pytest.MonkeyPatch) -> None:
    g = Graph()
    assert g.look(0.0, monkeypatch, _info(UNKNOWN, ENGINE)) == {}  # start: names not discovered yet
    assert g.look(1.0, monkeypatch, _info("lce_engine", ENGINE)) == {}  # named: the owner
    assert g.look(20.0, monkeypatch) == {}  # SIGSTOP: its lease ran out, gone from the graph
    assert g.look(30.0, monkeypatch, _info(UNKNOWN, ENGINE)) == {}  # SIGCONT: back, names to come
    assert g.look(45.0, monkeypatch, _info(UNKNOWN, ENGINE)) == {}  # the same participant: still the owner's
    assert g.look(46.0, monkeypatch, _info("lce_engine", ENGINE)) == {}


def test_a_stranger_that_stays_unnamed_is_still_named_after_the_grace(monkeypatch: pytest.MonkeyPatch) -> None:
    g = Graph()
    g.look(0.0, monkeypatch, _info("lce_engine", ENGINE))
    assert g.look(1.0, monkeypatch, _info(UNKNOWN, STRANGER)) == {}
    assert g.look(1.0 + recorder.UNNAMED_GRACE_S - 0.5, monkeypatch, _info(UNKNOWN, STRANGER)) == {}
    seen = g.look(1.0 + recorder.UNNAMED_GRACE_S, monkeypatch, _info(UNKNOWN, STRANGER))
    assert seen == {TOPIC: {f"(no ROS node: endpoint {STRANGER.hex()})"}}


def test_the_grace_starts_afresh_for_an_endpoint_seen_again(monkeypatch: pytest.MonkeyPatch) -> None:
    """A stranger unnamed at 0, gone, and back unnamed at 30 is given its grace from 30."""
    g = Graph()
    g.look(0.0, monkeypatch, _info(UNKNOWN, STRANGER))
    g.look(1.0, monkeypatch)
    assert g.look(30.0, monkeypatch, _info(UNKNOWN, STRANGER)) == {}
    assert g.look(30.0 + recorder.UNNAMED_GRACE_S, monkeypatch, _info(UNKNOWN, STRANGER)) != {}
