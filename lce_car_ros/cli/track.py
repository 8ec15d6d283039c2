"""``lce-car track --measured TOPIC``: the live tracker (node ``tracker``) in this process.

Follows the car that publishes ``sensor_msgs/JointState`` on TOPIC with the model of
``--config``/``--set`` (never the car's own parameters), publishes the tracked state under
``--namespace`` and, at exit (``--duration`` measurement seconds, or Ctrl-C), prints the final
estimates, the alarms and the update rate (one JSON object with ``--json``).
See :mod:`lce_car_ros.nodes.tracker`.
"""

# ruff: noqa: PLC0415

from __future__ import annotations

import argparse
import math

from lce_car_ros.cli._common import UsageError, add_parameter_options, decimal, integer, parameters_from, print_json


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "track", help="track a running car live from its encoder (EnKF) and raise alarms when it departs",
        description="Track a running car from its JointState: θ, ω, rope temperatures, freed groups; alarms.",
    )
    p.add_argument("--measured", required=True, metavar="TOPIC", help="the car's JointState topic")
    p.add_argument("--joint", default="wheel", help="joint name (default wheel)")
    p.add_argument("--free", default="", metavar="NAME[,NAME...]", help="slowly drifting groups to estimate too")
    p.add_argument("--duration", type=decimal, default=0.0,
                   help="measurement seconds to track (default: until Ctrl-C)")
    p.add_argument("--offset", type=decimal, default=0.0,
                   help="encoder offset θ_meas − θ [rad] (e.g. from lce-car fit)")
    p.add_argument("--noise", type=decimal, default=None, help="reading noise 1σ [rad] (default: 0.5 count of 4096)")
    p.add_argument("--members", type=integer, default=None, help="ensemble size (default 64)")
    p.add_argument("--window", type=integer, default=None, help="readings in the innovation test (default 50)")
    p.add_argument("--reliable", action="store_true", help="subscribe reliable (default: sensor-data best effort)")
    p.add_argument("--namespace", default="", help="namespace of the node and its tracked/* topics")
    add_parameter_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object at exit")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    base = parameters_from(args)
    if not math.isfinite(args.duration) or args.duration < 0:
        raise UsageError(f"--duration: got {args.duration!r}; allowed: measurement seconds ≥ 0 (0: until Ctrl-C)")
    from rclpy.parameter import Parameter

    from lce_car_ros.nodes.stand_in_car import run_until_finished
    from lce_car_ros.nodes.tracker import Tracker

    overrides = [Parameter(name, value=value) for name, value in base.as_dict().items()]  # type: ignore[no-untyped-call]
    options: dict[str, object] = {"measured_topic": args.measured, "joint": args.joint, "free": args.free,
                                  "duration": float(args.duration), "encoder_offset": float(args.offset),
                                  "reliable": bool(args.reliable)}
    options.update({name: value for name, value in (("noise", args.noise), ("members", args.members),
                                                     ("window", args.window)) if value is not None})
    overrides += [Parameter(name, value=value) for name, value in options.items()]  # type: ignore[no-untyped-call]
    summaries: list[dict[str, object]] = []
    run_until_finished(lambda: Tracker(parameter_overrides=overrides, namespace=args.namespace or None), None,
                       on_exit=lambda node: summaries.append(node.summary.as_json()))
    summary = summaries[0]
    if args.json:
        print_json(summary)
    else:
        print(f"tracked {summary['measurements']} readings at {summary['update_rate_hz']:.1f} /s; "
              f"{len(summary['alarms'])} alarm(s)")  # type: ignore[arg-type]
        for alarm in summary["alarms"]:  # type: ignore[attr-defined]
            print(f"  t = {alarm['t_s']:.3f} s {alarm['level']}: {alarm['message']}")
    return 0
