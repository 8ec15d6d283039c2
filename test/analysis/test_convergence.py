"""rk4 against the reference as a function of dt: first order because of the zone switching."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from lce_car_ros.analysis import convergence as conv
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def study() -> conv.ConvergenceStudy:
    return conv.convergence_study()  # defaults: dt = 4e-3 … 2.5e-4, t_end = 50 τ; about 1.5 s


def test_rk4_is_about_first_order_with_switching(study: conv.ConvergenceStudy) -> None:
    assert study.steps == conv.DEFAULT_STEPS and study.t_end == 50.0
    # Measured: 0.84 here; 0.78–1.09 over t_end = 30, 50, 70 and g = 5, β = 0.05, T0 = 0.5.
    assert 0.7 <= study.state_order <= 1.3
    # v̄ over a short window is noisier (measured 0.59–1.14 over the same cases; 0.73 here).
    assert 0.5 <= study.speed_order <= 1.5
    fine = [study.at(dt).state_error for dt in (2e-3, 1e-3, 5e-4, 2.5e-4)]
    assert all(a > b for a, b in itertools.pairwise(fine))  # each halving helps
    ratios = [a / b for a, b in itertools.pairwise(fine)]
    assert all(1.6 < r < 2.6 for r in ratios), ratios  # first order halves the error; fourth would divide by 16


def test_halving_the_step_understates_the_error(study: conv.ConvergenceStudy) -> None:
    real = study.at(2e-3).state_error
    estimate, speed_estimate = study.halving_estimate(2e-3)
    assert estimate < real / 1.5  # measured 6.8e-3 against 1.27e-2: a first-order scheme halves its error
    assert estimate == pytest.approx(np.max(np.abs(np.subtract(study.at(2e-3).state, study.at(1e-3).state))))
    assert speed_estimate > 0
    with pytest.raises(LceCarError, match="allowed: one of the study's steps"):
        study.halving_estimate(2.5e-4)
    line = study.summary_line(2e-3)
    assert line.startswith("rk4 at dt = 0.002: error 1.27e-02 in the state at t = 50") and "1.9x too small" in line
    assert study.summary_line(2.5e-4).endswith("relative in v̄.")


def test_errors_are_measured_against_the_reference(study: conv.ConvergenceStudy) -> None:
    r = study.at(1e-3)
    assert r.state_error == pytest.approx(np.max(np.abs(np.subtract(r.state, study.reference_state))), rel=1e-15)
    assert r.speed_error == pytest.approx(abs(r.speed / study.reference_speed - 1), rel=1e-12)
    assert 1e-4 < r.state_error < 1e-2 and study.reference_speed > 2  # the base case rolls at v̄ ≈ 2.28
    assert len(study.reference_state) == 2 + study.parameters.tube_count


def test_without_switching_the_scheme_is_exact_to_rounding() -> None:
    # T0 = 0: no rope ever moves, so zones do not matter; the wheel coasts until t ≈ 76.
    dark = conv.convergence_study(Parameters().replace(limit_temperature=0.0), steps=(4e-3, 1e-3, 2.5e-4), t_end=30.0)
    assert max(r.state_error for r in dark.rows) < 1e-11  # measured ≤ 3.7e-13, against 1e-3 … 1e-2 when lit


def test_table_and_plot(study: conv.ConvergenceStudy, tmp_path: Path) -> None:
    table = conv.convergence_table(study)
    assert "| 0.002 | 1.27e-02 |" in table and "first order" in table
    assert f"state {study.state_order:.2f}" in table
    png = conv.plot_convergence(study, tmp_path / "convergence.png")
    data = png.read_bytes()
    assert data.startswith(PNG) and len(data) > 20_000
    with pytest.raises(LceCarError, match="already exists"):
        conv.plot_convergence(study, png)
    assert png.read_bytes() == data
    rows = study.as_dict()["rows"]
    assert isinstance(rows, list) and [row["dt"] for row in rows] == list(conv.DEFAULT_STEPS)


def test_fit_order_is_the_slope() -> None:
    dts = np.array([4e-3, 2e-3, 1e-3])
    assert conv.fit_order(dts, 3.0 * dts**2) == pytest.approx(2.0, abs=1e-12)
    assert conv.fit_order(dts, 0.5 * dts) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(LceCarError, match="errors > 0"):
        conv.fit_order(dts, [1e-3, 0.0, 1e-4])
    with pytest.raises(LceCarError, match="at least 2 distinct steps"):
        conv.fit_order([1e-3, 1e-3], [1e-3, 1e-4])


def test_bad_studies_are_refused() -> None:
    with pytest.raises(LceCarError, match="divide t_end"):
        conv.convergence_study(steps=(3e-3, 1e-3), t_end=1.0)
    with pytest.raises(LceCarError, match="at least 2 steps"):
        conv.convergence_study(steps=(1e-3,))
    with pytest.raises(LceCarError, match="allowed: numbers in"):
        conv.convergence_study(steps=(1e-3, -1.0))
    with pytest.raises(LceCarError, match="a case that rolls"):
        conv.convergence_study(Parameters().replace(limit_temperature=0.0), steps=(2e-3, 1e-3), t_end=200.0)


def test_rk4_is_fourth_order_away_from_events() -> None:
    """Issue 18: with θ0 = 2π nothing switches, and the global order is RK4's own."""
    s = conv.smooth_order()
    assert s.stops == 0 and len(s.errors) == 4
    assert 3.8 < s.order < 4.2
    assert s.errors[0] > s.errors[-1] > 0


def test_the_zone_timing_check_sees_the_first_order() -> None:
    """rk4's zone switches against the reference's exact edge times: delays O(dt), on every switch."""
    rows = conv.event_timing()
    assert all(r.matched >= 20 for r in rows)
    order = conv.fit_order([r.dt for r in rows], [r.mean_delay for r in rows])
    assert 0.7 < order < 1.3
    assert all(r.mean_delay < 5 * r.dt for r in rows)
