"""``validator``: replay a recorded run over DDS and check it against the reference trajectory.

``ros2 run lce_car_ros validator --ros-args -p bag:=DIR [-p reference:=FILE] [-p rate:=X]``

1. reads the bag and runs every check of :mod:`lce_car_ros.analysis.validation` (the
   parameters and every change rebuilt from ``/lce_car/parameter_changes``; the reference
   from the core, or the given file);
2. replays the bag's messages on their topics (offered keep-all, reliable, transient-local, so
   that any reader matches), in log-time order:
   ``rate`` 0 = as fast as possible (default), else the recorded timing divided by ``rate``;
   the writers keep all history, so no reader misses a sample for the writer's sake;
3. publishes the result on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, one status
   ``lce_car/validation``: level OK or ERROR, message MATCH/MISMATCH, one key per check).

``wait_for_subscribers`` (int, default 0): before replaying, wait up to 10 s until
``/clock`` and ``/diagnostics`` each have that many subscribers. Exit status 0 match,
1 mismatch, 2 unreadable input (one line on stderr, nothing published).
"""

from __future__ import annotations

import importlib
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import try_shutdown

from lce_car_ros.analysis.validation import ValidationReport, format_report, validate
from lce_car_ros.bag.qos import Qos
from lce_car_ros.bag.reader import Bag, read_bag
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.nodes._dds import apply_defaults
from lce_car_ros.nodes.topics import DIAGNOSTICS

