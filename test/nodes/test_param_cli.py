"""`lce-car param list|get|set|describe` against a running twin, through the standard services."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from lce_car_ros.cli.main import main

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture
def running_twin(ros_domain: int) -> Iterator[subprocess.Popen[str]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--rtf", "2", "--no-record"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
    )
    assert proc.stderr is not None
    deadline = time.monotonic() + 60
    line = ""
    while "v̄ so far" not in line and time.monotonic() < deadline:  # the twin is running
        line = proc.stderr.readline()
    yield proc
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=30)


def param(*args: str) -> subprocess.CompletedProcess[str]:
    """Run ``lce-car param ...`` in this process (as the console script would) and capture it."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["param", *args])
    return subprocess.CompletedProcess(["lce-car", "param", *args], code, out.getvalue(), err.getvalue())


def test_param_commands(running_twin: subprocess.Popen[str]) -> None:
    listed = param("list", "lce_engine")
    assert listed.returncode == 0, listed.stderr
    names = listed.stdout.split()
    assert {"gravity", "damping", "tube_count", "ball_offset"} <= set(names)
    assert "wheel_radius" not in names  # declared on its owner only

    got = param("get", "/lce_engine", "gravity")
    assert (got.returncode, got.stdout.strip()) == (0, "10.0")

    described = param("describe", "lce_engine", "tube_count")
    assert described.returncode == 0
    assert "integer" in described.stdout and "read-only    yes" in described.stdout

    accepted = param("set", "lce_engine", "damping", "0.02")
    assert accepted.returncode == 0, accepted.stderr
    assert param("get", "lce_engine", "damping").stdout.strip() == "0.02"
    as_int = param("set", "lce_engine", "gravity", "9")
    assert as_int.returncode == 0, as_int.stderr
    assert param("get", "lce_engine", "gravity").stdout.strip() == "9.0"

    refused = param("set", "lce_engine", "gravity", "2000")
    assert refused.returncode == 1
    assert len(refused.stderr.strip().splitlines()) == 1 and "gravity" in refused.stderr
    assert param("get", "lce_engine", "gravity").stdout.strip() == "9.0"

    unknown = param("get", "lce_engine", "nosuch")
    assert unknown.returncode == 2 and "nosuch" in unknown.stderr

    assert param("get", "lce_engine").returncode == 2  # NAME missing
    assert running_twin.poll() is None  # the twin ran on


def test_param_unknown_node_is_bad_input(ros_domain: int) -> None:
    done = param("get", "no_such_node", "gravity", "--timeout", "0.5")
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "no_such_node" in done.stderr
