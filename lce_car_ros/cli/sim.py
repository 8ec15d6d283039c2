"""``lce-car sim``: run the ROS 2 digital twin (three nodes in lockstep over DDS)."""

# rclpy and the nodes are imported when the subcommand runs, so other subcommands stay light.
# ruff: noqa: PLC0415

from __future__ import annotations

import argparse
import itertools
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from lce_car_ros.cli._common import (
    OneLineParser,
    UsageError,
    add_parameter_options,
    decimal,
    fail,
    print_json,
    run_guarded,
)
from lce_car_ros.core.config import (
    SectionValue,
    apply_assignments,
    assignment_value,
    node_values,
    read_parameter_text,
    resolved_parameters,
    section_values,
)
from lce_car_ros.core.coupling import DEFAULT_EXCHANGE_DT, DEFAULT_SUBSTEP, OWNERS
from lce_car_ros.core.errors import LceCarError, ParameterError, shown
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.schema import Node, Parameters, owned_by, spec

HELP = "run the digital twin: three ROS 2 nodes in lockstep over DDS"
DESCRIPTION = ("Run the digital twin (times in the paper's units τ). Composed in one process by default; "
               "--processes runs the three nodes as child processes.")


def _attractor(parameters: Parameters, result: Any) -> dict[str, object] | None:
    """The attractor the run's final state settles on; None if parameters changed during the run,
    or if a signal stopped it (a stop must be prompt; the first search may compile its kernel)."""
    from lce_car_ros.core.limit_cycle import final_state, find_attractor

    changed = any(getattr(r, "revision", 1) > 1 for r in result.records)  # revision 1: the start values
    if result.builder is None or changed or result.interrupted or not result.builder.rows:
        return None
    return find_attractor(parameters, final_state(result.builder.trajectory())).as_dict()


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    configure(subparsers.add_parser("sim", help=HELP, description=DESCRIPTION))


