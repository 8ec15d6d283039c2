"""The validator node: replays a bag over DDS, publishes its verdict, exits 0 / 1 / 2."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lce_car_ros.analysis.references import shipped_directory
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.nodes.topics import CLOCK, DIAGNOSTICS
from test.bag.twin_bag import write_twin_bag

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]
CHILD = "import sys; from lce_car_ros.nodes.validator import main; sys.exit(main())"


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_twin_bag(tmp_path_factory.mktemp("v") / "run", exchanges=400)  # 20 τ: a cycle to compare


def _validator(*params: str) -> subprocess.Popen[str]:
    args = [sys.executable, "-c", CHILD, "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env={**os.environ, "PYTHONPATH": str(REPO)}, cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_replays_every_message_and_publishes_ok(ros_domain, good: Path):
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("validation_listener", context=context)
    clocks: list[object] = []
    verdicts: list[DiagnosticStatus] = []

    def on_diag(msg: DiagnosticArray) -> None:
        verdicts.extend(s for s in msg.status if s.name == "lce_car/validation")

    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(CLOCK.message_class, CLOCK.name, clocks.append, keep_all)
    node.create_subscription(DiagnosticArray, DIAGNOSTICS.name, on_diag, DIAGNOSTICS.qos())
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)])
    spinner.start()
    try:
        child = _validator(f"bag:={good}", "wait_for_subscribers:=1")
        out, err = child.communicate(timeout=60)
        deadline = time.monotonic() + 10
        expected = len(read_bag(good).by_topic("/clock"))
        while time.monotonic() < deadline and (len(clocks) < expected or not verdicts):
            time.sleep(0.05)
    finally:
        stop.set()
        spinner.join()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert child.returncode == 0, err
    assert "MATCH" in out and f"replayed   {len(read_bag(good).messages)} messages" in out
    assert len(clocks) == expected
    assert verdicts and verdicts[-1].level == DiagnosticStatus.OK and verdicts[-1].message == "MATCH"
    assert any(kv.key == "replica.max |Δsample|" for kv in verdicts[-1].values)


def test_wrong_reference_exits_1(ros_domain, good: Path):
    child = _validator(f"bag:={good}", f"reference:={shipped_directory() / 'fig2a_static.json'}", "rate:=0.0")
    out, err = child.communicate(timeout=60)
    assert child.returncode == 1, err
    assert "MISMATCH" in out


@pytest.mark.parametrize("params", [(), ("bag:=/nonexistent/bag",), ("bag:=/tmp", "rate:=-1.0")])
def test_unreadable_input_exits_2_with_one_line(ros_domain, params: tuple[str, ...]):
    child = _validator(*params)
    out, err = child.communicate(timeout=60)
    assert child.returncode == 2
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("validator: error:"), err
    assert out == ""


def test_cli_replay_publishes_too(ros_domain, good: Path, capsys: pytest.CaptureFixture[str]):
    from lce_car_ros.cli.main import main

    assert main(["validate", str(good), "--replay", "--rate", "0"]) == 0
    assert "result     MATCH" in capsys.readouterr().out
    assert main(["validate", str(good), "--replay", "--rate", "-2"]) == 2
    assert "--rate" in capsys.readouterr().err
