"""How long `lce-car sim` takes from SIGINT/SIGTERM to exit, in every mode (issue 11's 2 s goal).

Run:  .venv/bin/python benchmarks/bench_stop.py [--runs N]

The tests (test/faults/test_signals.py, test/foxglove/test_cli.py) bound only a hang (15 s):
a wall time asserted in a test is a speed claim that fails on a loaded machine though nothing
is wrong (issue 20). The speed is this figure. Each mode starts ``sim --duration 0 --json`` at
rtf 0 (as fast as possible) in a temporary directory, waits for its first status line (the
twin has run ~2 s), sends the signal and times the exit. Printed per mode: median and max over
the runs, with the machine's 1-minute load average first. Exit status 0 when every run of
every mode stopped within the goal (2 s), 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GOAL_S = 2.0
MODES: dict[str, tuple[tuple[str, ...], signal.Signals]] = {
    "composed-no-record-SIGINT": (("--no-record",), signal.SIGINT),
    "composed-record-SIGTERM": (("--bag", "bag"), signal.SIGTERM),
    "processes-no-record-SIGTERM": (("--processes", "--no-record"), signal.SIGTERM),
    "processes-record-SIGINT": (("--processes", "--bag", "bag"), signal.SIGINT),
    "composed-paced-record-SIGINT": (("--rtf", "5", "--bag", "bag"), signal.SIGINT),
    "live-view-composed-SIGINT": (("--no-record", "--foxglove", "FREE"), signal.SIGINT),
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def stop_time(args: tuple[str, ...], sig: signal.Signals) -> float:
    """Seconds from ``sig`` to the exit of one sim run (inf when it did not exit in 60 s)."""
    if "FREE" in args:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = str(probe.getsockname()[1])
        args = tuple(port if a == "FREE" else a for a in args)
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--json",
                                 *args], cwd=tmp, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        try:
            assert proc.stderr is not None
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                line = proc.stderr.readline()
                if not line or "v̄ so far" in line:
                    break
            sent = time.monotonic()
            proc.send_signal(sig)
            try:
                proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                return float("inf")
            return time.monotonic() - sent
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="runs per mode (default 3)")
    ns = parser.parse_args()
    print(f"load average (1 min) {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs; goal {GOAL_S:g} s")
    ok = True
    for name, (args, sig) in MODES.items():
        times = [stop_time(args, sig) for _ in range(ns.runs)]
        worst = max(times)
        ok &= worst <= GOAL_S
        print(f"{name:<32} median {statistics.median(times):6.2f} s  max {worst:6.2f} s  ({ns.runs} runs)"
              + ("" if worst <= GOAL_S else "  OVER THE GOAL"), flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