def main(argv: Sequence[str] | None = None, prog: str = "sim") -> int:
    """``sim`` as its own program (``ros2 run lce_car_ros sim [options] [--ros-args ...]``): errors
    and help name ``prog``; ``argv`` defaults to the command line."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = OneLineParser(prog=prog, description=DESCRIPTION)
    configure(parser)

    def body() -> int:
        args = parser.parse_args(ros_args_last(argv))
        handler: Callable[[argparse.Namespace], int] = args.handler
        return handler(args)

    return run_guarded(body, prog)


def configure(p: argparse.ArgumentParser) -> None:
    """The options of ``sim`` on ``p``; its handler reports errors under ``p.prog``."""
    from lce_car_ros.nodes.sim import DEFAULT_DURATION

    prog = p.prog

    def error(message: str) -> NoReturn:
        raise SystemExit(fail(f"{message} (see {prog} --help)", prog))

    p.error = error  # type: ignore[method-assign]
    add_parameter_options(p)
    p.add_argument("--duration", type=decimal, default=None,
                   help=f"sim time to run, in τ (default {DEFAULT_DURATION:g}; 0 = until Ctrl-C)")
    p.add_argument("--rtf", type=decimal, default=None, help="real-time factor; 0 = as fast as possible (default)")
    p.add_argument("--exchange-dt", type=decimal, default=None,
                   help=f"communication step Δ in τ (default {DEFAULT_EXCHANGE_DT:g})")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--bag", metavar="DIR",
                     help="record the run into this new MCAP bag directory (default: runs/<UTC timestamp>)")
    rec.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--processes", action="store_true", help="run the three nodes as three child processes")
    p.add_argument("--no-respawn", action="store_true",
                   help="with --processes: end the run when a node process dies (default: start it again, at most "
                        "3 times; it rejoins from its snapshot)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no status lines while running")
    p.add_argument("--foxglove", metavar="PORT", nargs="?", const=str(FOXGLOVE_PORT), default=None,
                   help=f"serve the running twin to the Foxglove app over its WebSocket protocol on PORT "
                        f"(default {FOXGLOVE_PORT}); docs/live_view.md")
    p.add_argument("--foxglove-host", metavar="HOST", default=None,
                   help=f"the address --foxglove listens on (default {FOXGLOVE_HOST}: this machine only)")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="arguments for rclpy (e.g. --params-file config/default.yaml)")
    p.set_defaults(handler=lambda args: run_guarded(lambda: run(args, prog), prog))


FOXGLOVE_PORT = 8765  # lce_car_ros.foxglove.server.DEFAULT_PORT (not imported: the SDK loads only with --foxglove)
FOXGLOVE_HOST = "127.0.0.1"


def foxglove_address(args: argparse.Namespace) -> tuple[str, int] | None:
    """(host, port) of ``--foxglove [PORT]`` and ``--foxglove-host HOST``, None without them;
    :class:`UsageError` for a port outside 1..65535, an empty host, or --foxglove-host without --foxglove."""
    if args.foxglove is None:
        if args.foxglove_host is not None:
            raise UsageError(f"--foxglove-host {shown(args.foxglove_host)}: allowed: only with --foxglove [PORT]")
        return None
    text = str(args.foxglove).strip()
    port = int(text) if text.isascii() and text.isdigit() and len(text) <= 5 else 0
    if not 1 <= port <= 65535:
        raise UsageError(f"--foxglove: got {shown(args.foxglove)}; allowed: a port number in 1..65535 "
                         f"(default {FOXGLOVE_PORT})")
    host = FOXGLOVE_HOST if args.foxglove_host is None else str(args.foxglove_host)
    if not host.strip() or host != host.strip() or "\n" in host:
        raise UsageError(f"--foxglove-host: got {shown(host)}; allowed: a host name or address, such as "
                         f"{FOXGLOVE_HOST} (default) or 0.0.0.0 (every interface)")
    return host, port


def ros_args_last(argv: Sequence[str]) -> list[str]:
    """Move a ``--ros-args ... [--]`` block to the end of ``argv`` (ROS 2's convention: ``--``
    ends the ROS arguments), so ``sim --ros-args -p x:=1 -- --duration 5`` parses."""
    argv = list(argv)
    if "--ros-args" not in argv:
        return argv
    start = argv.index("--ros-args")
    end = argv.index("--", start) if "--" in argv[start:] else len(argv)
    block = argv[start + 1 : end]
    return argv[:start] + argv[end + 1 :] + ["--ros-args", *block]


def _finite(name: str, value: float, low: float, high: float, *, low_open: bool = True) -> float:
    ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        left = "(" if low_open else "["
        raise UsageError(f"--{name}: got {value!r}; allowed: a finite number in {left}{low:g}, {high:g}]")
    return value


# Parameters every node of the twin declares besides its schema parameters (rclpy's own two,
# TwinNode's run id and observer mode).
COMMON_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service", "run_id", "observer_topics"})
RUN_OPTIONS = {"duration": "duration", "rtf": "rtf", "exchange_dt": "exchange-dt"}  # parameter → sim option


@dataclass(frozen=True)
class RosArgSettings:
    """What ``--ros-args`` sets: the schema parameters, and vehicle_odometry's run settings
    (``duration``, ``rtf``, ``exchange_dt``, ``substep`` → number) where given."""

    parameters: Parameters
    run: Mapping[str, float]


def ros_namespace(ros_args: Sequence[str]) -> str:
    """The namespace ``-r __ns:=NS`` (or ``--remap``) gives the twin's nodes, else ``/``."""
    ns = "/"
    for flag, value in itertools.pairwise(ros_args):
        if flag in ("-r", "--remap") and value.startswith("__ns:="):
            ns = value.removeprefix("__ns:=")
    return "/" + ns.strip("/") if ns.strip("/") else "/"


def declared_parameters(namespace: str = "/") -> dict[str, frozenset[str]]:
    """Fully qualified name → the parameters it declares, for the three nodes of the twin."""
    from lce_car_ros.nodes.vehicle_odometry import CONTROLS

    prefix = namespace.rstrip("/")
    return {f"{prefix}/{n.value}": COMMON_PARAMETERS | {s.name for s in owned_by(n)}
            | (frozenset(CONTROLS) if n is Node.VEHICLE_ODOMETRY else frozenset()) for n in OWNERS}


