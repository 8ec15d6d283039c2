"""``lce-car references``: list the shipped reference trajectories, or regenerate them.

``--regenerate DIR`` computes every case of :data:`lce_car_ros.analysis.references.CASES`
with the ``reference`` solver and writes ``<case>.json`` + ``<case>.npz`` into DIR (new
files only). The shipped set in ``config/references`` is this command's output.
"""

from __future__ import annotations

import argparse

from lce_car_ros.cli._common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser("references", help="list or regenerate the reference trajectories")
    p.add_argument("--regenerate", metavar="DIR", help="compute every case into DIR (files must not exist)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from lce_car_ros.analysis import references  # noqa: PLC0415 - numba/scipy only when used

    if args.regenerate:
        written = references.regenerate(args.regenerate)
        if args.json:
            print_json({"written": [str(p) for p in written]})
        else:
            for path in written:
                print(f"wrote {path}")
        return 0
    directory = references.shipped_directory()
    rows = [{"case": c.name, "description": c.description, "file": str(directory / f"{c.name}.json"),
             "exists": (directory / f"{c.name}.json").is_file()} for c in references.CASES]
    if args.json:
        print_json(rows)
    else:
        for r in rows:
            print(f"{r['case']:<32} {r['description']:<45} {'' if r['exists'] else '(missing) '}{r['file']}")
    return 0
