"""``lce-car calibrate``: score the paper's claims over a grid of mass ratio × ball offset."""

from __future__ import annotations

import argparse

from lce_car_ros.analysis.calibration import (
    DEFAULT_MASS_RATIOS,
    DEFAULT_OFFSETS,
    best,
    calibrate,
    check_grid,
    claims_total,
    leave_one_out,
)
from lce_car_ros.cli._common import UsageError, decimals, parameters_from, print_json
from lce_car_ros.cli.sweep import add_run_options, make_pool


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "calibrate", help="fit mass_ratio × ball_offset on the paper's critical values (with leave-one-out)",
        description="Score the paper's critical-value claims (from continuation) at every (M, L0) of a grid; "
        "report the best point and, for each claim, whether the point chosen without it predicts it.",
    )
    p.add_argument("--mass-ratios", type=decimals, default=list(DEFAULT_MASS_RATIOS), metavar="M1,M2,...",
                   help="mass ratios M (default " + ",".join(f"{m:g}" for m in DEFAULT_MASS_RATIOS) + ")")
    p.add_argument("--offsets", type=decimals, default=list(DEFAULT_OFFSETS), metavar="L1,L2,...",
                   help="ball offsets L0 (default " + ",".join(f"{x:g}" for x in DEFAULT_OFFSETS) + ")")
    add_run_options(p, plots=False)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    base = parameters_from(args)
    check_grid(args.mass_ratios, args.offsets)
    if len(set(args.mass_ratios)) != len(args.mass_ratios) or len(set(args.offsets)) != len(args.offsets):
        raise UsageError("--mass-ratios/--offsets: got repeated values; allowed: distinct values")
    with make_pool(args) as pool:
        points = calibrate(base, args.mass_ratios, args.offsets, pool)
    top = best(points)
    total = claims_total()
    loo = leave_one_out(points)
    if args.json:
        print_json({
            "claims": total,
            "best": {"mass_ratio": top.mass_ratio, "ball_offset": top.ball_offset, "score": top.score},
            "leave_one_out": {"agree": sum(r.agrees for r in loo), "rounds": [r.as_dict() for r in loo]},
            "current_defaults": {"mass_ratio": base.mass_ratio, "ball_offset": base.ball_offset,
                                 "on_grid": (base.mass_ratio, base.ball_offset) in
                                 {(g.mass_ratio, g.ball_offset) for g in points}},
            "grid": [g.as_dict() for g in points],
        })
        return 0
    print(f"score = critical-value claims agreeing out of {total} (mean |log error| in brackets), in sample")
    for g in sorted(points, key=lambda g: (-g.score, g.log_error)):
        print(f"M={g.mass_ratio:<6g} L0={g.ball_offset:<5g} score {g.score:>2}/{total}  log error {g.log_error:.3f}")
    on_grid = (base.mass_ratio, base.ball_offset) in {(g.mass_ratio, g.ball_offset) for g in points}
    print(f"best: M={top.mass_ratio:g}, L0={top.ball_offset:g} (current defaults: "
          f"M={base.mass_ratio:g}, L0={base.ball_offset:g}, {'on' if on_grid else 'not on'} this grid)")
    print(f"leave one out: {sum(r.agrees for r in loo)}/{len(loo)} claims agree at the point chosen without them")
    return 0
