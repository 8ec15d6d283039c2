"""A small depth-tested rasteriser (numpy): what a 3D viewer hides, hidden.

matplotlib's mplot3d sorts whole objects, not pixels, so it shows what lies behind an opaque
surface; this module draws triangles into a z-buffer as a GPU viewer does (Foxglove's 3D panel,
three.js; RViz, Ogre):

* the camera is Foxglove's 3D panel camera (:class:`Camera`, from a layout's ``cameraState``:
  ``distance``, ``phi``, ``thetaOffset``, ``targetOffset``, ``fovy``, ``near``, ``far``, as
  three.js places it in Foxglove's renderer: position = target + distance ·
  (sin φ sin θ, −sin φ cos θ, cos φ) with θ = −thetaOffset, orientation Rz(θ) Rx(φ), looking
  along its −z);
* opaque triangles first, each pixel kept where it is nearer than what is there (1/w, the
  reciprocal view depth, is affine in screen space and interpolated so);
* then the translucent ones (alpha < 1), far to near by their centroid's depth, each pixel
  blended over what is there where it passes the opaque depth (no depth write, front faces
  only: three.js' default for transparent materials);
* flat Lambert shading per triangle (a light from the camera's upper left, two-sided), lines as
  camera-facing quads of their world width (Foxglove draws marker lines in world units).

Triangles are clipped at the near plane (a road that runs under the camera).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
LIGHT_VIEW = np.array([-0.4, 0.5, 0.77])  # towards the light, in camera coordinates (x right, y up, z back)
AMBIENT = 0.45


@dataclass(frozen=True)
class Camera:
    """A perspective camera in world coordinates (metres)."""

    position: Array  # (3,)
    rotation: Array  # (3, 3): columns are the camera's x (right), y (up), z (back) in the world
    fovy_deg: float
    near: float
    far: float

    @classmethod
    def foxglove(cls, state: dict[str, Any], follow: Array) -> Camera:
        """The camera of a Foxglove 3D panel's ``cameraState``, following the point ``follow``
        (follow-position: the view frame's origin at the followed frame, axes of the display frame)."""
        phi = math.radians(float(state["phi"]))
        theta = -math.radians(float(state.get("thetaOffset", 0.0)))
        distance = float(state["distance"])
        target = np.asarray(follow, dtype=float) + np.asarray(state.get("targetOffset", (0, 0, 0)), dtype=float)
        offset = distance * np.array([math.sin(phi) * math.sin(theta), -math.sin(phi) * math.cos(theta),
                                      math.cos(phi)])
        cz, sz, cx, sx = math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
        rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
        return cls(target + offset, rz @ rx, float(state.get("fovy", 45.0)), float(state.get("near", 0.01)),
                   float(state.get("far", 5000.0)))

    def to_view(self, points: Array) -> Array:
        """World points (..., 3) in camera coordinates (x right, y up, −z forward)."""
        out: Array = (points - self.position) @ self.rotation
        return out


class Raster:
    """An RGB image and its depth buffer; :meth:`triangles` and :meth:`lines` draw, :meth:`image` reads."""

    def __init__(self, camera: Camera, width: int, height: int, background: tuple[float, float, float]) -> None:
        self.camera, self.width, self.height = camera, width, height
        self.colour = np.empty((height, width, 3))
        self.colour[:] = background
        self.inverse_depth = np.zeros((height, width))  # 1/w of the nearest opaque surface; 0: nothing
        self._translucent: list[tuple[float, Array, Array, float, bool]] = []
        self._focal = 0.5 * height / math.tan(0.5 * math.radians(camera.fovy_deg))

    def project(self, points: Array) -> tuple[Array, Array]:
        """(pixel x, pixel y) and the view depth w of world points (..., 3)."""
        v = self.camera.to_view(points)
        w = -v[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            px = 0.5 * self.width + self._focal * v[..., 0] / w
            py = 0.5 * self.height - self._focal * v[..., 1] / w
        return np.stack([px, py], axis=-1), w

    def _shade(self, tri_view: Array, rgb: Array) -> Array:
        n = np.cross(tri_view[1] - tri_view[0], tri_view[2] - tri_view[0])
        norm = float(np.linalg.norm(n))
        light = abs(float(n @ LIGHT_VIEW)) / (norm * float(np.linalg.norm(LIGHT_VIEW))) if norm > 0 else 1.0
        out: Array = rgb * (AMBIENT + (1.0 - AMBIENT) * light)
        return out

    def triangles(self, tris: Array, rgba: tuple[float, float, float, float], shade: bool = True,
                  double_sided: bool = False) -> None:
        """Draw triangles (N, 3, 3) of one colour; translucent ones (alpha < 1) are kept for :meth:`image`
        and show their front faces only (counterclockwise seen from the camera) unless ``double_sided``."""
        tris = np.asarray(tris, dtype=float).reshape(-1, 3, 3)
        rgb, alpha = np.asarray(rgba[:3], dtype=float), float(rgba[3])
        view = self.camera.to_view(tris)
        for whole, whole_view in zip(tris, view, strict=True):
            colour = self._shade(whole_view, rgb) if shade else rgb
            for tri in self._clip_near(whole, -whole_view[:, 2]):
                if alpha >= 1.0:
                    self._fill(tri, colour, 1.0, write_depth=True, front_only=False)
                else:
                    depth = float(-self.camera.to_view(tri)[:, 2].mean())
                    self._translucent.append((depth, tri, colour, alpha, not double_sided))

    def _clip_near(self, tri: Array, w: Array) -> list[Array]:
        """The parts of ``tri`` (world, view depths ``w``) in front of the near plane, as triangles,
        winding kept (Sutherland-Hodgman against one plane)."""
        near = self.camera.near
        if np.all(w >= near):
            return [tri]
        if np.all(w < near):
            return []
        polygon = []
        for j in range(3):
            a, b, wa, wb = tri[j], tri[(j + 1) % 3], w[j], w[(j + 1) % 3]
            if wa >= near:
                polygon.append(a)
            if (wa >= near) != (wb >= near):
                polygon.append(a + (near - wa) / (wb - wa) * (b - a))
        return [np.array([polygon[0], polygon[j], polygon[j + 1]]) for j in range(1, len(polygon) - 1)]

    def lines(self, segments: Array, rgba: tuple[float, float, float, float], width_m: float) -> None:
        """Draw line segments (M, 2, 3) as quads ``width_m`` wide, facing the camera."""
        segments = np.asarray(segments, dtype=float).reshape(-1, 2, 3)
        quads = []
        for a, b in segments:
            along = b - a
            towards = self.camera.position - 0.5 * (a + b)
            side = np.cross(along, towards)
            norm = float(np.linalg.norm(side))
            if norm == 0.0:
                continue
            side *= 0.5 * width_m / norm
            quads += [(a - side, b - side, b + side), (a - side, b + side, a + side)]
        if quads:
            self.triangles(np.array(quads), rgba, shade=False, double_sided=True)

    def _fill(self, tri: Array, colour: Array, alpha: float, write_depth: bool, front_only: bool) -> None:
        xy, w = self.project(tri)
        (x0, y0), (x1, y1), (x2, y2) = xy
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if area == 0.0 or not np.all(np.isfinite(xy)):
            return
        if front_only and area > 0.0:  # clockwise on screen (y down): a back face
            return
        c0, c1 = max(0, math.floor(xy[:, 0].min())), min(self.width - 1, math.ceil(xy[:, 0].max()))
        r0, r1 = max(0, math.floor(xy[:, 1].min())), min(self.height - 1, math.ceil(xy[:, 1].max()))
        if c0 > c1 or r0 > r1:
            return
        cols, rows = np.meshgrid(np.arange(c0, c1 + 1) + 0.5, np.arange(r0, r1 + 1) + 0.5)
        l1 = ((cols - x0) * (y2 - y0) - (x2 - x0) * (rows - y0)) / area
        l2 = ((x1 - x0) * (rows - y0) - (cols - x0) * (y1 - y0)) / area
        l0 = 1.0 - l1 - l2
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        if not inside.any():
            return
        inv = l0 / w[0] + l1 / w[1] + l2 / w[2]
        depth = self.inverse_depth[r0:r1 + 1, c0:c1 + 1]
        hit = inside & (inv > depth)
        if not hit.any():
            return
        block = self.colour[r0:r1 + 1, c0:c1 + 1]
        block[hit] = (1.0 - alpha) * block[hit] + alpha * colour
        if write_depth:
            depth[hit] = inv[hit]

    def image(self) -> npt.NDArray[np.uint8]:
        """The picture, (height, width, 3) uint8: the translucent triangles blended in, far to near."""
        for _depth, tri, colour, alpha, front_only in sorted(self._translucent, key=lambda item: -item[0]):
            self._fill(tri, colour, alpha, write_depth=False, front_only=front_only)
        self._translucent = []
        out: npt.NDArray[np.uint8] = np.clip(np.round(255.0 * self.colour), 0, 255).astype(np.uint8)
        return out


def cylinder_triangles(radius: float, length: float, pose: Array, segments: int = 32) -> Array:
    """A closed cylinder along its z, centred, at ``pose`` (4 × 4): (N, 3, 3), outward faces counterclockwise."""
    a = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=-1)
    h = 0.5 * length
    tris = []
    for (xa, ya), (xb, yb) in itertools.pairwise(ring):
        lo_a, lo_b, hi_a, hi_b = (xa, ya, -h), (xb, yb, -h), (xa, ya, h), (xb, yb, h)
        tris += [(lo_a, lo_b, hi_b), (lo_a, hi_b, hi_a), ((0, 0, h), hi_a, hi_b), ((0, 0, -h), lo_b, lo_a)]
    return transform(np.array(tris, dtype=float), pose)


def sphere_triangles(radius: float, pose: Array, segments: int = 20) -> Array:
    """A UV sphere at ``pose``: (N, 3, 3), outward faces counterclockwise."""
    u = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    v = np.linspace(0.0, math.pi, segments // 2 + 1)

    def p(i: int, j: int) -> tuple[float, float, float]:
        return (radius * math.cos(u[i]) * math.sin(v[j]), radius * math.sin(u[i]) * math.sin(v[j]),
                radius * math.cos(v[j]))

    tris = []
    for i in range(segments):
        for j in range(segments // 2):
            tris += [(p(i, j), p(i, j + 1), p(i + 1, j + 1)), (p(i, j), p(i + 1, j + 1), p(i + 1, j))]
    return transform(np.array(tris, dtype=float), pose)


def box_triangles(size: tuple[float, float, float], pose: Array) -> Array:
    """A box of ``size`` centred at ``pose``: 12 triangles, outward faces counterclockwise."""
    hx, hy, hz = (0.5 * s for s in size)
    c = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    tris = []
    for a, b, cc, d in faces:
        tris += [(c[a], c[b], c[cc]), (c[a], c[cc], c[d])]
    return transform(outward(np.array(tris, dtype=float)), pose)


def outward(tris: Array, centre: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Array:
    """The triangles of a convex solid around ``centre``, each wound counterclockwise seen from outside."""
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    inward = np.einsum("ij,ij->i", normals, tris.mean(axis=1) - np.asarray(centre)) < 0
    out = tris.copy()
    out[inward] = tris[inward][:, ::-1]
    return out


def transform(points: Array, pose: Array) -> Array:
    """Points (..., 3) through the 4 × 4 ``pose``."""
    out: Array = points @ pose[:3, :3].T + pose[:3, 3]
    return out