STATUS_NAME = "lce_car/validation"


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type``; :class:`LceCarError` if it is not installed."""
    package, _, name = type_name.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError):
        raise LceCarError(f"message type {type_name}: not installed; cannot replay it") from None


def qos_profile(record: Qos | None) -> QoSProfile:
    """The replay QoS: keep-all, reliable, transient-local. Every reader matches it whatever
    reliability and durability it asks for, and no sample is dropped before a reliable reader
    acknowledged it, however fast the replay (the recorded depth is only a reader's concern)."""
    del record
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_ALL,
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def diagnostics_message(report: ValidationReport, stamp: Any = None) -> DiagnosticArray:
    status = DiagnosticStatus()
    status.level = DiagnosticStatus.OK if report.passed else DiagnosticStatus.ERROR
    status.name = STATUS_NAME
    status.message = "MATCH" if report.passed else "MISMATCH"
    status.hardware_id = report.bag
    values = [KeyValue(key="reference", value=report.reference),
              KeyValue(key="coverage.t_end", value=repr(report.coverage.get("t_end"))),
              KeyValue(key="coverage.complete", value=str(report.coverage.get("complete")))]
    if report.start_exchange:  # a bag that starts at a snapshot (a recorder started late)
        values.append(KeyValue(key="start_exchange", value=str(report.start_exchange)))
    for c in report.checks:
        mark = "ok" if c.passed else "FAIL"
        values.append(KeyValue(key=f"{c.group}.{c.name}", value=f"{mark} {c.value!r} (allowed {c.tolerance!r})"))
    values += [KeyValue(key="note", value=n) for n in report.notes]
    status.values = values
    array = DiagnosticArray()
    if stamp is not None:
        array.header.stamp = stamp
    array.status = [status]
    return array


class Replayer:
    """Publishers for every topic of a bag, publishing its raw CDR messages in log-time order."""

    def __init__(self, node: Node, bag: Bag) -> None:
        self.node = node
        self.bag = bag
        self.publishers = {
            name: node.create_publisher(message_class(info.type), name,
                                        qos_profile(info.offered_qos[0] if info.offered_qos else None))
            for name, info in bag.topics.items()
        }

    def run(self, rate: float) -> int:
        order = sorted(range(len(self.bag.messages)), key=lambda i: (self.bag.messages[i].log_time, i))
        if not order:
            return 0
        start_log = self.bag.messages[order[0]].log_time
        start_wall = time.monotonic()
        for i in order:
            m = self.bag.messages[i]
            if rate > 0:
                due = start_wall + (m.log_time - start_log) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.publishers[m.topic].publish(m.data)
        return len(order)


def _wait_for(node: Node, publishers: Sequence[Any], count: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while count > 0 and time.monotonic() < deadline:
        if all(p.get_subscription_count() >= count for p in publishers):
            return
        time.sleep(0.02)
    del node


# Wall s a replay looks for a running twin before it publishes. Longer than sim's LOOK_S (0.5 s): on a
# loaded 2-core machine (two busy loops beside the suite) discovery of a running twin took longer than
# 0.5 s and the replay went ahead; a replay is rare and a few seconds before it cost nothing.
REPLAY_LOOK_S = 3.0


def _refuse_a_running_twin(node: Node) -> None:
    """:class:`LceCarError` when a twin's nodes are in the graph in this namespace: the replay would
    put another run's messages on its topics, which its recorder counts as foreign (issue 20: a
    replay into a running twin gave it 25 foreign messages). Looks for ``REPLAY_LOOK_S``."""
    from lce_car_ros.nodes.sim import TWIN_NAMES  # noqa: PLC0415 - the twin's names, one place

    until = time.monotonic() + REPLAY_LOOK_S
    names: list[str] = []
    while time.monotonic() < until and not names:
        names = sorted({n for n, ns in node.get_node_names_and_namespaces()
                        if ns == node.get_namespace() and n in TWIN_NAMES})
        time.sleep(0.05)
    if names:
        namespace = node.get_namespace()
        where = "/" if namespace == "/" else namespace + "/"
        domain = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
        raise LceCarError(f"a twin is running on ROS_DOMAIN_ID={domain} in namespace {namespace} "
                          f"({', '.join(where + n for n in names)}): a replay would put another run's messages on "
                          "its topics; nothing replayed; allowed: stop it, or replay with another ROS_DOMAIN_ID or "
                          "--ros-args -r __ns:=/<name>")


def replay_and_publish(bag_path: str, report: ValidationReport, *, rate: float = 0.0,
                       wait_for_subscribers: int = 0, node: Node | None = None) -> int:
    """Replay ``bag_path`` and publish ``report`` (own rclpy context unless ``node`` is given)."""
    bag = read_bag(bag_path)
    context = None
    if node is None:
        context = Context()
        apply_defaults()
        rclpy.init(context=context)
        node = Node("validator", context=context)
    try:
        _refuse_a_running_twin(node)
        replayer = Replayer(node, bag)
        diag_pub = replayer.publishers.get(DIAGNOSTICS.name) or node.create_publisher(
            DiagnosticArray, DIAGNOSTICS.name, DIAGNOSTICS.qos())
        watched = [diag_pub] + ([replayer.publishers["/clock"]] if "/clock" in replayer.publishers else [])
        _wait_for(node, watched, wait_for_subscribers)
        count = replayer.run(rate)
        last = max((m.log_time for m in bag.messages), default=0)
        stamp = rclpy.time.Time(nanoseconds=last).to_msg()
        diag_pub.publish(diagnostics_message(report, stamp))
        # let reliable readers fetch the last samples before the participant goes away
        pubs = list(replayer.publishers.values())
        deadline = time.monotonic() + 2.0
        for p in pubs:
            p.wait_for_all_acked(rclpy.duration.Duration(seconds=max(0.0, deadline - time.monotonic())))
        return count
    finally:
        if context is not None:
            node.destroy_node()  # type: ignore[no-untyped-call]
            try_shutdown(context=context)


def _param(node: Node, name: str, default: Any, kind: type, allowed: str) -> Any:
    """A node parameter of any ROS type, converted to ``kind`` (an int is fine for a float)."""
    value = node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, bool):
        raise LceCarError(f"parameter {name!r}: got {value!r}; allowed: {allowed}")
    if not isinstance(value, kind):
        raise LceCarError(f"parameter {name!r}: got {value!r}; allowed: {allowed}")
    return value


def main(args: Sequence[str] | None = None) -> int:
    from lce_car_ros.nodes._cli import exit_on_help  # noqa: PLC0415 - shared -h (nodes/_cli.py)

    exit_on_help("validator", __doc__, args)
    apply_defaults()
    rclpy.init(args=None if args is None else list(args))
    node = Node("validator")
    try:
        bag_path = _param(node, "bag", "", str, "a bag directory path")
        reference_path = _param(node, "reference", "", str, "a reference file path")
        rate = _param(node, "rate", 0.0, float, "0 (as fast as possible) or a number > 0")
        wait = _param(node, "wait_for_subscribers", 0, int, "an integer >= 0")
        if not bag_path:
            raise LceCarError("parameter 'bag' is not set; allowed: -p bag:=DIR (a bag directory)")
        if not (rate >= 0.0 and rate < float("inf")):
            raise LceCarError(f"parameter 'rate': got {rate!r}; allowed: 0 (as fast as possible) or a number > 0")
        from lce_car_ros.analysis.bag_series import load_run  # noqa: PLC0415
        from lce_car_ros.analysis.references import load  # noqa: PLC0415

        reference = load(reference_path) if reference_path else None
        report = validate(load_run(bag_path), reference)
        count = replay_and_publish(bag_path, report, rate=rate, wait_for_subscribers=wait, node=node)
        print(format_report(report))
        print(f"replayed   {count} messages")
        return 0 if report.passed else 1
    except LceCarError as exc:
        print(f"validator: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
