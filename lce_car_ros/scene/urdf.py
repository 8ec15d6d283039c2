"""The URDF of the car (body, wheels, turntable with n tubes) from the parameters and scales.

Links: ``base_link`` (the linkage between the axles), ``wheel`` (the front wheel, the engine,
with the turntable disc on its right side), ``rear_wheel``, ``tube_<i>`` (a glass tube; the
coloured rope, ball and spring inside are markers, see :mod:`lce_car_ros.scene.markers`).
Joints: ``wheel`` and ``rear_wheel`` continuous about +y (the angle θ on /joint_states and
/tf), ``tube_<i>`` fixed to ``wheel`` with the transforms of
:func:`lce_car_ros.scene.frames.tube_transforms`. Sizes as in :mod:`lce_car_ros.scene.geometry`.

Masses (``<inertial>``, SI from the scales): each wheel is a solid disc of mass M m (M =
mass_ratio, m = ball_mass), Iyy = ½ M m R² about its axle, Ixx = Izz = M m (3 R² + w²) / 12: two
such wheels rolling without slipping have the moment 2 (½ + 1) M m R² = 3 M m R² about their
contact points, eq. (17)'s 3 M R². Each ball is a solid sphere of mass m (2/5 m r²) in its tube's
link, at its place at ambient temperature (L0 along the tube). base_link, the root, has none: the
model gives the body no mass, and KDL (robot_state_publisher) refuses an inertia on the root.
``<collision>``: the wheels and the body, with their visual shapes; the tubes have none (the model
lets them sweep the road, where L0 + 1 > R).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from lce_car_ros.core.schema import Parameters
from lce_car_ros.scene.frames import BASE_LINK, REAR_WHEEL, WHEEL, tube_transforms
from lce_car_ros.scene.geometry import CarGeometry

ROBOT_NAME = "lce_car"
MATERIALS = {
    "body": (0.35, 0.38, 0.42, 1.0),
    "tyre": (0.25, 0.25, 0.27, 1.0),
    "turntable": (0.75, 0.75, 0.78, 1.0),
    "glass": (0.85, 0.92, 1.0, 0.3),
}


def _f(x: float) -> str:
    return repr(float(x))


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


Vec3 = tuple[float, float, float]


def _visual(link: ET.Element, material: str, shape: str, size: dict[str, str],
            xyz: Vec3 = (0.0, 0.0, 0.0), rpy: Vec3 = (0.0, 0.0, 0.0), *, collide: bool = False) -> None:
    """A ``<visual>`` of ``link`` (and a ``<collision>`` of the same shape where ``collide``)."""
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz=_vec(*xyz), rpy=_vec(*rpy))
    ET.SubElement(ET.SubElement(visual, "geometry"), shape, size)
    ET.SubElement(visual, "material", name=material)
    if collide:
        collision = ET.SubElement(link, "collision")
        ET.SubElement(collision, "origin", xyz=_vec(*xyz), rpy=_vec(*rpy))
        ET.SubElement(ET.SubElement(collision, "geometry"), shape, size)


def _inertial(link: ET.Element, mass_kg: float, inertia: Vec3, xyz: Vec3 = (0.0, 0.0, 0.0)) -> None:
    """The ``<inertial>`` of ``link``: ``mass_kg`` at ``xyz``, principal moments (Ixx, Iyy, Izz) [kg m²]."""
    inertial = ET.Element("inertial")
    link.insert(0, inertial)
    ET.SubElement(inertial, "origin", xyz=_vec(*xyz), rpy=_vec(0.0, 0.0, 0.0))
    ET.SubElement(inertial, "mass", value=_f(mass_kg))
    ixx, iyy, izz = inertia
    ET.SubElement(inertial, "inertia", ixx=_f(ixx), ixy="0.0", ixz="0.0", iyy=_f(iyy), iyz="0.0", izz=_f(izz))


def wheel_inertia(mass_kg: float, radius_m: float, width_m: float) -> Vec3:
    """(Ixx, Iyy, Izz) of a solid disc of ``mass_kg`` with its axle along y."""
    across = mass_kg * (3.0 * radius_m**2 + width_m**2) / 12.0
    return across, 0.5 * mass_kg * radius_m**2, across


def ball_inertia(mass_kg: float, radius_m: float) -> Vec3:
    """(Ixx, Iyy, Izz) of a solid sphere."""
    i = 0.4 * mass_kg * radius_m**2
    return i, i, i


def _cylinder(radius: float, length: float) -> dict[str, str]:
    return {"radius": _f(radius), "length": _f(length)}


def robot_description(parameters: Parameters) -> str:
    """The URDF text (XML) of the car with ``parameters``."""
    g = CarGeometry.of(parameters)
    robot = ET.Element("robot", name=ROBOT_NAME)
    for name, rgba in MATERIALS.items():
        ET.SubElement(ET.SubElement(robot, "material", name=name), "color", rgba=_vec(*rgba))
    on_y = (0.5 * math.pi, 0.0, 0.0)  # a cylinder's axis (z) onto y
    on_x = (0.0, 0.5 * math.pi, 0.0)

    base = ET.SubElement(robot, "link", name=BASE_LINK)
    beam = 0.2 * g.length_unit_m
    _visual(base, "body", "box", {"size": _vec(g.link_length_m, beam, beam)},
            xyz=(-0.5 * g.link_length_m, 0.0, g.axle_height_m), collide=True)

    ball_kg = parameters.ball_mass
    wheel_kg = parameters.mass_ratio * ball_kg
    for name, x in ((WHEEL, 0.0), (REAR_WHEEL, -g.link_length_m)):
        link = ET.SubElement(robot, "link", name=name)
        _inertial(link, wheel_kg, wheel_inertia(wheel_kg, g.wheel_radius_m, g.wheel_width_m))
        _visual(link, "tyre", "cylinder", _cylinder(g.wheel_radius_m, g.wheel_width_m), rpy=on_y, collide=True)
        joint = ET.SubElement(robot, "joint", name=name, type="continuous")
        ET.SubElement(joint, "parent", link=BASE_LINK)
        ET.SubElement(joint, "child", link=name)
        ET.SubElement(joint, "origin", xyz=_vec(x, 0.0, g.axle_height_m), rpy=_vec(0, 0, 0))
        ET.SubElement(joint, "axis", xyz=_vec(0, 1, 0))
    wheel = robot.find(f"link[@name='{WHEEL}']")
    assert wheel is not None
    _visual(wheel, "turntable", "cylinder", _cylinder(g.hub_radius_m, 0.5 * g.tube_width_m),
            xyz=(0.0, -g.turntable_offset_m, 0.0), rpy=on_y)

    tube_length = g.rope_anchor_m - g.hub_radius_m
    for tf in tube_transforms(g):
        link = ET.SubElement(robot, "link", name=tf.child)
        _inertial(link, ball_kg, ball_inertia(ball_kg, 0.5 * g.ball_diameter_m), xyz=(g.ball_offset_m, 0.0, 0.0))
        _visual(link, "glass", "cylinder", _cylinder(0.6 * g.tube_width_m, tube_length),
                xyz=(g.hub_radius_m + 0.5 * tube_length, 0.0, 0.0), rpy=on_x)
        joint = ET.SubElement(robot, "joint", name=tf.child, type="fixed")
        ET.SubElement(joint, "parent", link=tf.parent)
        ET.SubElement(joint, "child", link=tf.child)
        pitch = 2.0 * math.atan2(tf.rotation.y, tf.rotation.w)
        ET.SubElement(joint, "origin", xyz=_vec(*tf.translation), rpy=_vec(0.0, pitch, 0.0))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
