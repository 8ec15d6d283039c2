"""SIGINT/SIGTERM stop `lce-car sim` in every mode with a true summary, and no node process
outlives its `sim`, SIGKILL included (issue 11, items 2 and 3).

The stop is bounded only against a hang (``STOP_WITHIN_S``, 15 s): how fast it is (the goal is
2 s) is a speed figure, printed by ``benchmarks/bench_stop.py``; asserted here it failed on a
loaded machine though nothing was wrong (issue 20: 2.08 s against 2.0).

Every mode runs at rtf 0 (as fast as possible: the mode that ignored signals before) unless it
says otherwise. "True summary": the JSON summary counts exactly the wheel steps the bag holds
(k = 0..exchanges), so the twin did not run on behind it."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from test.faults.helpers import REPO, WHEEL_STEP, child_env, descendants

pytestmark = pytest.mark.ros

STOP_WITHIN_S = 15.0  # a hang bound; the speed: benchmarks/bench_stop.py


def _start(tmp_path: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--json",
                             *args], cwd=tmp_path, env=child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_running(proc: subprocess.Popen[str], timeout: float = 60.0) -> list[str]:
    """Read stderr until the first status line (the twin has run ~2 s); the lines read."""
    assert proc.stderr is not None
    deadline = time.monotonic() + timeout
    lines: list[str] = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if "v̄ so far" in line:
            return lines
    proc.kill()
    raise AssertionError("no status line: " + "".join(lines[-5:]))


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")


def _set_paused(value: str) -> None:
    from lce_car_ros.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["param", "set", "vehicle_odometry", "paused", value])
    assert code == 0, err.getvalue()


MODES = {
    "composed-no-record-SIGINT": ((), signal.SIGINT),
    "composed-record-SIGTERM": (("--bag", "bag"), signal.SIGTERM),
    "processes-no-record-SIGTERM": (("--processes", "--no-record"), signal.SIGTERM),
    "processes-record-SIGINT": (("--processes", "--bag", "bag"), signal.SIGINT),
    "composed-paused-SIGINT": (("--no-record", "paused"), signal.SIGINT),
    "processes-paused-record-SIGTERM": (("--processes", "--bag", "bag", "paused"), signal.SIGTERM),
    "composed-paced-record-SIGINT": (("--rtf", "5", "--bag", "bag"), signal.SIGINT),
}


@pytest.mark.parametrize("mode", list(MODES))
def test_a_signal_stops_sim_with_a_true_summary(ros_domain: int, tmp_path: Path, mode: str) -> None:
    args, sig = MODES[mode]
    paused = "paused" in args
    args = tuple(a for a in args if a != "paused")
    if "--bag" not in args and "--no-record" not in args:
        args = (*args, "--no-record")
    proc = _start(tmp_path, *args)
    try:
        _wait_running(proc)
        if paused:
            _set_paused("true")
            time.sleep(0.5)
        children = [p for p in descendants(proc.pid) if p != proc.pid]
        t0 = time.monotonic()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-2000:]
    assert took <= STOP_WITHIN_S, f"{mode}: {took:.2f} s from {sig.name} to exit"
    assert "Traceback" not in err and "FATAL" not in err, err[-2000:]
    summary = json.loads(out)
    assert summary["interrupted"] is True
    assert summary["exchanges"] >= 1
    assert summary["mode"] == ("processes" if "--processes" in args else "composed")
    if "--processes" in args:
        assert len(children) == 3
    assert not [p for p in children if _alive(p)], "a node process outlived sim"
    if "--bag" in args:
        from lce_car_ros.bag.reader import scan

        mcap = next((tmp_path / "bag").glob("*.mcap"))
        steps = scan(mcap).topic_counts()[WHEEL_STEP]
        assert steps == summary["exchanges"] + 1, f"bag has {steps} wheel steps, summary {summary['exchanges']}"


def test_node_processes_die_with_a_killed_sim(ros_domain: int, tmp_path: Path) -> None:
    proc = _start(tmp_path, "--processes", "--no-record")
    try:
        _wait_running(proc)
        children = [p for p in descendants(proc.pid) if p != proc.pid]
        assert len(children) == 3
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 3.0
        while any(_alive(p) for p in children) and time.monotonic() < deadline:
            time.sleep(0.05)
        survivors = [p for p in children if _alive(p)]
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in children if "children" in locals() else []:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
    assert survivors == [], f"node processes {survivors} outlived their SIGKILLed sim"


def test_a_node_started_by_a_dead_parent_exits(ros_domain: int) -> None:
    # the parent died before the child could ask for PR_SET_PDEATHSIG: the child must not run on
    env = child_env({"LCE_CAR_PARENT_PID": "1"})
    done = subprocess.run([sys.executable, "-m", "lce_car_ros.nodes.light_source"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0 and "Traceback" not in done.stderr
