"""A ``--processes`` twin heals (issue 20, item 9): a node process killed with SIGKILL is started
again by sim (one stderr line, a bounded count), rejoins from its peers' snapshot and history,
and the bag validates MATCH. ``--no-respawn`` keeps the old behaviour: the run ends, exit 2.
Before, any death ended the run with "a node process exited early: lce_engine rc=-9"."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test.faults.helpers import node_child, processes_sim, validate_cli

pytestmark = pytest.mark.ros


def _run_and_kill(tmp_path: Path, *args: str) -> tuple[int, str, str]:
    with processes_sim(tmp_path, tmp_path / "bag", "--duration", "30", "--rtf", "0.5", *args) as (sim, lines):
        # --rtf is sim s per wall s (τ = 0.1 s): 0.5 paces 5 τ per wall s, so the kill lands ~5 τ
        # into the 30 τ run on any machine (at --rtf 5 an idle machine ran unpaced, at ~14 τ/s,
        # and finished before the kill: CI, stop 24).
        time.sleep(1.0)
        assert sim.poll() is None, "".join(lines[-5:])
        os.kill(node_child(sim.pid, "lce_engine"), signal.SIGKILL)
        out, err = sim.communicate(timeout=240)
    return sim.returncode, out, "".join(lines) + err


def test_a_killed_node_is_respawned_and_the_bag_validates(ros_domain: int, tmp_path: Path) -> None:
    rc, out, err = _run_and_kill(tmp_path)
    assert rc == 0, err[-3000:]
    assert "lce-car sim: the lce_engine process exited (rc=-9); starting it again (restart 1 of at most 3)" in err
    summary = json.loads(out)
    assert summary["respawned"] == ["lce_engine rc=-9"] and summary["exchanges"] == 600, summary
    assert not summary["interrupted"]
    done = validate_cli(tmp_path / "bag")
    assert done.returncode == 0 and done.stdout.splitlines()[-1] == "result     MATCH", done.stdout[-3000:]


def test_no_respawn_ends_the_run_as_before(ros_domain: int, tmp_path: Path) -> None:
    rc, out, err = _run_and_kill(tmp_path, "--no-respawn")
    assert rc == 2 and out == "", (rc, out[-500:])
    assert "a node process exited early: lce_engine rc=-9" in err and "starting it again" not in err, err[-2000:]
