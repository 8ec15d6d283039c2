"""A still of the 3D scene as Foxglove's 3D panel would draw it: depth-tested, from the layout's camera.

It reads what the scene topics carry, not the drawing code of :mod:`lce_car_ros.scene.render`:
the URDF text (each link's visuals: cylinders, boxes, spheres with their origins and
materials), the /tf transforms (each link placed at its frame's pose in ``odom``) and the
markers (cylinders, spheres, cubes, line strips and lists, triangle lists, text, each in its own
frame); and the layout's 3D panel (``config/foxglove/lce_car.json``): its camera
(``cameraState``, following ``followTf`` by position), its background colour and its grid
layers. It draws them with the z-buffer of :mod:`lce_car_ros.scene.raster`, so what an opaque
surface hides stays hidden, and translucent surfaces blend as three.js blends them. Foxglove
itself is not available here; this is the project's own stand-in for a screenshot (what it
does not do as Foxglove does: no antialiasing, no shadows, flat shading, text drawn last over
everything).

:func:`picture_of_bag` renders a recorded bag at a sim time: ``python -c "from
lce_car_ros.scene.render3d import picture_of_bag as p; p('runs/base', 100.0, 'scene.png')"``.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.scene.frames import BASE_LINK, Transform, frame_matrices
from lce_car_ros.scene.markers import MarkerSpec, MarkerType
from lce_car_ros.scene.raster import Camera, Raster, box_triangles, cylinder_triangles, sphere_triangles

Matrix = npt.NDArray[np.float64]
LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove" / "lce_car.json"
PANEL = "3D!lce_car"


def rpy_matrix(roll: float, pitch: float, yaw: float) -> Matrix:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    out: Matrix = rz @ ry @ rx
    return out


def _pose(xyz: str, rpy: str) -> Matrix:
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(*(float(v) for v in rpy.split()))
    out[:3, 3] = [float(v) for v in xyz.split()]
    return out


def _hex_rgb(text: str) -> tuple[float, float, float]:
    h = text.lstrip("#")
    return (int(h[0:2], 16) / 255, int(h[2:4], 16) / 255, int(h[4:6], 16) / 255)


def three_d_panel(layout: Path = LAYOUT) -> dict[str, Any]:
    """The 3D panel's configuration in the layout file."""
    config = json.loads(Path(layout).read_text(encoding="utf-8"))["configById"]
    panel = config.get(PANEL)
    if not isinstance(panel, dict):
        raise LceCarError(f"{layout}: no panel {PANEL!r}; allowed: a layout with the lce_car 3D panel")
    return panel


def _draw_urdf(raster: Raster, urdf: str, poses: dict[str, Matrix]) -> None:
    root = ET.fromstring(urdf)
    materials = {m.get("name"): [float(v) for v in (m.find("color").get("rgba") or "").split()]  # type: ignore[union-attr]
                 for m in root.findall("material")}
    for link in root.findall("link"):
        frame = poses.get(link.get("name") or "")
        if frame is None:
            continue
        for visual in link.findall("visual"):
            origin = visual.find("origin")
            pose = frame @ (_pose(origin.get("xyz", "0 0 0"), origin.get("rpy", "0 0 0")) if origin is not None
                            else np.eye(4))
            material = visual.find("material")
            rgba = materials.get(material.get("name") if material is not None else None, [0.5, 0.5, 0.5, 1.0])
            colour = (rgba[0], rgba[1], rgba[2], rgba[3])
            geometry = visual.find("geometry")
            if geometry is None:
                continue
            cylinder, box, sphere = geometry.find("cylinder"), geometry.find("box"), geometry.find("sphere")
            if cylinder is not None:
                raster.triangles(cylinder_triangles(float(cylinder.get("radius", 0)),
                                                    float(cylinder.get("length", 0)), pose, 48), colour)
            elif box is not None:
                size = [float(v) for v in (box.get("size") or "0 0 0").split()]
                raster.triangles(box_triangles((size[0], size[1], size[2]), pose), colour)
            elif sphere is not None:
                raster.triangles(sphere_triangles(float(sphere.get("radius", 0)), pose), colour)


