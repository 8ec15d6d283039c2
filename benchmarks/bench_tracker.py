"""Benchmark of the tracker (issue 19): readings per second on one core and the latency from a
reading to its published estimate.

Feeds ``--readings`` encoder readings of the stand-in car's model (100 Hz, 4096 counts, 0.5
count noise) into the ``tracker`` node's subscription callback in this process, pinned to one
core, with every publisher live (tracked/odom, joint_states, temperatures, prediction,
/diagnostics): the latency is the callback's time from the reading's arrival to its last
publish; the rate is readings over the total wall time, and over the process's CPU time (what
one core gives when it is not shared). DDS transport is not included.
Run: ``.venv/bin/python benchmarks/bench_tracker.py [--readings 3000] [--members 64]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--readings", type=int, default=3000)
    parser.add_argument("--members", type=int, default=64)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import rclpy  # noqa: PLC0415
    from rclpy.parameter import Parameter  # noqa: PLC0415
    from sensor_msgs.msg import JointState  # noqa: PLC0415

    from lce_car_ros.core.schema import Parameters  # noqa: PLC0415
    from lce_car_ros.estimation.sensor import Encoder  # noqa: PLC0415
    from lce_car_ros.estimation.synthetic import EncoderCar  # noqa: PLC0415
    from lce_car_ros.nodes._dds import apply_defaults  # noqa: PLC0415
    from lce_car_ros.nodes.tracker import Tracker  # noqa: PLC0415

    apply_defaults()
    rclpy.init()
    car = EncoderCar(Parameters(), Encoder(), seed=1)
    msgs = []
    for _ in range(args.readings + 2):
        t, y = car.read()
        msg = JointState()
        stamp = round((1000.0 + t) * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp // 10**9, stamp % 10**9
        msg.name = ["wheel"]
        msg.position = [y]
        msgs.append(msg)
    node = Tracker(parameter_overrides=[Parameter("members", value=args.members)])  # type: ignore[no-untyped-call]
    started = time.perf_counter()
    cpu = time.process_time()
    for msg in msgs:
        node._on_reading(msg)
    wall = time.perf_counter() - started
    cpu = time.process_time() - cpu
    lat = np.asarray(node.summary.latencies_s) * 1e3
    print(f"tracker, {args.members} members, one core: {len(lat)} readings in {wall:.2f} s = "
          f"{len(lat) / wall:.0f} readings/s wall; {cpu:.2f} s of CPU = {len(lat) / cpu:.0f} readings per CPU second "
          f"(need ≥ 200; wall and CPU differ when other processes share the core: load average "
          f"{os.getloadavg()[0]:.1f})")
    print(f"latency reading → published estimate: median {np.median(lat):.2f} ms, p95 {np.percentile(lat, 95):.2f} ms, "
          f"max {lat.max():.2f} ms (need median ≤ 10 ms)")
    print(f"alarms over {args.readings / 100:.0f} s of an unchanged car: {len(node.summary.alarms)}")
    node.destroy_node()  # type: ignore[no-untyped-call]
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
