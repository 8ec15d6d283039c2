"""``lce-car sweep NAME START STOP COUNT``: v̄ and A against one parameter (Figs. 6–14).

Also holds the options every analysis command shares (run settings, backend, cache, plots).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from lce_car_ros.analysis.pool import ANALYSIS_SETTINGS, Pool
from lce_car_ros.analysis.report import plot_sweep
from lce_car_ros.analysis.sweeps import LIMIT_CYCLE_VALUES, limit_cycle_panel, sweep, sweep_cases
from lce_car_ros.cli._common import (
    UsageError,
    add_parameter_options,
    decimal,
    integer,
    output_directory,
    parameters_from,
    print_json,
)
from lce_car_ros.core import batch
from lce_car_ros.core.solvers.base import RunSettings


def add_run_options(p: argparse.ArgumentParser, *, plots: bool = True) -> None:
    """--t-end, --dt, --workers, --scheduler, --cache, --json, --plots, --no-progress."""
    add_parameter_options(p)
    p.add_argument("--t-end", type=decimal, default=ANALYSIS_SETTINGS.t_end,
                   help=f"rk4 warm-up of every point in τ before its attractor is searched (default "
                        f"{ANALYSIS_SETTINGS.t_end:g}); the reported values are the attractor's")
    p.add_argument("--dt", type=decimal, default=ANALYSIS_SETTINGS.dt,
                   help=f"rk4 step of the warm-up in τ (default {ANALYSIS_SETTINGS.dt:g})")
    p.add_argument("--workers", type=integer, default=os.cpu_count() or 1,
                   help="N: a local pool of N processes (default: one per CPU); 0: this process, numba threads")
    p.add_argument("--scheduler", metavar="ADDR", help="dask.distributed scheduler address (tcp://host:port)")
    p.add_argument("--cache", metavar="DIR", help="cache finished points in DIR; a rerun resumes from it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    if plots:
        p.add_argument("--plots", metavar="DIR", help="write PNG figures into DIR (created; files never overwritten)")


def run_settings(args: argparse.Namespace) -> RunSettings:
    return RunSettings(t_end=args.t_end, dt=args.dt, sample_dt=max(args.dt, min(1.0, args.t_end / 10)))


def make_pool(args: argparse.Namespace) -> Pool:
    if args.workers < 0:
        raise UsageError(f"--workers: got {args.workers}; allowed: an integer >= 0")
    return Pool(workers=args.workers, scheduler=args.scheduler, cache_dir=args.cache, progress=not args.no_progress)


def plots_dir(args: argparse.Namespace) -> Path | None:
    """The --plots directory, created if missing; None without --plots."""
    if not getattr(args, "plots", None):
        return None
    d = Path(args.plots)
    if d.exists() and not d.is_dir():
        raise UsageError(f"--plots {d}: exists and is not a directory")
    output_directory(d)  # one line, not a traceback, when d cannot be made (a file in the way)
    return d


def new_path(directory: Path, name: str) -> Path:
    path = directory / name
    if path.exists():
        raise UsageError(f"{path}: already exists; refusing to overwrite it (choose a new --plots directory)")
    return path


def check_memory(points: int, settings: RunSettings, what: str) -> None:
    batch.check_memory(batch.estimate_bytes(points, settings), what)


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "sweep", help="v̄ and A against one parameter (Figs. 6–14)",
        description="Evaluate COUNT evenly spaced values of NAME in [START, STOP] over the base case.",
    )
    p.add_argument("name", metavar="NAME", help="g, T0, alpha, R, beta, delta, k_l, k_s, theta0 or a schema name")
    p.add_argument("start", metavar="START", type=decimal)
    p.add_argument("stop", metavar="STOP", type=decimal)
    p.add_argument("count", metavar="COUNT", type=integer)
    add_run_options(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    base = parameters_from(args)
    settings = run_settings(args)
    cases = sweep_cases(args.name, args.start, args.stop, args.count, base)  # validates before anything runs
    check_memory(len(cases), settings, "sweep")
    out_dir = plots_dir(args)
    with make_pool(args) as pool:
        result = sweep(args.name, args.start, args.stop, args.count, base, pool.runner(settings, label="sweep"))
        values = [v for v in LIMIT_CYCLE_VALUES.get(result.name, ()) if args.start <= v <= args.stop]
        cycles, absent = (limit_cycle_panel(result.name, values, base, pool.runner(settings, label="limit cycles"))
                          if out_dir is not None and values else ([], []))
    if out_dir is not None:
        plot_sweep(result, new_path(out_dir, f"sweep_{result.name}.png"), cycles, absent)
    if args.json:
        print_json({**result.as_dict(), "t_end": settings.t_end, "dt": settings.dt})
    else:
        print(f"{'value':>12} {'pattern':>16} {'v̄':>10} {'A':>10} {'period':>10} {'converged':>9} {'|λ|max':>8}")
        for v, s in zip(result.values, result.summaries, strict=True):
            print(f"{v:12.6g} {s.pattern.value:>16} {s.mean_speed:10.5g} {s.amplitude:10.4g} {s.period:10.5g} "
                  f"{'yes' if s.converged else 'NO':>9} {s.spectral_radius:8.4g}")
    sys.stdout.flush()
    return 0
