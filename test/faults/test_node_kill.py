"""SIGKILL one node of a three-process twin (with a standalone recorder) mid-run.

The survivors stop advancing (the lockstep takes no step on stale input: every recorded wheel
step is bit-equal to the uninterrupted in-process run), name the missing peer in their log and
on /diagnostics (status ``lce_car/peers``, level ERROR) (within a second of wall time on an idle
machine: benchmarks/faults_report.py prints the latency; here a 15 s hang bound), and the
recorder's bag stays valid. Started again, the node is seen back by the survivors and the run
resumes: the restarted node restores the newest snapshot of its previous life that its peers
hold (``topics.SNAPSHOT_EVERY`` = 200 exchanges; before the first one it starts at exchange 0)
and redoes the exchanges since from its peers' history, so the resumed trajectory is bit-equal
to an uninterrupted one; it republishes its outputs of the redone exchanges, which the bag then
holds twice (counted, docs/faults.md). A restart after 20 000 exchanges:
test/faults/test_restart_late.py."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test.faults.scenarios import kill_node

pytestmark = pytest.mark.ros


def _check(victim: str, tmp_path: Path) -> None:
    seed = int(os.environ.get("LCE_FAULT_SEED", time.time_ns() % 1_000_000))
    out = kill_node(tmp_path, victim, seed)
    where = f"(LCE_FAULT_SEED={seed}) {out}"
    assert out.problems == [], where
    survivors = {"light_source", "lce_engine", "vehicle_odometry"} - {victim}
    # stop advancing: the exchanges in flight complete (k_at_kill is the observer's view, itself a
    # few exchanges late on a busy machine: up to 4 were seen after it), then nothing for a second
    assert out.k_at_kill >= 60, where
    assert out.k_after_stall - out.k_at_kill <= 10 and out.k_later == out.k_after_stall, where
    # name the missing peer, in the log and on /diagnostics: bounded here only against a hang (15 s;
    # issue 20: a wall time in a test fails on a loaded machine); the latency, within a second on an
    # idle one, is a figure printed by benchmarks/faults_report.py
    assert set(out.detected_s) == survivors and max(out.detected_s.values()) <= 15.0, where
    assert all(out.logged[n] for n in survivors), where
    # the bag stays valid and every step taken is the uninterrupted run's
    assert out.bag_complete and out.replica_equal and out.validated, where
    # restarted: seen back, the run resumes, and the whole recorded run is the uninterrupted one
    assert set(out.back_s) == survivors, where
    assert out.k_after_restart >= out.k_later + 200, where


def test_killing_the_engine(ros_domain: int, tmp_path: Path) -> None:
    _check("lce_engine", tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("victim", ["light_source", "vehicle_odometry"])
def test_killing_another_node(ros_domain: int, tmp_path: Path, victim: str) -> None:
    _check(victim, tmp_path)