def _ros_values(ros: Sequence[str], namespace: str) -> dict[str, dict[str, SectionValue]]:
    """The values ``--params-file FILE`` and ``-p [NODE:]NAME:=VALUE`` give each node, in order."""
    declared = declared_parameters(namespace)
    out: dict[str, dict[str, SectionValue]] = {n: {} for n in declared}
    i = 0
    while i < len(ros):
        flag = ros[i]
        if flag in ("--params-file", "-p", "--param") and i + 1 >= len(ros):
            raise UsageError(f"--ros-args {flag}: needs a value")
        if flag == "--params-file":
            path = ros[i + 1]
            values = node_values(section_values(read_parameter_text(path), path), declared, path)
        elif flag in ("-p", "--param"):
            text = ros[i + 1]
            source = f"--ros-args {flag} {shown(text)}"
            target, sep, value = text.partition(":=")
            node, colon, name = target.rpartition(":")
            if not sep or not name or "\n" in value:
                raise UsageError(f"{source}: allowed: [NODE:]NAME:=VALUE on one line")
            section = ("/" + node.lstrip("/")) if colon else "/**"
            values = node_values([SectionValue(section, name, assignment_value(value, source), None, source)],
                                 declared, source)
        else:
            i += 1
            continue
        for n, given in values.items():
            out[n].update(given)
        i += 2
    return out


def _checked_run_setting(v: SectionValue, source: str) -> object:
    """A run setting of vehicle_odometry as sim takes it, or :class:`UsageError`."""
    if v.name == "paused" and v.value is not False:
        raise UsageError(f"{source}: paused = {shown(v.value)}; allowed: false (sim starts the twin itself; "
                         "pause it while it runs with `lce-car param set vehicle_odometry paused true`)")
    if v.name == "use_sim_time" and v.value is not True:
        raise UsageError(f"{source}: use_sim_time = {shown(v.value)}; allowed: true (the twin's stamps are "
                         "sim time from 0)")
    if v.name in ("duration", "rtf", "exchange_dt", "substep"):
        if isinstance(v.value, bool) or not isinstance(v.value, (int, float)):
            raise UsageError(f"{source}: {v.name} = {shown(v.value)}; allowed: a number")
        return float(v.value)
    return v.value


def ros_arg_settings(args: argparse.Namespace) -> RosArgSettings:
    """Defaults → --config → --ros-args (--params-file, -p [NODE:]NAME:=VALUE) → --set.

    A name none of the nodes a value is for declares is refused; so are ``paused: true`` and
    ``use_sim_time: false``. ``run_id`` is always a fresh one (docs/twin.md, "Parameter files").
    """
    params = resolved_parameters(args.config)
    by_node = _ros_values(list(args.ros_args), ros_namespace(args.ros_args))
    checked: dict[str, object] = {}
    run: dict[str, float] = {}
    for fqn, values in by_node.items():
        for name, v in values.items():
            source = v.source if v.line is None else f"{v.source}:{v.line}"
            if name in Parameters.SPECS:
                if spec(name).owner.value != fqn.rsplit("/", 1)[1]:
                    continue
                try:
                    checked[name] = spec(name).coerce(v.value)
                except ParameterError as exc:
                    raise UsageError(f"{source}: {exc}") from None
            else:
                value = _checked_run_setting(v, source)
                if name in ("duration", "rtf", "exchange_dt", "substep"):
                    assert isinstance(value, float)
                    run[name] = value
    params = Parameters.from_mapping(checked, base=params)
    return RosArgSettings(apply_assignments(args.assignments, params), run)


def parameters_with_ros_args(args: argparse.Namespace) -> Parameters:
    """The schema parameters of :func:`ros_arg_settings`."""
    return ros_arg_settings(args).parameters


def _run_option(args: argparse.Namespace, name: str, settings: RosArgSettings, default: float) -> float:
    """A run setting: the sim option, or the same parameter in --ros-args, or ``default``;
    both given and different is refused."""
    option = RUN_OPTIONS[name]
    given = getattr(args, option.replace("-", "_"))
    ros = settings.run.get(name)
    if given is not None and ros is not None and given != ros:
        raise UsageError(f"--{option}: got {given!r}, but --ros-args sets {name} = {ros!r}; allowed: one value "
                         "(drop one of them)")
    return float(given if given is not None else ros if ros is not None else default)


