"""A node stopped past its lease comes back as itself (issue 20, item 4): ``sim --processes``,
the lce_engine child SIGSTOPped for 10 s (its 3 s lease runs out at every peer) and continued.
Before, sim warned of "publishers other than the twin's ... /lce_car/rope_temperature by (no ROS
node: endpoint 010f78fd…)" and validate said MATCH (NOT CLEAN: ...): the engine's own writers,
rediscovered endpoints first and names later, were taken for a stranger's. The end-to-end check
of "Done when" (CLEAN); it depends on discovery's timing, and passed here before the fix too: the
deterministic reproduction is test/nodes/test_recorder_publishers.py."""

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

STOPPED_S = 10.0


def test_a_stopped_and_continued_node_is_not_a_foreign_publisher(ros_domain: int, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with processes_sim(tmp_path, bag, "--duration", "0", "--rtf", "3") as (sim, lines):
        engine = node_child(sim.pid, "lce_engine")
        engine_stopped = time.monotonic()
        try:
            os.kill(engine, signal.SIGSTOP)
            time.sleep(STOPPED_S)
        finally:
            os.kill(engine, signal.SIGCONT)
        assert time.monotonic() - engine_stopped >= STOPPED_S
        time.sleep(8.0)  # the run resumes (~24 τ at rtf 3); past the recorder's 10 s grace for unnamed endpoints
        sim.send_signal(signal.SIGINT)
        out, err = sim.communicate(timeout=60)
    err = "".join(lines) + err
    assert sim.returncode == 0, err[-3000:]
    summary = json.loads(out)
    assert summary["foreign_publishers"] == {} and summary["foreign_messages"] == 0, (summary, err[-2000:])
    assert "other than the twin" not in err and "no ROS node" not in err, err[-2000:]
    done = validate_cli(bag)
    assert done.stdout.splitlines()[-1] == "result     MATCH", done.stdout[-3000:]
    assert done.returncode == 0
