"""Shared CLI plumbing: one-line errors, exit codes, parameter options, safe output files."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from lce_car_ros.core.config import resolved_parameters
from lce_car_ros.core.errors import SHOWN_CHARS, LceCarError, shown
from lce_car_ros.core.schema import NUMBER_SYNTAX, Parameters, parse_number

EXIT_OK = 0
EXIT_MISMATCH = 1
EXIT_BAD_INPUT = 2

PROG = "lce-car"


class UsageError(LceCarError):
    """The command line itself is wrong."""


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit status 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


def decimal(text: str) -> float:
    """argparse ``type`` for a number option: :data:`~lce_car_ros.core.schema.NUMBER_SYNTAX`
    (Python's ``float`` also takes ``1_0``, ``１０`` and ``" 10"``), plus ``inf``/``nan`` words
    so that the option's own range check names them."""
    value = parse_number(text)
    if value is None and text.lower() in ("inf", "+inf", "-inf", "nan", "infinity", "+infinity", "-infinity"):
        return float(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"got {shown(text)}; allowed: {NUMBER_SYNTAX}")
    return float(value)


INTEGER_SYNTAX = "an ASCII integer such as 3 or -2 (no spaces, underscores, decimal point or other digits)"


def integer(text: str) -> int:
    """argparse ``type`` for an integer option: ASCII digits with an optional sign (Python's
    ``int`` also takes ``1_0``, ``１０`` and ``" 10"``)."""
    value = parse_number(text)
    if not isinstance(value, int):
        raise argparse.ArgumentTypeError(f"got {shown(text)}; allowed: {INTEGER_SYNTAX}")
    return value


def decimals(text: str) -> list[float]:
    """argparse ``type`` for a comma-separated list of finite numbers, each :func:`decimal`."""
    values = []
    for item in text.split(","):
        value = parse_number(item)
        if value is None or not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"got {shown(text)}; allowed: one or more finite numbers separated by "
                                             f"commas, each {NUMBER_SYNTAX}")
        values.append(float(value))
    return values


def add_parameter_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="ROS 2 params file (default: the paper's base case)")
    parser.add_argument(
        "--set", metavar="NAME=VALUE", action="append", default=[], dest="assignments",
        help="override one parameter; repeatable",
    )


def parameters_from(args: argparse.Namespace) -> Parameters:
    return resolved_parameters(args.config, args.assignments)


LONG_TOKEN_CHARS = 4 * SHOWN_CHARS  # an ordinary path is shorter; a hostile one is cut
_LONG_TOKEN = re.compile(rf"\S{{{LONG_TOKEN_CHARS + 1},}}")


def one_line(message: str) -> str:
    """``message`` on one line, each token over 160 characters (a path, a value) cut to its first 80."""
    flat = " ".join(message.split())
    return _LONG_TOKEN.sub(lambda m: f"{m.group()[: 2 * SHOWN_CHARS]}...({len(m.group())} chars)", flat)


def fail(message: str, prog: str = PROG) -> int:
    print(f"{prog}: error: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def run_guarded(body: Callable[[], int], prog: str = PROG) -> int:
    """Run ``body``; turn domain errors into one line and exit 2, Ctrl-C into 130.

    An ``OSError`` that no command turned into a domain error (a file name too long for the
    file system, a full disk, no permission) is one line and exit 2 too: it names the file.
    """
    try:
        return body()
    except LceCarError as exc:
        return fail(str(exc), prog)
    except BrokenPipeError:
        return EXIT_OK
    except OSError as exc:
        where = f"{shown(exc.filename)}: " if exc.filename is not None else ""
        return fail(f"{where}{exc.strerror or type(exc).__name__}; allowed: a path that can be read or created", prog)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def json_ready(value: object) -> object:
    """Replace non-finite floats by None, recursively, so the JSON is standard."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value


def print_json(payload: object) -> None:
    print(json.dumps(json_ready(payload), indent=2, sort_keys=False, allow_nan=False))


def _umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_new_file(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Create ``path`` through a temporary file and an atomic rename; never overwrite."""
    target = Path(path)
    if target.exists():
        raise UsageError(f"{target}: already exists; refusing to overwrite it (choose a new path)")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{target}: directory {parent} does not exist")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name[:64]}.", dir=parent)
    except OSError as exc:
        raise UsageError(f"{target}: cannot create a file in {parent} ({exc.strerror or exc})") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; a new file gets the user's umask, as open() gives
        write(tmp)
        os.link(tmp, target)  # fails if target appeared meanwhile: no overwrite race
    except FileExistsError:
        raise UsageError(f"{target}: already exists; refusing to overwrite it (choose a new path)") from None
    except OSError as exc:  # a full disk, a name too long, a file system without hard links
        raise UsageError(f"{target}: cannot write it ({exc.strerror or exc}); nothing written") from None
    finally:
        tmp.unlink(missing_ok=True)
    return target


def output_directory(path: str | Path) -> Path:
    """Create (if needed) the directory ``path`` for a command's outputs and check it is writable.

    Raises :class:`UsageError` with one line when it cannot be made or written (a file in the
    way, no permission, read-only file system), before any work starts.
    """
    target = Path(path)
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{target}: cannot create the output directory ({exc.strerror or exc})") from None
    if not os.access(target, os.W_OK | os.X_OK):
        raise UsageError(f"{target}: output directory is not writable")
    return target


def dispatch(argv: Sequence[str] | None, build: Callable[[], argparse.ArgumentParser]) -> int:
    def body() -> int:
        parser = build()
        args = parser.parse_args(argv)
        handler: Callable[[argparse.Namespace], int] = args.handler
        return handler(args)

    return run_guarded(body)
