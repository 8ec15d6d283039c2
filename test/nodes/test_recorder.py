"""The recorder node: every twin topic through DDS into the bag, exact counts; SIGTERM and SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from lce_car_ros.bag.reader import read_bag, scan
from lce_car_ros.bag.repair import repair
from lce_car_ros.core.errors import BagError
from lce_car_ros.nodes import recorder
from lce_car_ros.nodes.topics import TOPICS, Topic
from lce_car_ros.scene.messages import SCENE_TOPICS

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]
CHILD = "import sys; from lce_car_ros.nodes.recorder import main; sys.exit(main())"


def message(t: Topic, k: int) -> object:
    """A message of ``t`` for exchange k (sim time k × 0.01 s), stamped the twin's way."""
    msg = t.message_class()
    sec, nsec = divmod(k * 10_000_000, 1_000_000_000)
    if hasattr(msg, "header"):
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        msg.header.frame_id = "base_link"
    elif hasattr(msg, "clock"):
        msg.clock.sec, msg.clock.nanosec = sec, nsec
    elif hasattr(msg, "stamp"):
        msg.stamp.sec, msg.stamp.nanosec = sec, nsec
        msg.node = "/lce_engine"
    else:
        msg.data = [float(k), k * 0.01, 1.5 * k]
    return msg


def expected_log_time(k: int) -> int:
    return k * 10_000_000


def _start_recorder(bag: Path, flush: float = 0.1) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, "--ros-args", "-p", f"bag:={bag}", "-p", f"flush_interval:={flush}"],
        env=env, cwd=REPO, stderr=subprocess.PIPE,
    )


