"""Soak: a long recorded twin run; resident memory, bag completeness and exact message counts.

Runs ``lce-car sim --duration T --bag DIR --quiet --json`` (T = 10,000 τ by default) as a
child process, samples VmRSS from /proc/<pid>/status of the sim and every descendant process
(``--processes``: the three node processes too) every ``--sample-s`` wall seconds, then checks
the bag: complete (footer, summary, metadata.yaml), per-topic counts in the MCAP statistics and
in metadata.yaml equal to the exact counts the lockstep gives, and the wheel steps k = 0..N each
exactly once. Prints the memory growth of each process after the warm-up (peak of the samples
after ``--warmup-s`` wall seconds against their first one) and the counts.

    PYTHONPATH=. .venv/bin/python benchmarks/soak.py [--duration 10000] [--processes] [--keep]

``--no-record --wall-s W`` (issue 11, item 7: ``--duration 1e6 --no-record``) records nothing and
stops the sim with SIGINT after W wall seconds; it prints each process's RSS slope after the
warm-up (least squares, MB per hour) and judges it against ``--max-slope`` (1 MB/h):

    PYTHONPATH=. .venv/bin/python benchmarks/soak.py --duration 1e6 --no-record --wall-s 600

With ``--no-record`` the sim prints its status lines (``t = … τ``, every 2 s) and the soak reads
them: the monitor's ring of ``SUMMARY_ROWS`` (2^18) exchanges has wrapped at the first line with
t ≥ 2^18·Δ, and from then on the slope is taken (issue 20, item 11: the ring filling is ~17 MB
of growth that is not a leak). Full, the ring drops its older half, and again every 2^17
exchanges; between two trims the rows kept grow from 2^17 to 2^18, and with them what each status
line computes over them; at a trim they halve. RSS is a sawtooth with that period (docs/faults.md,
"Soak"), and a least-squares slope depends on where the window ends in it. The slopes of
the lowest RSS at each trim and of the highest before it do not. ``--after-wrap-s S`` stops the
sim S wall seconds after the wrap (``--wall-s`` stays a cap). It prints the wrap's wall time,
each process's slope after the wrap and in the two halves of that window (does it level off?),
the trim slopes, and the load average (1 min) seen over the run:

    PYTHONPATH=. .venv/bin/python benchmarks/soak.py --duration 1e6 --no-record --after-wrap-s 3600 \
        --wall-s 4800 [--processes]

It also prints where the sim imports ``lce_car_ros`` from (a frozen copy: run the script from
``git worktree add --detach DIR`` with ``PYTHONPATH=DIR``, and the sim and its node processes,
which get the same ``PYTHONPATH`` and working directory, import from DIR).

``--no-record --in-process --wall-s W`` runs the same twin (composed, configured as ``lce-car sim``
configures it) in this process instead, and splits the RSS slope: glibc's heap in use and free
inside it (``mallinfo2``), Python's allocated blocks, and the twin's Python containers that grew
after the warm-up; ``--malloc-trim`` calls ``malloc_trim(0)`` at every sample (issue 11, item 7:
docs/faults.md, "Not fixed"):

    PYTHONPATH=. .venv/bin/python benchmarks/soak.py --no-record --in-process --wall-s 400 --warmup-s 120

Exit status 0: every process grew < ``--max-growth`` (10 %) and the bag is complete with exact
counts (with ``--no-record``: every slope < ``--max-slope``); 1 otherwise. Loopback only, in
its own ROS domain (``--domain``, default 101; the test
suite uses 10..99). The bag goes to a new temporary directory, removed at the end unless
``--keep`` (it is about 1 GB at 10,000 τ).
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import gc
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import yaml
from mcap.reader import make_reader

from lce_car_ros.bag.cdr import float64_array
from lce_car_ros.nodes.sim import SUMMARY_ROWS
from test.faults.helpers import REPO, WHEEL_STEP, cmdline, descendants, expected_counts, rss_kib


def _role(pid: int, root: int) -> str:
    text = cmdline(pid)
    for name in ("light_source", "lce_engine", "vehicle_odometry"):
        if f"lce_car_ros.nodes.{name}" in text:
            return name
    return "sim" if pid == root else text[:40]


def sample_memory(child: subprocess.Popen[bytes], every_s: float) -> dict[int, list[tuple[float, int]]]:
    """VmRSS [KiB] of the child and its descendants every ``every_s`` s until it exits."""
    start = time.monotonic()
    samples: dict[int, list[tuple[float, int]]] = {}
    roles: dict[int, str] = {}
    loads: list[float] = []
    sample_memory.loads = loads  # type: ignore[attr-defined]
    while child.poll() is None:
        now = time.monotonic() - start
        loads.append(os.getloadavg()[0])
        for pid in descendants(child.pid):
            rss = rss_kib(pid)
            if rss is not None:
                samples.setdefault(pid, []).append((now, rss))
                roles.setdefault(pid, _role(pid, child.pid))
        time.sleep(every_s)
    sample_memory.roles = roles  # type: ignore[attr-defined]
    return samples


class StderrProgress:
    """Reads the sim's stderr in a thread: the status lines' sim time, the wall time at which the
    monitor's ring wrapped (the first line with t ≥ ``wrap_tau``), the other lines (the last 200).
    With ``after_wrap_s`` > 0 it calls ``on_stop`` that many wall seconds after the wrap."""

    def __init__(self, child: subprocess.Popen[bytes], started: float, wrap_tau: float, after_wrap_s: float) -> None:
        self.child, self.started, self.wrap_tau, self.after_wrap_s = child, started, wrap_tau, after_wrap_s
        self.wrapped_at: float | None = None
        self.last_tau = 0.0
        self.other: collections.deque[str] = collections.deque(maxlen=200)
        self.lines: list[tuple[float, float]] = []  # (wall s, τ) of every status line
        self.on_stop: Callable[[], None] | None = None
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        assert self.child.stderr is not None
        for raw in self.child.stderr:
            line = raw.decode(errors="replace")
            m = STATUS.match(line)
            if m is None:
                self.other.append(line)
                continue
            self.last_tau = float(m.group(1))
            now = time.monotonic() - self.started
            self.lines.append((now, self.last_tau))
            if self.wrapped_at is None and self.last_tau >= self.wrap_tau:
                self.wrapped_at = now
                print(f"soak: the ring wrapped by wall {now:.0f} s (t = {self.last_tau:.1f} τ); "
                      f"load average {os.getloadavg()[0]:.2f}", flush=True)
            if (self.wrapped_at is not None and self.after_wrap_s > 0 and now >= self.wrapped_at + self.after_wrap_s
                    and self.on_stop is not None):
                self.on_stop()


def trim_walls(lines: list[tuple[float, float]], wrap_tau: float) -> list[float]:
    """Wall s of each trim of the monitor's ring: full at 2^18 rows (``wrap_tau``) it drops its
    older half, and so again every 2^17 exchanges (``wrap_tau / 2``): the first status line at or
    past each trim's sim time (status lines come every 2 s)."""
    out: list[float] = []
    j = 0
    for wall, tau in lines:
        if tau >= wrap_tau * (1 + j / 2):
            out.append(wall)
            while tau >= wrap_tau * (1 + j / 2):
                j += 1
    return out


