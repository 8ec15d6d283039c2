"""Marker specs for what a URDF cannot show (``visualization_msgs/Marker`` fields, typed).

Per tube i, in frame ``tube_<i>`` (x along the tube, metres):

* ``tubes``: a cylinder from the hub to the rope anchor, coloured by the rope's temperature on
  the scale of :mod:`lce_car_ros.scene.colours`;
* ``balls``: a sphere at x = (L0 + x_i) L_i, the ball at its displacement x_i;
* ``ropes``: a line from the ball to the anchor at (L0 + 1) L_i: its length is the rope
  length (1 − x_i) L_i;
* ``springs``: a zigzag from the hub to the ball.

The tubes are see-through (alpha :data:`TUBE_ALPHA`), so a depth-tested viewer shows the ball,
rope and spring inside them (docs/img/scene_3d.png is such a render, :mod:`lce_car_ros.scene.raster`).

In ``base_link``: ``zone``, the illumination zone as a translucent wedge (a triangle fan) of
angle θ0 about the front axle, from the upper edge at θ0/2 above +x clockwise to θ0/2 below;
``light``, the light source that lights it (a lamp ahead of the zone on the turntable plane,
shining back along −x onto the axle: the zone is fixed to the car, so is its lamp); ``label``,
a text with t, v, v̄ and the pattern above the car (always the last marker).

In ``odom``: ``road``, the ground under the car wherever it is: a strip from
:data:`ROAD_BEHIND` L_i behind base_link to :data:`ROAD_AHEAD` L_i ahead (id 0), with a tick
across it at every L_i of odom x from :data:`TICKS_BEHIND` L_i behind to :data:`TICKS_AHEAD`
ahead (id 1; longer every 10 L_i), fixed to the road, so the car is seen to move over them.
"""

from __future__ import annotations

import enum
import functools
import itertools
import math
from dataclasses import dataclass

from lce_car_ros.core.units import Scales
from lce_car_ros.scene.colours import Rgba, temperature_colour
from lce_car_ros.scene.frames import BASE_LINK, ODOM, Quaternion, tube_frame
from lce_car_ros.scene.geometry import CarGeometry
from lce_car_ros.scene.state import NO_LABEL, CarState, RunLabel

Point = tuple[float, float, float]

ROPE_COLOUR = Rgba(0.55, 0.27, 0.07)
BALL_COLOUR = Rgba(0.2, 0.2, 0.2)
SPRING_COLOUR = Rgba(0.3, 0.3, 0.85)
ZONE_COLOUR = Rgba(1.0, 0.85, 0.1, 0.35)
LABEL_COLOUR = Rgba(0.08, 0.08, 0.1)  # on the layout's light background
TUBE_ALPHA = 0.3
ROAD_COLOUR = Rgba(0.55, 0.57, 0.6)
TICK_COLOUR = Rgba(0.97, 0.97, 0.97)
LAMP_COLOUR = Rgba(1.0, 0.93, 0.35)
LAMP_HOUSING_COLOUR = Rgba(0.15, 0.15, 0.18)
ROAD_BEHIND = 40  # L_i of road drawn behind base_link
ROAD_AHEAD = 20  # L_i ahead
TICKS_BEHIND = 20  # L_i behind base_link that carry ticks (a marker array's bytes: 33 ticks, 1.6 kB)
TICKS_AHEAD = 12
ROAD_HALF_WIDTH = 8.0  # L_i either side of the car's mid-plane
ZONE_SEGMENTS = 24
SPRING_TURNS = 6
ALONG_X = Quaternion.about_y(0.5 * math.pi)  # a cylinder's axis (its z) turned onto x


class MarkerType(enum.IntEnum):
    """``visualization_msgs/Marker`` type constants used here."""

    CUBE = 1
    SPHERE = 2
    CYLINDER = 3
    LINE_STRIP = 4
    LINE_LIST = 5
    TEXT_VIEW_FACING = 9
    TRIANGLE_LIST = 11


@dataclass(frozen=True)
class MarkerSpec:
    """One marker: where, what shape, what size [m], what colour; ``points`` for lines and triangles."""

    ns: str
    id: int
    type: MarkerType
    frame_id: str
    position: Point
    orientation: Quaternion
    scale: Point
    colour: Rgba
    points: tuple[Point, ...] = ()
    text: str = ""


def label_text(state: CarState, run: RunLabel) -> str:
    """``t = … τ (… s)   v = … m/s   v̄ = … L_i/τ (note)   pattern: …``; the note
    (:attr:`RunLabel.mean_note`) says what v̄ is when it is not the run's converged answer."""
    scales = Scales.of(state.parameters)
    mean = "-" if math.isnan(run.mean_speed) else f"{run.mean_speed:.4g} L_i/τ"
    return (f"t = {state.t:.2f} τ ({scales.seconds(state.t):.3f} s)   v = {scales.speed(state.speed):.4f} m/s   "
            f"v̄ = {mean}{f' ({run.mean_note})' if run.mean_note else ''}   pattern: {run.pattern}")