class Publisher:
    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("synthetic_twin", context=self.context)
        self.pubs = {t.name: self.node.create_publisher(t.message_class, t.name, t.qos()) for t in TOPICS}

    def wait_matched(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= 1 for p in self.pubs.values()):
                return
            time.sleep(0.05)
        raise AssertionError("the recorder never matched every topic")

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _wait_on_disk(mcap: Path, expected: dict[str, int], timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    counts: dict[str, int] = {}
    while time.monotonic() < deadline:
        if mcap.exists():
            counts = scan(mcap).topic_counts()
            if counts == expected:
                return
        time.sleep(0.1)
    raise AssertionError(f"on disk {counts}, expected {expected}")


def test_every_topic_round_trips_with_exact_counts_and_sigterm_closes_the_bag(ros_domain, tmp_path: Path):
    bag = tmp_path / "bag"
    child = _start_recorder(bag)
    pub = Publisher()
    try:
        pub.wait_matched()
        expected = {t.name: 20 + i for i, t in enumerate(TOPICS)}
        # the standalone recorder also records the nodes' snapshot topics (none published here)
        expected.update(dict.fromkeys((t.name for t in recorder.SNAPSHOT_TOPICS), 0))
        sent: dict[str, list[object]] = {t.name: [] for t in TOPICS}
        for k in range(max(expected.values())):
            for t in TOPICS:
                if k < expected[t.name]:
                    msg = message(t, k)
                    pub.pubs[t.name].publish(msg)
                    sent[t.name].append(msg)
        _wait_on_disk(bag / "bag_0.mcap", expected)
    finally:
        pub.close()
        child.send_signal(signal.SIGTERM)
        _, err = child.communicate(timeout=20)
    assert child.returncode == 0, err.decode()
    b = read_bag(bag)  # complete: summary, footer, metadata.yaml
    assert (bag / "metadata.yaml").exists()
    assert b.scan.topic_counts() == expected
    for t in TOPICS:
        got = b.by_topic(t.name)
        # compared decoded: rclpy's local serializer leaves CDR padding bytes uninitialised
        assert [deserialize_message(m.data, t.message_class) for m in got] == sent[t.name], t.name
        assert [m.log_time for m in got] == [expected_log_time(k) for k in range(expected[t.name])], t.name
        assert b.topics[t.name].type == t.type_name
        qos = b.topics[t.name].offered_qos[0]
        assert qos.reliability == "reliable"
        assert qos.durability == ("transient_local" if t.transient_local else "volatile"), t.name
    assert json.loads(b.custom_data[recorder.TOPICS_KEY]) == [t.name for t in (*TOPICS, *recorder.SNAPSHOT_TOPICS)]


def test_sigkill_then_repair_keeps_everything_older_than_one_second(ros_domain, tmp_path: Path):
    bag = tmp_path / "killed"
    child = _start_recorder(bag, flush=0.25)
    pub = Publisher()
    wheel = next(t for t in TOPICS if t.name == "/joint_states")
    published: list[tuple[int, float]] = []
    try:
        pub.wait_matched()
        start = time.time()
        k = 0
        while time.time() - start < 2.5:
            pub.pubs[wheel.name].publish(message(wheel, k))
            published.append((k, time.time()))
            k += 1
            time.sleep(0.005)
        killed_at = time.time()
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        pub.close()
    with pytest.raises(BagError, match="repair"):
        read_bag(bag)
    repair(bag, tmp_path / "recovered")
    got = {m.log_time for m in read_bag(tmp_path / "recovered").by_topic(wheel.name)}
    must = {expected_log_time(k) for k, wall in published if wall < killed_at - 1.0}
    assert len(must) > 50
    assert must <= got, f"{len(must - got)} messages older than 1 s were lost"


def test_attach_hook_records_the_parameter_snapshot_and_refuses_an_existing_bag(ros_domain, tmp_path: Path):
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        node = recorder.attach(executor, bag=tmp_path / "b", parameters={"gravity": 10.0},
                               run_info={"duration": 5.0}, context=context)
        assert not node.matched() and "/clock" in node.unmatched()
        node.close()
        executor.remove_node(node)
        node.destroy_node()
        b = read_bag(tmp_path / "b")
        assert json.loads(b.custom_data[recorder.PARAMETERS_KEY]) == {"gravity": 10.0}
        assert json.loads(b.custom_data[recorder.RUN_KEY]) == {"duration": 5.0}
        with pytest.raises(BagError, match="already exists"):
            recorder.attach(executor, bag=tmp_path / "b", context=context)
    finally:
        rclpy.shutdown(context=context)


def test_existing_bag_directory_gives_one_line_and_exit_2(ros_domain, tmp_path: Path):
    (tmp_path / "taken").mkdir()
    child = _start_recorder(tmp_path / "taken")
    _, err = child.communicate(timeout=30)
    assert child.returncode == 2
    lines = err.decode().strip().splitlines()
    assert lines[-1].startswith("recorder: error:") and "already exists" in lines[-1]
    assert "Traceback" not in err.decode()


def test_a_bad_scene_every_gives_one_line_and_exit_2(ros_domain, tmp_path: Path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-c", CHILD, "--ros-args", "-p", f"bag:={tmp_path / 'bag'}",
                              "-p", "scene_every:=-3"], env=env, cwd=REPO, stderr=subprocess.PIPE)
    _, err = child.communicate(timeout=30)
    assert child.returncode == 2
    lines = err.decode().strip().splitlines()
    assert lines[-1] == ("recorder: error: parameter 'scene_every': got '-3'; allowed: an integer in [0, 1000000] "
                         "(0 = no scene topics)")
    assert "Traceback" not in err.decode() and not (tmp_path / "bag").exists()


def test_scene_every_k_records_tf_and_markers_every_kth_exchange(ros_domain, tmp_path: Path):
    from lce_car_ros.core.schema import Parameters
    from lce_car_ros.nodes import sim

    recorder.SimRecorder.scene_every = 4
    try:
        result = sim.run_twin(sim.SimConfig(parameters=Parameters(), duration=3.0, bag=tmp_path / "k4", quiet=True))
    finally:
        recorder.SimRecorder.scene_every = recorder.DEFAULT_SCENE_EVERY
    b = read_bag(tmp_path / "k4")
    dt_ns = 0.05 * Parameters().time_scale * 1e9
    assert len(result.wheel_steps) == 61
    assert [round(m.log_time / dt_ns) for m in b.by_topic("/tf")] == list(range(0, 61, 4))
    # the markers of the last scene exchange once more at the end, with the final label
    assert [round(m.log_time / dt_ns) for m in b.by_topic("/lce_car/markers")] == [*range(0, 61, 4), 60]
    assert len(b.by_topic("/robot_description")) == 1
    assert json.loads(b.custom_data[recorder.SCENE_KEY]) == {"every": 4, "source": "recorder"}


# ----------------------------------------------------------------------------- the real twin
TWIN_CHILD = """
import sys
from pathlib import Path
from lce_car_ros.core.schema import Parameters
from lce_car_ros.nodes import sim
sim.run_twin(sim.SimConfig(parameters=Parameters(), duration=float(sys.argv[2]), bag=Path(sys.argv[1]), quiet=True))
"""


