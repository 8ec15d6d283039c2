"""``lce-car``: the project's command line.

Start-up is kept proportional to the command: only the module of the subcommand named on the
command line is imported (with its numba, scipy, matplotlib or rclpy); every other subcommand
is registered from :data:`COMMANDS` alone, by name and help line, which is all that
``lce-car --help`` shows. ``test/cli/test_startup.py`` checks that these lines match the
modules' own.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from lce_car_ros import __version__
from lce_car_ros.cli._common import PROG, OneLineParser, dispatch


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, the module (under ``lce_car_ros.cli``) whose ``register``
    builds its parser, and its help line in ``lce-car --help``."""

    name: str
    module: str
    help: str


COMMANDS: tuple[Command, ...] = (
    Command("simulate", "simulate", "integrate the model offline and print its summary"),
    Command("schema", "schema", "print the parameter schema"),
    Command("bag", "bag", "inspect or repair a recorded bag"),
    Command("analyze", "analyze", "summarise a recorded run (bag) and write its series and figures"),
    Command("references", "references", "list or regenerate the reference trajectories"),
    Command("validate", "validate", "check a recorded run against the reference trajectory"),
    Command("sweep", "sweep", "v̄ and A against one parameter (Figs. 6–14)"),
    Command("critical", "critical", "critical value of a parameter: eq. (21) and bisection on simulation"),
    Command("continue", "continuation", "follow the rolling orbit in one parameter: folds, touch points, bistability"),
    Command("phase-diagram", "phase_diagram", "Fig. 5: patterns over (T0, α) and both boundaries"),
    Command("calibrate", "calibrate",
            "fit mass_ratio × ball_offset on the paper's critical values (with leave-one-out)"),
    Command("reproduce", "reproduce", "run every check of the paper and write a report"),
    Command("sim", "sim", "run the digital twin: three ROS 2 nodes in lockstep over DDS"),
    Command("param", "param", "list, get, set, describe or dump a running node's parameters"),
    Command("fmu", "fmu", "write the car as an FMI 2.0 co-simulation FMU (native binary and C sources)"),
    Command("fit", "fit", "fit the model's groups to a measured run (CSV or bag): estimates, errors, identifiability"),
    Command("track", "track", "track a running car live from its encoder (EnKF) and raise alarms when it departs"),
    Command("car", "car", "run a stand-in car: an encoder's JointState from a model car (for the tracker and the fit)"),
)


def build_parser(selected: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``lce-car`` parser; ``selected``: the subcommands built in full (their modules
    imported), None for all. The others get a parser with their help line only."""
    parser = OneLineParser(prog=PROG, description="Digital twin of the LCE-engined self-propelled car.")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=OneLineParser)
    for command in COMMANDS:
        if selected is None or command.name in selected:
            importlib.import_module(f"lce_car_ros.cli.{command.module}").register(sub)
        else:
            sub.add_parser(command.name, help=command.help)
    return parser


def named_command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word that is not an option, or the word after
    ``--``), None if none."""
    for i, word in enumerate(argv):
        if word == "--":
            return argv[i + 1] if i + 1 < len(argv) else None
        if not word.startswith("-"):
            return word
    return None


def main(argv: Sequence[str] | None = None) -> int:
    words = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in words:  # only `sim` takes them; its module reorders them
        from lce_car_ros.cli.sim import ros_args_last  # noqa: PLC0415 - imports the twin's core

        words = ros_args_last(words)
    chosen = named_command(words)
    return dispatch(words, lambda: build_parser(() if chosen is None else (chosen,)))


if __name__ == "__main__":
    sys.exit(main())
