"""Why a signal must end the executor turn itself (issue 12 item 5, docs/faults.md): rclpy's
EventsExecutor does not return from ``spin_until_future_complete`` at its timeout while
callbacks keep making events, as a twin running flat out does. A handler that only set a flag
(sim's before) left sim in that turn for good; ``sim._Stop`` completes the turn's future."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from std_msgs.msg import Empty

from lce_car_ros.nodes.executor import make_executor
from lce_car_ros.nodes.sim import _Stop

pytestmark = pytest.mark.ros


@pytest.fixture
def flooding(ros_domain: int) -> Iterator[Any]:
    """An executor whose one callback publishes the next message: events never stop coming."""
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("flood", context=context)
    pub = node.create_publisher(Empty, "flood", QoSProfile(depth=10))
    node.create_subscription(Empty, "flood", lambda _m: pub.publish(Empty()), QoSProfile(depth=10))
    executor = make_executor(context)
    executor.add_node(node)
    for _ in range(5):
        pub.publish(Empty())
    try:
        yield executor
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def _spin_turn(executor: Any, turn: Future, alarm_s: float, on_alarm: Any) -> float:
    """Wall seconds one 0.05 s turn lasted, a SIGALRM ``alarm_s`` in calling ``on_alarm``."""
    old = signal.signal(signal.SIGALRM, on_alarm)
    started = time.monotonic()
    try:
        signal.setitimer(signal.ITIMER_REAL, alarm_s)
        executor.spin_until_future_complete(turn, timeout_sec=0.05)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return time.monotonic() - started


def test_the_stop_handler_ends_a_turn_that_events_keep_going(flooding: Any) -> None:
    stop = _Stop()
    stop.turn = Future()  # type: ignore[no-untyped-call]
    lasted = _spin_turn(flooding, stop.turn, 0.3, stop)
    assert stop.requested and lasted < 15.0, lasted  # without the handler the turn never ends


def test_a_flag_alone_does_not_end_it(flooding: Any) -> None:
    """The executor's own timeout does not hold under a flood (what the stop handler works around):
    a turn with only a flag set at 0.3 s is still running 1 s later, ended then by a second alarm."""
    if type(flooding).__name__ != "EventsExecutor":
        pytest.skip("LCE_CAR_EXECUTOR=single: SingleThreadedExecutor honours its timeout")
    turn: Future = Future()  # type: ignore[no-untyped-call]
    seen: list[float] = []

    def flag_then_end(*_: object) -> None:
        seen.append(time.monotonic())
        if len(seen) == 1:
            signal.setitimer(signal.ITIMER_REAL, 1.0)  # the second alarm ends the turn
        else:
            turn.set_result(False)  # type: ignore[no-untyped-call]

    lasted = _spin_turn(flooding, turn, 0.3, flag_then_end)
    assert len(seen) == 2 and lasted >= 1.2, (seen, lasted)
