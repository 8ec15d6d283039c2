"""The side view checked by its pixels: the wheel turns by the recorded angle, a lit tube is
the hot end of the scale, the static case's frames are identical; and the GIF/MP4 writers."""

from __future__ import annotations

import io
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lce_car_ros.analysis.bag_series import RecordedRun
from lce_car_ros.core.model import is_lit, tube_phase
from lce_car_ros.scene.colours import COLD, HOT, temperature_colour
from lce_car_ros.scene.geometry import CarGeometry
from lce_car_ros.scene.render import (
    HUB_RGB,
    SPOKE_RGB,
    TICK_RGB,
    ProgressBar,
    SideView,
    plan_frames,
    tick_spacing,
    write_animation,
)
from lce_car_ros.scene.state import CarState, recorded_states


def centroid(image: np.ndarray, rgb: tuple[int, int, int], tolerance: int = 3) -> tuple[float, float]:
    """(column, row) centroid of the pixels of colour ``rgb`` in the scene (left of the legend,
    which shows the same two dots)."""
    scene = image[:, : int(0.83 * image.shape[1])]
    mask = np.all(np.abs(scene.astype(int) - np.array(rgb)) <= tolerance, axis=2)
    rows, cols = np.nonzero(mask)
    assert len(rows) > 20, f"colour {rgb} not found"
    return float(cols.mean()), float(rows.mean())


def spoke_angle(image: np.ndarray) -> float:
    """Angle of the spoke dot about the hub, counterclockwise as seen in the image [rad]."""
    hub_c, hub_r = centroid(image, HUB_RGB)
    dot_c, dot_r = centroid(image, SPOKE_RGB)
    return math.atan2(-(dot_r - hub_r), dot_c - hub_c)


