"""`-h`/`--help` on every installed executable prints its usage and exits 0 without starting a
node; errors name the program as the user invoked it (issue 12, item 6)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = "lce_car_ros"
ROOT = Path(__file__).resolve().parents[2]
EXECUTABLES = (
    "sim", "light_source", "lce_engine", "vehicle_odometry", "recorder", "validator", "tracker", "stand_in_car",
)


def _run(cmd: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    """``cmd`` as ``ros2 run`` would start it: a plain PATH, this tree's package first."""
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "PYTHONPATH": str(ROOT),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": os.environ.get("ROS_DOMAIN_ID", "0")}
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60, check=False)


def _installed(name: str) -> Path:
    exe = Path(sys.prefix) / "lib" / PACKAGE / name
    if not exe.exists():
        pytest.fail("run `make install` first")
    return exe


@pytest.mark.parametrize("flag", ["-h", "--help"])
@pytest.mark.parametrize("name", EXECUTABLES)
def test_help_prints_usage_and_exits_0(name: str, flag: str, tmp_path: Path, ros_domain: int) -> None:
    # A node that started would spin until signalled: returning within the timeout, 0, is the check.
    proc = _run([str(_installed(name)), flag], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: {name} "), proc.stdout[:200]
    assert "--ros-args" in proc.stdout
    assert proc.stderr == ""


def test_help_of_the_console_script(tmp_path: Path) -> None:
    proc = _run([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "-h"], tmp_path)
    assert proc.returncode == 0 and proc.stdout.startswith("usage: lce-car sim "), proc.stdout[:200]
    proc = _run([sys.executable, "-m", "lce_car_ros.cli.main", "--help"], tmp_path)
    assert proc.returncode == 0 and proc.stdout.startswith("usage: lce-car "), proc.stdout[:200]


@pytest.mark.parametrize("name", [n for n in EXECUTABLES if n != "sim"])
def test_a_node_refuses_a_stray_word_naming_itself(name: str, tmp_path: Path) -> None:
    proc = _run([str(_installed(name)), "--bogus", "--ros-args", "-p", "x:=1"], tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{name}: error: ") and "'--bogus'" in lines[0]


def test_sim_errors_name_the_program_as_invoked(tmp_path: Path) -> None:
    under_ros2_run = _run([str(_installed("sim")), "--duration", "-1"], tmp_path)
    under_lce_car = _run([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "-1"], tmp_path)
    for proc, prog in ((under_ros2_run, "sim"), (under_lce_car, "lce-car sim")):
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert lines[0].startswith(f"{prog}: error: --duration: got -1.0"), lines[0]
    bad_option = _run([str(_installed("sim")), "--no-such-option"], tmp_path)
    assert bad_option.returncode == 2
    assert bad_option.stderr.strip().startswith("sim: error: unrecognized arguments: --no-such-option")
