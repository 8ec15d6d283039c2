"""``lce-car param list|get|set|describe NODE [NAME [VALUE]]``: ``ros2 param`` without the ros2 CLI.

A small rclpy client of the standard parameter services of NODE (``/NODE/list_parameters``,
``get_parameters``, ``set_parameters``, ``describe_parameters``). VALUE is typed as
``ros2 param set`` types it: an integer, else a float, else true/false, else a string.
Exit status: 0 done, 1 the node refused the change (its reason is printed), 2 bad input
(unknown node or parameter, malformed command line).
"""

# rclpy and the nodes are imported when the subcommand runs, so other subcommands stay light.
# ruff: noqa: PLC0415

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from lce_car_ros.cli._common import EXIT_BAD_INPUT, EXIT_MISMATCH, UsageError
from lce_car_ros.core.errors import LceCarError

ACTIONS = ("list", "get", "set", "describe")


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "param", help="list, get, set or describe a running node's parameters",
        description="Client of the standard ROS 2 parameter services of a running node (like `ros2 param`).",
    )
    p.add_argument("action", choices=ACTIONS, help="what to do")
    p.add_argument("node", metavar="NODE", help="node name, e.g. lce_engine or /lce_engine")
    p.add_argument("name", metavar="NAME", nargs="?", help="parameter name (get, set, describe)")
    p.add_argument("value", metavar="VALUE", nargs="?", help="new value (set)")
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the node (default 5)")
    p.set_defaults(handler=run)


def parse_value(text: str) -> Any:
    """Type a command-line value the way ``ros2 param set`` does."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        pass
    else:
        return value
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    return text


class NodeNotFoundError(LceCarError):
    """No node of that name answered on its parameter services."""


def _type_name(t: int) -> str:
    from rcl_interfaces.msg import ParameterType

    names = {getattr(ParameterType, n): n.removeprefix("PARAMETER_").lower() for n in dir(ParameterType)
             if n.startswith("PARAMETER_")}
    return names.get(t, str(t))


def _value_text(v: Any) -> str:
    from lce_car_ros.nodes._params import from_value_msg

    value = from_value_msg(v)
    if value is None:
        return "(not set)"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value) if not isinstance(value, str) else value


def run(args: argparse.Namespace) -> int:
    if args.action in ("get", "describe") and (args.name is None or args.value is not None):
        raise UsageError(f"param {args.action}: needs NODE NAME (see --help)")
    if args.action == "set" and (args.name is None or args.value is None):
        raise UsageError("param set: needs NODE NAME VALUE (see --help)")
    if args.action == "list" and args.name is not None:
        raise UsageError("param list: needs only NODE (see --help)")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f"--timeout: got {args.timeout!r}; allowed: a finite number > 0")
    node_name = "/" + args.node.strip("/")
    from lce_car_ros.nodes._dds import apply_defaults

    apply_defaults()

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import try_shutdown

    context = rclpy.context.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        client = rclpy.create_node("lce_car_param_client", context=context, start_parameter_services=False)
        return _act(client, node_name, args)
    finally:
        try_shutdown(context=context)


def _call(node: Any, srv_type: Any, service: str, request: Any, timeout: float) -> Any:
    import rclpy

    cli = node.create_client(srv_type, service)
    if not cli.wait_for_service(timeout_sec=timeout):
        raise NodeNotFoundError(f"node {service.rsplit('/', 1)[0]!r}: no parameter service answered within "
                                f"{timeout:g} s; allowed: the name of a running node (e.g. lce_engine)")
    from rclpy.executors import SingleThreadedExecutor

    future = cli.call_async(request)
    executor = SingleThreadedExecutor(context=node.context)
    rclpy.spin_until_future_complete(node, future, executor=executor, timeout_sec=timeout)
    executor.shutdown()
    if not future.done():
        raise NodeNotFoundError(f"{service}: no reply within {timeout:g} s")
    return future.result()


def _act(node: Any, target: str, args: argparse.Namespace) -> int:
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters

    from lce_car_ros.nodes._params import ros_parameter

    t = args.timeout
    if args.action == "list":
        reply = _call(node, ListParameters, f"{target}/list_parameters", ListParameters.Request(), t)
        for name in sorted(reply.result.names):
            print(name)
        return 0
    described = _call(node, DescribeParameters, f"{target}/describe_parameters",
                      DescribeParameters.Request(names=[args.name]), t)
    known = _call(node, ListParameters, f"{target}/list_parameters", ListParameters.Request(), t).result.names
    if args.name not in known:
        print(f"lce-car: error: node {target!r} has no parameter {args.name!r}; allowed: one of "
              f"{', '.join(sorted(known))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.action == "describe":
        d = described.descriptors[0]
        print(f"parameter    {d.name}")
        print(f"type         {_type_name(d.type)}")
        print(f"description  {d.description}")
        if d.additional_constraints:
            print(f"constraints  {d.additional_constraints}")
        for r in d.floating_point_range:
            print(f"range        [{r.from_value!r}, {r.to_value!r}]" + (f" step {r.step!r}" if r.step else ""))
        for r in d.integer_range:
            print(f"range        [{r.from_value}, {r.to_value}]" + (f" step {r.step}" if r.step > 1 else ""))
        print(f"read-only    {'yes' if d.read_only else 'no'}")
        return 0
    if args.action == "get":
        reply = _call(node, GetParameters, f"{target}/get_parameters", GetParameters.Request(names=[args.name]), t)
        print(_value_text(reply.values[0]))
        return 0
    value = parse_value(args.value)
    request = SetParameters.Request(parameters=[ros_parameter(args.name, value).to_parameter_msg()])
    result = _call(node, SetParameters, f"{target}/set_parameters", request, t).results[0]
    if not result.successful:
        print(f"lce-car: set refused: {result.reason or 'no reason given'}", file=sys.stderr)
        return EXIT_MISMATCH
    print(f"set {args.name} = {args.value}")
    return 0