def wrapped(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def state_at(run: RecordedRun, k: int) -> CarState:
    (s,) = recorded_states(run, [k])
    return s


def test_the_wheel_turns_by_the_recorded_angle(twin_run: RecordedRun):
    view = SideView(state_at(twin_run, 0))
    theta = twin_run.series["theta"]
    try:
        base = spoke_angle(view.render(state_at(twin_run, 40)))
        for k in (57, 140, 333):
            turned = -(spoke_angle(view.render(state_at(twin_run, k))) - base)  # clockwise positive
            recorded = theta[k] - theta[40]
            assert abs(recorded) > 0.3
            assert wrapped(turned - recorded) == pytest.approx(0.0, abs=0.005), (k, turned, recorded)
    finally:
        view.close()


def tube_fill(view: SideView, image: np.ndarray, s: CarState, i: int) -> tuple[int, int, int]:
    """The most common colour along tube i between its ball and its rope anchor."""
    g = CarGeometry.of(s.parameters)
    (sx, sz), (dx, dz) = view.tube_poses(s)[i].start, view.tube_poses(s)[i].direction
    nx, nz = -dz, dx
    ball = g.ball_offset_m + s.displacements[i] * g.length_unit_m + g.ball_diameter_m
    samples = []
    for r in np.linspace(ball, g.rope_anchor_m - 0.05 * g.length_unit_m, 12):
        for offset in (-0.6, -0.4, 0.4, 0.6):
            col, row = view.to_pixel(sx + r * dx + offset * 0.5 * g.tube_width_m * nx,
                                     sz + r * dz + offset * 0.5 * g.tube_width_m * nz)
            samples.append(tuple(int(v) for v in image[round(row), round(col)]))
    return max(set(samples), key=samples.count)


def rgb255(c: tuple[float, float, float]) -> np.ndarray:
    return np.round(255 * np.array(c))


def test_a_lit_tube_is_the_hot_end_of_the_scale(stuck_run: RecordedRun):
    last = len(stuck_run.series["t"]) - 1
    s = state_at(stuck_run, last)
    p = s.parameters
    assert is_lit(s.theta, tube_phase(0, 2), p.illumination_angle)
    assert not is_lit(s.theta, tube_phase(1, 2), p.illumination_angle)
    assert s.temperatures[0] == pytest.approx(p.limit_temperature, abs=1e-8)  # lit for 20 τ
    view = SideView(s)
    try:
        image = view.render(s)
        assert np.abs(np.array(tube_fill(view, image, s, 0)) - rgb255(HOT)).max() <= 1
        assert np.abs(np.array(tube_fill(view, image, s, 1)) - rgb255(COLD)).max() <= 1
        halfway = state_at(stuck_run, 14)  # t = 0.7 τ: T_0 = 1 − e^−0.7, not yet hot
        image = view.render(halfway)
        fill = np.array(tube_fill(view, image, halfway, 0))
        want = rgb255(temperature_colour(halfway.temperatures[0], p.limit_temperature).rgb())
        assert np.abs(fill - want).max() <= 1 and np.abs(fill - rgb255(HOT)).max() > 20
    finally:
        view.close()


def test_the_static_cases_frames_are_identical(static_run: RecordedRun):
    omega = static_run.series["omega"]
    stop = int(np.nonzero(omega)[0][-1]) + 1
    assert static_run.summary().pattern.value == "static" and stop < len(omega) - 200
    view = SideView(state_at(static_run, 0))
    try:
        r0, r1, c0, c1 = view.scene_box()
        frames = [view.render(state_at(static_run, k))[r0:r1, c0:c1] for k in (stop, stop + 100, len(omega) - 1)]
        moving = view.render(state_at(static_run, stop - 300))[r0:r1, c0:c1]
    finally:
        view.close()
    assert all(np.array_equal(frames[0], f) for f in frames[1:])
    assert not np.array_equal(frames[0], moving)


def test_gif_frames_and_timing(static_run: RecordedRun, tmp_path: Path):
    times = static_run.series["t"]
    plan = plan_frames(times, 80.0, 100.0, 5, 2.0)
    assert len(plan.exchanges) == 10 and plan.exchanges[0] == 1600 and plan.exchanges[-1] == 2000
    states = list(recorded_states(static_run, plan.exchanges))
    progress = io.StringIO()
    out = write_animation(states, tmp_path / "anim.tmp", 5, ".gif", progress=ProgressBar(10, progress))
    assert progress.getvalue().endswith("10/10 frames\n")
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.n_frames == 10 and gif.size == (640, 400)
        assert gif.info["duration"] == 200
        pictures = []
        for j in range(gif.n_frames):
            gif.seek(j)
            pictures.append(np.asarray(gif.convert("RGB")))
    view = SideView(states[0])
    r0, r1, c0, c1 = view.scene_box()
    view.close()
    assert all(np.array_equal(pictures[0][r0:r1, c0:c1], p[r0:r1, c0:c1]) for p in pictures[1:])  # at rest
    assert not np.array_equal(pictures[0], pictures[-1])  # the caption's time moves on


def test_each_gif_frame_shows_its_own_state(twin_run: RecordedRun, tmp_path: Path):
    ks = (0, 37, 90, 151, 260, 399)
    states = list(recorded_states(twin_run, ks))
    out = write_animation(states, tmp_path / "anim.tmp", 10, ".gif")
    with Image.open(out) as gif:
        assert gif.n_frames == len(ks)
        for j, k in enumerate(ks):
            gif.seek(j)
            angle = spoke_angle(np.asarray(gif.convert("RGB")))
            assert wrapped(angle + twin_run.series["theta"][k]) == pytest.approx(0.0, abs=0.005), (j, k)


def test_mp4(twin_run: RecordedRun, tmp_path: Path):
    pytest.importorskip("imageio_ffmpeg")
    states = list(recorded_states(twin_run, range(0, 40, 4)))
    out = write_animation(states, tmp_path / "anim.tmp", 10, ".mp4")
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and out.stat().st_size > 1000


def test_animate_case_for_a_report(tmp_path: Path):
    from lce_car_ros.core.schema import Parameters
    from lce_car_ros.scene.render import animate_case

    static = animate_case(Parameters(limit_temperature=0.0), tmp_path / "static.gif", duration=100.0,
                          seconds=3.0, fps=5)
    moving = animate_case(Parameters(), tmp_path / "moving.gif", duration=20.0, seconds=2.0, fps=5)
    assert len(static.exchanges) == 15 and static.exchanges[-1] == 2000 and len(moving.exchanges) == 10
    with Image.open(tmp_path / "static.gif") as gif:
        frames = []
        for j in range(gif.n_frames):
            gif.seek(j)
            frames.append(np.asarray(gif.convert("RGB")))
    view = SideView(CarState(0.0, 0.0, 0.0, (0.0, 0.0), Parameters()))
    r0, r1, c0, c1 = view.scene_box()
    view.close()
    at_rest = [j for j, k in enumerate(static.exchanges) if k * 0.05 > 78.4]  # the wheel stops at 78.4 τ
    assert len(at_rest) >= 3
    assert all(np.array_equal(frames[at_rest[0]][r0:r1, c0:c1], frames[j][r0:r1, c0:c1]) for j in at_rest)
    assert not np.array_equal(frames[0][r0:r1, c0:c1], frames[at_rest[0]][r0:r1, c0:c1])


def test_the_legend_names_the_two_dots(twin_run: RecordedRun):
    view = SideView(state_at(twin_run, 0))
    try:
        image = view.render(state_at(twin_run, 0))
    finally:
        view.close()
    legend = image[:, int(0.83 * image.shape[1]):]
    for rgb in (HUB_RGB, SPOKE_RGB):  # each dot's colour, to the eye, also in the legend beside its words ...
        near = np.all(np.abs(legend.astype(int) - np.array(rgb)) <= 8, axis=2).sum()
        exact = np.all(np.abs(legend.astype(int) - np.array(rgb)) <= 3, axis=2).sum()
        assert near > 20 and exact == 0, rgb  # ... but not where a search for the scene's dot looks


def tick_columns(view: SideView, image: np.ndarray, s: CarState) -> np.ndarray:
    """Columns of the road's ticks: runs of the tick colour in a pixel row just under the road line."""
    unit = CarGeometry.of(s.parameters).length_unit_m
    _col, row = view.to_pixel(0.0, -0.2 * unit)
    line = np.all(np.abs(image[round(row)].astype(int) - np.array(TICK_RGB)) <= 10, axis=1)
    _r0, _r1, c0, c1 = view.scene_box()
    line[:c0] = line[c1:] = False
    cols = np.flatnonzero(line)
    runs = np.split(cols, np.flatnonzero(np.diff(cols) > 1) + 1) if len(cols) else []
    return np.array([r.mean() for r in runs if len(r)])


def road_motion(states: list[CarState], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(seen, true) per frame pair [px]: the seen shift of the road against the car's true move.
    Seen: the smallest move that carries a tick of one frame onto a tick of the next (the eye's
    rule of least motion, which makes the wagon-wheel effect); a tick that has just come into
    view has only far candidates, so it does not decide."""
    view = SideView(states[0], spacing_li=spacing)
    try:
        px_per_m = view.to_pixel(1.0, 0.0)[0] - view.to_pixel(0.0, 0.0)[0]
        columns = [tick_columns(view, view.render(s), s) for s in states]
    finally:
        view.close()
    unit = CarGeometry.of(states[0].parameters).length_unit_m
    seen, true = [], []
    for (a, b), (s0, s1) in zip(itertools.pairwise(columns), itertools.pairwise(states), strict=True):
        assert len(a) and len(b), "no tick in view"
        shifts = [float(c - a[np.argmin(np.abs(a - c))]) for c in b]
        seen.append(min(shifts, key=abs))
        true.append(-(s1.distance - s0.distance) * unit * px_per_m)  # the road moves back as the car goes
    return np.array(seen), np.array(true)


def test_the_road_moves_at_the_cars_true_speed_between_frames(twin_run: RecordedRun):
    """The default animation, 10 fps in real time (τ = 0.1 s: one frame per τ, 2.2 L_i a frame)."""
    p = twin_run.parameters
    times = twin_run.series["t"]
    t0, t1 = 8.0, float(times[-1])
    plan = plan_frames(times, t0, t1, 10, (t1 - t0) * p.time_scale)
    states = list(recorded_states(twin_run, plan.exchanges))
    steps = np.diff([s.distance for s in states])
    assert steps.min() > 1.5  # L_i a frame: more than a tick spacing of 1 L_i
    spacing = tick_spacing([s.distance for s in states])
    assert spacing >= 2.5 * steps.max()
    seen, true = road_motion(states, spacing)
    assert np.all(np.abs(seen - true) <= 0.2 * np.abs(true)), (seen, true)
    # the ticks of one L_i the animation had: the wagon-wheel effect, far from the true motion
    aliased, true_again = road_motion(states, 1.0)
    assert np.array_equal(true, true_again)
    assert np.median(np.abs(aliased - true) / np.abs(true)) > 0.5, (aliased, true)


def test_tick_spacing_is_a_round_multiple_of_the_largest_step():
    assert tick_spacing([0.0, 0.1, 0.2]) == 1.0
    assert tick_spacing([0.0, 2.2, 4.3]) == 10.0  # 2.5 × 2.2 = 5.5 → 10
    assert tick_spacing([0.0, 1.0, 2.9]) == 5.0
    assert tick_spacing([0.0, 30.0]) == 100.0
    assert tick_spacing([5.0]) == 1.0
    assert tick_spacing([3.0, 2.0, 1.0]) == 5.0  # backwards counts too


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_animation_files_get_the_users_umask(twin_run: RecordedRun, tmp_path: Path, suffix: str, umask: int):
    """``lce-car analyze --animate`` writes through write_new_file (a mkstemp file, 0600, linked
    into place): the file ends with the mode a plain open() would give, 0666 & ~umask, as PNGs do."""
    import os
    import stat

    from lce_car_ros.cli._common import write_new_file

    if suffix == ".mp4":
        pytest.importorskip("imageio_ffmpeg")
    states = list(recorded_states(twin_run, range(0, 12, 4)))
    old = os.umask(umask)
    try:
        out = write_new_file(tmp_path / f"car{suffix}", lambda tmp: write_animation(states, tmp, 10, suffix))
        plain = tmp_path / "plain"
        plain.write_bytes(b"")
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask == stat.S_IMODE(plain.stat().st_mode)
