"""Throughput of the batch engine against a plain C loop of the same scheme, same cases, same machine.

Builds ``benchmarks/c/rk4_loop.c`` (the single-case C version of ``rk4_kernel``; read, not
edited) with ``cc -O2 -ffp-contract=off``, then for the same ``--cases`` parameter sets:

* C: ``nproc`` processes at once, each running its share of the cases one after another
  (all cores used); throughput = total RK4 steps / wall time;
* batch: :func:`lce_car_ros.core.batch.run_batch` with numba threads on all cores.

Prints steps/s in all and per core for both, their ratio (goal: batch within 1.5x of C per
core), and whether the final states agree bit for bit. Timings are best of ``--reps``.

Usage: .venv/bin/python benchmarks/bench_batch.py [--cases N] [--t-end T] [--dt DT] [--reps R]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from lce_car_ros.core import batch  # noqa: E402
from lce_car_ros.core.model import pack  # noqa: E402
from lce_car_ros.core.schema import Parameters  # noqa: E402
from lce_car_ros.core.solvers.base import RunSettings  # noqa: E402


def build_c(workdir: Path) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise SystemExit("bench_batch: no C compiler (cc, gcc or clang) on PATH")
    exe = workdir / "rk4_loop"
    src = REPO / "benchmarks" / "c" / "rk4_loop.c"
    subprocess.run([cc, "-O2", "-ffp-contract=off", "-o", str(exe), str(src), "-lm"], check=True)
    return exe


def cases(count: int) -> list[Parameters]:
    base = Parameters()
    t0s = np.linspace(0.6, 1.4, count)
    return [base.replace(limit_temperature=float(t)) for t in t0s]


def c_args(exe: Path, p: Parameters, settings: RunSettings) -> list[str]:
    n_steps, every = batch.step_count(settings)
    v = pack(p)
    values = [*v[:8], p.tube_count, v[9], p.initial_angle, p.initial_angular_velocity, settings.dt]
    text = [repr(float(x)) if i != 8 else str(int(x)) for i, x in enumerate(values)]
    return [str(exe), "1", *text, str(n_steps), str(every)]


def run_c(exe: Path, ps: list[Parameters], settings: RunSettings, workers: int) -> tuple[float, list[dict[str, str]]]:
    """All cases on ``workers`` concurrent processes (a shell loop each); wall time and outputs."""
    shares: list[list[int]] = [list(range(i, len(ps), workers)) for i in range(workers)]
    with tempfile.TemporaryDirectory() as tmp:
        scripts = []
        for w, share in enumerate(shares):
            lines = [" ".join(c_args(exe, ps[i], settings)) + f" > {tmp}/out_{i}.txt" for i in share]
            script = Path(tmp) / f"w{w}.sh"
            script.write_text("set -e\n" + "\n".join(lines) + "\n")
            scripts.append(script)
        started = time.perf_counter()
        procs = [subprocess.Popen(["sh", str(s)]) for s in scripts]
        for proc in procs:
            if proc.wait() != 0:
                raise SystemExit("bench_batch: the C loop failed")
        wall = time.perf_counter() - started
        outs = []
        for i in range(len(ps)):
            kv = dict(line.split("=", 1) for line in (Path(tmp) / f"out_{i}.txt").read_text().split())
            outs.append(kv)
    return wall, outs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--t-end", type=float, default=600.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    if args.cases < 1 or args.reps < 1 or not (args.t_end > 0 and args.dt > 0):
        print("bench_batch: --cases and --reps must be >= 1, --t-end and --dt > 0", file=sys.stderr)
        return 2
    cores = numba.get_num_threads()
    settings = RunSettings(t_end=args.t_end, dt=args.dt, sample_dt=10 * args.dt)
    ps = cases(args.cases)
    n_steps, _ = batch.step_count(settings)
    total = n_steps * len(ps)

    batch.run_batch(ps[:1], RunSettings(t_end=1.0, dt=args.dt, sample_dt=10 * args.dt))  # compile / load
    best_batch = math.inf
    kept: dict[int, object] = {}
    for _ in range(args.reps):
        started = time.perf_counter()
        _, kept, _ = batch.run_batch(ps, settings, keep=lambda _i: True)
        best_batch = min(best_batch, time.perf_counter() - started)

    with tempfile.TemporaryDirectory() as tmp:
        exe = build_c(Path(tmp))
        best_c = math.inf
        outs: list[dict[str, str]] = []
        for _ in range(args.reps):
            wall, outs = run_c(exe, ps, settings, cores)
            best_c = min(best_c, wall)

    same = 0
    for i, out in enumerate(outs):
        final = kept[i].samples[-1]  # type: ignore[attr-defined]
        c_final = [float(out[k]) for k in ("t", "theta", "omega", "w_drive", "w_damping", "w_rolling")]
        same += all(a == b for a, b in zip(final[:6], c_final, strict=True))
    batch_rate = total / best_batch
    c_rate = total / best_c
    print(f"machine: {os.cpu_count()} CPUs, numba threads {cores}, threading layer {numba.threading_layer()}")
    print(f"cases={len(ps)} steps_per_case={n_steps} dt={args.dt:g} t_end={args.t_end:g} reps={args.reps}")
    print(f"batch_steps_per_s={batch_rate:.4g} per_core={batch_rate / cores:.4g} (best {best_batch:.3f} s)")
    print(f"c_steps_per_s={c_rate:.4g} per_core={c_rate / cores:.4g} (best {best_c:.3f} s, {cores} processes)")
    ratio = c_rate / batch_rate
    print(f"c_over_batch_per_core={ratio:.3f} (goal <= 1.5: {'met' if ratio <= 1.5 else 'NOT met'})")
    print(f"final_state_bitwise_equal={same}/{len(ps)}")
    print("note: C runs include one process start per case (~1 ms each)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
