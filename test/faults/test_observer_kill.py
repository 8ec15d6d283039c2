"""A dying observer never stalls the twin (issue 11, item 8): a standalone recorder beside a
paced composed `sim` is SIGKILLed; the twin runs on and still stops on SIGINT.

Before the package's participant profile (nodes/_dds.py, 3 s lease instead of Fast DDS's 20 s)
the dead recorder's readers stayed matched, and once the writers' histories were full of samples
it never acknowledged, the twin fell from ~33 to ~8 τ/s here for 20-40 s. The test checks the
mechanism, not a speed: the dead recorder's node leaves the DDS graph within 15 s (its 3 s lease;
with the default 20 s lease it is still there). The rates before and after the kill are
``benchmarks/faults_report.py --only observer``'s figures (a rate in a test is a speed claim,
and under load it fails with nothing wrong: issue 20)."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test.faults.scenarios import GONE_WITHIN_S, kill_observer

pytestmark = pytest.mark.ros


def test_a_killed_recorder_does_not_stall_the_twin(ros_domain: int, tmp_path: Path) -> None:
    out = kill_observer(tmp_path)
    assert out.present_before, out  # else "gone" below would prove nothing
    assert out.gone_after_s is not None, f"the killed recorder was still in the graph {GONE_WITHIN_S} s later: {out}"
    assert out.lines_before >= 2 and out.lines_after >= 3, out  # the twin ran on: status lines after the kill
    assert out.tau_after > out.tau_at_kill, out  # and its sim time advanced
    assert out.exit_code == 0 and out.stop_s <= 15.0 and out.interrupted, out  # a hang bound: bench_stop.py times it
