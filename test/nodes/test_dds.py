"""DDS defaults (lce_car_ros/nodes/_dds.py): loopback unless the user chose, in every main."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lce_car_ros.nodes import _dds
from test.conftest import REPO
from test.nodes.test_twin import _tx_packets

VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"


def test_apply_defaults_sets_loopback_and_keeps_a_users_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in _dds.DEFAULTS:
        monkeypatch.delenv(name, raising=False)
    _dds.apply_defaults()
    assert os.environ[VARIABLE] == "LOCALHOST" and os.environ["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    monkeypatch.setenv(VARIABLE, "SUBNET")
    monkeypatch.setenv("FASTDDS_BUILTIN_TRANSPORTS", "DEFAULT")
    _dds.apply_defaults()
    assert os.environ[VARIABLE] == "SUBNET" and os.environ["FASTDDS_BUILTIN_TRANSPORTS"] == "DEFAULT"


@pytest.mark.ros
def test_standalone_mains_stay_on_loopback_without_the_variable(ros_domain: int, tmp_path: Path) -> None:
    """The standalone recorder and a node started with the variable unset send nothing off loopback."""
    before = _tx_packets()
    if not before:
        pytest.skip("no non-loopback interface to watch")
    env = {k: v for k, v in os.environ.items() if k != VARIABLE}
    commands = [
        [sys.executable, "-m", "lce_car_ros.nodes.recorder", "--ros-args", "-p", f"bag:={tmp_path / 'bag'}"],
        [sys.executable, "-m", "lce_car_ros.nodes.light_source"],
    ]
    procs = [subprocess.Popen(c, cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE) for c in commands]
    try:
        time.sleep(6.0)  # imports, participant creation and a few discovery announcements
        assert all(p.poll() is None for p in procs), [p.stderr.read() if p.stderr else b"" for p in procs]
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            p.wait(timeout=20)
    after = _tx_packets()
    assert {k: after[k] - before.get(k, 0) for k in after} == dict.fromkeys(after, 0)
