"""The side view of the car (matplotlib, Agg) and its animation from a recorded run.

The view looks along +y from the car's right side (x forward to the right, z up) and follows
base_link: the car stays put, the road's tick marks move past. Positions come from the /tf
transforms (:mod:`lce_car_ros.scene.frames`) projected onto x–z, and the tube colours from
:mod:`lce_car_ros.scene.colours`, so the picture shows what /tf and the markers say. Fixed
colours the pixel tests look for: the axle hub #ff00ff, and the wheel's spoke dot #00c800 on
the rim at the wheel frame's +x (it turns by θ, clockwise positive); the legend names both.

The road never aliases: ticks that move by nearly a whole spacing between frames seem to
stand still or creep backwards (the wagon-wheel effect; at 10 fps and 1 τ a frame the car moves
2.2 L_i, and ticks one L_i apart seemed to move a tenth of that). :func:`tick_spacing` chooses the
spacing for an animation from the largest distance the car moves between two of its frames, so
that it is at least :data:`SPACING_PER_STEP` times that: the nearest tick of the next frame is
then the same tick, and the eye reads the true motion. Each tick carries its distance along the
road (metres of odom x), which reads true at any speed.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.scene.colours import temperature_colour
from lce_car_ros.scene.frames import BASE_LINK, WHEEL, frame_matrices, transforms, tube_frame
from lce_car_ros.scene.geometry import CarGeometry
from lce_car_ros.scene.markers import ROPE_COLOUR, ZONE_COLOUR, label_text
from lce_car_ros.scene.state import NO_LABEL, CarState, RunLabel, trajectory_states

HUB_RGB = (255, 0, 255)
SPOKE_RGB = (0, 200, 0)
SPOKE_LINE_RGB = (0, 110, 0)
WIDTH_PX, HEIGHT_PX, DPI = 640, 400, 100
TICK_RGB = (70, 70, 70)
# the legend's dots: the same colours to the eye, 8 levels off, so that a pixel search for the
# scene's hub and spoke dots (tolerance 3) finds the scene's own only
LEGEND_HUB_RGB = (247, 0, 247)
LEGEND_SPOKE_RGB = (0, 192, 0)
FORMATS = (".gif", ".mp4")
MAX_TICK_LABELS = 5
SPACING_PER_STEP = 2.5  # tick spacing / the largest step between frames: the nearest tick is the same tick
NICE_SPACINGS = (1, 2, 5)  # × 10^k L_i
Picture = npt.NDArray[np.uint8]


def tick_spacing(distances_li: Sequence[float] | npt.NDArray[np.float64]) -> float:
    """The road's tick spacing [L_i] for frames whose car positions are ``distances_li`` [L_i]:
    the smallest of 1, 2, 5, 10, 20, 50, ... L_i that is at least :data:`SPACING_PER_STEP` times
    the largest move between two successive frames (1 L_i for a car that hardly moves)."""
    x = np.asarray(distances_li, dtype=float)
    step = float(np.max(np.abs(np.diff(x)))) if len(x) > 1 else 0.0
    if not math.isfinite(step):
        raise LceCarError("animation: a car position is not finite; allowed: finite θ in every frame")
    need = SPACING_PER_STEP * step
    decade = 1.0
    while True:
        for nice in NICE_SPACINGS:
            if nice * decade >= need:
                return nice * decade
        decade *= 10.0


def _pyplot() -> Any:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def _rgb(c: tuple[int, int, int]) -> tuple[float, float, float]:
    return (c[0] / 255, c[1] / 255, c[2] / 255)


def _legend_image(width_px: int, height_px: int) -> Picture:
    """The temperature scale with its labels and what the two marked dots are, as an RGB image (rows top down)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
    fig.patch.set_facecolor("white")
    for y, rgb, words in ((0.2, LEGEND_HUB_RGB, "front axle\n(the engine)"),
                          (0.06, LEGEND_SPOKE_RGB, "rim mark:\nturns with θ")):
        fig.patches.append(_dot(fig, (0.1, y + 0.025), rgb))
        fig.text(0.2, y + 0.025, words, fontsize=6.5, va="center", ha="left")
    bar = fig.add_axes((0.05, 0.36, 0.2, 0.55))
    ramp = np.linspace(0.0, 1.0, 128)
    bar.imshow(np.array([temperature_colour(f, 1.0).rgb() for f in ramp])[:, None, :], origin="lower",
               aspect="auto", extent=(0, 1, 0, 1), interpolation="nearest")
    bar.set_xticks([])
    bar.set_yticks([0, 0.5, 1], ["ambient", "T0/2", "T0"], fontsize=7)
    bar.yaxis.tick_right()
    bar.set_title("rope", fontsize=7)
    fig.canvas.draw()
    image: Picture = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    plt.close(fig)
    return image


