"""Frames, URDF, colour scale and markers of a car state, against the model and the scales."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from lce_car_ros.analysis.bag_series import RecordedRun
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.model import is_lit, tube_phase
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.units import Scales
from lce_car_ros.scene.colours import COLD, HOT, MIDDLE, temperature_colour
from lce_car_ros.scene.frames import (
    BASE_LINK,
    ODOM,
    REAR_WHEEL,
    WHEEL,
    frame_matrices,
    moving_transforms,
    static_transforms,
    transforms,
    tube_frame,
)
from lce_car_ros.scene.geometry import CarGeometry
from lce_car_ros.scene.markers import TUBE_ALPHA, MarkerType, markers, rope_length_m
from lce_car_ros.scene.state import CarState, RunLabel, recorded_states
from lce_car_ros.scene.urdf import robot_description

P = Parameters(tube_count=3, illumination_angle=0.7 * math.pi, wheel_radius=2.2, ball_offset=2.8, length_scale=0.03)


def state(theta: float, temperatures: tuple[float, ...] = (0.2, 0.9, 0.0), p: Parameters = P) -> CarState:
    return CarState(t=3.0, theta=theta, omega=0.7, temperatures=temperatures, parameters=p)


def side_angle(m: np.ndarray) -> float:
    """Angle of a frame's +x in the x–z plane, counterclockwise from +x seen from −y."""
    return math.atan2(m[2, 0], m[0, 0])


