"""The REP 105 transforms of a car state, as typed values (what /tf carries).

Frames (REP 103: x forward, y left, z up; metres):

* ``odom`` (fixed; x along the road, its origin where the car starts, REP 105) → ``base_link``:
  translation (R (θ − θ(0)) L_i, 0, 0), no rotation, the same pose /odom reports;
* ``base_link`` → ``wheel`` (the front wheel, the engine): translation (0, 0, R L_i) to the axle,
  rotation θ about +y (clockwise positive as the paper counts it, seen by a viewer on the
  car's right looking along +y: rolling forward);
* ``base_link`` → ``rear_wheel``: one linkage length behind, the same rotation θ (same radius);
* ``wheel`` → ``tube_<i>``: fixed, onto the turntable plane, x along tube i (its ball sits at
  x = (L0 + x_i) L_i), rotation −(θ0/2 − φ_i) about +y.

So tube i points at θ0/2 − θ − φ_i from +x (counterclockwise as that viewer sees it), and it is
in the lit wedge [−θ0/2, θ0/2] exactly when 0 ≤ mod(θ + φ_i, 2π) ≤ θ0, the paper's rule.

As robot_state_publisher publishes a URDF's joints, the live twin sends the fixed ones
(:func:`static_transforms`, wheel → tube_i) once on /tf_static (transient local) and the moving
ones (:func:`moving_transforms`) on /tf every exchange; :func:`transforms` gives both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.schema import Parameters
from lce_car_ros.scene.geometry import CarGeometry
from lce_car_ros.scene.state import CarState

ODOM = "odom"
BASE_LINK = "base_link"
WHEEL = "wheel"
REAR_WHEEL = "rear_wheel"


def tube_frame(i: int) -> str:
    return f"tube_{i}"


@dataclass(frozen=True)
class Quaternion:
    """Unit quaternion (x, y, z, w)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0

    @classmethod
    def about_y(cls, angle: float) -> Quaternion:
        """Rotation by ``angle`` [rad] about +y (right-handed: +x turns towards −z)."""
        return cls(0.0, math.sin(0.5 * angle), 0.0, math.cos(0.5 * angle))

    def matrix(self) -> npt.NDArray[np.float64]:
        """The 3 × 3 rotation matrix."""
        x, y, z, w = self.x, self.y, self.z, self.w
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])


@dataclass(frozen=True)
class Transform:
    """``child`` in ``parent``: p_parent = R p_child + translation [m]."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: Quaternion

    def matrix(self) -> npt.NDArray[np.float64]:
        """The 4 × 4 homogeneous matrix."""
        out = np.eye(4)
        out[:3, :3] = self.rotation.matrix()
        out[:3, 3] = self.translation
        return out


def tube_transforms(geometry: CarGeometry) -> tuple[Transform, ...]:
    """wheel → tube_i, fixed (also the URDF's fixed joints)."""
    return tuple(
        Transform(WHEEL, tube_frame(i), (0.0, -geometry.turntable_offset_m, 0.0),
                  Quaternion.about_y(-geometry.tube_angle(i)))
        for i in range(geometry.tube_count)
    )


def moving_transforms(state: CarState) -> tuple[Transform, ...]:
    """The transforms that move (/tf): odom → base_link, base_link → wheel and rear_wheel (the
    URDF's continuous joints)."""
    g = CarGeometry.of(state.parameters)
    x = state.distance * g.length_unit_m
    spin = Quaternion.about_y(state.theta)
    return (
        Transform(ODOM, BASE_LINK, (x, 0.0, 0.0), Quaternion()),
        Transform(BASE_LINK, WHEEL, (0.0, 0.0, g.axle_height_m), spin),
        Transform(BASE_LINK, REAR_WHEEL, (-g.link_length_m, 0.0, g.axle_height_m), spin),
    )


def static_transforms(parameters: Parameters) -> tuple[Transform, ...]:
    """The fixed transforms (/tf_static): wheel → tube_i, the URDF's fixed joints."""
    return tube_transforms(CarGeometry.of(parameters))


def transforms(state: CarState) -> tuple[Transform, ...]:
    """Every transform of ``state``: odom → base_link, base_link → wheel, rear_wheel, wheel → tube_i."""
    return (*moving_transforms(state), *static_transforms(state.parameters))


def frame_matrices(tfs: tuple[Transform, ...], root: str = ODOM) -> dict[str, npt.NDArray[np.float64]]:
    """The pose (4 × 4) of every frame reachable from ``root`` in ``root`` coordinates."""
    poses = {root: np.eye(4)}
    pending = list(tfs)
    while pending:
        progressed = False
        for tf in list(pending):
            if tf.parent in poses:
                poses[tf.child] = poses[tf.parent] @ tf.matrix()
                pending.remove(tf)
                progressed = True
        if not progressed:
            break
    return poses
