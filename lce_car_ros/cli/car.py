"""``lce-car car``: the stand-in car (node ``stand_in_car``) in this process: an encoder on a model car.

``--encoder counts=4096,noise=0.5,rate=100,offset=0`` (any subset) sets the encoder; ``--set``
and ``--config`` the car's groups (changeable live with ``ros2 param set /stand_in_car NAME V``).
See :mod:`lce_car_ros.nodes.stand_in_car`.
"""

# ruff: noqa: PLC0415

from __future__ import annotations

import argparse
import math

from lce_car_ros.cli._common import UsageError, add_parameter_options, decimal, integer, parameters_from
from lce_car_ros.core.schema import parse_number

ENCODER_KEYS = {"counts": "encoder_counts", "noise": "encoder_noise", "rate": "encoder_rate",
                "offset": "encoder_offset"}


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "car", help="run a stand-in car: an encoder's JointState from a model car (for the tracker and the fit)",
        description="Publish a model car's wheel encoder as a real driver would (best-effort sensor QoS).",
    )
    p.add_argument("--topic", default="/car/joint_states", help="JointState topic (default /car/joint_states)")
    p.add_argument("--joint", default="wheel", help="joint name (default wheel)")
    p.add_argument("--encoder", default="", metavar="KEY=V[,KEY=V...]",
                   help="counts (per turn), noise (counts, 1σ), rate (Hz), offset (rad)")
    p.add_argument("--duration", type=decimal, default=0.0, help="sensor seconds to publish (default: until Ctrl-C)")
    p.add_argument("--speed", type=decimal, default=1.0, help="pace × real time (default 1)")
    p.add_argument("--seed", type=integer, default=0, help="noise seed (default 0)")
    add_parameter_options(p)
    p.set_defaults(handler=run)


def encoder_options(text: str) -> dict[str, float | int]:
    out: dict[str, float | int] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, _, value = item.partition("=")
        number = parse_number(value)
        if key not in ENCODER_KEYS or number is None or not math.isfinite(number):
            raise UsageError(f"--encoder: got {item!r}; allowed: KEY=NUMBER with KEY one of {', '.join(ENCODER_KEYS)}")
        name = ENCODER_KEYS[key]
        if name == "encoder_counts":
            if not isinstance(number, int):
                raise UsageError(f"--encoder: counts={value}; allowed: an integer")
            out[name] = number
        else:
            out[name] = float(number)
    return out


def run(args: argparse.Namespace) -> int:
    base = parameters_from(args)
    encoder = encoder_options(args.encoder)
    from rclpy.parameter import Parameter

    from lce_car_ros.estimation.sensor import Encoder
    from lce_car_ros.nodes.stand_in_car import ENCODER, StandInCar, run_until_finished

    values = {**ENCODER, **encoder}
    Encoder(counts=int(values["encoder_counts"]), noise_counts=float(values["encoder_noise"]),
            rate_hz=float(values["encoder_rate"]), offset_rad=float(values["encoder_offset"]))  # checks them
    options = {"topic": args.topic, "joint": args.joint, "duration": float(args.duration),
               "speed": float(args.speed), "seed": int(args.seed), **encoder}
    overrides = [Parameter(n, value=v) for n, v in {**base.as_dict(), **options}.items()]  # type: ignore[no-untyped-call]
    return run_until_finished(lambda: StandInCar(parameter_overrides=overrides), None)
