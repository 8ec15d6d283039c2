"""``lce-car analyze DIR``: the summary of a recorded run, its time series and figures (no ROS).

Prints pattern, v̄, A, period, work per cycle, energy balance and how much of the run the
bag holds; ``--json`` one JSON object; ``--csv FILE`` the per-exchange series (new file);
``--plots OUT`` Fig. 2 / Fig. 3 style PNGs into directory OUT (files must not exist).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path
from typing import Any

from lce_car_ros.cli._common import UsageError, print_json, write_new_file


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "analyze", help="summarise a recorded run (bag) and write its series and figures",
        description="Summarise a bag recorded from the twin: pattern, speed, amplitude, period, work, energy.",
    )
    p.add_argument("bag", metavar="DIR", help="rosbag2 bag directory written by the recorder")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--csv", metavar="FILE", help="write the per-exchange time series to a new CSV file")
    p.add_argument("--plots", metavar="OUT", help="write fig2.png and fig3.png into directory OUT")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from lce_car_ros.analysis.bag_series import load_run  # noqa: PLC0415 - keeps `lce-car --help` fast
    from lce_car_ros.analysis.plots import check_output_directory, write_plots  # noqa: PLC0415

    if args.csv and Path(args.csv).exists():
        raise UsageError(f"{args.csv}: already exists; refusing to overwrite it (choose a new path)")
    if args.plots:
        check_output_directory(args.plots)
    recorded = load_run(args.bag)
    summary = recorded.summary()
    payload: dict[str, Any] = {
        "bag": str(recorded.path),
        **summary.as_dict(),
        "coverage": recorded.coverage.as_dict(),
        "exchange_dt": recorded.exchange_dt,
        "parameters": recorded.parameters.as_dict(),
        "changes": [{"exchange": j, "values": v} for j, v in recorded.changes],
        "lost": list(recorded.gaps),
    }
    if args.csv:
        write_new_file(args.csv, lambda tmp: _write_csv(recorded.series, tmp))
        payload["csv"] = args.csv
    if args.plots:
        payload["plots"] = [str(p) for p in write_plots(recorded, args.plots)]
    if args.json:
        print_json(payload)
    else:
        _print_human(payload)
    return 0


def _write_csv(series: dict[str, Any], path: Path) -> None:
    names = list(series)
    rows = len(series["t"])
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for i in range(rows):
            writer.writerow([repr(float(series[n][i])) for n in names])


def _fmt(value: object, unit: str) -> str:
    return f"{value:.6g} {unit}" if isinstance(value, float) else "-"


def _print_human(p: dict[str, Any]) -> None:
    cov = p["coverage"]
    print(f"bag          {p['bag']}")
    print(f"pattern      {p['pattern']}")
    print(f"mean speed   {_fmt(p['mean_speed'], 'L_i/τ')}")
    print(f"amplitude    {_fmt(p['amplitude'], 'L_i')}")
    print(f"period       {_fmt(p['period'], 'τ per 2π/n')}   cycles {p['cycles']}")
    print(f"work/cycle   drive {_fmt(p['drive_work'], '')}  damping {_fmt(p['damping_work'], '')}  "
          f"net {_fmt(p['net_work'], 'm L_i²/τ²')}")
    print(f"energy       residual {p['energy_residual']:.2e} (relative, whole run)")
    frac = cov["fraction"]
    held = f"{cov['exchanges']} exchanges to t = {cov['t_end']:.6g} τ"
    if frac is not None:
        held += f" of {cov['planned_t_end']:.6g} τ planned ({100 * frac:.1f} %)"
    if cov["repaired"]:
        held += "; repaired bag"
    print(f"recorded     {held}, {cov['messages']} messages")
    if p["lost"]:
        print(f"LOST         messages missing before later ones: {', '.join(p['lost'])}")
    if p["changes"]:
        print(f"changes      {len(p['changes'])} parameter change(s) during the run")
    for key in ("csv", "plots"):
        if key in p:
            print(f"wrote        {p[key]}")