def trim_slopes(series: list[tuple[float, int]], trims: list[float]) -> tuple[float | None, float | None]:
    """Slopes [MB/h] of the lowest RSS around each trim (±10 s) and of the highest in the 30 s
    before it: what the sawtooth between trims leaves as a trend, free of the phase of the
    window's ends."""
    lows, highs = [], []
    for w in trims:
        near = [rss for t, rss in series if w - 10 <= t <= w + 10]
        before = [rss for t, rss in series if w - 30 <= t <= w + 2]
        if near and before:
            lows.append((w, min(near)))
            highs.append((w, max(before)))
    return slope_mb_per_hour(lows, 0.0), slope_mb_per_hour(highs, 0.0)


STATUS = re.compile(r"^t = \s*([0-9.eE+-]+) τ")


def growth(series: list[tuple[float, int]], warmup_s: float) -> tuple[int, int, int, float] | None:
    """(baseline, peak, final) KiB after the warm-up and the relative growth peak/baseline − 1."""
    after = [rss for t, rss in series if t >= warmup_s]
    if len(after) < 2:
        return None
    base, peak = after[0], max(after)
    return base, peak, after[-1], peak / base - 1.0


def slope_mb_per_hour(series: list[tuple[float, int]], warmup_s: float) -> float | None:
    """Least-squares slope of VmRSS after the warm-up, in MB (10^6 bytes) per hour of wall time."""
    after = [(t, rss * 1024 / 1e6) for t, rss in series if t >= warmup_s]
    if len(after) < 3:
        return None
    n = len(after)
    mt = sum(t for t, _ in after) / n
    mr = sum(r for _, r in after) / n
    var = sum((t - mt) ** 2 for t, _ in after)
    return 3600.0 * sum((t - mt) * (r - mr) for t, r in after) / var if var > 0 else None


