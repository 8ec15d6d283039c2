"""Lockstep under load: with both cores kept busy by other processes, the recorded data of a
three-process twin is identical to an unloaded run (every topic, message for message, byte for
byte, log times included; the three start records on /lce_car/parameter_changes, which share
sim time 0, compared as a set); only the wall time differs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from lce_car_ros.bag.reader import read_bag
from test.faults.helpers import exchanges_by_topic, expected_counts, gaps, start_twin

pytestmark = pytest.mark.ros

DURATION = 20.0  # τ: 400 exchanges
BURNER = "import time\nend = time.monotonic() + {limit}\nwhile time.monotonic() < end:\n    pass\n"


def _without_peer_status(messages: list[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from lce_car_ros.nodes._peers import STATUS_NAME

    return [(t, d) for t, d in messages
            if not any(s.name == STATUS_NAME for s in deserialize_message(d, DiagnosticArray).status)]


def _record(bag: Path) -> float:
    started = time.monotonic()
    child = start_twin(bag, DURATION, mode="processes")
    try:
        _, err = child.communicate(timeout=180)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
    assert child.returncode == 0, err.decode()[-2000:]
    return time.monotonic() - started


def test_recorded_data_is_identical_under_load(ros_domain: int, tmp_path: Path) -> None:
    quiet_s = _record(tmp_path / "quiet")
    burners = [subprocess.Popen([sys.executable, "-c", BURNER.format(limit=180)]) for _ in range(os.cpu_count() or 2)]
    try:
        time.sleep(0.5)
        loaded_s = _record(tmp_path / "loaded")
    finally:
        for b in burners:
            b.kill()
            b.wait()
    quiet, loaded = read_bag(tmp_path / "quiet"), read_bag(tmp_path / "loaded")
    counts = quiet.scan.topic_counts()
    expected = expected_counts(round(DURATION / 0.05))
    assert {t: counts.get(t) for t in expected} == expected, f"unloaded run: {counts}, expected {expected}"
    if loaded.scan.topic_counts() != counts:
        ks = exchanges_by_topic(tmp_path / "loaded")
        detail = {t: (len(v), max(v)) for t, v in ks.items()}
        raise AssertionError(f"under load the bag lost messages: {detail}; gaps {gaps(ks)}")
    for name in quiet.topics:
        a = [(m.log_time, m.data) for m in quiet.by_topic(name)]
        b = [(m.log_time, m.data) for m in loaded.by_topic(name)]
        if name == "/diagnostics":
            # the peer watch's wall-clock status (a peer's lease lapsed on the starved machine)
            # is not the twin's data; everything else on /diagnostics is sim-derived
            a, b = _without_peer_status(a), _without_peer_status(b)
        if name == "/lce_car/parameter_changes":
            # three publishers' start records, all at sim time 0: their arrival order is the
            # one thing scheduling decides (docs/faults.md); the records themselves must agree
            a, b = sorted(a), sorted(b)
        assert a == b, f"{name} differs under load"
    print(f"unloaded {quiet_s:.1f} s, loaded {loaded_s:.1f} s (wall, start-up included)")
