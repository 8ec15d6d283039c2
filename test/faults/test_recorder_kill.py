"""The recorder, or the whole recording ``sim``, killed with SIGINT, SIGTERM or SIGKILL at a
random point (seed printed; ``LCE_FAULT_SEED=N`` replays one).

SIGINT/SIGTERM: a complete bag (no repair needed) holding every wheel step published before the
signal (an observer's view) and, for the sim, every exchange its own monitor took. SIGKILL:
after ``lce-car bag repair`` every wheel step that was in the file's complete chunks just
before the kill is there (a kill loses only what was not yet on disk). Always: every
per-exchange topic holds exactly k = 0..K (no gap, no duplicate) and the bag validates over
what it holds. ``benchmarks/faults_report.py`` runs these N times and prints what a SIGKILL
lost in wall time (the window before the kill, and the steps older than 1 s; its goal: none):
a wall time, so not asserted here (issue 20: under load it fails with nothing wrong)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test.faults.scenarios import Outcome, kill_recorder, kill_sim

pytestmark = pytest.mark.ros


def _seed() -> int:
    return int(os.environ.get("LCE_FAULT_SEED", time.time_ns() % 1_000_000))


def check(out: Outcome, seed: int) -> None:
    where = f"(LCE_FAULT_SEED={seed}) {out}"
    assert out.gaps == [], where
    assert out.validated, where
    assert out.bag_steps >= 20, where
    if out.sig == "SIGKILL":
        assert out.exit_code == -signal.SIGKILL, where
        assert out.repaired, where
        assert out.bag_steps >= out.on_disk_before_kill >= 20, where
    else:
        assert out.exit_code == 0, where
        assert out.complete and not out.repaired, where
        assert out.lost == 0, where
        if out.fault == "sim":
            assert out.monitor_exchanges is not None and out.bag_steps >= out.monitor_exchanges + 1, where


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT], ids=lambda s: s.name)
def test_sim_killed(ros_domain: int, tmp_path: Path, sig: signal.Signals) -> None:
    seed = _seed()
    check(kill_sim(tmp_path, sig, seed), seed)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT], ids=lambda s: s.name)
def test_recorder_killed(ros_domain: int, tmp_path: Path, sig: signal.Signals) -> None:
    seed = _seed()
    check(kill_recorder(tmp_path, sig, seed), seed)
