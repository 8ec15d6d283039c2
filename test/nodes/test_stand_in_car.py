"""The stand-in car over DDS: encoder JointState on best-effort sensor QoS, sensor-clock stamps,
live parameter changes checked by the schema."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
HANG_S = 120.0


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def test_publishes_encoder_readings_and_takes_parameter_sets(ros_domain: int) -> None:
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from lce_car_ros.cli.main import main

    car = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "car", "--topic", "/car/joint_states",
                            "--duration", "30", "--encoder", "counts=1024,noise=0,rate=50"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    received: list[tuple[int, float]] = []
    rclpy.init()
    try:
        node = rclpy.create_node("test_listener")
        node.create_subscription(JointState, "/car/joint_states",
                                 lambda m: received.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                                            m.position[0])), qos_profile_sensor_data)
        deadline = time.monotonic() + HANG_S
        while len(received) < 60 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        assert len(received) >= 60
        stamps = [t for t, _ in received]
        steps = [b - a for a, b in itertools.pairwise(stamps)]
        assert min(steps) > 0 and all(s % 20_000_000 == 0 for s in steps)  # stamps k / rate on the sensor clock
        q = 2 * 3.141592653589793 / 1024
        assert all(abs(th / q - round(th / q)) < 1e-6 for _, th in received)  # whole counts
        refused = subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "param", "set", "stand_in_car",
                                  "thermal_contraction", "1.5"], capture_output=True, text=True, env=_env(),
                                 check=False,
                                 timeout=HANG_S)
        assert refused.returncode == 1 and "thermal_contraction" in refused.stdout + refused.stderr
        assert main(["param", "set", "stand_in_car", "limit_temperature", "0.0"]) == 0
    finally:
        rclpy.try_shutdown()
        car.terminate()
        car.communicate(timeout=HANG_S)


@pytest.mark.parametrize(("args", "expected"), [
    (["--encoder", "counts=0"], "counts"),
    (["--encoder", "pixels=3"], "allowed: KEY=NUMBER"),
    (["--encoder", "rate=-5"], "rate"),
    (["--set", "damping=-1"], "damping"),
])
def test_bad_car_options_are_one_line_and_exit_2(args: list[str], expected: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from lce_car_ros.cli.main import main

    assert main(["car", *args]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1


def test_bad_tracker_options_are_one_line_and_exit_2(ros_domain: int, capsys: pytest.CaptureFixture[str]) -> None:
    from lce_car_ros.cli.main import main

    assert main(["track", "--measured", "/x", "--free", "no_such_group", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "no_such_group" in err and len(err.strip().splitlines()) == 1
    assert main(["track", "--measured", "/x", "--duration", "nan"]) == 2
    assert "--duration" in capsys.readouterr().err