def _draw_marker(raster: Raster, spec: MarkerSpec, frame: Matrix) -> tuple[Matrix, str] | None:
    """Draw one marker; a text marker is returned (its position, its text) to be written last."""
    pose = np.eye(4)
    pose[:3, :3] = spec.orientation.matrix()
    pose[:3, 3] = spec.position
    pose = frame @ pose
    colour = spec.colour.rgba()
    points = (np.array(spec.points) @ pose[:3, :3].T + pose[:3, 3]) if spec.points else np.zeros((0, 3))
    if spec.type is MarkerType.CYLINDER:
        raster.triangles(cylinder_triangles(0.5 * spec.scale[0], spec.scale[2], pose), colour)
    elif spec.type is MarkerType.SPHERE:
        raster.triangles(sphere_triangles(0.5 * spec.scale[0], pose), colour)
    elif spec.type is MarkerType.CUBE:
        raster.triangles(box_triangles(spec.scale, pose), colour)
    elif spec.type is MarkerType.LINE_STRIP and len(points) > 1:
        raster.lines(np.stack([points[:-1], points[1:]], axis=1), colour, spec.scale[0])
    elif spec.type is MarkerType.LINE_LIST and len(points) > 1:
        raster.lines(points[: len(points) // 2 * 2].reshape(-1, 2, 3), colour, spec.scale[0])
    elif spec.type is MarkerType.TRIANGLE_LIST and len(points) >= 3:
        raster.triangles(points[: len(points) // 3 * 3].reshape(-1, 3, 3), colour, shade=False, double_sided=True)
    elif spec.type is MarkerType.TEXT_VIEW_FACING:
        return pose, spec.text
    return None


def _draw_grids(raster: Raster, panel: dict[str, Any], poses: dict[str, Matrix], pixel_m: float) -> None:
    """The panel's ``foxglove.Grid`` layers: lines ``lineWidth`` pixels wide (at the target's distance)."""
    for layer in panel.get("layers", {}).values():
        if layer.get("layerId") != "foxglove.Grid" or not layer.get("visible", True):
            continue
        frame = poses.get(layer.get("frameId", "odom"))
        if frame is None:
            continue
        size, divisions = float(layer.get("size", 10)), int(layer.get("divisions", 10))
        offset = np.asarray(layer.get("position", (0, 0, 0)), dtype=float)
        ticks = np.linspace(-0.5 * size, 0.5 * size, divisions + 1)
        segments = [((t, -0.5 * size, 0.0), (t, 0.5 * size, 0.0)) for t in ticks] + \
                   [((-0.5 * size, t, 0.0), (0.5 * size, t, 0.0)) for t in ticks]
        world = (np.array(segments) + offset) @ frame[:3, :3].T + frame[:3, 3]
        raster.lines(world, (*_hex_rgb(layer.get("color", "#248eff")), 1.0), float(layer.get("lineWidth", 1)) * pixel_m)


def render_scene(urdf: str, tfs: tuple[Transform, ...], specs: tuple[MarkerSpec, ...], width_px: int = 960,
                 height_px: int = 600, panel: dict[str, Any] | None = None) -> npt.NDArray[np.uint8]:
    """The picture (height, width, 3) of the scene from the 3D panel's camera (default: the shipped layout's)."""
    from PIL import Image, ImageDraw  # noqa: PLC0415

    panel = three_d_panel() if panel is None else panel
    poses = frame_matrices(tfs)
    follow = poses.get(str(panel.get("followTf", BASE_LINK)), np.eye(4))[:3, 3]
    camera = Camera.foxglove(panel["cameraState"], follow)
    background = _hex_rgb(panel.get("scene", {}).get("backgroundColor", "#303030"))
    raster = Raster(camera, width_px, height_px, background)
    pixel_m = 2.0 * float(panel["cameraState"]["distance"]) * math.tan(0.5 * math.radians(camera.fovy_deg)) / height_px
    _draw_grids(raster, panel, poses, pixel_m)
    _draw_urdf(raster, urdf, poses)
    texts = [t for spec in specs if spec.frame_id in poses
             for t in [_draw_marker(raster, spec, poses[spec.frame_id])] if t is not None]
    image = Image.fromarray(raster.image())
    draw = ImageDraw.Draw(image)
    font = _font(max(10, height_px // 45))
    for pose, text in texts:
        (x, y), w = raster.project(pose[:3, 3])
        if w > camera.near:
            draw.text((float(x), float(y)), text, fill=(20, 20, 25), font=font, anchor="mm")
    out: npt.NDArray[np.uint8] = np.asarray(image).copy()
    return out


def _font(size: int) -> Any:
    from PIL import ImageFont  # noqa: PLC0415

    try:
        import matplotlib  # noqa: PLC0415

        return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size)
    except (ImportError, OSError):
        return ImageFont.load_default()


def write_scene_picture(urdf: str, tfs: tuple[Transform, ...], specs: tuple[MarkerSpec, ...], target: Path,
                        width_px: int = 960, height_px: int = 600, panel: dict[str, Any] | None = None) -> Path:
    """A PNG of :func:`render_scene` at ``target``."""
    from PIL import Image  # noqa: PLC0415

    Image.fromarray(render_scene(urdf, tfs, specs, width_px, height_px, panel)).save(target, format="PNG")
    return Path(target)


def picture_of_bag(bag: str | Path, t: float, target: str | Path, width_px: int = 960, height_px: int = 600,
                   panel: dict[str, Any] | None = None) -> Path:
    """A PNG of a recorded twin bag's scene at sim time ``t`` [τ] (the last exchange at or before it),
    labelled with the run's pattern and v̄ as ``lce-car analyze`` finds them."""
    from lce_car_ros.analysis.bag_series import load_run  # noqa: PLC0415
    from lce_car_ros.scene.frames import transforms  # noqa: PLC0415
    from lce_car_ros.scene.markers import markers  # noqa: PLC0415
    from lce_car_ros.scene.outcome import run_label  # noqa: PLC0415
    from lce_car_ros.scene.state import recorded_states  # noqa: PLC0415
    from lce_car_ros.scene.urdf import robot_description  # noqa: PLC0415

    run = load_run(bag)
    times = run.series["t"]
    if not (math.isfinite(t) and float(times[0]) <= t <= float(times[-1])):
        raise LceCarError(f"{bag}: t = {t!r} τ; allowed: a recorded time, {float(times[0]):g} to {float(times[-1]):g}")
    k = int(np.searchsorted(times, t + 1e-9, side="right") - 1)
    (state,) = recorded_states(run, [k])
    return write_scene_picture(robot_description(state.parameters), transforms(state), markers(state, run_label(run)),
                               Path(target), width_px, height_px, panel)
