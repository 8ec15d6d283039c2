"""lce_car_ros/foxglove/channels.py: the relay readers' QoS. A relay thread that is held up
(a loaded machine) must not lose /clock: the server's time and the /clock channel would skip
exchanges (test_services' play from 0 once saw its first 14 times after play missing)."""

from __future__ import annotations

import time

import pytest

pytest.importorskip("rclpy")

from lce_car_ros.foxglove.channels import CLOCK_READER_DEPTH, READER_DEPTH, reader_qos
from lce_car_ros.nodes import topics

pytestmark = pytest.mark.ros

HELD = 300  # /clock messages published while the reader's thread takes none: 0.3 s at --rtf 5


def _received_after_a_stall(depth: int) -> list[int]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("relay_probe", context=context)
        got: list[int] = []
        node.create_subscription(Clock, "/clock", lambda m: got.append(m.clock.nanosec), reader_qos(False, depth))
        pub = node.create_publisher(Clock, "/clock", topics.CLOCK.qos())  # as vehicle_odometry publishes it
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "no match"
            executor.spin_once(timeout_sec=0.05)
        for i in range(1, HELD + 1):  # nobody takes them meanwhile: the relay thread is held up
            msg = Clock()
            msg.clock.nanosec = i * 5_000_000
            pub.publish(msg)
        time.sleep(0.5)  # delivered into the reader's history
        end = time.monotonic() + 5.0
        while time.monotonic() < end and len(got) < HELD:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
        return got
    finally:
        rclpy.try_shutdown(context=context)


def test_a_held_up_relay_loses_no_clock_but_the_other_readers_keep_their_depth(ros_domain: int) -> None:
    assert topics.CLOCK.depth is not None and topics.CLOCK.depth <= CLOCK_READER_DEPTH
    assert _received_after_a_stall(CLOCK_READER_DEPTH) == [i * 5_000_000 for i in range(1, HELD + 1)]
    # the other channels' readers: the oldest are dropped, by design (a live view never makes the
    # twin wait); what /clock's reader did before
    dropped = _received_after_a_stall(READER_DEPTH)
    assert dropped == [i * 5_000_000 for i in range(HELD - READER_DEPTH + 1, HELD + 1)]
