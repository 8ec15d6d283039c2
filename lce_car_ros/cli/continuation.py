"""``lce-car continue NAME START STOP``: pseudo-arclength continuation of the rolling orbit."""

from __future__ import annotations

import argparse

from lce_car_ros.analysis.critical import resolve_name
from lce_car_ros.cli._common import (
    UsageError,
    add_parameter_options,
    decimal,
    integer,
    output_directory,
    parameters_from,
    print_json,
)
from lce_car_ros.core.continuation import DEFAULT_MAX_POINTS, continue_orbit


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "continue", help="follow the rolling orbit in one parameter: folds, touch points, bistability",
        description="Pseudo-arclength continuation of the rolling limit cycle of NAME from the end of "
        "[START, STOP] where the base case rolls; reports folds, period doublings, the value where the "
        "orbit touches ω = 0, the static branch and the bistable range.",
    )
    p.add_argument("name", metavar="NAME", help="g, T0, alpha, R, beta, delta, k_l, k_s, theta0 or a schema name")
    p.add_argument("start", metavar="START", type=decimal)
    p.add_argument("stop", metavar="STOP", type=decimal)
    add_parameter_options(p)
    p.add_argument("--max-points", type=integer, default=DEFAULT_MAX_POINTS,
                   help=f"at most this many branch points (default {DEFAULT_MAX_POINTS})")
    p.add_argument("--plots", metavar="DIR", help="write the bifurcation diagram into DIR (never overwritten)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    base = parameters_from(args)
    name = resolve_name(args.name, any_parameter=True)
    if not 2 <= args.max_points <= 100_000:
        raise UsageError(f"--max-points: got {args.max_points}; allowed: an integer in [2, 100000]")
    target = None
    if args.plots:
        target = output_directory(args.plots) / f"bifurcation_{name}.png"
        if target.exists():
            raise UsageError(f"{target}: already exists; refusing to overwrite it (choose a new --plots directory)")
    branch = continue_orbit(base, name, args.start, args.stop, max_points=args.max_points)
    if target is not None:
        from lce_car_ros.analysis.bifurcation import plot_branch  # noqa: PLC0415 - matplotlib only when plotting

        plot_branch(branch, target)
    if args.json:
        print_json(branch.as_dict())
        return 0
    c = branch.critical
    print(f"{name}: {len(branch.points)} orbits from {branch.points[0].value:.6g} to {branch.points[-1].value:.6g}; "
          f"{branch.end_reason}")
    for b in branch.bifurcations:
        how = "" if b.end is None else f"; end: {b.end.value}, followed a {b.cycles}-cycle attractor"
        print(f"  {b.kind.value:<6} at {b.value:.6g} (v̄ ≈ {b.mean_speed:.4g}{how})")
    if c is None:
        print("critical value: none in the range")
    else:
        print(f"critical value: {c.kind.value} at {c.value:.6g}" + ("" if c.end is None else f" (end: {c.end.value})"))
    rng = branch.bistable_range
    print(f"bistable range: [{rng[0]:.6g}, {rng[1]:.6g}] (stable rolling orbit and static state coexist)"
          if rng else "bistable range: none")
    if target is not None:
        print(f"diagram: {target}")
    return 0