def test_the_twin_is_recorded_message_for_message(ros_domain, tmp_path: Path):
    from visualization_msgs.msg import MarkerArray

    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.analysis.validation import validate
    from lce_car_ros.core.coupling import physical_fields
    from lce_car_ros.core.schema import Parameters
    from lce_car_ros.nodes import sim
    from lce_car_ros.scene.live import RUNNING
    from lce_car_ros.scene.outcome import run_label

    result = sim.run_twin(sim.SimConfig(parameters=Parameters(), duration=3.0, bag=tmp_path / "twin", quiet=True))
    b = read_bag(tmp_path / "twin")
    counts = b.scan.topic_counts()
    steps = len(result.wheel_steps)
    assert steps == 61 and len(result.laws) == steps
    per_exchange = {"/clock", "/joint_states", "/odom", "/lce_car/wheel_step", "/lce_car/illumination_schedule",
                    "/lce_car/illumination", "/lce_car/torque_law", "/lce_car/wrench", "/lce_car/torques",
                    "/lce_car/ball_displacement", "/lce_car/rope_length", "/lce_car/rope_tension"}
    for name in per_exchange:
        assert counts[name] == steps, name
    assert counts["/lce_car/rope_temperature"] == 2 * steps
    assert counts["/lce_car/parameter_changes"] == len(result.records) == 3
    assert counts["/diagnostics"] >= 1
    assert set(counts) == {t.name for t in TOPICS} | {t.name for t in SCENE_TOPICS}
    scene = len(range(0, steps, recorder.DEFAULT_SCENE_EVERY))  # k = 0, every, 2 every, ...
    # the markers once more at the end: the last scene exchange with the run's final label
    assert counts["/tf"] == scene and counts["/lce_car/markers"] == scene + 1 and counts["/robot_description"] == 1
    assert counts["/tf_static"] == 1  # the fixed joints once (transient-local); /tf carries the moving ones
    run = load_run(tmp_path / "twin")
    marker_arrays = [deserialize_message(m.data, MarkerArray) for m in b.by_topic("/lce_car/markers")]
    labels = [next(mk.text for mk in a.markers if mk.ns == "label") for a in marker_arrays]
    assert all(f"pattern: {RUNNING}" in text and "(so far)" in text for text in labels[:-1])
    assert b.by_topic("/lce_car/markers")[-1].log_time == b.by_topic("/lce_car/markers")[-2].log_time
    # the last scene exchange is the last exchange (60 = 15 x 4): the label is `lce-car analyze`'s
    # answer from the bag's final state, to the digit
    answer = run_label(run)
    assert answer.pattern != RUNNING and answer.mean_note == "", answer
    assert labels[-1].endswith(f"   v̄ = {answer.mean_speed:.4g} L_i/τ   pattern: {answer.pattern}"), labels[-1]
    recorded = {int(v[0]): tuple(v) for v in (list(deserialize_message(m.data, t.message_class).data)
                for t in TOPICS if t.name == "/lce_car/wheel_step" for m in b.by_topic(t.name))}
    # repr: M_F is NaN at k = 0, and NaN != NaN
    assert {k: repr(physical_fields(v)) for k, v in recorded.items()} == \
        {k: repr(physical_fields(v)) for k, v in result.wheel_steps.items()}
    report = validate(run)  # 3 τ hold no whole cycle: every data check passes, the invariants cannot (no MATCH)
    assert [c.name for c in report.checks if not c.passed and c.group != "invariants"] == []
    assert not report.passed and next(c for c in report.checks if c.name == "pattern").value == "undetermined"
    custom = json.loads(b.custom_data[recorder.RUN_KEY])
    assert custom["duration"] == 3.0 and custom["exchange_dt"] == 0.05


