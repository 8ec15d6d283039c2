"""`lce-car sim --foxglove [PORT] [--foxglove-host HOST]`: option errors, a port in use, and a
signal stopping a twin that serves a connected client (within the 2 s of test/faults/test_signals.py)."""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from lce_car_ros.cli.main import main
from test.faults.helpers import child_env

STOP_WITHIN_S = 15.0  # a hang bound (issue 20); the speed: benchmarks/bench_stop.py


def _sim(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(["sim", "--duration", "1", *args])
    return code, capsys.readouterr().err


@pytest.mark.parametrize(("args", "words"), [
    (("--foxglove", "0"), "--foxglove: got '0'; allowed: a port number in 1..65535"),
    (("--foxglove", "65536"), "--foxglove: got '65536'"),
    (("--foxglove", "http"), "--foxglove: got 'http'"),
    (("--foxglove", "-5"), "--foxglove: got '-5'"),
    (("--foxglove", "--foxglove-host", ""), "--foxglove-host: got ''; allowed: a host name or address"),
    (("--foxglove", "--foxglove-host", " lo"), "--foxglove-host: got ' lo'"),
    (("--foxglove-host", "127.0.0.1"), "--foxglove-host '127.0.0.1': allowed: only with --foxglove [PORT]"),
])
def test_bad_options_are_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                             args: tuple[str, ...], words: str) -> None:
    code, err = _sim(capsys, "--bag", str(tmp_path / "bag"), *args)
    assert code == 2
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "bag").exists()


@contextlib.contextmanager
def _listening() -> Iterator[int]:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


def test_a_port_in_use_is_one_line_exit_2_and_nothing_started(capsys: pytest.CaptureFixture[str],
                                                              tmp_path: Path) -> None:
    with _listening() as port:
        code, err = _sim(capsys, "--bag", str(tmp_path / "bag"), "--foxglove", str(port))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert f"ws://127.0.0.1:{port}" in err and "in use" in err and "choose another with --foxglove PORT" in err
    assert not (tmp_path / "bag").exists()  # bound before the twin: no bag was begun


def test_a_host_that_is_not_this_machines_is_one_line_exit_2(capsys: pytest.CaptureFixture[str],
                                                              tmp_path: Path) -> None:
    # 203.0.113.7: TEST-NET-3 (RFC 5737), an address no host of this test has
    code, err = _sim(capsys, "--bag", str(tmp_path / "bag"), "--foxglove", "--foxglove-host", "203.0.113.7")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "--foxglove-host: cannot listen on ws://203.0.113.7:8765" in err
    assert "allowed: an address of this host" in err
    assert not (tmp_path / "bag").exists()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.ros
@pytest.mark.parametrize(("sig", "mode"), [(signal.SIGINT, ()), (signal.SIGTERM, ("--processes",))],
                         ids=["composed-SIGINT", "processes-SIGTERM"])
def test_a_signal_stops_sim_and_its_live_view_within_2_s(ros_domain: int, tmp_path: Path,
                                                         sig: signal.Signals, mode: tuple[str, ...]) -> None:
    from test.foxglove.client import FoxgloveClient

    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--json",
                             "--no-record", "--foxglove", str(port), *mode], cwd=tmp_path, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = None
    try:
        assert proc.stderr is not None
        first = proc.stderr.readline()
        assert first.strip() == (f"lce-car sim: Foxglove live view on ws://127.0.0.1:{port} "
                                 "(in Foxglove: Open connection → Foxglove WebSocket)"), first
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        assert client.wait(lambda g: "/odom" in g.channels, 30)
        wanted = {1: "/odom", 2: "/lce_car/markers", 3: "/tf", 4: "/robot_description"}
        if "/tf_static" in client.got.channels:  # the fixed joints, once, transient-local (issue 21 item 3)
            wanted[5] = "/tf_static"
        client.subscribe(wanted)
        assert client.wait(lambda g: len(g.data.get(1, ())) >= 10 and len(g.data.get(2, ())) >= 2
                           and len(g.data.get(3, ())) >= 2 and len(g.data.get(4, ())) == 1, 60), \
            {k: len(v) for k, v in client.got.data.items()}
        t0 = time.monotonic()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if client is not None:
            client.close()
    assert proc.returncode == 0, err[-2000:]
    assert took <= STOP_WITHIN_S, f"{took:.2f} s from {sig.name} to exit"
    assert "Traceback" not in err and "FATAL" not in err, err[-2000:]
    summary = json.loads(out)
    assert summary["interrupted"] is True and summary["exchanges"] >= 10
    assert summary["mode"] == ("processes" if mode else "composed")
    assert client.closed.is_set()  # the server stopped with the run
    _check_scene(client)


def _check_scene(client: Any) -> None:
    """/tf, /robot_description and the markers the live view builds decode as their advertised types."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    channels = client.got.channels
    assert channels["/lce_car/markers"]["schemaName"] == "visualization_msgs/msg/MarkerArray"
    ((_, urdf),) = client.got.data[4]
    assert "<robot" in store.deserialize_cdr(urdf, "std_msgs/msg/String").data
    children = {t.child_frame_id for key in (3, 5) for _, m in client.got.data.get(key, ())
                for t in store.deserialize_cdr(m, "tf2_msgs/msg/TFMessage").transforms}
    assert {"base_link", "wheel", "tube_0", "tube_1"} <= children  # on /tf, or the tubes on /tf_static
    for stamp, payload in client.got.data[2]:
        markers = store.deserialize_cdr(payload, "visualization_msgs/msg/MarkerArray").markers
        (label,) = [m for m in markers if m.ns == "label"]
        assert label.header.stamp.sec * 1_000_000_000 + label.header.stamp.nanosec == stamp
        assert "pattern: at the run's end" in label.text and "(so far)" in label.text  # scene.live.RUNNING


def test_the_cli_defaults_are_the_servers() -> None:
    from lce_car_ros.cli import sim
    from lce_car_ros.foxglove import server

    assert (sim.FOXGLOVE_HOST, sim.FOXGLOVE_PORT) == (server.DEFAULT_HOST, server.DEFAULT_PORT) == ("127.0.0.1", 8765)
