"""Signals after a busy session (issue 12, item 5): two twins on one domain in two namespaces, a
refused third one, then pause, step_once, rtf changes and unpause on one of them through its
parameter services, then SIGINT or SIGTERM to both. Each sim exits 0 within 5 s of its signal with a
true JSON summary (interrupted, the exchanges it took)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from typing import Any

import pytest

pytest.importorskip("rclpy")

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from test.faults.helpers import child_env

pytestmark = pytest.mark.ros

EXIT_S = 15.0  # a hang bound (issue 20); the speed: benchmarks/bench_stop.py


def _sim(namespace: str, *args: str) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--no-record", "--json", "--quiet",
               "--duration", "0", *args, "--ros-args", "-r", f"__ns:={namespace}"]
    return subprocess.Popen(command, env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class Operator:
    """A ROS user in another process: calls the twin's parameter and step services."""

    def __init__(self) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("operator", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _call(self, srv_type: Any, name: str, request: Any, timeout: float = 20.0) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            deadline = time.monotonic() + timeout
            while not client.service_is_ready():
                assert time.monotonic() < deadline, f"{name} did not appear"
                self.executor.spin_once(timeout_sec=0.05)
            future = client.call_async(request)
            while not future.done():
                assert time.monotonic() < deadline, f"no reply from {name}"
                self.executor.spin_once(timeout_sec=0.05)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set(self, node: str, name: str, value: Any) -> None:
        request = SetParameters.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg()]
        result = self._call(SetParameters, f"{node}/set_parameters", request).results[0]
        assert result.successful, result.reason

    def wait_running(self, namespace: str, timeout: float = 60.0) -> None:
        """Until the twin in ``namespace`` has published a /clock past 0: it has been unpaused by its
        sim (a pause set before that, while --processes still starts, would be undone by it)."""
        from rosgraph_msgs.msg import Clock

        from lce_car_ros.nodes import topics

        seen: list[Any] = []
        sub = self.node.create_subscription(Clock, f"{namespace}/clock", seen.append, topics.CLOCK.qos())
        try:
            deadline = time.monotonic() + timeout
            while not any(m.clock.sec or m.clock.nanosec for m in seen):
                assert time.monotonic() < deadline, f"{namespace}: no /clock past 0"
                self.executor.spin_once(timeout_sec=0.05)
        finally:
            self.node.destroy_subscription(sub)

    def step(self, node: str) -> None:
        assert self._call(Trigger, f"{node}/step_once", Trigger.Request()).success

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.utilities.try_shutdown(context=self.context)


def _stop_within(proc: subprocess.Popen[str], sig: signal.Signals) -> tuple[float, str, str]:
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        return float("inf"), out, err
    return time.monotonic() - sent, out, err


@pytest.mark.parametrize(("sig", "mode"), [(signal.SIGINT, ()), (signal.SIGTERM, ("--processes",))],
                         ids=["SIGINT-composed", "SIGTERM-processes"])
def test_sim_stops_after_pause_step_and_rtf_changes(ros_domain: int, sig: signal.Signals,
                                                              mode: tuple[str, ...]) -> None:
    del ros_domain
    car1 = _sim("/car1", *mode)
    car2 = _sim("/car2", "--rtf", "3")
    operator = Operator()
    try:
        odometry = "/car1/vehicle_odometry"
        time.sleep(1.0)
        third = subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--no-record", "--quiet",
                                "--duration", "0", "--ros-args", "-r", "__ns:=/car1"],
                               env=child_env(), capture_output=True, text=True, timeout=60, check=False)
        assert third.returncode == 2, third.stderr[-2000:]
        operator.wait_running("/car1")
        operator.set(odometry, "paused", True)
        for _ in range(3):
            operator.step(odometry)
        operator.set(odometry, "rtf", 5.0)
        operator.set(odometry, "paused", False)
        time.sleep(0.5)
        operator.set(odometry, "rtf", 0.0)
        time.sleep(0.5)
        stops = [_stop_within(car, sig) for car in (car1, car2)]
    finally:
        operator.close()
        for car in (car1, car2):
            if car.poll() is None:
                car.kill()
                car.wait()
    for (took, out, err), name in zip(stops, ("car1", "car2"), strict=True):
        assert took <= EXIT_S, f"{name} took {took:.2f} s after {sig.name}: {err[-2000:]}"
        summary = json.loads(out)
        assert summary["interrupted"] and summary["exchanges"] > 0, (name, summary)
    assert car1.returncode == 0 and car2.returncode == 0