def check_bag(bag: Path, expected: dict[str, int]) -> list[str]:
    """Problems found in the bag (empty: complete, counts exact, wheel steps 0..N once each)."""
    problems = []
    metadata = bag / "metadata.yaml"
    mcaps = sorted(bag.glob("*.mcap"))
    if not metadata.exists():
        problems.append("metadata.yaml missing (bag not closed)")
    if len(mcaps) != 1:
        return [*problems, f"expected one .mcap, found {len(mcaps)}"]
    with mcaps[0].open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            return [*problems, "no MCAP summary/statistics (bag not closed)"]
        channels = {cid: ch.topic for cid, ch in summary.channels.items()}
        stats = {channels[cid]: n for cid, n in summary.statistics.channel_message_counts.items()}
        ks = []
        for _schema, _channel, message in reader.iter_messages(topics=[WHEEL_STEP]):
            values = float64_array(message.data)
            ks.append(-1 if values is None else int(values[0]))
    got = {t: stats.get(t, 0) for t in expected}
    for topic, n in expected.items():
        if got[topic] != n:
            problems.append(f"{topic}: {got[topic]} messages in the MCAP statistics, expected {n}")
    extra = set(stats) - set(expected)
    if any(stats[t] for t in extra):
        problems.append(f"unexpected topics with messages: {sorted(t for t in extra if stats[t])}")
    if metadata.exists():
        info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
        meta = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
        for topic, n in expected.items():
            if meta.get(topic) != n:
                problems.append(f"{topic}: {meta.get(topic)} in metadata.yaml, expected {n}")
    n_steps = expected[WHEEL_STEP]
    if sorted(ks) != list(range(n_steps)):
        missing = sorted(set(range(n_steps)) - set(ks))
        problems.append(f"wheel steps not exactly 0..{n_steps - 1}: {len(ks)} found, missing {missing[:10]}")
    return problems


class _MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
                                                 "uordblks", "fordblks", "keepcost")]


def _containers() -> dict[str, int]:
    """len() of every list, dict, set, deque held in an attribute of a live lce_car_ros object."""
    out = {}
    for obj in gc.get_objects():
        if not str(getattr(type(obj), "__module__", "")).startswith("lce_car_ros"):
            continue
        for name, value in getattr(obj, "__dict__", {}).items():
            if isinstance(value, (list, dict, set, collections.deque)):
                out[f"{type(obj).__qualname__}.{name} @{id(obj):x}"] = len(value)
    return out


