"""Security: during a full run with recording no packet leaves on a non-loopback interface and the
twin's processes listen on nothing but DDS; configuration is loaded safely; outputs are never
overwritten."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lce_car_ros.cli.main import main as cli
from test.bag.twin_bag import write_twin_bag
from test.faults.helpers import Socket, child_env, descendants, sockets_of, start_twin, tx_packets, wait_for_steps

BARE_NODE = ("import rclpy, time; from rclpy.node import Node; rclpy.init(); n = Node('bare'); "
             "print('up', flush=True); time.sleep(30)")
UDP_UNCONNECTED = 0x07
TCP_LISTEN = 0x0A


def _ephemeral() -> range:
    low, high = (int(v) for v in Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    return range(low, high + 1)


def _dds_range(domain: int) -> range:
    """RTPS well-known ports of a domain (port base 7400, domain gain 250): 7400 + 250 d + [0, 250)."""
    base = 7400 + 250 * domain
    return range(base, base + 250)


def _bare_participant_sockets() -> list[Socket]:
    """The sockets of a bare rclpy node (Fast DDS and nothing else) in this domain."""
    child = subprocess.Popen([sys.executable, "-c", BARE_NODE], env=child_env(), stdout=subprocess.PIPE)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == b"up"
        time.sleep(0.5)
        return sockets_of([child.pid])
    finally:
        child.kill()
        child.wait()


def _classify(s: Socket, domain: int) -> str:
    if s.proto.startswith("tcp"):
        return "tcp"
    if s.port in _dds_range(domain):
        return "dds-domain"
    if s.port in _ephemeral():
        return "ephemeral"
    if 7000 <= s.port < 7400:
        return "fast-dds-fixed"  # one per participant, independent of the domain (a bare node has it too)
    return "other"


@pytest.mark.ros
def test_no_packet_off_loopback_and_only_dds_sockets_during_a_recorded_run(ros_domain: int, tmp_path: Path) -> None:
    bare = {_classify(s, ros_domain) for s in _bare_participant_sockets()}
    assert bare <= {"dds-domain", "ephemeral", "fast-dds-fixed"}, bare
    before = tx_packets()
    child = start_twin(tmp_path / "bag", 30.0, mode="processes")
    try:
        wait_for_steps(tmp_path / "bag" / "bag_0.mcap", 50, child)
        pids = descendants(child.pid)
        assert len(pids) >= 4, pids  # the sim (monitor + recorder) and the three node processes
        found = sockets_of(pids)
        _, err = child.communicate(timeout=180)
        assert child.returncode == 0, err.decode()[-2000:]
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
    after = tx_packets()
    assert {k: after[k] - before.get(k, 0) for k in after} == dict.fromkeys(after, 0), "packets left on a NIC"
    kinds = {s: _classify(s, ros_domain) for s in found}
    assert found, "no socket found: the /proc walk is broken"
    assert [s for s, k in kinds.items() if k == "tcp"] == [], "a TCP socket (listener or connection)"
    assert [s for s, k in kinds.items() if k == "other"] == [], "a UDP port outside what DDS uses"
    assert all(s.state == UDP_UNCONNECTED for s in found), found
    assert set(kinds.values()) <= bare | {"dds-domain"}, (set(kinds.values()), bare)
    assert "dds-domain" in kinds.values()


def test_yaml_is_loaded_safely(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    marker = tmp_path / "pwned"
    config = tmp_path / "evil.yaml"
    config.write_text(f"/**:\n  ros__parameters:\n    gravity: !!python/object/apply:os.system ['touch {marker}']\n")
    assert cli(["simulate", "--config", str(config), "--t-end", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "evil.yaml:3" in err[0] and "Traceback" not in err[0], err
    assert not marker.exists()


def test_existing_outputs_are_never_overwritten(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "keep.txt").write_text("mine")
    csv = tmp_path / "out.csv"
    csv.write_text("mine")
    source = write_twin_bag(tmp_path / "source", exchanges=20)
    cases = [
        ["sim", "--bag", str(taken), "--duration", "1"],
        ["simulate", "--t-end", "1", "--csv", str(csv)],
        ["bag", "repair", str(source), "--out", str(taken)],
        ["analyze", str(source), "--csv", str(csv)],
    ]
    for argv in cases:
        assert cli(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "exists" in err[0] and "Traceback" not in err[0], (argv, err)
    assert (taken / "keep.txt").read_text() == "mine" and sorted(p.name for p in taken.iterdir()) == ["keep.txt"]
    assert csv.read_text() == "mine"
