"""Fig. 5: the eq. (21) boundary and the simulated boundary over (T0, α)."""

from __future__ import annotations

import math

import pytest

from lce_car_ros.analysis.phase import CURVE_POINTS, check_grid, phase_diagram
from lce_car_ros.analysis.pool import default_runner
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import RunSettings

SHORT = RunSettings(t_end=150.0, dt=2e-3, sample_dt=1.0)


def test_phase_diagram_boundaries() -> None:
    base = Parameters().replace(mass_ratio=2.0)
    d = phase_diagram(base, t0_count=5, alpha_count=3, t0_range=(0.0, 1.4), alpha_range=(0.15, 0.35),
                      runner=default_runner(SHORT), tolerance=1e-2)
    k = 2 * base.rolling_resistance * (base.spring_stiffness + base.lce_stiffness) / base.lce_stiffness
    for a, t_m, t_p in zip(d.alpha, d.analytic_t0, d.printed_t0, strict=True):
        assert t_m == pytest.approx(k * base.mass_ratio / a, rel=1e-6)  # α T0 = 2δM(k_s+k_l)/k_l
        assert t_p == pytest.approx(k / a, rel=1e-6)
    # the drawn curves: eq. (21) at CURVE_POINTS α (a smooth curve, not the grid's 3 points)
    assert len(d.curve_alpha) == len(d.curve_t0) == len(d.curve_printed_t0) == CURVE_POINTS
    assert list(d.curve_alpha) == sorted(d.curve_alpha)
    assert d.curve_alpha[0] == pytest.approx(0.15) and d.curve_alpha[-1] == pytest.approx(0.35)
    drawn = [(a, t) for a, t in zip(d.curve_alpha, d.curve_t0, strict=True) if math.isfinite(t)]
    assert len(drawn) == CURVE_POINTS  # k M / α lies inside [0, 1.4] for every α in [0.15, 0.35]
    for a, t_m in drawn:
        assert t_m == pytest.approx(k * base.mass_ratio / a, rel=1e-6)
    for initial in ("paper", "rest"):
        for ia, t_sim in enumerate(d.simulated_t0[initial]):
            row = d.patterns[initial][ia]
            assert row[0] == "static"  # T0 = 0 never moves
            if math.isfinite(t_sim):
                # the bisected boundary lies between the last static and the first self-propelling grid point
                first = row.index("self-propulsion")
                assert d.t0[first - 1] <= t_sim <= d.t0[first]
                assert t_sim >= d.analytic_t0[ia] - 1e-9  # starting is necessary for self-propulsion


def test_grid_limits() -> None:
    with pytest.raises(ParameterError):
        check_grid(1, 5)
    with pytest.raises(ParameterError, match="at most"):
        check_grid(10_000, 10_000)