def _twin_child(bag: Path, exchanges_on_disk: int = 120) -> subprocess.Popen[bytes]:
    child = subprocess.Popen([sys.executable, "-c", TWIN_CHILD, str(bag), "200"], cwd=REPO,
                             env={**os.environ, "PYTHONPATH": str(REPO)}, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    mcap = bag / f"{bag.name}_0.mcap"
    while time.monotonic() < deadline:
        if mcap.exists() and scan(mcap).topic_counts().get("/lce_car/wheel_step", 0) >= exchanges_on_disk:
            return child
        time.sleep(0.2)
    child.kill()
    raise AssertionError(f"the twin did not record {exchanges_on_disk} exchanges in time")


def test_sigterm_of_a_recording_twin_gives_a_complete_bag(ros_domain, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]):
    from lce_car_ros.cli.main import main as cli

    bag = tmp_path / "twin"
    child = _twin_child(bag, exchanges_on_disk=400)  # 20 τ: a cycle for the invariants to compare
    child.send_signal(signal.SIGTERM)
    assert child.wait(timeout=30) == 0
    b = read_bag(bag)  # complete and indexed, metadata.yaml included
    assert (bag / "metadata.yaml").exists() and b.scan.complete
    counts = b.scan.topic_counts()
    assert counts["/lce_car/wheel_step"] >= 400
    assert cli(["validate", str(bag), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert not report["coverage"]["complete"] and report["coverage"]["fraction"] < 1.0


def test_sigkill_of_a_recording_twin_then_repair_then_validate(ros_domain, tmp_path: Path):
    from lce_car_ros.cli.main import main as cli

    bag = tmp_path / "twin"
    mcap = bag / "twin_0.mcap"
    child = _twin_child(bag, exchanges_on_disk=400)  # 20 τ: a cycle for the invariants to compare
    try:
        on_disk = scan(mcap).topic_counts()["/lce_car/wheel_step"]
        time.sleep(1.2)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    assert not (bag / "metadata.yaml").exists()
    assert cli(["validate", str(bag)]) == 2  # damaged: repair first
    report = repair(bag, tmp_path / "recovered")
    assert report.topic_counts["/lce_car/wheel_step"] >= on_disk
    assert cli(["validate", str(tmp_path / "recovered")]) == 0


def test_the_ros_free_layers_name_the_twins_topics():
    from lce_car_ros.analysis import bag_series
    from lce_car_ros.nodes.topics import topic
    from test.bag.synthetic import TYPES

    for name, type_name in bag_series.REQUIRED.items():
        assert topic(name).type_name == type_name
    for name in bag_series.OPTIONAL_ARRAYS:
        assert topic(name).type_name == "std_msgs/msg/Float64MultiArray"
    assert set(TYPES) == {t.type_name for t in TOPICS}
    assert recorder.WHEEL_STEP_TOPIC == bag_series.WHEEL_STEP


def test_the_same_run_records_the_same_data(ros_domain, tmp_path: Path):
    from lce_car_ros.core.schema import Parameters
    from lce_car_ros.nodes import sim

    for name in ("a", "b"):
        sim.run_twin(sim.SimConfig(parameters=Parameters().replace(damping=0.02), duration=1.5,
                                   bag=tmp_path / name, quiet=True))
    a, b = read_bag(tmp_path / "a"), read_bag(tmp_path / "b")
    assert set(a.topics) == set(b.topics) >= {t.name for t in SCENE_TOPICS}
    for name in a.topics:
        first, second = a.by_topic(name), b.by_topic(name)
        assert [(m.log_time, m.data) for m in first] == [(m.log_time, m.data) for m in second], name


def test_a_live_parameter_change_is_recorded_and_rebuilt(ros_domain, tmp_path: Path):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.analysis.validation import validate
    from lce_car_ros.core.schema import Node as Owner
    from lce_car_ros.core.schema import Parameters
    from lce_car_ros.nodes import sim

    state: dict[str, object] = {}

    def hook(handle: object, result: sim.TwinResult) -> None:
        if "future" in state or result.builder is None or len(result.builder.rows) < 30:
            return
        node = handle[Owner.VEHICLE_ODOMETRY]  # type: ignore[index]
        client = node.create_client(SetParameters, "/lce_engine/set_parameters")
        request = SetParameters.Request()
        request.parameters = [Parameter("damping", value=0.05).to_parameter_msg()]
        state["client"], state["future"] = client, client.call_async(request)

    result = sim.run_twin(sim.SimConfig(parameters=Parameters(), duration=20.0, bag=tmp_path / "c", quiet=True),
                          during=hook)  # 20 τ: a cycle for the invariants to compare
    changed = [r for r in result.records if r.revision > 1]
    assert len(changed) == 1
    run = load_run(tmp_path / "c")
    assert run.changes == ((changed[0].exchange, {"damping": 0.05}),)
    report = validate(run)
    assert report.passed, [c for c in report.checks if not c.passed]
    assert "parameter changes" in report.reference