def wrapped(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("theta", [0.0, 0.3, 1.75 * math.pi, -2.0, 11.0])
def test_frames_follow_rep105_and_the_scales(theta: float):
    s = state(theta)
    scales = Scales.of(P)
    tfs = {tf.child: tf for tf in transforms(s)}
    assert tfs[BASE_LINK].parent == ODOM and tfs[WHEEL].parent == BASE_LINK
    # odom's origin is where the car starts (REP 105): θ(0) = initial_angle is x = 0
    assert tfs[BASE_LINK].translation == (
        pytest.approx(scales.metres(P.wheel_radius * (theta - P.initial_angle))), 0.0, 0.0)
    assert tfs[WHEEL].translation[2] == pytest.approx(scales.metres(P.wheel_radius))
    poses = frame_matrices(transforms(s))
    wheel = poses[WHEEL]
    assert wrapped(side_angle(wheel) + theta) == pytest.approx(0.0, abs=1e-12)  # +x turned clockwise by θ
    for i in range(P.tube_count):
        m = poses[tube_frame(i)]
        assert tfs[tube_frame(i)].parent == WHEEL
        expected = 0.5 * P.illumination_angle - theta - tube_phase(i, P.tube_count)
        assert wrapped(side_angle(m) - expected) == pytest.approx(0.0, abs=1e-12)
        assert m[1, 3] == pytest.approx(-CarGeometry.of(P).turntable_offset_m)


def test_a_tube_points_into_the_lit_wedge_exactly_when_the_model_lights_it():
    rng = np.random.default_rng(7)
    half = 0.5 * P.illumination_angle
    for theta in rng.uniform(-20, 20, 300):
        poses = frame_matrices(transforms(state(float(theta))))
        for i in range(P.tube_count):
            in_wedge = abs(wrapped(side_angle(poses[tube_frame(i)]))) <= half + 1e-9
            phase = tube_phase(i, P.tube_count)
            if abs(abs(wrapped(side_angle(poses[tube_frame(i)]))) - half) > 1e-6:  # not on an edge
                assert in_wedge == bool(is_lit(float(theta), phase, P.illumination_angle)), (theta, i)


def test_urdf_has_the_body_wheels_and_tubes_at_the_scales():
    root = ET.fromstring(robot_description(P))
    links = {link.get("name") for link in root.findall("link")}
    assert links == {"base_link", "wheel", "rear_wheel", "tube_0", "tube_1", "tube_2"}
    joints = {j.get("name"): j for j in root.findall("joint")}
    wheel = joints["wheel"]
    assert wheel.get("type") == "continuous" and wheel.find("axis").get("xyz") == "0.0 1.0 0.0"
    assert float(wheel.find("origin").get("xyz").split()[2]) == pytest.approx(2.2 * 0.03)
    radius = float(root.find("link[@name='wheel']/visual/geometry/cylinder").get("radius"))
    assert radius == pytest.approx(2.2 * 0.03)
    fixed = {tf.child: tf for tf in transforms(state(0.0)) if tf.parent == WHEEL}
    for i in range(3):
        j = joints[f"tube_{i}"]
        assert j.get("type") == "fixed" and j.find("parent").get("link") == "wheel"
        pitch = float(j.find("origin").get("rpy").split()[1])
        q = fixed[f"tube_{i}"].rotation
        assert wrapped(pitch - 2 * math.atan2(q.y, q.w)) == pytest.approx(0.0, abs=1e-12)
        tube = j.find("origin").get("xyz").split()
        assert float(tube[1]) == pytest.approx(fixed[f"tube_{i}"].translation[1])


def test_colour_scale_ends_and_middle():
    assert temperature_colour(0.0, 1.0).rgb() == pytest.approx(COLD)
    assert temperature_colour(1.0, 1.0).rgb() == pytest.approx(HOT)
    assert temperature_colour(0.75, 1.5).rgb() == pytest.approx(MIDDLE)
    assert temperature_colour(5.0, 1.0).rgb() == pytest.approx(HOT)  # clipped
    assert temperature_colour(0.0, 0.0).rgb() == pytest.approx(COLD)  # T0 = 0: everything is ambient
    quarter = temperature_colour(0.25, 1.0).rgb()
    assert quarter == pytest.approx(tuple(0.5 * (a + b) for a, b in zip(COLD, MIDDLE, strict=True)))


def test_markers_ball_rope_zone_and_label():
    s = state(0.4)
    g = CarGeometry.of(P)
    specs = markers(s, RunLabel("self-propulsion", 1.234))
    by = {(m.ns, m.id): m for m in specs}
    assert len(by) == len(specs)  # (ns, id) unique, as a MarkerArray needs
    for i, (temperature, x) in enumerate(zip(s.temperatures, s.displacements, strict=True)):
        assert by["tubes", i].colour == temperature_colour(temperature, P.limit_temperature).with_alpha(TUBE_ALPHA)
        assert by["tubes", i].frame_id == f"tube_{i}" and by["tubes", i].type is MarkerType.CYLINDER
        assert by["balls", i].position[0] == pytest.approx((P.ball_offset + x) * P.length_scale)
        assert rope_length_m(by["ropes", i]) == pytest.approx((1 - x) * P.length_scale)
        assert x == pytest.approx(P.displacement_gain * temperature)
    zone = by["zone", 0]
    assert zone.type is MarkerType.TRIANGLE_LIST and len(zone.points) % 3 == 0 and zone.colour.a < 1
    centre = np.array(zone.points[0])
    angles = [math.atan2(p[2] - centre[2], p[0] - centre[0]) for p in zone.points if not np.allclose(p, centre)]
    assert max(angles) - min(angles) == pytest.approx(P.illumination_angle)
    assert max(angles) == pytest.approx(0.5 * P.illumination_angle)
    assert centre[2] == pytest.approx(g.axle_height_m)
    text = by["label", 0].text
    assert "t = 3.00 τ (0.300 s)" in text and "v̄ = 1.234 L_i/τ" in text and "pattern: self-propulsion" in text


def test_states_of_a_recording_follow_its_series_and_changes(twin_run: RecordedRun):
    states = list(recorded_states(twin_run))
    assert len(states) == len(twin_run.series["t"])
    k = 123
    assert states[k].theta == twin_run.series["theta"][k] and states[k].exchange == k
    assert states[k].temperatures == (twin_run.series["temperature_0"][k], twin_run.series["temperature_1"][k])
    recorded = twin_run.series["displacement_0"][k]  # the engine's published x_0, in L_i
    assert states[k].displacements[0] == pytest.approx(recorded, rel=1e-9)
    assert states[k].stamp_ns == round(twin_run.series["t"][k] * 0.1 * 1e9)
    with pytest.raises(LceCarError, match="one per tube"):
        CarState(0.0, 0.0, 0.0, (0.0,), Parameters())
    with pytest.raises(LceCarError, match="RecordedRun"):
        list(recorded_states([1, 2]))


def test_urdf_rpy_and_the_3d_still(tmp_path):
    from lce_car_ros.scene.frames import Quaternion
    from lce_car_ros.scene.render3d import rpy_matrix, write_scene_picture

    for pitch in (-2.0, 0.4, 1.3):
        assert np.allclose(rpy_matrix(0.0, pitch, 0.0), Quaternion.about_y(pitch).matrix())
    s = state(0.9)
    out = write_scene_picture(robot_description(P), transforms(s), markers(s), tmp_path / "scene.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_change_during_the_run_reaches_the_states_and_the_zone(tmp_path):
    from lce_car_ros.analysis.bag_series import load_run
    from test.bag.twin_bag import write_twin_bag

    run = load_run(write_twin_bag(tmp_path / "changed", exchanges=200, changes=[(120, {"illumination_angle": 1.0})]))
    states = list(recorded_states(run, [119, 120, 200]))
    assert [s.parameters.illumination_angle for s in states] == [0.5 * math.pi, 1.0, 1.0]
    for s in states:
        zone = next(m for m in markers(s) if m.ns == "zone")
        c = zone.points[0]
        angles = [math.atan2(p[2] - c[2], p[0] - c[0]) for p in zone.points if p != c]
        assert max(angles) - min(angles) == pytest.approx(s.parameters.illumination_angle)


def test_a_wheel_radius_change_moves_the_drawn_axle(tmp_path):
    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.scene.render import HUB_RGB, SideView
    from test.bag.twin_bag import write_twin_bag

    run = load_run(write_twin_bag(tmp_path / "radius", exchanges=100, changes=[(50, {"wheel_radius": 2.0})]))
    before, after = recorded_states(run, [49, 50])
    view = SideView(before)
    try:
        rows = []
        for s in (before, after):
            image = view.render(s)
            hub = np.all(np.abs(image.astype(int) - np.array(HUB_RGB)) <= 3, axis=2)
            rows.append(np.nonzero(hub)[0].mean())
            assert rows[-1] == pytest.approx(view.to_pixel(0.0, CarGeometry.of(s.parameters).axle_height_m)[1],
                                             abs=1.0)
    finally:
        view.close()
    assert rows[1] > rows[0] + 5  # the axle is lower in the picture (rows grow downwards)


@pytest.mark.parametrize("n", [1, 3, 5])
def test_any_tube_count_renders(n: int):
    from lce_car_ros.scene.render import SideView

    p = Parameters(tube_count=n)
    s = CarState(1.0, 0.3, 0.5, tuple(0.1 * i for i in range(n)), p)
    view = SideView(s)
    try:
        image = view.render(s)
    finally:
        view.close()
    assert image.shape == (400, 640, 3) and len(view.tube_poses(s)) == n
    assert len([m for m in markers(s) if m.ns == "tubes"]) == n


def test_the_scene_imports_no_ros():
    import pkgutil
    import subprocess
    import sys

    import lce_car_ros.scene

    modules = [m.name for m in pkgutil.walk_packages(lce_car_ros.scene.__path__, "lce_car_ros.scene.")]
    assert "lce_car_ros.scene.render" in modules and "lce_car_ros.scene.cdr" in modules
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "{'rclpy', 'rosidl_runtime_py', 'std_msgs', 'sensor_msgs', 'rcl_interfaces', 'tf2_msgs'})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.strip() == ""


def test_tf_and_tf_static_split_the_joints_as_robot_state_publisher_does():
    s = state(0.7)
    moving = moving_transforms(s)
    fixed = static_transforms(P)
    assert {tf.child for tf in moving} == {BASE_LINK, WHEEL, REAR_WHEEL}
    assert [tf.child for tf in fixed] == [tube_frame(i) for i in range(P.tube_count)]
    assert transforms(s) == (*moving, *fixed)
    root = ET.fromstring(robot_description(P))
    kinds = {j.get("name"): j.get("type") for j in root.findall("joint")}
    assert {tf.child for tf in fixed} == {n for n, k in kinds.items() if k == "fixed"}
    assert {tf.child for tf in moving} - {BASE_LINK} == {n for n, k in kinds.items() if k == "continuous"}


@pytest.mark.parametrize("parameters", [P, Parameters(tube_count=5, mass_ratio=40.0, ball_mass=0.002)],
                         ids=["three-tubes", "five-tubes"])
def test_urdf_parses_with_inertials_from_the_models_masses_and_collisions(parameters: Parameters):
    urdf = pytest.importorskip("urdf_parser_py.urdf")
    robot = urdf.URDF.from_xml_string(robot_description(parameters))
    links = {link.name: link for link in robot.links}
    assert robot.get_root() == BASE_LINK and links[BASE_LINK].inertial is None  # KDL: no inertia on the root
    wheel_kg = parameters.mass_ratio * parameters.ball_mass
    expected = {WHEEL: wheel_kg, REAR_WHEEL: wheel_kg,
                **{tube_frame(i): parameters.ball_mass for i in range(parameters.tube_count)}}
    assert {name: link.inertial.mass for name, link in links.items() if link.inertial is not None} == expected
    g = CarGeometry.of(parameters)
    for name in expected:
        inertial = links[name].inertial
        i = inertial.inertia
        tensor = np.array([[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]])
        eigen = np.linalg.eigvalsh(tensor)
        assert eigen.min() > 0.0, (name, eigen)  # positive definite
        assert eigen.max() <= eigen.sum() - eigen.max() + 1e-18  # the triangle inequality of a real body
        if name in (WHEEL, REAR_WHEEL):
            assert i.iyy == pytest.approx(0.5 * wheel_kg * g.wheel_radius_m**2)  # a disc about its axle
            assert inertial.origin.xyz == [0.0, 0.0, 0.0]
        else:
            assert inertial.origin.xyz == pytest.approx([g.ball_offset_m, 0.0, 0.0])  # the ball at ambient
    # the model's moment about the contact points, eq. (17): 3 M R² (in m L_i²)
    contact = sum(links[n].inertial.inertia.iyy + wheel_kg * g.wheel_radius_m**2 for n in (WHEEL, REAR_WHEEL))
    assert contact == pytest.approx(parameters.inertia * parameters.ball_mass * g.length_unit_m**2)
    for name in (BASE_LINK, WHEEL, REAR_WHEEL):
        (collision,) = links[name].collisions
        assert collision.geometry is not None
    joints = {j.name: j for j in robot.joints}
    assert {n: j.type for n, j in joints.items()} == {
        WHEEL: "continuous", REAR_WHEEL: "continuous", **{tube_frame(i): "fixed" for i in range(parameters.tube_count)}}
