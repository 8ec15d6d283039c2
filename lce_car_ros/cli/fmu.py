"""``lce-car fmu``: write the car as an FMI 2.0 Co-Simulation FMU (docs/fmu.md)."""

from __future__ import annotations

import argparse

from lce_car_ros.cli._common import UsageError, add_parameter_options, decimal, parameters_from, write_new_file
from lce_car_ros.core.stability import check_step
from lce_car_ros.export.build import Written, write_archive
from lce_car_ros.export.variables import DEFAULT_DT, markdown_table, variable_table

FMI_VERSIONS = ("2",)  # FMI 3.0 is not built (docs/fmu.md, "Not done, not tested")
HELP = "write the car as an FMI 2.0 co-simulation FMU (native binary and C sources)"


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "fmu", help=HELP,
        description=("Write an FMI 2.0 Co-Simulation FMU of the car: its parameters (the schema's, with "
                      "--config/--set as start values), inputs limit_temperature and illumination_angle, the "
                      "outputs of `simulate --csv` and their SI companions; binaries/linux64 compiled now with "
                      "the system's C compiler, the C sources in sources/."),
    )
    p.add_argument("out", nargs="?", metavar="OUT.fmu", help="the FMU file to create (refused if it exists)")
    add_parameter_options(p)
    p.add_argument("--dt", type=decimal, default=None, help="the rk4 step in τ, the FMU's parameter dt (default 1e-3)")
    p.add_argument("--fmi", default="2", metavar="VERSION", help="FMI version: 2 (the only one built)")
    p.add_argument("--variables", action="store_true",
                   help="print the FMU's variable table (Markdown) instead of writing an FMU")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.fmi not in FMI_VERSIONS:
        raise UsageError(f"--fmi: got {args.fmi!r}; allowed: {' or '.join(FMI_VERSIONS)} (FMI 3.0 is not built)")
    parameters = parameters_from(args)
    dt = DEFAULT_DT if args.dt is None else args.dt
    table = variable_table(parameters, dt)
    check_step(parameters, dt, "fmu")
    if args.variables:
        if args.out is not None:
            raise UsageError("--variables prints the table; allowed: --variables without OUT.fmu, or OUT.fmu alone")
        print(markdown_table(table), end="")
        return 0
    if args.out is None:
        raise UsageError("no OUT.fmu given; allowed: lce-car fmu OUT.fmu [--set NAME=VALUE ...] (or --variables)")
    if not args.out.endswith(".fmu"):
        raise UsageError(f"{args.out}: allowed: a path ending in .fmu")
    written: list[Written] = []
    path = write_new_file(args.out, lambda tmp: written.append(write_archive(table, tmp)))
    print(f"{path}: FMI 2.0 co-simulation FMU, model lce_car, {written[0].variables} variables, guid "
          f"{written[0].guid}, binaries/linux64/lce_car.so compiled by {written[0].compiler}, C sources in sources/")
    return 0