def _default_bag() -> Path:
    from lce_car_ros.nodes.recorder import default_bag_directory

    return Path(default_bag_directory())


def run(args: argparse.Namespace, prog: str = "lce-car sim") -> int:
    from lce_car_ros.nodes._dds import dds_output_to_stderr, require_startable
    from lce_car_ros.nodes._lockstep import SystemExitError
    from lce_car_ros.nodes.sim import (
        DEFAULT_DURATION,
        SUMMARY_ROWS,
        SimConfig,
        TwinResult,
        run_twin,
    )

    require_startable()  # a domain id or DDS profile that cannot start: one line, exit 2, before any file
    settings = ros_arg_settings(args)
    parameters = settings.parameters
    duration = _finite("duration", _run_option(args, "duration", settings, DEFAULT_DURATION), 0.0, 1e9,
                       low_open=False)
    from lce_car_ros.nodes.vehicle_odometry import EXCHANGE_DT_RANGE

    exchange_dt = _finite("exchange-dt", _run_option(args, "exchange_dt", settings, DEFAULT_EXCHANGE_DT),
                          *EXCHANGE_DT_RANGE, low_open=False)
    rtf = _finite("rtf", _run_option(args, "rtf", settings, 0.0), 0.0, 1e6, low_open=False)
    substep = _finite("ros-args substep", settings.run.get("substep", DEFAULT_SUBSTEP), 1e-6, 1.0)
    if duration > 0 and duration < exchange_dt:
        raise UsageError(f"--duration: got {duration!r}; allowed: 0 or at least --exchange-dt ({exchange_dt!r})")
    bag = None
    if args.bag is not None and not args.bag.strip():
        raise UsageError(f"--bag: got {args.bag!r}; allowed: a new directory path (or --no-record)")
    if args.bag:
        bag = Path(args.bag)
        if bag.exists():
            raise UsageError(f"{bag}: already exists; refusing to overwrite it (choose a new path)")
    elif not args.no_record:
        bag = _default_bag()
    config = SimConfig(parameters=parameters, duration=duration, exchange_dt=exchange_dt, substep=substep, rtf=rtf,
                       processes=args.processes, bag=bag, ros_args=tuple(args.ros_args), quiet=args.quiet,
                       respawns=0 if args.no_respawn else SimConfig.respawns,
                       keep_arrays=False, summary_rows=SUMMARY_ROWS)

    def status(result: TwinResult, wall: float) -> None:
        if args.quiet:
            return
        builder = result.builder
        if builder is None or builder.first_row is None or len(builder.rows) < 2:
            return
        t, theta = builder.rows[-1][0], builder.rows[-1][1]
        v = parameters.wheel_radius * (theta - builder.first_row[1]) / t if t > 0 else math.nan
        pattern = summarize(result.builder.trajectory()).pattern.value if result.builder else "-"
        print(f"t = {t:9.2f} τ   v̄ so far = {v:8.4f} L_i/τ   pattern so far: {pattern:15s}"
              f"   {t / wall:6.1f} τ/s", file=sys.stderr, flush=True)

    address = foxglove_address(args)
    live = None
    if address is not None:
        from lce_car_ros.foxglove.server import bind

        live = bind(*address)  # before the twin: a port in use stops here, before any bag exists
        print(f"{prog}: Foxglove live view on {live.url} (in Foxglove: Open connection → Foxglove WebSocket)",
              file=sys.stderr, flush=True)
    try:
        with dds_output_to_stderr():  # Fast DDS logs on stdout; stdout holds only sim's own output
            result = run_twin(config, on_status=status, attach=[live.attach] if live is not None else [])
    except RuntimeError as exc:
        if type(exc).__name__ != "UnknownROSArgsError":  # rclpy's, raised by rclpy.init
            raise LceCarError(str(exc)) from None
        raise UsageError(
            f"--ros-args: unknown ROS arguments {exc}; allowed: ROS 2 arguments (--params-file FILE, "
            "-p NAME:=VALUE, --log-level LEVEL, ...); put sim options before --ros-args or end the ROS "
            "arguments with --"
        ) from None
    except TimeoutError as exc:
        raise LceCarError(str(exc)) from None
    except SystemExitError as exc:  # a node refused its start value (e.g. -p observer_topics:=x)
        raise UsageError(str(exc)) from None
    finally:
        if live is not None:
            live.close()  # run_twin closes it too; this covers a failure before it attached
    s = result.summary
    attractor = _attractor(parameters, result)
    payload = {
        "pattern": s.pattern.value if s else None,
        "mean_speed": s.mean_speed if s else None,
        "amplitude": s.amplitude if s else None,
        "period": s.period if s else None,
        "cycles": s.cycles if s else 0,
        "exchanges": result.exchanges,
        "sim_time": result.exchanges * exchange_dt,
        "wall_s": result.wall_s,
        "steps_per_s": result.steps_per_s,
        "tau_per_wall_s": result.exchanges * exchange_dt / result.wall_s if result.wall_s > 0 else None,
        "real_time_factor": result.exchanges * exchange_dt * parameters.time_scale / result.wall_s
        if result.wall_s > 0 else None,
        "interrupted": result.interrupted,
        # ResetSimulation calls taken: the summary and exchanges are of the segment since the last
        "resets": result.resets,
        "respawned": result.respawned,
        "summary_from": result.builder.window_start if result.builder is not None else 0.0,
        "run_id": result.run_id,
        "foreign_messages": result.foreign_total,
        "foreign_by_participant": result.foreign,
        "foreign_publishers": result.foreign_publishers,
        "mode": "processes" if args.processes else "composed",
        "exchange_dt": exchange_dt,
        "bag": str(bag) if bag is not None else None,
        "parameters": parameters.as_dict(),
        # pattern, mean_speed, amplitude and period above are this run's own window averages (from
        # summary_from on): they still carry the transient. The converged values are these:
        "attractor": attractor,
    }
    if result.foreign_total:
        print(f"{prog}: warning: ignored {result.foreign_total} foreign messages (not of run "
              f"{result.run_id}; another participant publishes the twin's topics on this ROS domain): "
              + "; ".join(f"{who}: {sum(c.values())}" for who, c in sorted(result.foreign.items())),
              file=sys.stderr)
    if result.foreign_publishers:
        from lce_car_ros.bag.writer import foreign_publishers_line

        print(f"{prog}: warning: {foreign_publishers_line(result.foreign_publishers)}", file=sys.stderr)
    if args.json:
        print_json(payload)
    else:
        def fmt(v: object) -> str:
            return f"{v:.6g}" if isinstance(v, float) and math.isfinite(v) else "-"

        print(f"pattern      {payload['pattern'] or '-'}{'  (interrupted)' if result.interrupted else ''}")
        if attractor is None:
            found_by = f"lce-car analyze {bag} finds it" if bag is not None else "not recorded (--no-record)"
            print(f"attractor    - (interrupted, or parameters changed during the run; {found_by})")
        elif attractor["converged"]:
            print(f"attractor    {attractor['pattern']}: v̄ {fmt(attractor['mean_speed'])} L_i/τ, "
                  f"A {fmt(attractor['amplitude'])} L_i, period {fmt(attractor['period'])} τ "
                  f"(converged, {attractor['method']}; from the run's final state)")
        else:
            print(f"attractor    NOT CONVERGED ({attractor['reason']})")
        start = result.builder.window_start if result.builder is not None else 0.0
        half = 0.5 * (start + result.exchanges * exchange_dt)
        print(f"run average  v̄ {fmt(payload['mean_speed'])} L_i/τ, A {fmt(payload['amplitude'])} L_i over "
              f"t ≥ {fmt(half)} τ of this run (still carries the transient)")
        print(f"exchanges    {result.exchanges} of Δ = {exchange_dt:g} τ ({payload['mode']}), "
              f"{fmt(result.steps_per_s)} steps/s, {fmt(payload['tau_per_wall_s'])} τ/s, "
              f"real-time factor {fmt(payload['real_time_factor'])}")
        print(f"bag          {bag if bag is not None else '- (not recorded)'}")
        if result.resets:
            print(f"resets       {result.resets} (ResetSimulation): the lines above are of the run since the last one")
        if result.foreign_total:
            print(f"foreign      {result.foreign_total} messages ignored (not of run {result.run_id})")
    return 0