def _dot(fig: Any, centre: tuple[float, float], rgb: tuple[int, int, int]) -> Any:
    from matplotlib.patches import Ellipse  # noqa: PLC0415

    width_px, height_px = fig.get_size_inches() * fig.dpi
    d = 9.0  # px
    return Ellipse(centre, d / width_px, d / height_px, transform=fig.transFigure, facecolor=_rgb(rgb),
                   edgecolor="none")


@dataclass(frozen=True)
class TubePose:
    """Tube i in the side view (base_link x–z, metres): its frame's origin and its +x."""

    start: tuple[float, float]
    direction: tuple[float, float]  # unit vector along the tube


class SideView:
    """A reusable figure that draws one :class:`CarState` at a time (artists are updated, not rebuilt)."""

    def __init__(self, first: CarState, width_px: int = WIDTH_PX, height_px: int = HEIGHT_PX,
                 spacing_li: float = 1.0) -> None:
        """``spacing_li``: the road's tick spacing [L_i] (:func:`tick_spacing` for an animation)."""
        if not (math.isfinite(spacing_li) and spacing_li > 0):
            raise LceCarError(f"side view: tick spacing {spacing_li!r} L_i; allowed: a finite number > 0")
        self.spacing_li = float(spacing_li)
        plt = _pyplot()
        from matplotlib.patches import Circle, Polygon, Wedge  # noqa: PLC0415

        self.geometry = g = CarGeometry.of(first.parameters)
        self.n = first.parameters.tube_count
        self.figure = fig = plt.figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
        fig.patch.set_facecolor("white")
        self.axes = ax = fig.add_axes((0.02, 0.02, 0.8, 0.78))
        ax.set_aspect("equal")
        ax.set_axis_off()
        reach = g.reach_m + 0.3 * g.length_unit_m
        left = -g.link_length_m - g.wheel_radius_m - 0.5 * g.length_unit_m
        ax.set_xlim(left, reach)
        ax.set_ylim(min(-0.6 * g.length_unit_m, g.axle_height_m - reach), g.axle_height_m + reach)
        self._road_ticks = ax.plot([], [], color=_rgb(TICK_RGB), lw=2.0, solid_capstyle="butt", zorder=2)[0]
        in_view = math.ceil((reach - left) / (self.spacing_li * g.length_unit_m)) + 1
        self._label_every = max(1, math.ceil(in_view / MAX_TICK_LABELS))  # text costs ~2 ms a label a frame
        self._tick_labels = [ax.text(0.0, 0.0, "", fontsize=7, ha="center", va="top", color="0.25", zorder=2,
                                     clip_on=True) for _ in range(math.ceil(in_view / self._label_every) + 1)]
        ax.axhline(0.0, color="0.35", lw=1.5, zorder=1)
        self._zone = Wedge((0.0, g.axle_height_m), reach - 0.15 * g.length_unit_m, 0.0, 0.0,
                           facecolor=ZONE_COLOUR.rgb(), alpha=ZONE_COLOUR.a, edgecolor="none", zorder=4.5)
        ax.add_patch(self._zone)
        self._wheels = [Circle((x, g.axle_height_m), g.wheel_radius_m, facecolor="0.82", edgecolor="0.2", lw=1.5,
                               zorder=3) for x in (0.0, -g.link_length_m)]
        for wheel in self._wheels:
            ax.add_patch(wheel)
        self._link = ax.plot([-g.link_length_m, 0.0], [g.axle_height_m] * 2, color="0.3", lw=3, zorder=4)[0]
        self._rear_spoke = ax.plot([], [], color="0.5", lw=1.5, zorder=4)[0]
        self._spoke = ax.plot([], [], color=_rgb(SPOKE_LINE_RGB), lw=2.0, zorder=5)[0]
        self._spoke_dot = Circle((0.0, 0.0), 0.18 * g.length_unit_m, facecolor=_rgb(SPOKE_RGB), edgecolor="none",
                                 zorder=9)
        ax.add_patch(self._spoke_dot)
        self._tubes = [Polygon(np.zeros((4, 2)), closed=True, edgecolor="0.25", lw=0.6, zorder=6)
                       for _ in range(self.n)]
        for p in self._tubes:
            ax.add_patch(p)
        self._springs = [ax.plot([], [], color="0.4", lw=0.8, zorder=7)[0] for _ in range(self.n)]
        self._ropes = [ax.plot([], [], color=ROPE_COLOUR.rgb(), lw=1.6, zorder=7)[0] for _ in range(self.n)]
        self._balls = [Circle((0.0, 0.0), 0.5 * g.ball_diameter_m, facecolor="0.15", edgecolor="none", zorder=8)
                       for _ in range(self.n)]
        for b in self._balls:
            ax.add_patch(b)
        self._hub = Circle((0.0, g.axle_height_m), 0.22 * g.length_unit_m, facecolor=_rgb(HUB_RGB),
                           edgecolor="none", zorder=10)
        ax.add_patch(self._hub)
        self._caption = fig.text(0.02, 0.97, "", va="top", ha="left", fontsize=9, family="DejaVu Sans")
        # the colour scale, drawn once into a raw image: text costs ~2 ms a frame per label
        legend = _legend_image(round(0.14 * width_px), round(0.72 * height_px))
        fig.figimage(legend, xo=round(0.84 * width_px), yo=round(0.06 * height_px), origin="upper")

    def tube_poses(self, state: CarState) -> tuple[TubePose, ...]:
        """Each tube's axis in the view, from the state's /tf transforms."""
        poses = frame_matrices(transforms(state), root=BASE_LINK)
        out = []
        for i in range(self.n):
            m = poses[tube_frame(i)]
            out.append(TubePose((float(m[0, 3]), float(m[2, 3])), (float(m[0, 0]), float(m[2, 0]))))
        return tuple(out)

    def draw(self, state: CarState, run: RunLabel = NO_LABEL) -> None:
        """Update every artist to ``state``."""
        g = CarGeometry.of(state.parameters)
        unit = g.length_unit_m
        ax = self.axes
        left, right = ax.get_xlim()
        spacing = self.spacing_li * unit
        car = state.distance * unit  # odom x of base_link [m]
        first, last = math.floor((car + left) / spacing), math.ceil((car + right) / spacing)
        xs = np.arange(first, last + 1) * spacing - car  # the ticks in view, fixed in odom
        self._road_ticks.set_data(np.repeat(xs, 3), np.tile([0.0, -0.35 * unit, np.nan], len(xs)))
        labelled = [j for j in range(first, last + 1) if j % self._label_every == 0
                    and left <= j * spacing - car <= right]  # fixed to the road: a label moves with its tick
        for text, j in itertools.zip_longest(self._tick_labels, labelled[: len(self._tick_labels)]):
            if j is None:
                text.set_text("")
            else:
                text.set_position((j * spacing - car, -0.42 * unit))
                text.set_text(f"{j * spacing:.2f} m")
        for disc, x in zip(self._wheels, (0.0, -g.link_length_m), strict=True):  # R may change during a run
            disc.set_center((x, g.axle_height_m))
            disc.set_radius(g.wheel_radius_m)
        self._link.set_data([-g.link_length_m, 0.0], [g.axle_height_m] * 2)
        self._hub.set_center((0.0, g.axle_height_m))
        self._zone.set_center((0.0, g.axle_height_m))
        half = math.degrees(0.5 * g.zone_angle)
        self._zone.set_theta1(-half)
        self._zone.set_theta2(half)
        wheel = frame_matrices(transforms(state), root=BASE_LINK)[WHEEL]
        spoke = (float(wheel[0, 0]), float(wheel[2, 0]))  # the wheel frame's +x in the view
        axle = (0.0, g.axle_height_m)
        rim = (axle[0] + 0.85 * g.wheel_radius_m * spoke[0], axle[1] + 0.85 * g.wheel_radius_m * spoke[1])
        self._spoke.set_data([axle[0], rim[0]], [axle[1], rim[1]])
        self._spoke_dot.set_center(rim)
        rear = (-g.link_length_m, g.axle_height_m)
        self._rear_spoke.set_data([rear[0], rear[0] + g.wheel_radius_m * spoke[0]],
                                  [rear[1], rear[1] + g.wheel_radius_m * spoke[1]])
        half_w = 0.5 * g.tube_width_m
        t0 = state.parameters.limit_temperature
        for i, (pose, x, temperature) in enumerate(zip(self.tube_poses(state), state.displacements,
                                                      state.temperatures, strict=True)):
            (sx, sz), (dx, dz) = pose.start, pose.direction
            nx, nz = -dz, dx
            a, b = g.hub_radius_m, g.rope_anchor_m
            corners = [(sx + r * dx + s * half_w * nx, sz + r * dz + s * half_w * nz)
                       for r, s in ((a, -1), (b, -1), (b, 1), (a, 1))]
            self._tubes[i].set_xy(corners)
            self._tubes[i].set_facecolor(temperature_colour(temperature, t0).rgb())
            ball = g.ball_offset_m + x * unit
            bx, bz = sx + ball * dx, sz + ball * dz
            self._balls[i].set_center((bx, bz))
            self._ropes[i].set_data([bx, sx + b * dx], [bz, sz + b * dz])
            count = 10
            rs = np.linspace(a, ball - 0.5 * g.ball_diameter_m, count + 1)
            offs = 0.6 * half_w * np.array([0.0, *[(1 if j % 2 else -1) for j in range(1, count)], 0.0])
            self._springs[i].set_data(sx + rs * dx + offs * nx, sz + rs * dz + offs * nz)
        self._caption.set_text(label_text(state, run).replace("   v̄", "\nv̄"))

    def render(self, state: CarState, run: RunLabel = NO_LABEL) -> Picture:
        """Draw ``state`` and return the picture, shape (height, width, 3), uint8 RGB."""
        self.draw(state, run)
        self.figure.canvas.draw()
        rgba: Picture = np.asarray(self.figure.canvas.buffer_rgba())
        return rgba[:, :, :3].copy()

    def to_pixel(self, x: float, z: float) -> tuple[float, float]:
        """(column, row) in :meth:`render`'s image of the view point (x, z) [m, base_link]."""
        col, row_up = self.axes.transData.transform((x, z))
        height = self.figure.canvas.get_width_height()[1]
        return float(col), float(height - row_up)

    def scene_box(self) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1) of the scene in the image: everything but the caption."""
        height = self.figure.canvas.get_width_height()[1]
        box = self.axes.get_window_extent()
        return (int(height - box.y1), int(height - box.y0), int(box.x0), int(box.x1))

    def close(self) -> None:
        _pyplot().close(self.figure)


@dataclass(frozen=True)
class AnimationPlan:
    """Which recorded exchanges become frames: ``exchanges[j]`` is shown in frame j."""

    exchanges: tuple[int, ...]
    fps: int

    @property
    def seconds(self) -> float:
        return len(self.exchanges) / self.fps


def plan_frames(times: Sequence[float] | npt.NDArray[np.float64], t_from: float, t_to: float, fps: int,
                seconds: float) -> AnimationPlan:
    """Frames at ``fps`` for ``seconds`` of animation over sim times [t_from, t_to] [τ]; each frame
    shows the last recorded exchange at or before its time (``times``: t_k per exchange, rising)."""
    if not (t_to > t_from):
        raise LceCarError(f"animation: --from {t_from:g} τ, --to {t_to:g} τ; allowed: from < to")
    count = max(2, round(seconds * fps))
    frame_times = np.linspace(t_from, t_to, count)
    grid = np.asarray(times)
    ks = np.clip(np.searchsorted(grid, frame_times + 1e-9 * max(1.0, abs(t_to)), side="right") - 1, 0, len(grid) - 1)
    return AnimationPlan(tuple(int(k) for k in ks), fps)


class ProgressBar:
    """``animate [#####.....]  j/N frames`` on one line of ``stream``, redrawn in place."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 30) -> None:
        self.total, self.width = total, width
        self.stream = stream if stream is not None else sys.stderr
        self._last = -1

    def __call__(self, done: int, _total: int | None = None) -> None:
        filled = self.width * done // max(1, self.total)
        if filled == self._last and done != self.total:
            return
        self._last = filled
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\ranimate [{bar}] {done}/{self.total} frames")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def gif_palette(first: Any) -> Any:
    """A 256-colour palette (a Pillow "P" image) for a whole animation: the temperature scale in
    96 steps, 32 greys, the fixed colours of the drawing, and the rest from the first frame."""
    from PIL import Image  # noqa: PLC0415

    ramp = [temperature_colour(f, 1.0).rgb() for f in np.linspace(0.0, 1.0, 96)]
    greys = [(v, v, v) for v in np.linspace(0.0, 1.0, 32)]
    fixed = [_rgb(HUB_RGB), _rgb(SPOKE_RGB), _rgb(SPOKE_LINE_RGB), ROPE_COLOUR.rgb()]
    wanted = [tuple(round(255 * c) for c in rgb) for rgb in (*ramp, *greys, *fixed)]
    spare = 256 - len(wanted)
    rest = first.quantize(spare, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE).getpalette()
    palette = Image.new("P", (1, 1))
    palette.putpalette([c for rgb in wanted for c in rgb] + list(rest[: 3 * spare]))
    return palette


def _writer(suffix: str, fps: int) -> Any:
    from matplotlib import animation  # noqa: PLC0415
    from PIL import Image  # noqa: PLC0415

    if suffix == ".gif":
        class _Gif(animation.AbstractMovieWriter):
            """matplotlib's PillowWriter, but every frame mapped, as grabbed, onto one palette (see
            :func:`gif_palette`): unchanged pixels stay unchanged from frame to frame, a palette
            frame is a quarter of the RGBA one, and the mapping is 40× faster than Pillow's
            default quantizer; the format is named (the temporary file has no .gif suffix)."""

            def setup(self, fig: Any, outfile: Any, dpi: float | None = None) -> None:
                super().setup(fig, outfile, dpi=dpi)
                self.images: list[Any] = []
                self.palette: Any = None

            def grab_frame(self, **_savefig_kwargs: Any) -> None:
                # Animation.save has just drawn this frame (draw_idle after the update, which Agg
                # runs at once); PillowWriter's savefig would draw it a second time.
                canvas: Any = self.fig.canvas
                frame = Image.fromarray(np.asarray(canvas.buffer_rgba())[:, :, :3])
                if self.palette is None:
                    self.palette = gif_palette(frame)
                self.images.append(frame.quantize(palette=self.palette, dither=Image.Dither.NONE))

            def finish(self) -> None:
                self.images[0].save(self.outfile, format="GIF", save_all=True, append_images=self.images[1:],
                                    duration=round(1000 / self.fps), loop=0)

        return _Gif(fps=fps)
    try:
        import imageio_ffmpeg  # type: ignore[import-untyped]  # noqa: PLC0415
    except ImportError:
        raise LceCarError("--animate FILE.mp4 needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                          "allowed without it: FILE.gif") from None
    import matplotlib  # noqa: PLC0415

    matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p", "-f", "mp4"])


def write_animation(states: Sequence[CarState], target: Path, fps: int, fmt: str = ".gif",
                    run: RunLabel = NO_LABEL, progress: Callable[[int, int], None] | None = None) -> Path:
    """Render ``states`` (one per frame) into the file ``target`` as ``fmt`` (".gif" or ".mp4")."""
    from matplotlib import animation  # noqa: PLC0415

    if not states:
        raise LceCarError("animation: no frame to render")
    if fmt not in FORMATS:
        raise LceCarError(f"animation format {fmt[:16]!r}; allowed: one of {', '.join(FORMATS)}")
    suffix = fmt
    view = SideView(states[0], spacing_li=tick_spacing([st.distance for st in states]))
    try:
        def update(j: int) -> list[Any]:
            view.draw(states[j], run)
            return []

        anim = animation.FuncAnimation(view.figure, update, frames=len(states), blit=False, repeat=False,
                                       cache_frame_data=False)
        writer = _writer(suffix, fps)
        anim.save(str(target), writer=writer, dpi=DPI,
                  progress_callback=(lambda j, n: progress(j + 1, n)) if progress else None)
    finally:
        view.close()
    return target


def animate_case(parameters: Parameters, target: Path, duration: float, seconds: float, fps: int = 10,
                 fmt: str = ".gif") -> AnimationPlan:
    """Simulate ``parameters`` for ``duration`` [τ] with the core's coupled run (the twin's
    arithmetic, no DDS) and write its animation, ``seconds`` long, into the file ``target`` as is
    (for a report: ``lce-car reproduce`` can show the self-propulsion and static cases)."""
    from lce_car_ros.core.coupling import DEFAULT_EXCHANGE_DT, CoupledRun  # noqa: PLC0415
    from lce_car_ros.core.limit_cycle import final_state, find_attractor  # noqa: PLC0415

    if not (math.isfinite(duration) and duration > 0):
        raise LceCarError(f"animation: duration {duration!r} τ; allowed: a finite number > 0")
    exchanges = max(1, round(duration / DEFAULT_EXCHANGE_DT))
    trajectory = CoupledRun(parameters).run(exchanges)
    times = trajectory.samples[: exchanges + 1, 0]
    plan = plan_frames(times, 0.0, float(times[-1]), fps, seconds)
    attractor = find_attractor(parameters, final_state(trajectory))  # the label's v̄: the attractor's, not the run's
    speed = attractor.mean_speed if attractor.converged else math.nan
    states = list(trajectory_states(trajectory, parameters, plan.exchanges))
    write_animation(states, target, fps, fmt, RunLabel(attractor.pattern.value, float(speed)))
    return plan
