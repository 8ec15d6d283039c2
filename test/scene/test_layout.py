"""The shipped Foxglove layout against a bag recorded from the live twin (`lce-car sim`).

The recorder writes /tf, /robot_description and /lce_car/markers into the bag itself
(lce_car_ros.scene.live; ``write_scene_copy`` remains for bags recorded before). Every topic a
panel names must be in that bag with the type the panel reads, and every message path must
resolve, in the recorded messages, to what the panel shows (numbers for plots, text for the
raw-message panel). The message-path subset evaluated here: ``.field``,
``[N]``, ``[:]`` and ``{field==value}`` filters, as Foxglove writes them.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from lce_car_ros.bag.reader import Bag, read_bag

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "config" / "foxglove" / "lce_car.json"
THREE_D = {"/tf": "tf2_msgs/msg/TFMessage", "/robot_description": "std_msgs/msg/String",
           "/lce_car/markers": "visualization_msgs/msg/MarkerArray"}
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
_TOKEN = re.compile(r'\.([A-Za-z_][A-Za-z0-9_]*)|\[(-?\d+|:)\]|\{([A-Za-z0-9_.]+)==("[^"]*"|-?[\d.]+)\}')


def split_path(path: str) -> tuple[str, list[tuple[str, str, str, str]]]:
    topic = re.match(r"/[A-Za-z0-9_/]+", path)
    assert topic, path
    rest, tokens, at = path[topic.end():], [], 0
    while at < len(rest):
        m = _TOKEN.match(rest, at)
        assert m, f"{path}: cannot parse {rest[at:]!r}"
        tokens.append(m.groups(""))
        at = m.end()
    return topic.group(0), tokens


def _field(value: Any, dotted: str) -> Any:
    for name in dotted.split("."):
        value = getattr(value, name)
    return value


def evaluate(path: str, message: Any) -> list[Any]:
    """The values ``path`` selects in ``message`` (a decoded message of the path's topic)."""
    _topic, tokens = split_path(path)
    values = [message]
    for field, index, flt, wanted in tokens:
        if field:
            values = [getattr(v, field) for v in values]
        elif index == ":":
            values = [item for v in values for item in v]
        elif index:
            values = [v[int(index)] for v in values if -len(v) <= int(index) < len(v)]
        else:
            target = json.loads(wanted)
            values = [v for v in values if _field(v, flt) == target]
    return values


def panels(layout: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return layout["configById"]


def layout_leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return layout_leaves(node["first"]) + layout_leaves(node["second"])


@pytest.fixture
def recorded(ros_domain: int, tmp_path: Path) -> Bag:
    """3 τ of the live twin recorded by `lce-car sim` (own domain, loopback), scene topics included."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "ROS_DOMAIN_ID": str(ros_domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    root = tmp_path
    done = subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "3", "--bag",
                           str(root / "live"), "--quiet"], env=env, cwd=REPO, capture_output=True, text=True,
                          timeout=240, check=False)
    assert done.returncode == 0, done.stderr
    return read_bag(root / "live")


def test_layout_panels_are_the_ones_asked_for():
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    kinds = sorted(name.split("!")[0] for name in panels(layout))
    assert kinds == ["3D", "CallService", "CallService", "CallService", "CallService", "DiagnosticStatusPanel",
                     "DiagnosticSummary", "Parameters", "Plot", "Plot", "Plot", "Plot", "Plot", "RawMessages",
                     "StateTransitions"]
    assert sorted(layout_leaves(layout["layout"])) == sorted(panels(layout))
    three_d = panels(layout)["3D!lce_car"]
    assert three_d["followTf"] == "base_link" and three_d["followMode"] == "follow-position"
    plotted = {p["value"] for name, c in panels(layout).items() if name.startswith("Plot!") for p in c["paths"]}
    for wanted in ("/joint_states.velocity[0]", "/lce_car/torques.data[2]", "/lce_car/torques.data[3]",
                   '/lce_car/rope_temperature{header.frame_id=="tube_0"}.temperature',
                   "/lce_car/ball_displacement.data[2]"):
        assert wanted in plotted


def test_every_panel_has_a_title_under_foxgloves_current_key():
    """Foxglove reads a panel's title from ``foxglovePanelTitle`` (the key its own exported
    layouts carry); the units are in the titles."""
    for name, config in panels(json.loads(LAYOUT.read_text(encoding="utf-8"))).items():
        assert "title" not in config, name
        assert isinstance(config.get("foxglovePanelTitle"), str) and config["foxglovePanelTitle"], name


def test_speed_and_angular_velocity_are_on_separate_plots():
    plots = {name: c for name, c in panels(json.loads(LAYOUT.read_text(encoding="utf-8"))).items()
             if name.startswith("Plot!")}
    holding = {path: name for name, c in plots.items() for path in (p["value"] for p in c["paths"])}
    omega, v = holding["/joint_states.velocity[0]"], holding["/odom.twist.twist.linear.x"]
    assert omega != v and len(plots[omega]["paths"]) == len(plots[v]["paths"]) == 1
    assert "rad/s" in plots[omega]["foxglovePanelTitle"] and "m/s" in plots[v]["foxglovePanelTitle"]


def test_the_3d_panel_follows_the_car_over_a_light_background_with_a_long_grid():
    three_d = panels(json.loads(LAYOUT.read_text(encoding="utf-8")))["3D!lce_car"]
    background = three_d["scene"]["backgroundColor"].lstrip("#")
    grey = sum(int(background[i:i + 2], 16) for i in (0, 2, 4)) / (3 * 255)
    tyre = 0.25  # the URDF's tyre (0.25, 0.25, 0.27): contrast against the background
    assert grey - tyre > 0.5
    grid = three_d["layers"]["grid"]
    # the default 200 τ run goes 8.6 m along +x; the grid covers [-1, 39] m of odom
    assert grid["frameId"] == "odom" and grid["position"][0] - 0.5 * grid["size"] <= -1.0
    assert grid["position"][0] + 0.5 * grid["size"] >= 30.0


def test_call_service_buttons_name_the_live_views_services_with_valid_requests():
    from lce_car_ros.foxglove.services import BRIDGED

    offered = {f"/sim_control/{b.service}": b for b in BRIDGED}
    buttons = {name: c for name, c in panels(json.loads(LAYOUT.read_text(encoding="utf-8"))).items()
               if name.startswith("CallService!")}
    assert set(buttons) == {"CallService!pause", "CallService!play", "CallService!step", "CallService!reset"}
    requests = {}
    for name, config in buttons.items():
        bridged = offered[config["serviceName"]]
        payload = json.loads(config["requestPayload"])
        request = bridged.srv.Request()
        for field in payload:  # every field the payload names is one of the request's
            assert hasattr(request, field), (name, field)
        requests[name] = (bridged.service, payload)
    assert requests["CallService!pause"] == ("set_simulation_state", {"state": {"state": 2}})
    assert requests["CallService!play"] == ("set_simulation_state", {"state": {"state": 1}})
    assert requests["CallService!step"][0] == "step_simulation" and requests["CallService!step"][1]["steps"] > 0
    assert requests["CallService!reset"][0] == "reset_simulation"
    from simulation_interfaces.msg import SimulationState

    assert (SimulationState.STATE_PAUSED, SimulationState.STATE_PLAYING) == (2, 1)


def test_setup_installs_the_layout_under_share():
    probe = ("import json, runpy, setuptools; setuptools.setup = lambda **kw: print(json.dumps(kw['data_files']));"
             " runpy.run_path('setup.py')")
    out = subprocess.run([sys.executable, "-c", probe], cwd=REPO, capture_output=True, text=True, check=True).stdout
    data_files = dict(json.loads(out.strip().splitlines()[-1]))
    assert "config/foxglove/lce_car.json" in data_files["share/lce_car_ros/config/foxglove"]


@pytest.mark.ros
def test_every_topic_of_the_layout_is_in_a_recorded_bag_with_its_type(recorded: Bag):
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    topics = recorded.topics
    decode = recorded.decoder()
    config = panels(layout)

    three_d = config["3D!lce_car"]
    for name in [*three_d["topics"], "/tf", "/tf_static"]:
        assert topics[name].type == THREE_D.get(name, THREE_D["/tf"]), name
    moving = {t.child_frame_id for t in decode(recorded.by_topic("/tf")[-1]).transforms}
    (static,) = recorded.by_topic("/tf_static")  # once, transient-local: a late reader still gets it
    fixed = {t.child_frame_id for t in decode(static).transforms}
    assert topics["/tf_static"].offered_qos[0].durability == "transient_local"
    assert moving == {"base_link", "wheel", "rear_wheel"} and fixed == {"tube_0", "tube_1"}
    frames = moving | fixed
    assert three_d["followTf"] in frames
    urdf = decode(recorded.by_topic("/robot_description")[0]).data
    assert all(f'<link name="{f}">' in urdf for f in frames if f != "base_link")

    checked = 0
    for name, panel in config.items():
        kind = name.split("!")[0]
        if kind == "Plot":
            for entry in panel["paths"]:
                topic, _ = split_path(entry["value"])
                assert topic in topics, (name, topic)
                messages = [decode(m) for m in recorded.by_topic(topic)]
                if entry["timestampMethod"] == "headerStamp":
                    assert all(hasattr(m, "header") for m in messages), (name, topic)
                values = [v for m in messages for v in evaluate(entry["value"], m)]
                assert len(values) >= len(messages) // 2 > 0, entry["value"]
                assert all(isinstance(v, float) and math.isfinite(v) for v in values), entry["value"]
                checked += 1
        elif kind == "StateTransitions":
            for entry in panel["paths"]:
                topic, _ = split_path(entry["value"])
                values = [v for m in recorded.by_topic(topic) for v in evaluate(entry["value"], decode(m))]
                assert values and set(values) <= {0.0, 1.0}, entry["value"]  # lit or dark
                checked += 1
        elif kind == "RawMessages":
            topic, _ = split_path(panel["topicPath"])
            texts = [v for m in recorded.by_topic(topic) for v in evaluate(panel["topicPath"], decode(m))]
            assert texts and all(isinstance(t, str) and "pattern:" in t and "v̄" in t for t in texts)
            checked += 1
        elif kind in ("DiagnosticSummary", "DiagnosticStatusPanel"):
            assert topics[panel["topicToRender"]].type == DIAGNOSTICS
            statuses = {(s.hardware_id, s.name) for m in recorded.by_topic(panel["topicToRender"])
                        for s in decode(m).status}
            if kind == "DiagnosticStatusPanel":
                assert (panel["selectedHardwareId"], panel["selectedName"]) in statuses
            checked += 1
    assert checked == 8 + 2 + 1 + 2
