"""``lce-car fit DATA --free NAME[,NAME...]``: the maximum-likelihood fit of the freed groups to a measured run.

DATA is a CSV (``t_s,theta_rad``) or a rosbag2 bag (``sensor_msgs/msg/JointState`` on
``--topic`` for ``--joint``). The groups not freed are held at the defaults, ``--config`` and
``--set``. Method and sensor model: :mod:`lce_car_ros.estimation.fit`, docs/twin_of_a_car.md.
Exit status: 0 converged, 1 not converged, 2 bad input.
"""

from __future__ import annotations

import argparse
import math

from lce_car_ros.cli._common import (
    EXIT_MISMATCH,
    EXIT_OK,
    add_parameter_options,
    output_directory,
    parameters_from,
    print_json,
)
from lce_car_ros.estimation.measured import DEFAULT_JOINT, DEFAULT_TOPIC, load


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "fit", help="fit the model's groups to a measured run (CSV or bag): estimates, errors, identifiability",
        description="Maximum-likelihood fit of the freed groups, the initial state and the encoder offset to a "
                    "measured wheel angle.",
    )
    p.add_argument("data", metavar="DATA", help="CSV with header t_s,theta_rad, or a rosbag2 bag directory")
    p.add_argument("--free", required=True, metavar="NAME[,NAME...]",
                   help="groups to fit, comma-separated (e.g. mass_ratio,damping)")
    add_parameter_options(p)
    p.add_argument("--topic", default=DEFAULT_TOPIC, help=f"JointState topic in a bag (default {DEFAULT_TOPIC})")
    p.add_argument("--joint", default=DEFAULT_JOINT, help=f"joint name (default {DEFAULT_JOINT})")
    p.add_argument("--intervals", choices=("auto", "jacobian", "profile"), default="auto",
                   help="95 %% intervals: auto (the profile likelihood where the curvature is not quadratic, "
                        "else the Jacobian's; the default), jacobian, or profile (every estimate)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plots", metavar="DIR", help="write the fit, residual and corner figures into DIR")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from lce_car_ros.estimation.fit import check_freed, fit  # noqa: PLC0415 - scipy and numba on demand

    base = parameters_from(args)
    free = check_freed([name.strip() for name in args.free.split(",") if name.strip()])
    plots = output_directory(args.plots) if args.plots else None
    data = load(args.data, args.topic, args.joint)
    result = fit(data, free, base, intervals=args.intervals)
    if plots is not None:
        from lce_car_ros.estimation.figures import write_figures  # noqa: PLC0415 - matplotlib on demand

        write_figures(result, data, plots)
    if args.json:
        print_json(result.as_json())
    else:
        _print_text(result, data.source, data.t_s.size, data.duration_s)
    return EXIT_OK if result.converged else EXIT_MISMATCH


def _print_text(result: object, source: str, samples: int, duration: float) -> None:
    from lce_car_ros.estimation.fit import FitResult  # noqa: PLC0415

    assert isinstance(result, FitResult)
    print(f"{source}: {samples} samples over {duration:.6g} s; {result.message} in {result.compute_s:.1f} s")
    for name, e in result.estimates.items():
        lo, hi = e.ci95
        print(f"  {name:26s} {e.value:.8g} ± {e.stderr:.3g}  (95 %: {lo:.8g} .. {hi:.8g}, {_method(e)})")
    if result.not_identifiable:
        print(f"  not identifiable together: {', '.join(result.not_identifiable)}; identified instead:")
        for c in result.combinations:
            lo, hi = c.estimate.ci95
            print(f"    {c.combination.name} = {c.combination.formula} = {c.estimate.value:.8g} ± "
                  f"{c.estimate.stderr:.3g}  (95 %: {lo:.8g} .. {hi:.8g}, {_method(c.estimate)})")
    w = result.whiteness
    print(f"  residual RMS {result.residual_rms_rad:.4g} rad; white noise {result.noise_rad:.4g} rad, resolution "
          f"{result.resolution_rad:.4g} rad; Ljung-Box Q({w.lags}) = {w.ljung_box_q:.4g}, p = {w.p_value:.3g}: "
          f"{'white' if w.white else 'NOT white: the model misses something'}")
    if not all(math.isfinite(v) for v in result.curvature.values()):
        print("  curvature check: not finite for some group")


def _method(e: object) -> str:
    from lce_car_ros.estimation.uncertainty import Estimate  # noqa: PLC0415

    assert isinstance(e, Estimate)
    if e.interval != "profile":
        return "Jacobian"
    return "profile likelihood" + (f", open at {'/'.join(e.open_ends)}" if e.open_ends else "")
