"""The depth-tested 3D still: the z-buffer hides what lies behind, the see-through tubes show the
balls, ropes and springs, and the road lies under the car wherever it has gone."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from lce_car_ros.core.schema import Parameters
from lce_car_ros.scene.frames import frame_matrices, transforms
from lce_car_ros.scene.markers import BALL_COLOUR, ROAD_COLOUR, MarkerSpec, markers
from lce_car_ros.scene.raster import Camera, Raster, box_triangles, sphere_triangles
from lce_car_ros.scene.render3d import render_scene, three_d_panel, write_scene_picture
from lce_car_ros.scene.state import CarState, RunLabel
from lce_car_ros.scene.urdf import robot_description

P = Parameters()
SIDE = {"distance": 1.0, "phi": 90.0, "thetaOffset": 0.0, "targetOffset": [0, 0, 0], "fovy": 45, "near": 0.01,
        "far": 100}


def test_the_foxglove_camera_sits_where_foxgloves_renderer_puts_it():
    cam = Camera.foxglove({**SIDE, "phi": 60.0, "thetaOffset": 30.0, "distance": 2.0}, np.array([1.0, 0.0, 0.0]))
    phi, theta = math.radians(60), -math.radians(30)
    want = np.array([1.0, 0, 0]) + 2.0 * np.array([math.sin(phi) * math.sin(theta), -math.sin(phi) * math.cos(theta),
                                                   math.cos(phi)])
    assert cam.position == pytest.approx(want)
    forward = -cam.rotation[:, 2]  # the camera looks along its −z, at the target
    assert forward == pytest.approx((np.array([1.0, 0, 0]) - want) / 2.0)
    assert cam.rotation[:, 1][2] > 0  # its up has +z in it
    level = Camera.foxglove(SIDE, np.zeros(3))  # φ = 90°: level, from −y (the car's right), looking along +y
    assert level.position == pytest.approx([0.0, -1.0, 0.0]) and -level.rotation[:, 2] == pytest.approx([0, 1, 0])


def _centre_pixel(raster: Raster, point: tuple[float, float, float]) -> tuple[int, int]:
    (x, y), _w = raster.project(np.array(point))
    return round(float(y)), round(float(x))


def test_an_opaque_box_hides_a_sphere_behind_it_and_a_translucent_one_does_not():
    cam = Camera.foxglove(SIDE, np.zeros(3))
    behind = np.eye(4)
    behind[1, 3] = 0.2  # farther from the camera (at y = −1)
    red, grey = (1.0, 0.0, 0.0, 1.0), (0.5, 0.5, 0.5)
    pictures = {}
    for alpha in (1.0, 0.3):
        for order in ("sphere first", "box first"):  # a depth test, not the drawing order, decides
            r = Raster(cam, 200, 200, grey)
            box = box_triangles((0.2, 0.02, 0.2), np.eye(4))
            sphere = sphere_triangles(0.05, behind)
            if order == "sphere first":
                r.triangles(sphere, red)
                r.triangles(box, (0.1, 0.9, 0.1, alpha))
            else:
                r.triangles(box, (0.1, 0.9, 0.1, alpha))
                r.triangles(sphere, red)
            pictures[alpha, order] = r.image()
    row, col = _centre_pixel(Raster(cam, 200, 200, grey), (0.0, 0.2, 0.0))
    for order in ("sphere first", "box first"):
        hidden = pictures[1.0, order][row, col].astype(int)
        assert hidden[1] > 100 and hidden[0] < 60  # the green box, no red
        seen = pictures[0.3, order][row, col].astype(int)
        assert seen[0] > 120 and seen[0] > seen[1] + 40  # red through the translucent box
    assert np.array_equal(pictures[1.0, "sphere first"], pictures[1.0, "box first"])


def test_a_road_under_the_camera_is_clipped_not_dropped():
    cam = Camera.foxglove({**SIDE, "phi": 70.0, "distance": 0.5}, np.zeros(3))
    r = Raster(cam, 160, 120, (1.0, 1.0, 1.0))
    road = np.array([[(-5, -5, 0), (5, -5, 0), (5, 5, 0)], [(-5, -5, 0), (5, 5, 0), (-5, 5, 0)]], dtype=float)
    assert np.any(-cam.to_view(road)[..., 2] < cam.near)  # it runs under and behind the camera
    r.triangles(road, (0.2, 0.2, 0.2, 1.0), shade=False)
    image = r.image()
    assert np.all(image[-1] == 51)  # the bottom row, just ahead of the camera's feet, is road


def _state_at(t: float, theta: float) -> CarState:
    return CarState(t, theta, 0.88, (0.35, 0.9), P)


def _picture(state: CarState, specs: tuple[MarkerSpec, ...], panel: dict[str, object]) -> np.ndarray:
    return render_scene(robot_description(state.parameters), transforms(state), specs, 480, 300, panel)


def _engine_panel() -> dict[str, object]:
    panel = dict(three_d_panel())
    panel["cameraState"] = {**panel["cameraState"], "distance": 0.14, "phi": 80, "thetaOffset": 0,
                            "targetOffset": [0.0, 0.0, 0.05]}
    return panel


def test_the_see_through_tubes_show_the_balls_and_springs_and_opaque_ones_would_not():
    s = _state_at(100.0, 96.0)
    specs = markers(s, RunLabel("self-propulsion", 2.053))
    panel = _engine_panel()
    full = _picture(s, specs, panel)
    no_balls = _picture(s, tuple(m for m in specs if m.ns != "balls"), panel)
    no_springs = _picture(s, tuple(m for m in specs if m.ns != "springs"), panel)
    opaque = tuple(dataclasses.replace(m, colour=dataclasses.replace(m.colour, a=1.0)) if m.ns == "tubes" else m
                   for m in specs)
    opaque_full = _picture(s, opaque, panel)
    opaque_no_balls = _picture(s, tuple(m for m in opaque if m.ns != "balls"), panel)
    opaque_no_springs = _picture(s, tuple(m for m in opaque if m.ns != "springs"), panel)
    ball_pixels = np.any(full != no_balls, axis=2)
    spring_pixels = np.any(full != no_springs, axis=2)
    assert ball_pixels.sum() > 2 * 20 and spring_pixels.sum() > 2 * 20  # both balls, both springs show
    dark = full[ball_pixels].mean(axis=0)
    assert dark.max() < 160 and np.abs(dark - 255 * np.array(BALL_COLOUR.rgb())).max() < 110  # dark ball through glass
    # the same scene with opaque tubes: the depth test hides balls and springs inside them
    assert np.any(opaque_full != opaque_no_balls, axis=2).sum() == 0
    assert np.any(opaque_full != opaque_no_springs, axis=2).sum() == 0


def test_the_road_is_under_the_car_at_100_tau_of_a_long_run():
    s = _state_at(100.0, 96.0)  # θ = 96 rad: 4.5-4.8 m along the road, far beyond a 2 m grid
    poses = frame_matrices(transforms(s))
    x = poses["base_link"][0, 3]
    assert x == pytest.approx(s.distance * P.length_scale) and x > 4.5
    panel = three_d_panel()
    picture = _picture(s, markers(s), panel)
    cam = Camera.foxglove(panel["cameraState"], poses["base_link"][:3, 3])
    r = Raster(cam, 480, 300, (0, 0, 0))
    background = np.round(255 * np.array([int(panel["scene"]["backgroundColor"][i:i + 2], 16) / 255
                                          for i in (1, 3, 5)]))
    road = 255 * np.array(ROAD_COLOUR.rgb())
    for dx in (-0.15, -0.066, 0.0, 0.05):  # under the rear axle, the middle, base_link, ahead
        row, col = _centre_pixel(r, (x + dx, -0.06, 0.0))  # the near half of the road, beside the wheels
        pixel = picture[row, col].astype(float)
        assert np.abs(pixel - background).max() > 40, dx  # not the empty background
        assert np.abs(pixel - road).max() < 80, (dx, pixel)  # the road's grey, shaded


def test_write_scene_picture_is_a_png(tmp_path: Path):
    s = _state_at(3.0, 1.0)
    out = write_scene_picture(robot_description(P), transforms(s), markers(s), tmp_path / "scene.png", 240, 150)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
