"""The tracker fed the stand-in car live over DDS: it tracks, publishes its topics and raises an
alarm when the light is switched off with a parameter set (the filter's accuracy and timing
against known truth: test/estimation/test_filter.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
HANG_S = 240.0


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def test_tracks_the_stand_in_car_and_alarms_when_the_light_goes_off(ros_domain: int) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Temperature

    car = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "car", "--duration", "120"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    tracker = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "track", "--measured",
                                "/car/joint_states", "--duration", "30", "--json"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    seen: dict[str, list[object]] = {"odom": [], "temp": [], "diag": []}
    rclpy.init()
    try:
        node = rclpy.create_node("test_tracker_listener")
        node.create_subscription(Odometry, "/tracked/odom", seen["odom"].append, 10)
        node.create_subscription(Temperature, "/tracked/temperatures", seen["temp"].append, 10)
        node.create_subscription(DiagnosticArray, "/diagnostics", seen["diag"].append, 10)
        deadline = time.monotonic() + HANG_S
        while len(seen["odom"]) < 200 and time.monotonic() < deadline and tracker.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert len(seen["odom"]) >= 200, tracker.stderr.read() if tracker.stderr else ""
        subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "param", "set", "stand_in_car",
                        "limit_temperature", "0.0"], check=True, capture_output=True, env=_env(), timeout=HANG_S)
        while tracker.poll() is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        out, err = tracker.communicate(timeout=HANG_S)
    finally:
        rclpy.try_shutdown()
        car.terminate()
        car.communicate(timeout=HANG_S)
    assert tracker.returncode == 0, err
    summary = json.loads(out)
    assert summary["measurements"] > 200
    assert {"theta_rad", "omega_rad_s", "temperature_1", "temperature_2"} <= set(summary["estimates"])
    assert summary["alarms"], summary
    assert summary["alarms"][0]["level"] in ("WARN", "ERROR")
    odom = seen["odom"][-1]
    assert odom.pose.covariance[0] > 0 and odom.twist.covariance[0] > 0  # type: ignore[attr-defined]
    assert all(t.variance > 0 for t in seen["temp"][-2:])  # type: ignore[attr-defined]
    statuses = [s for a in seen["diag"] for s in a.status if s.name == "lce_car/tracker"]  # type: ignore[attr-defined]
    assert statuses and any(s.level in (b"\x01", b"\x02", 1, 2) for s in statuses)
