"""Figs. 2–3, the energy budget and the work loop: written, non-trivial, never overwritten; the
loop's area is the net work; the damping torque has the paper's (negative) sign everywhere."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from lce_car_ros.analysis import figures as fg
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import RunSettings, Trajectory, get_solver

PNG = b"\x89PNG\r\n\x1a\n"


def _rk4(p: Parameters, t_end: float, sample_dt: float = 0.01) -> Trajectory:
    return get_solver("rk4").solve(p, RunSettings(t_end=t_end, dt=1e-3, sample_dt=sample_dt))


@pytest.fixture(scope="module")
def rolling() -> Trajectory:
    return _rk4(Parameters(), 300.0)  # about 78 cycles: a solid band if drawn whole


@pytest.fixture(scope="module")
def static() -> Trajectory:
    return _rk4(Parameters().replace(limit_temperature=0.0), 120.0)  # stops at t ≈ 76


def _pixels(path: Path) -> np.ndarray:
    plt = fg.pyplot()
    return np.asarray(plt.imread(path))[..., :3]


def _titled(fig: object) -> list[str]:
    return sorted(ax.get_title() for ax in fig.axes if ax.get_title().startswith("("))  # type: ignore[attr-defined]


def test_paper_figures_are_written_non_trivial_and_never_overwritten(
    rolling: Trajectory, static: Trajectory, tmp_path: Path
) -> None:
    paths = fg.write_paper_figures(static, rolling, tmp_path)
    assert [p.name for p in paths] == ["fig2.png", "fig3.png", "energy.png", "work_loop.png"]
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG) and len(data) > 20_000, p.name
        pixels = _pixels(p)
        assert pixels.std() > 0.05, p.name  # not blank
        assert (pixels < 0.9).mean() > 0.01, p.name  # something drawn beyond the frame
    before = {p.name: p.read_bytes() for p in paths}
    with pytest.raises(LceCarError, match="already exists"):
        fg.write_paper_figures(static, rolling, tmp_path)
    with pytest.raises(LceCarError, match="already exists"):
        fg.plot_fig3(fg.from_trajectory(rolling), tmp_path / "fig3.png")
    assert {p.name: p.read_bytes() for p in paths} == before
    assert sorted(q.name for q in tmp_path.iterdir()) == sorted(before)  # no temporary file left


def test_fig2_has_four_panels_and_zooms_on_the_last_cycles(rolling: Trajectory, static: Trajectory) -> None:
    still, rolled = fg.from_trajectory(static, "static"), fg.from_trajectory(rolling, "rolling")
    assert not still.rolling and rolled.rolling and rolled.cycles > 60
    fig = fg.draw_fig2([still, rolled], cycles=4)
    titles = _titled(fig)
    assert [t[:3] for t in titles] == ["(a)", "(b)", "(c)", "(d)"]
    course = next(ax for ax in fig.axes if ax.get_title().startswith("(c)"))
    (line,) = course.get_lines()
    t = line.get_xdata()
    start, end = rolled.boundaries[-5, 0], rolled.boundaries[-1, 0]
    assert t[0] >= start and t[-1] <= end  # the last 4 whole cycles, not 300 τ, no trailing part
    assert t[0] - start < 0.011 and end - t[-1] < 0.011  # to the sample (dt 0.01)
    entries = rolled.boundaries[:, 0]
    assert ((entries > t[0] - 0.011) & (entries < t[-1] + 0.011)).sum() == 5  # 4 cycles: 5 zone entries
    assert 3.9 < (t[-1] - t[0]) / summarize(rolling).period < 4.1  # (the old window showed about 5)
    assert "last 4 cycles" in course.get_title()
    strips = [ax for ax in fig.axes if ax.get_title().startswith("whole run")]
    assert len(strips) == 2  # both runs' whole-run companions
    assert sorted(ax.get_xlim() for ax in strips) == [(0.0, still.t[-1]), (0.0, rolled.t[-1])]
    static_course = next(ax for ax in fig.axes if ax.get_title().startswith("(a)"))
    ts = static_course.get_lines()[0].get_xdata()
    stop = fg.stop_time(still)
    assert stop is not None and 60.0 < stop < 90.0  # stops at t ≈ 76 (the fixture)
    assert ts[0] == 0.0 and stop < ts[-1] <= 1.26 * stop  # the decay to its stop, not the whole run
    assert f"to its stop (t̄ = {stop:.3g})" in static_course.get_title()
    fg.pyplot().close(fig)


def test_fig3_has_panels_a_to_f_in_the_papers_symbols(rolling: Trajectory) -> None:
    fig = fg.draw_fig3(fg.from_trajectory(rolling))
    titles = _titled(fig)
    assert [t[:3] for t in titles] == ["(a)", "(b)", "(c)", "(d)", "(e)", "(f)"]
    labels = " ".join(ax.get_xlabel() + ax.get_ylabel() for ax in fig.axes)
    for symbol in (r"$\bar{t}$", r"$\theta$", r"$\bar{F}_l$", r"$\bar{L} = L/L_i$", r"$\bar{v}", "dimensionless"):
        assert symbol in labels, symbol
    fg.pyplot().close(fig)


def test_damping_torque_has_the_papers_sign_in_data_and_figure(rolling: Trajectory) -> None:
    data = fg.from_trajectory(rolling)
    p = rolling.parameters
    x = p.displacement_gain * rolling.temperature
    expected = -p.damping * rolling.omega * np.sum((x + p.ball_offset) ** 2, axis=1)
    np.testing.assert_allclose(data.damping_torque, expected, rtol=1e-14)
    assert np.all(rolling.omega > 0) and np.all(data.damping_torque < 0)
    fig = fg.draw_fig3(data)
    panel = next(ax for ax in fig.axes if ax.get_title().startswith("(b)"))
    y = np.concatenate([ln.get_ydata() for ln in panel.get_lines() if len(ln.get_ydata()) > 2])
    assert np.nanmax(y) < 0  # drawn negative
    assert r"-\bar{\beta}" in panel.get_title()
    fg.pyplot().close(fig)


def test_work_loop_area_is_the_net_work_on_the_limit_cycle() -> None:
    tr = _rk4(Parameters(), 2400.0)  # long enough that the spin-up transient (≈ 225 τ) is gone
    p = tr.parameters
    data = fg.from_trajectory(tr)
    loop = fg.work_loop(data)
    assert loop.angle[0] == 0.0
    # rk4 places a zone entry by linear interpolation within its step (measured 1.4e-6 rad off).
    assert loop.angle[-1] == pytest.approx(2 * math.pi / p.tube_count, abs=1e-5)
    # Trapezoid over samples 0.01 τ apart: measured 1.1e-5 relative against the solver's
    # own work integrals over the same cycle, 1.3e-5 against the summary's window average.
    assert loop.area == pytest.approx(loop.net_work, rel=5e-5)
    s = summarize(tr)
    assert loop.area == pytest.approx(s.net_work, rel=5e-5)
    # On the limit cycle the net work balances rolling resistance, 2 g δ M per radian (measured 1.7e-7).
    assert s.net_work == pytest.approx(p.stiction_torque * 2 * math.pi / p.tube_count, rel=1e-5)
    assert loop.rolling_work == pytest.approx(p.stiction_torque * loop.angle[-1], rel=1e-9)


def test_work_loop_area_is_an_integral_that_converges_with_the_samples() -> None:
    errors = []
    for sample_dt in (0.04, 0.005):
        tr = get_solver("reference").solve(Parameters(), RunSettings(t_end=50.0, sample_dt=sample_dt))
        loop = fg.work_loop(fg.from_trajectory(tr))
        errors.append(abs(loop.area / loop.net_work - 1))
    assert errors[1] < errors[0] / 8  # measured 8.7e-5 and 2.1e-6
    assert errors[1] < 1e-5


def test_energy_budget_closes_every_cycle(rolling: Trajectory) -> None:
    b = fg.energy_budget(fg.from_trajectory(rolling))
    assert b.drive.shape == b.residual.shape == (summarize(rolling, 0.0).cycles,)
    scale = np.max(np.abs(b.drive))
    assert np.max(np.abs(b.residual)) < 1e-9 * scale
    assert np.all(b.damping > 0) and np.all(b.rolling > 0) and np.all(b.drive > 0)
    np.testing.assert_allclose(b.net, b.drive - b.damping)
    assert np.all(np.diff(b.end_time) > 0)


def test_envelope_and_broken_lines() -> None:
    t = np.linspace(0.0, 100.0, 100_001)
    y = np.sin(7 * t) * np.exp(-t / 50)
    c, lo, hi = fg.envelope(t, y, bins=500)
    assert c.shape == lo.shape == hi.shape == (500,)
    assert lo.min() == y.min() and hi.max() == y.max() and np.all(lo <= hi)
    x, yy = fg.broken(np.linspace(0.0, 3 * math.pi, 301)[:-1], np.arange(300.0), math.pi)  # wraps at π, 2π
    assert np.isnan(x).sum() == 2 and np.nanmax(x) < math.pi and np.isnan(yy).sum() == 2 and x.shape == (302,)


def test_bad_requests_raise_domain_errors(static: Trajectory, rolling: Trajectory, tmp_path: Path) -> None:
    still = fg.from_trajectory(_rk4(Parameters().replace(limit_temperature=0.0, initial_angular_velocity=0.0), 5.0))
    assert still.cycles == 0
    with pytest.raises(LceCarError, match="whole cycle"):
        fg.energy_budget(still)
    with pytest.raises(LceCarError, match="whole cycle"):
        fg.work_loop(still)
    with pytest.raises(LceCarError, match="allowed: an index"):
        fg.work_loop(fg.from_trajectory(rolling), cycle=10_000)
    with pytest.raises(LceCarError, match="cycles: got 0"):
        fg.window_start(fg.from_trajectory(rolling), 0)
    with pytest.raises(LceCarError, match="one or more runs"):
        fg.draw_fig2([])
    with pytest.raises(LceCarError, match="not a directory"):
        fg.write_paper_figures(static, rolling, tmp_path / "missing")
    with pytest.raises(LceCarError, match="allowed"):
        fg.from_arrays(Parameters(), "bad", np.zeros(3), np.zeros(2), np.zeros(3), np.zeros((3, 2)), np.zeros((0, 8)))
    assert not any(tmp_path.iterdir())
