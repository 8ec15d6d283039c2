"""``lce-car analyze DIR``: the summary of a recorded run, its time series and figures (no ROS).

Prints pattern, v̄, A, period, work per cycle, energy balance and how much of the run the
bag holds; ``--json`` one JSON object; ``--csv FILE`` the per-exchange series (new file);
``--plots OUT`` Fig. 2 / Fig. 3 style PNGs into directory OUT (files must not exist);
``--animate FILE.gif|FILE.mp4`` the side view of the car over ``--from``/``--to`` [τ] at
``--fps`` frames per second, lasting ``--seconds`` (default: real time at the time scale τ),
with a progress bar on stderr (lce_car_ros.scene.render). A bag with signs of another
participant (messages of another run that the recorder ignored, lockstep messages that
contradict the run's own) gets one warning line on stderr and JSON ``foreign``. Every output is checked writable
before the bag is read, and is a new file: nothing is ever overwritten.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lce_car_ros.cli._common import (
    PROG,
    UsageError,
    decimal,
    integer,
    one_line,
    output_directory,
    print_json,
    write_new_file,
)
from lce_car_ros.core.limit_cycle import final_state, find_attractor
from lce_car_ros.core.schema import Parameters

ANIMATION_FORMATS = (".gif", ".mp4")
DEFAULT_FPS = 10
MAX_FPS = 60
MAX_FRAMES = 36_000


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "analyze", help="summarise a recorded run (bag) and write its series and figures",
        description="Summarise a bag recorded from the twin: pattern, speed, amplitude, period, work, energy.",
    )
    p.add_argument("bag", metavar="DIR", help="rosbag2 bag directory written by the recorder")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--csv", metavar="FILE", help="write the per-exchange time series to a new CSV file")
    p.add_argument("--plots", metavar="OUT", help="write fig2.png and fig3.png into directory OUT")
    p.add_argument("--animate", metavar="FILE", help="render the car's side view into a new FILE.gif or FILE.mp4")
    p.add_argument("--from", dest="t_from", metavar="T", type=decimal,
                   help="animation start, sim time [τ] (default: the recording's start)")
    p.add_argument("--to", dest="t_to", metavar="T", type=decimal, help="animation end [τ] (default: the end)")
    p.add_argument("--fps", type=integer, default=None, help=f"animation frames per second (default {DEFAULT_FPS})")
    p.add_argument("--seconds", type=decimal, default=None,
                   help="animation length [s] (default: real time, (to − from) τ seconds)")
    p.set_defaults(handler=run)


def _probe(directory: Path, what: Path) -> None:
    """Refuse (one line) when no file can be created in ``directory``."""
    try:
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as exc:
        raise UsageError(f"{what}: cannot write there ({exc.strerror or exc})") from None


def _check_new_file(path: str, suffixes: tuple[str, ...] | None = None) -> Path:
    target = Path(path)
    if suffixes is not None and target.suffix.lower() not in suffixes:
        raise UsageError(f"{path[:80]}: unknown output format {target.suffix[:16]!r}; allowed: a file ending in "
                         f"{' or '.join(suffixes)}")
    if target.exists() or target.is_symlink():
        raise UsageError(f"{path[:80]}: already exists; refusing to overwrite it (choose a new path)")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{path[:80]}: directory {str(parent)[:80]} does not exist")
    _probe(parent, target)
    return target


def _check_animation_options(args: argparse.Namespace) -> None:
    given = [name for name, value in (("--from", args.t_from), ("--to", args.t_to), ("--fps", args.fps),
                                      ("--seconds", args.seconds)) if value is not None]
    if not args.animate:
        if given:
            raise UsageError(f"{given[0]} applies to --animate only; allowed: --animate FILE {given[0]} ...")
        return
    for name, value in (("--from", args.t_from), ("--to", args.t_to)):
        if value is not None and not math.isfinite(value):
            raise UsageError(f"{name} {value}: allowed: a finite sim time in τ")
    if args.fps is not None and not 1 <= args.fps <= MAX_FPS:
        raise UsageError(f"--fps {args.fps}: allowed: an integer in [1, {MAX_FPS}]")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UsageError(f"--seconds {args.seconds}: allowed: a finite number > 0")
    _check_new_file(args.animate, ANIMATION_FORMATS)


def _written(path: str | Path, write: Callable[[], Any]) -> Any:
    """Run ``write``; an OSError (disk full, permissions changed meanwhile) becomes one line."""
    try:
        return write()
    except OSError as exc:
        raise UsageError(f"{str(path)[:80]}: cannot write ({exc.strerror or exc})") from None


def run(args: argparse.Namespace) -> int:
    from lce_car_ros.analysis.bag_series import load_run  # noqa: PLC0415 - keeps `lce-car --help` fast
    from lce_car_ros.analysis.plots import check_output_directory, write_plots  # noqa: PLC0415

    if args.csv:
        _check_new_file(args.csv)
    _check_animation_options(args)
    if args.plots:
        check_output_directory(args.plots)
        _probe(output_directory(args.plots), Path(args.plots))
    recorded = load_run(args.bag)
    warning = recorded.foreign.warning()
    if warning is not None:
        print(f"{PROG} analyze: warning: {recorded.path}: {one_line(warning)}", file=sys.stderr)
    recording = recorded.summary()
    final = _final_parameters(recorded)
    attractor = find_attractor(final, final_state(recorded.trajectory, final))
    found = attractor.as_dict()
    payload: dict[str, Any] = {
        "bag": str(recorded.path),
        **{k: found[k] for k in ("pattern", "mean_speed", "amplitude", "period", "net_work", "drive_work",
                                 "damping_work", "min_speed", "converged", "residual", "multipliers", "stable")},
        "attractor": {k: found[k] for k in ("method", "returns", "cycles", "section", "direction", "reason",
                                            "rest_angle")},
        "recording": {"cycles": recording.cycles, "energy_residual": recording.energy_residual,
                      "pattern_at_end": recording.pattern.value},
        "coverage": recorded.coverage.as_dict(),
        "exchange_dt": recorded.exchange_dt,
        "parameters": recorded.parameters.as_dict(),
        "changes": [{"exchange": j, "values": v} for j, v in recorded.changes],
        "lost": list(recorded.gaps),
        "resets": recorded.resets,
        "from_snapshot": recorded.start is not None,
        "start_exchange": recorded.start_exchange,
        "start_note": recorded.start_note(),
        "foreign_messages": recorded.foreign.ignored + recorded.foreign.conflicts,
        "foreign": recorded.foreign.as_dict(),
    }
    if args.csv:
        _written(args.csv, lambda: write_new_file(args.csv, lambda tmp: _write_csv(recorded.series, tmp)))
        payload["csv"] = args.csv
    if args.plots:
        payload["plots"] = [str(p) for p in _written(args.plots, lambda: write_plots(recorded, args.plots))]
    if args.animate:
        payload["animation"] = _animate(recorded, args, found)
    if args.json:
        print_json(payload)
    else:
        _print_human(payload)
    return 0


def _final_parameters(recorded: Any) -> Parameters:
    """The parameters in force at the end of the recording (the start ones with every change applied)."""
    p: Parameters = recorded.parameters
    for _, values in recorded.changes:
        p = p.replace(**values)
    return p


def _animate(recorded: Any, args: argparse.Namespace, found: dict[str, Any]) -> dict[str, Any]:
    from lce_car_ros.scene.render import ProgressBar, plan_frames, write_animation  # noqa: PLC0415
    from lce_car_ros.scene.state import RunLabel, recorded_states  # noqa: PLC0415

    times = recorded.series["t"]
    start, end = float(times[0]), float(times[-1])
    t_from = start if args.t_from is None else args.t_from
    t_to = end if args.t_to is None else args.t_to
    if not start <= t_from < t_to <= end:
        raise UsageError(f"--from {t_from:g} --to {t_to:g}: allowed: {start:g} <= from < to <= {end:g} "
                         "(the recorded sim times, τ)")
    fps = DEFAULT_FPS if args.fps is None else args.fps
    seconds = (t_to - t_from) * recorded.parameters.time_scale if args.seconds is None else args.seconds
    if seconds * fps > MAX_FRAMES:
        raise UsageError(f"--seconds {seconds:g} at --fps {fps}: {seconds * fps:.0f} frames; allowed: at most "
                         f"{MAX_FRAMES}")
    plan = plan_frames(times, t_from, t_to, fps, seconds)
    states = list(recorded_states(recorded, plan.exchanges))
    label = RunLabel(str(found["pattern"]), float(found["mean_speed"]) if found["converged"] and
                     found["mean_speed"] is not None else float("nan"))
    bar = ProgressBar(len(states))
    fmt = Path(args.animate).suffix.lower()
    def render(tmp: Path) -> None:
        write_animation(states, tmp, fps, fmt, label, progress=bar)

    _written(args.animate, lambda: write_new_file(args.animate, render))
    return {"file": args.animate, "frames": len(states), "fps": fps, "from": t_from, "to": t_to,
            "seconds": len(states) / fps}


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
    state = "converged" if p["converged"] else f"NOT CONVERGED ({p['attractor']['reason']})"
    print(f"pattern      {p['pattern']}  (the attractor from the recorded final state: {state})")
    print(f"mean speed   {_fmt(p['mean_speed'], 'L_i/τ')}")
    print(f"amplitude    {_fmt(p['amplitude'], 'L_i')}")
    print(f"period       {_fmt(p['period'], 'τ per 2π/n')}   (recording: {p['recording']['cycles']} cycles)")
    print(f"work/cycle   drive {_fmt(p['drive_work'], '')}  damping {_fmt(p['damping_work'], '')}  "
          f"net {_fmt(p['net_work'], 'm L_i²/τ²')}")
    print(f"energy       residual {p['recording']['energy_residual']:.2e} (relative, whole recording)")
    frac = cov["fraction"]
    held = f"{cov['exchanges']} exchanges to t = {cov['t_end']:.6g} τ"
    if frac is not None:
        held += f" of {cov['planned_t_end']:.6g} τ planned ({100 * frac:.1f} %)"
    if cov["repaired"]:
        held += "; repaired bag"
    print(f"recorded     {held}, {cov['messages']} messages")
    if p["start_note"]:
        print(f"start        {p['start_note']}")
    if p["lost"]:
        print(f"LOST         messages missing before later ones: {', '.join(p['lost'])}")
    if p["resets"]:
        print(f"resets       {p['resets']} (ResetSimulation): the lines above are of the run after the last one")
    if p["foreign_messages"]:
        f = p["foreign"]
        print(f"FOREIGN      {f['ignored']} ignored by the recorder, {f['conflicts']} in the bag contradicting "
              "the run's own (see the warning)")
    if p["foreign"]["publishers"]:
        print(f"FOREIGN      publishers on {', '.join(sorted(p['foreign']['publishers']))}, topics without a run id "
              "(see the warning)")
    if p["changes"]:
        print(f"changes      {len(p['changes'])} parameter change(s) during the run")
    for key in ("csv", "plots"):
        if key in p:
            print(f"wrote        {p[key]}")
    if "animation" in p:
        a = p["animation"]
        print(f"wrote        {a['file']} ({a['frames']} frames at {a['fps']} fps, t = {a['from']:g}–{a['to']:g} τ)")
