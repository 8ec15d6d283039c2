"""Where the composed twin's time goes: its rate against the relay ring with parts taken away.

An ablation, not a supported mode: it runs the composed twin (base case, observer topics on
demand, nobody subscribing) as ``lce-car sim --no-record`` does, then

* ``no /clock`` — the nodes without ``use_sim_time`` (so without their /clock subscriptions),
* ``no monitor`` — the three nodes alone, timed from unpause to the last wheel step,
* both,

each against a relay ring measured just before it (benchmarks/bench_twin.py), and prints the
medians of ``--repeats`` rounds. It shows how much of the gap to the ring is /clock and the
monitor and how much is the nodes' own work.

    PYTHONPATH=. .venv/bin/python benchmarks/twin_ceiling.py [--duration 100] [--repeats 3]

Runs on loopback in its own ROS domain (ROS_DOMAIN_ID, default 94).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

os.environ.setdefault("ROS_DOMAIN_ID", "94")

import rclpy
from rclpy.parameter import Parameter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_twin import ring_composed

from lce_car_ros.core.schema import Node, Parameters
from lce_car_ros.nodes import _lockstep, sim, topics
from lce_car_ros.nodes._dds import apply_defaults

apply_defaults()  # the twin's DDS defaults (loopback, UDP), for the ring too


@contextmanager
def without_sim_time() -> Iterator[None]:
    original = _lockstep.TwinNode.__init__

    def init(self: Any, *, parameter_overrides: Any = (), **kwargs: Any) -> None:
        original(self, parameter_overrides=[*parameter_overrides, Parameter("use_sim_time", value=False)], **kwargs)

    _lockstep.TwinNode.__init__ = init  # type: ignore[method-assign]
    try:
        yield
    finally:
        _lockstep.TwinNode.__init__ = original  # type: ignore[method-assign]


def with_monitor(duration: float) -> float:
    return sim.run_twin(sim.SimConfig(Parameters(), duration=duration, keep_arrays=False, quiet=True)).steps_per_s


def nodes_alone(duration: float) -> float:
    """Exchanges per second of the three composed nodes with no monitor (to odometry's last step)."""
    context = rclpy.context.Context()
    rclpy.init(context=context)
    config = sim.SimConfig(Parameters(), duration=duration, keep_arrays=False)
    nodes = sim._composed_nodes(config, context)
    executor = sim.make_executor(context)
    for n in nodes.values():
        executor.add_node(n)
    odometry = nodes[Node.VEHICLE_ODOMETRY]
    engine = nodes[Node.LCE_ENGINE]
    deadline = time.monotonic() + 30
    while (odometry.pubs[topics.WHEEL_STEP.name].get_subscription_count() < 1
           or engine.pubs[topics.TORQUE_LAW.name].get_subscription_count() < 1):
        executor.spin_once(timeout_sec=0.01)
        if time.monotonic() > deadline:
            raise TimeoutError("the nodes did not match")
    started = time.monotonic()
    odometry.set_parameters([Parameter("paused", value=False)])
    while not odometry.finished:
        executor.spin_once(timeout_sec=0.1)
    wall = time.monotonic() - started
    executor.shutdown()
    for n in nodes.values():
        n.destroy_node()
    rclpy.try_shutdown(context=context)
    return config.exchanges / wall


def main() -> int:
    ap = argparse.ArgumentParser(description="composed twin rate with /clock and/or the monitor taken away")
    ap.add_argument("--duration", type=float, default=100.0, help="τ per twin run")
    ap.add_argument("--trips", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    variants = (("twin as sim runs it", False, with_monitor), ("no /clock", True, with_monitor),
                ("no monitor", False, nodes_alone), ("no /clock, no monitor", True, nodes_alone))
    with_monitor(5.0)  # warm-up
    rates: dict[str, list[tuple[float, float]]] = {label: [] for label, _, _ in variants}
    for _ in range(args.repeats):
        for label, no_clock, run in variants:
            ring = ring_composed(args.trips)
            if no_clock:
                with without_sim_time():
                    twin = run(args.duration)
            else:
                twin = run(args.duration)
            rates[label].append((ring, twin))
    print(f"composed, base case, Δ = 0.05 τ, observer topics on demand; medians of {args.repeats} rounds")
    print("| variant | relay ring trips/s | twin exchanges/s | twin / ring | µs per exchange |")
    print("|---|---|---|---|---|")
    for label, _, _ in variants:
        ring = statistics.median(r for r, _ in rates[label])
        twin = statistics.median(t for _, t in rates[label])
        print(f"| {label} | {ring:.0f} | {twin:.0f} | {twin / ring:.2f} | {1e6 / twin:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