def in_process(args: argparse.Namespace) -> int:
    """The composed --no-record twin in this process; RSS against glibc's heap and Python's blocks."""
    os.environ.update({"ROS_DOMAIN_ID": str(args.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    from lce_car_ros.core.errors import LceCarError  # noqa: PLC0415 - the twin only in this mode
    from lce_car_ros.core.schema import Parameters  # noqa: PLC0415
    from lce_car_ros.nodes.sim import SimConfig, run_twin  # noqa: PLC0415

    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = _MallInfo2
    start = time.monotonic()
    rows: list[tuple[float, int, int, int, int, int]] = []  # t, k, rss KiB, in use B, free B, Python blocks
    state: dict[str, object] = {"next": 0.0, "warm": None}

    def sample(nodes: dict[object, object], _result: object) -> None:
        now = time.monotonic() - start
        if now < float(state["next"]):  # type: ignore[arg-type]
            return
        state["next"] = now + args.sample_s
        if args.malloc_trim:
            libc.malloc_trim(0)
        info = libc.mallinfo2()
        k = max(int(getattr(n, "next_k", 0)) for n in nodes.values())
        rows.append((now, k, rss_kib(os.getpid()) or 0, info.uordblks, info.fordblks, sys.getallocatedblocks()))
        if state["warm"] is None and now >= args.warmup_s:
            state["warm"] = (k, _containers())
        if args.wall_s > 0 and now >= args.wall_s and "end" not in state:
            state["end"] = _containers()  # before the nodes are destroyed
            os.kill(os.getpid(), signal.SIGINT)

    config = SimConfig(parameters=Parameters(), duration=args.duration, exchange_dt=args.exchange_dt,
                       keep_arrays=False, summary_rows=SUMMARY_ROWS, quiet=True)
    try:
        result = run_twin(config, during=sample)
    except LceCarError as exc:  # another twin on this domain, say
        print(f"soak: error: {exc}", file=sys.stderr)
        return 2
    print(f"exchanges {result.exchanges} in {time.monotonic() - start:.0f} s"
          + ("; malloc_trim(0) at every sample" if args.malloc_trim else ""))
    after = [r for r in rows if r[0] >= args.warmup_s]
    if len(after) < 3:
        print("no samples after the warm-up")
        return 1
    t0, k0, *first = after[0]
    t1, k1, *last = after[-1]
    print(f"after the warm-up ({args.warmup_s:g} s): {t1 - t0:.0f} s, {k1 - k0} exchanges")
    ok = True
    for i, name in enumerate(("RSS", "glibc heap in use", "glibc heap free")):
        to_kib = 1 if i == 0 else 1 / 1024  # RSS is in KiB, mallinfo2 in bytes
        series = [(r[0], round(r[2 + i] * to_kib)) for r in after]
        slope = slope_mb_per_hour(series, 0.0)
        per_k = (series[-1][1] - series[0][1]) * 1024 / max(1, k1 - k0)
        print(f"  {name:18s} {series[0][1] * 1024 / 1e6:9.2f} -> {series[-1][1] * 1024 / 1e6:9.2f} MB   "
              f"slope {slope or 0.0:8.2f} MB/h   {per_k:6.2f} B per exchange")
        if i == 0:
            ok = slope is not None and slope < args.max_slope
    print(f"  {'Python blocks':18s} {first[3]} -> {last[3]} ({last[3] - first[3]:+d})")
    warm = state["warm"]
    if isinstance(warm, tuple):
        before, end = warm[1], state.get("end")
        now = end if isinstance(end, dict) else _containers()
        grew = {key: (before.get(key), n) for key, n in sorted(now.items()) if n != before.get(key)}
        print("  containers that changed: " + ("; ".join(f"{key} {a} -> {b}" for key, (a, b) in grew.items())
                                               or "none"))
    print(f"\nsoak: {'PASS' if ok else 'FAIL'} (in-process; RSS slope goal < {args.max_slope:g} MB/h)")
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10_000.0, help="sim time in τ (default 10000)")
    ap.add_argument("--exchange-dt", type=float, default=0.05)
    ap.add_argument("--processes", action="store_true", help="three node processes instead of composed")
    ap.add_argument("--sample-s", type=float, default=2.0, help="wall seconds between memory samples")
    ap.add_argument("--warmup-s", type=float, default=60.0, help="wall seconds of warm-up (not judged)")
    ap.add_argument("--max-growth", type=float, default=0.10, help="allowed relative RSS growth (default 0.10)")
    ap.add_argument("--domain", type=int, default=101, help="ROS_DOMAIN_ID (default 101)")
    ap.add_argument("--keep", action="store_true", help="keep the bag")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON to this new file")
    ap.add_argument("--no-record", action="store_true", help="run without a bag; judge the RSS slope")
    ap.add_argument("--wall-s", type=float, default=0.0, help="SIGINT the sim after this many wall s (0: never)")
    ap.add_argument("--after-wrap-s", type=float, default=0.0, help="with --no-record: SIGINT the sim this many "
                    "wall s after the monitor's ring wrapped (0: never)")
    ap.add_argument("--max-slope", type=float, default=1.0, help="allowed RSS slope, MB/hour (with --no-record)")
    ap.add_argument("--in-process", action="store_true", help="with --no-record: the twin in this process, the RSS "
                    "split into glibc heap in use / free, Python blocks and containers")
    ap.add_argument("--malloc-trim", action="store_true", help="with --in-process: malloc_trim(0) at every sample")
    args = ap.parse_args()
    if args.in_process:
        if not args.no_record:
            print("soak: error: --in-process needs --no-record", file=sys.stderr)
            return 2
        return in_process(args)
    if args.json and Path(args.json).exists():
        print(f"soak: error: {args.json}: already exists; refusing to overwrite it", file=sys.stderr)
        return 2

    workdir = Path(tempfile.mkdtemp(prefix="lce_soak_"))
    bag = workdir / "bag"
    env = {**os.environ, "PYTHONPATH": str(REPO), "ROS_DOMAIN_ID": str(args.domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    cmd = [sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", repr(args.duration),
           "--exchange-dt", repr(args.exchange_dt), *([] if args.no_record else ["--quiet"]), "--json",
           *(["--no-record"] if args.no_record else ["--bag", str(bag)])]
    if args.processes:
        cmd.append("--processes")
    print("soak: " + " ".join(cmd[2:]), flush=True)
    where = subprocess.run([sys.executable, "-c", "import lce_car_ros; print(lce_car_ros.__file__)"], cwd=REPO,
                           env=env, capture_output=True, text=True, check=False).stdout.strip()
    print(f"soak: lce_car_ros imported from {where} (PYTHONPATH={REPO}, cwd {REPO}); "
          f"{os.cpu_count()} CPUs, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    started = time.monotonic()
    child = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    wrap_tau = SUMMARY_ROWS * args.exchange_dt
    progress = StderrProgress(child, started, wrap_tau, args.after_wrap_s if args.no_record else 0.0)

    def interrupt() -> None:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)

    progress.on_stop = interrupt
    if args.wall_s > 0:
        stopper = threading.Timer(args.wall_s, interrupt)
        stopper.daemon = True
        stopper.start()
    samples = sample_memory(child, args.sample_s)
    out = child.stdout.read() if child.stdout is not None else b""
    child.wait()
    progress.thread.join(timeout=10)
    err = "".join(progress.other).encode()
    wall = time.monotonic() - started
    roles: dict[int, str] = getattr(sample_memory, "roles", {})
    ok = child.returncode == 0
    print(f"sim exit status {child.returncode}, wall {wall:.1f} s")
    if not ok:
        print(err.decode(errors="replace")[-2000:])
    summary = json.loads(out.decode()) if ok and out.strip() else {}
    if summary:
        print(f"exchanges {summary['exchanges']}, {summary['tau_per_wall_s']:.1f} τ/s, pattern {summary['pattern']}, "
              f"v̄ {summary['mean_speed']:.6g}")
    results: dict[str, object] = {"command": " ".join(cmd[2:]), "wall_s": wall, "exit": child.returncode,
                                  "summary": summary, "memory": [], "bag_problems": [], "imported_from": where,
                                  "series": {f"{roles.get(pid, '?')} {pid}": v for pid, v in samples.items()},
                                  "status_lines": progress.lines}
    loads: list[float] = list(getattr(sample_memory, "loads", []))
    if loads:
        print(f"load average (1 min) over the run: min {min(loads):.2f}, mean {sum(loads) / len(loads):.2f}, "
              f"max {max(loads):.2f} ({os.cpu_count()} CPUs)")
        results["load_1min"] = {"min": min(loads), "mean": sum(loads) / len(loads), "max": max(loads)}
    if args.no_record:
        wrapped = progress.wrapped_at
        if wrapped is None:
            last = progress.last_tau
            print(f"the ring ({SUMMARY_ROWS} exchanges, t = {wrap_tau:g} τ) did not wrap: last status line "
                  f"t = {last:g} τ; slopes after the warm-up only, not the goal's window")
        else:
            print(f"the ring ({SUMMARY_ROWS} exchanges) wrapped at wall {wrapped:.0f} s (first status line with "
                  f"t ≥ {wrap_tau:g} τ); {wall - wrapped:.0f} wall s after it, to t = {progress.last_tau:.0f} τ")
            results["wrapped_at_wall_s"] = wrapped
            results["wall_s_after_wrap"] = wall - wrapped
            trims = trim_walls(progress.lines, wrap_tau)
            results["trims_wall_s"] = trims
            print(f"the ring was trimmed {len(trims)} times (the first at the wrap, then every {SUMMARY_ROWS // 2} "
                  "exchanges)")
            print("\nresident memory after the wrap (slope: least squares over the samples after it; "
                  "first and second half of that window; the lowest RSS at each trim and the highest before it)")
            print(f"{'process':18s} {'pid':>7s} {'samples':>7s} {'at wrap':>11s} {'final':>10s} "
                  f"{'slope MB/h':>11s} {'1st half':>9s} {'2nd half':>9s} {'at trims':>9s} {'pre-trim':>9s}")
            for pid, series in sorted(samples.items()):
                after = [(t, rss) for t, rss in series if t >= wrapped]
                slope = slope_mb_per_hour(after, 0.0)
                if slope is None:
                    continue
                mid = after[0][0] + (after[-1][0] - after[0][0]) / 2
                halves = [slope_mb_per_hour([x for x in after if x[0] < mid], 0.0),
                          slope_mb_per_hour([x for x in after if x[0] >= mid], 0.0)]
                good = slope < args.max_slope
                results.setdefault("after_wrap", []).append(  # type: ignore[attr-defined]
                    {"process": roles.get(pid, "?"), "pid": pid, "samples": len(after), "at_wrap_kib": after[0][1],
                     "final_kib": after[-1][1], "slope_mb_per_hour": slope, "halves_mb_per_hour": halves})
                by_trim = trim_slopes(after, trims)
                results["after_wrap"][-1]["trim_slopes_mb_per_hour"] = by_trim  # type: ignore[index]
                shown = " ".join(f"{h:9.2f}" if h is not None else f"{'-':>9s}" for h in (*halves, *by_trim))
                print(f"{roles.get(pid, '?'):18s} {pid:7d} {len(after):7d} {after[0][1] / 1024:7.1f} MiB "
                      f"{after[-1][1] / 1024:6.1f} MiB {slope:11.2f} {shown}{'' if good else '  <-- over the goal'}")
                ok = ok and good
    print(f"\nresident memory (VmRSS; warm-up {args.warmup_s:g} s, then peak vs first sample after it)")
    print(f"{'process':18s} {'pid':>7s} {'samples':>7s} {'at warm-up end':>15s} {'peak':>10s} {'final':>10s} "
          f"{'growth':>8s} {'slope MB/h':>11s}")
    for pid, series in sorted(samples.items()):
        g = growth(series, args.warmup_s)
        if g is None:
            continue
        base, peak, final, rel = g
        slope = slope_mb_per_hour(series, args.warmup_s)
        results["memory"].append({"process": roles.get(pid, "?"), "pid": pid, "samples": len(series),  # type: ignore[attr-defined]
                                  "baseline_kib": base, "peak_kib": peak, "final_kib": final, "growth": rel,
                                  "slope_mb_per_hour": slope})
        good = (args.no_record and progress.wrapped_at is not None) or (
            (slope is not None and slope < args.max_slope) if args.no_record else rel < args.max_growth)
        flag = "" if good else "  <-- over the limit"
        shown = f"{slope:11.2f}" if slope is not None else f"{'-':>11s}"
        print(f"{roles.get(pid, '?'):18s} {pid:7d} {len(series):7d} {base / 1024:12.1f} MiB {peak / 1024:6.1f} MiB "
              f"{final / 1024:6.1f} MiB {100 * rel:7.2f} % {shown}{flag}")
        ok = ok and good
    if not results["memory"]:
        print("no process lived past the warm-up: growth not measured")
        ok = False
    n = round(args.duration / args.exchange_dt)
    expected = expected_counts(n, exchange_dt=args.exchange_dt)
    if args.no_record:
        print(f"\nsoak: {'PASS' if ok else 'FAIL'} (no bag; RSS slope goal < {args.max_slope:g} MB/h)")
        if args.json:
            Path(args.json).write_text(json.dumps(results, indent=2, sort_keys=True))
        shutil.rmtree(workdir, ignore_errors=True)
        return 0 if ok else 1
    problems = check_bag(bag, expected) if bag.exists() else ["no bag written"]
    results["bag_problems"] = problems
    results["expected_counts"] = expected
    print(f"\nbag {bag}: {'complete, counts exact' if not problems else 'PROBLEMS'}")
    for topic, count in expected.items():
        print(f"  {topic:34s} expected {count}")
    for p in problems:
        print(f"  problem: {p}")
    ok = ok and not problems
    if bag.exists():
        size = sum(p.stat().st_size for p in bag.iterdir())
        print(f"  size {size / 2**20:.1f} MiB")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, sort_keys=True))
    if not args.keep:
        shutil.rmtree(workdir, ignore_errors=True)
    print(f"\nsoak: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
