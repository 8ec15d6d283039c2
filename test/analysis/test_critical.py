"""Eq. (21) against simulation, and the dynamic critical values found by bisection."""

from __future__ import annotations

import math

import pytest

from lce_car_ros.analysis import critical
from lce_car_ros.analysis.pool import default_runner
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import EventKind, RunSettings
from lce_car_ros.core.solvers.rk4 import Rk4Solver

SHORT = RunSettings(t_end=200.0, dt=2e-3, sample_dt=1.0)


def _closed_form_t0(p: Parameters, m: float) -> float:
    # n = 2, θ0 < π: only the centred ball is lit; g cancels.
    return 2 * p.rolling_resistance * m * (p.spring_stiffness + p.lce_stiffness) / (
        p.lce_stiffness * p.thermal_contraction
    )


@pytest.mark.parametrize("m", [1.0, 2.5])
def test_analytic_threshold_matches_closed_form(m: float) -> None:
    base = Parameters().replace(mass_ratio=m)
    (t0,) = critical.analytic_critical("T0", base)
    assert t0 == pytest.approx(_closed_form_t0(base, m), rel=1e-9)
    (printed,) = critical.analytic_critical("T0", base, printed=True)
    assert printed == pytest.approx(_closed_form_t0(base, 1.0), rel=1e-9)
    # eq. (21) does not contain g, β or R: no root, whatever the range
    for name in ("g", "beta", "R"):
        assert critical.analytic_critical(name, base) == ()


@pytest.mark.parametrize("m", [1.0, 3.0])
def test_analytic_threshold_against_simulation_from_rest(m: float) -> None:
    """From rest with the lit ball at the zone centre, the wheel starts iff eq. (21) (with M) says so."""
    base = Parameters().replace(mass_ratio=m)
    t0c = _closed_form_t0(base, m)
    solver = Rk4Solver()
    for factor, should_start in ((0.5, False), (0.8, False), (1.25, True), (2.0, True)):
        p = critical.initial_state(base.replace(limit_temperature=factor * t0c), "rest")
        assert (critical.analytic_margin(p) > 0) is should_start
        tr = solver.solve(p, RunSettings(t_end=30.0, dt=2e-3, sample_dt=1.0))
        started = tr.events_of(EventKind.START).shape[0] > 0
        assert started is should_start, (factor, m)


def test_printed_form_ignores_the_mass_ratio() -> None:
    p = Parameters().replace(mass_ratio=4.0, limit_temperature=0.3)
    assert critical.analytic_margin(p, printed=True) > 0 > critical.analytic_margin(p)


def test_dynamic_critical_brackets_a_real_change_of_pattern() -> None:
    base = Parameters()
    run = default_runner(SHORT)
    (res,) = critical.dynamic_critical(
        ["T0"], base, runner=run, scan=6, tolerance=1e-3, ranges={"limit_temperature": (0.0, 1.0)}
    )
    assert len(res.transitions) == 1
    t = res.transitions[0]
    assert t.half_width <= 0.5e-3 + 1e-12
    assert not t.propels_below
    below, above = run([base.replace(limit_temperature=t.below), base.replace(limit_temperature=t.above)])
    assert below.pattern is not Pattern.SELF_PROPULSION
    assert above.pattern is Pattern.SELF_PROPULSION
    assert res.analytic and res.analytic[0] < t.value  # the start condition is necessary, not sufficient


def test_names_are_checked() -> None:
    assert critical.resolve_name("alpha") == "thermal_contraction"
    assert critical.resolve_name("spring_stiffness") == "spring_stiffness"
    with pytest.raises(ParameterError, match="one of g, T0"):
        critical.resolve_name("foo")
    with pytest.raises(ParameterError):
        critical.resolve_name("mass_ratio")  # not a parameter of section 4
    assert critical.resolve_name("mass_ratio", any_parameter=True) == "mass_ratio"
    with pytest.raises(ParameterError):
        critical.initial_state(Parameters(), "sideways")
    assert math.isclose(critical.initial_state(Parameters(), "rest").initial_angle, 0.25 * math.pi)
