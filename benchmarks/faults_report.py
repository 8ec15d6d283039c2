"""Runs each fault of the fault suite N times and prints the table of docs/faults.md.

    PYTHONPATH=. .venv/bin/python benchmarks/faults_report.py [--runs 5] [--only sim,recorder,node,load,observer]

Faults: the recording ``sim`` and the standalone recorder killed with SIGINT, SIGTERM and
SIGKILL at a random point (seeded, printed); one node of a three-process twin SIGKILLed at a
random exchange, then started again; the twin recorded with both cores kept busy; a standalone
recorder SIGKILLed beside a paced ``sim --rtf 5`` (``observer``: the twin's rate before and
after, the figure test/faults/test_observer_kill.py no longer asserts; not in the default set).
The SIGKILL rows give the lost window and the steps lost more than 1 s before the kill, the
figures test/faults/test_recorder_kill.py no longer asserts (issue 20: a wall time in a test is
a speed claim). Loopback
only; run i uses ROS_DOMAIN_ID 1 + i mod 9 (the tests use 10..99, the soak 101), so a killed
run's lingering DDS participants never meet the next run. Prints one row per fault and the
seeds; ``--json FILE`` also writes every outcome.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "1")

from test.faults.scenarios import kill_node, kill_observer, kill_recorder, kill_sim

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
_run = 0


def _domain() -> None:
    global _run  # noqa: PLW0603
    os.environ["ROS_DOMAIN_ID"] = str(1 + _run % 9)
    _run += 1


def _kill_rows(kind: str, runs: int, seed0: int, outcomes: list[dict[str, object]]) -> list[str]:
    fn = kill_sim if kind == "sim" else kill_recorder
    rows = []
    for sig in SIGNALS:
        got = []
        for i in range(runs):
            _domain()
            seed = seed0 + i
            with tempfile.TemporaryDirectory(prefix="lce_fault_") as tmp:
                out = fn(Path(tmp), sig, seed)
            got.append(out)
            outcomes.append({"seed": seed, **dataclasses.asdict(out)})
            print(f"  {kind} {sig.name} seed {seed}: {out.bag_steps} steps in the bag, lost {out.lost}, "
                  f"validated {out.validated}", file=sys.stderr, flush=True)
        complete = sum(o.complete for o in got)
        rows.append(
            f"| {'`sim` (composed, recording)' if kind == 'sim' else 'standalone recorder'} | {sig.name} | {runs} | "
            f"{statistics.median(o.kill_after_s for o in got):.2f} s | "
            f"{statistics.median(o.seen_before_kill for o in got):.0f} | "
            f"{complete}/{runs} complete, {sum(o.repaired for o in got)}/{runs} repaired | "
            f"{max(o.lost for o in got)} (max), {max(o.lost_window_s for o in got):.2f} s (max) | "
            f"{max(o.lost_older_than_1s for o in got)} | "
            f"{sum(not o.gaps for o in got)}/{runs} | {sum(bool(o.validated) for o in got)}/{runs} |")
    return rows


def _node_rows(runs: int, seed0: int, outcomes: list[dict[str, object]]) -> list[str]:
    rows = []
    for victim in ("light_source", "lce_engine", "vehicle_odometry"):
        got = []
        for i in range(runs):
            _domain()
            seed = seed0 + i
            with tempfile.TemporaryDirectory(prefix="lce_fault_") as tmp:
                out = kill_node(Path(tmp), victim, seed)
            got.append(out)
            outcomes.append({"seed": seed, **dataclasses.asdict(out)})
            print(f"  node {victim} seed {seed}: detected {out.detected_s}, resumed to {out.k_after_restart}, "
                  f"problems {out.problems}", file=sys.stderr, flush=True)
        latencies = [v for o in got for v in o.detected_s.values()]
        detected = sum(len(o.detected_s) == 2 for o in got)
        dup = [sum(o.duplicates.values()) for o in got]
        rows.append(
            f"| {victim} | SIGKILL | {runs} | {statistics.median(o.k_at_kill for o in got):.0f} | "
            f"{max(o.k_later - o.k_at_kill for o in got)} | "
            f"{detected}/{runs}, {max(latencies) if latencies else float('nan'):.2f} s (max) | "
            f"{sum(all(o.logged.values()) for o in got)}/{runs} | "
            f"{sum(o.k_after_restart >= o.k_later + 200 for o in got)}/{runs} | "
            f"{sum(o.replica_equal for o in got)}/{runs} | {sum(o.bag_complete and o.validated for o in got)}/{runs} | "
            f"{statistics.median(dup):.0f} |")
    return rows


def _load_row(runs: int, outcomes: list[dict[str, object]]) -> list[str]:
    from test.faults import test_load  # noqa: PLC0415

    same, walls = 0, []
    for _ in range(runs):
        _domain()
        with tempfile.TemporaryDirectory(prefix="lce_fault_") as tmp:
            t = Path(tmp)
            try:
                test_load.test_recorded_data_is_identical_under_load(int(os.environ["ROS_DOMAIN_ID"]), t)
                ok = True
                error = ""
            except AssertionError as exc:
                ok, error = False, str(exc)[:500]
        same += ok
        outcomes.append({"fault": "load", "identical": ok, "error": error})
        print(f"  load: identical {ok} {error}", file=sys.stderr, flush=True)
    del walls
    return [f"| both cores busy (2 busy-loop processes), three-process twin, 20 τ recorded | {runs} | "
            f"{same}/{runs} identical to the unloaded run |"]


def _observer_rows(runs: int, outcomes: list[dict[str, object]]) -> list[str]:
    rows = []
    for _ in range(runs):
        _domain()
        with tempfile.TemporaryDirectory(prefix="lce_fault_") as tmp:
            out = kill_observer(Path(tmp))
        outcomes.append({"fault": "observer", **dataclasses.asdict(out)})
        gone = f"{out.gone_after_s:.1f} s" if out.gone_after_s is not None else "not within 15 s"
        ratio = out.rate_after / out.rate_before if out.rate_before > 0 else float("nan")
        rows.append(f"| {os.getloadavg()[0]:.1f} | {out.rate_before:.1f} | {out.rate_after:.1f} | {ratio:.2f} | "
                    f"{gone} | {out.stop_s:.2f} s, exit {out.exit_code} |")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--only", default="sim,recorder,node,load")
    ap.add_argument("--seed", type=int, default=int(time.time()) % 100_000)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    if args.json and Path(args.json).exists():
        print(f"faults_report: error: {args.json}: already exists; refusing to overwrite it", file=sys.stderr)
        return 2
    only = set(args.only.split(","))
    outcomes: list[dict[str, object]] = []
    started = time.monotonic()
    print(f"faults_report: {args.runs} runs per fault, seeds from {args.seed}")
    if only & {"sim", "recorder"}:
        print("\n| fault | signal | runs | kill after (median) | wheel steps seen before the kill (median) | "
              "bag | lost of those: count, window before the kill | lost > 1 s before the kill | "
              "no gap / duplicate | validates |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for kind in ("sim", "recorder"):
            if kind in only:
                for row in _kill_rows(kind, args.runs, args.seed, outcomes):
                    print(row, flush=True)
    if "node" in only:
        print("\n| node killed | signal | runs | at exchange (median) | steps after the kill (max) | "
              "named on /diagnostics by both survivors, latency | named in both logs | resumed after restart | "
              "whole run bit-equal to uninterrupted | bag valid | messages recorded twice (median) |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for row in _node_rows(args.runs, args.seed, outcomes):
            print(row, flush=True)
    if "load" in only:
        print("\n| load | runs | recorded data |")
        print("|---|---|---|")
        for row in _load_row(args.runs, outcomes):
            print(row, flush=True)
    if "observer" in only:
        print("\n| load (1 min) | τ/s before the kill | τ/s in the 9 s after | after/before (goal ≥ 0.6) | "
              "recorder left the graph after | SIGINT to exit |")
        print("|---|---|---|---|---|---|")
        for row in _observer_rows(args.runs, outcomes):
            print(row, flush=True)
    print(f"\n{time.monotonic() - started:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(outcomes, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