def road_markers(state: CarState) -> tuple[MarkerSpec, MarkerSpec]:
    """The road strip and its ticks in odom around the car of ``state`` (module docstring)."""
    g = CarGeometry.of(state.parameters)
    unit = g.length_unit_m
    x = state.distance * unit
    lo, hi = x - ROAD_BEHIND * unit, x + ROAD_AHEAD * unit
    w = ROAD_HALF_WIDTH * unit
    z = -0.002 * unit  # just under z = 0, so the layout's grid and the ticks lie on it
    a, b, c, d = (lo, -w, z), (hi, -w, z), (hi, w, z), (lo, w, z)
    strip = MarkerSpec("road", 0, MarkerType.TRIANGLE_LIST, ODOM, (0.0, 0.0, 0.0), Quaternion(), (1.0, 1.0, 1.0),
                       ROAD_COLOUR, (a, b, c, a, c, d))
    ticks: list[Point] = []
    for j in range(math.ceil((x - TICKS_BEHIND * unit) / unit), math.floor((x + TICKS_AHEAD * unit) / unit) + 1):
        half = w if j % 10 == 0 else 0.5 * w
        ticks += [(j * unit, -half, 0.0), (j * unit, half, 0.0)]
    lines = MarkerSpec("road", 1, MarkerType.LINE_LIST, ODOM, (0.0, 0.0, 0.0), Quaternion(), (0.08 * unit, 0.0, 0.0),
                       TICK_COLOUR, tuple(ticks))
    return strip, lines


def lamp_markers(geometry: CarGeometry) -> tuple[MarkerSpec, MarkerSpec]:
    """The light source in base_link: a bulb ahead of the zone on the turntable plane, in a housing behind it."""
    g, unit = geometry, geometry.length_unit_m
    x = g.reach_m + 1.2 * unit
    y = -g.turntable_offset_m
    bulb = MarkerSpec("light", 0, MarkerType.SPHERE, BASE_LINK, (x, y, g.axle_height_m), Quaternion(),
                      (0.6 * unit, 0.6 * unit, 0.6 * unit), LAMP_COLOUR)
    housing = MarkerSpec("light", 1, MarkerType.CUBE, BASE_LINK, (x + 0.45 * unit, y, g.axle_height_m), Quaternion(),
                         (0.3 * unit, 0.9 * unit, 0.9 * unit), LAMP_HOUSING_COLOUR)
    return bulb, housing


@functools.lru_cache(maxsize=64)
def zone_points(geometry: CarGeometry, radius: float) -> tuple[Point, ...]:
    """The lit wedge as a triangle list in base_link (centre at the axle, on the turntable plane)."""
    cx, cy, cz = 0.0, -geometry.turntable_offset_m, geometry.axle_height_m
    half = 0.5 * geometry.zone_angle
    angles = [half - geometry.zone_angle * j / ZONE_SEGMENTS for j in range(ZONE_SEGMENTS + 1)]
    rim = [(cx + radius * math.cos(a), cy, cz + radius * math.sin(a)) for a in angles]
    out: list[Point] = []
    for a, b in itertools.pairwise(rim):
        out += [(cx, cy, cz), a, b]
    return tuple(out)


def _spring(start: float, end: float, amplitude: float) -> tuple[Point, ...]:
    count = 2 * SPRING_TURNS
    middle = [(start + (end - start) * j / count, 0.0, amplitude * (1 if j % 2 else -1)) for j in range(1, count)]
    return ((start, 0.0, 0.0), *middle, (end, 0.0, 0.0))


def markers(state: CarState, run: RunLabel = NO_LABEL) -> tuple[MarkerSpec, ...]:
    """The markers of ``state`` (see the module docstring), ordered tubes, balls, ropes, springs, zone,
    light, road, label."""
    g = CarGeometry.of(state.parameters)
    unit = g.length_unit_m
    t0 = state.parameters.limit_temperature
    tube_length = g.rope_anchor_m - g.hub_radius_m
    out: list[MarkerSpec] = []
    balls = [g.ball_offset_m + x * unit for x in state.displacements]
    for i, temperature in enumerate(state.temperatures):
        out.append(MarkerSpec("tubes", i, MarkerType.CYLINDER, tube_frame(i),
                              (g.hub_radius_m + 0.5 * tube_length, 0.0, 0.0), ALONG_X,
                              (g.tube_width_m, g.tube_width_m, tube_length),
                              temperature_colour(temperature, t0).with_alpha(TUBE_ALPHA)))
    for i, ball in enumerate(balls):
        d = g.ball_diameter_m
        out.append(MarkerSpec("balls", i, MarkerType.SPHERE, tube_frame(i), (ball, 0.0, 0.0), Quaternion(),
                              (d, d, d), BALL_COLOUR))
    for i, ball in enumerate(balls):
        out.append(MarkerSpec("ropes", i, MarkerType.LINE_STRIP, tube_frame(i), (0.0, 0.0, 0.0), Quaternion(),
                              (0.06 * unit, 0.0, 0.0), ROPE_COLOUR,
                              ((ball, 0.0, 0.0), (g.rope_anchor_m, 0.0, 0.0))))
    for i, ball in enumerate(balls):
        out.append(MarkerSpec("springs", i, MarkerType.LINE_STRIP, tube_frame(i), (0.0, 0.0, 0.0), Quaternion(),
                              (0.03 * unit, 0.0, 0.0), SPRING_COLOUR,
                              _spring(g.hub_radius_m, ball - 0.5 * g.ball_diameter_m, 0.3 * g.tube_width_m)))
    out.append(MarkerSpec("zone", 0, MarkerType.TRIANGLE_LIST, BASE_LINK, (0.0, 0.0, 0.0), Quaternion(),
                          (1.0, 1.0, 1.0), ZONE_COLOUR, zone_points(g, g.reach_m + 0.25 * unit)))
    out += [*lamp_markers(g), *road_markers(state)]
    out.append(MarkerSpec("label", 0, MarkerType.TEXT_VIEW_FACING, BASE_LINK,
                          (-0.5 * g.link_length_m, 0.0, g.axle_height_m + g.reach_m + 1.0 * unit), Quaternion(),
                          (0.0, 0.0, 0.5 * unit), LABEL_COLOUR, text=label_text(state, run)))
    return tuple(out)


def rope_length_m(spec: MarkerSpec) -> float:
    """Length of a ``ropes`` marker's line [m]."""
    (a, b) = spec.points
    return math.dist(a, b)
