"""The limit-cycle solver: fixed points of the return map, multipliers, fallback, not converged."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lce_car_ros.core.limit_cycle import (
    RTOL,
    TOLERANCE,
    ReturnMap,
    SearchBudget,
    SectionPoint,
    find_attractor,
    relative_residual,
)
from lce_car_ros.core.metrics import Pattern, summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, solve
from lce_car_ros.core.solvers.reference import ReferenceRun, WheelState


def state_at(p: Parameters, t_end: float) -> WheelState:
    """The reference solver's state at ``t_end`` from the initial condition."""
    run = ReferenceRun(p, RunSettings(t_end=t_end, sample_dt=t_end), RTOL, RTOL, samples=False)
    run.integrate()
    return run.state()


@pytest.mark.parametrize("changes", [{}, {"gravity": 1.0}])
def test_answer_does_not_depend_on_t_end(changes: dict[str, float]) -> None:
    p = Parameters().replace(**changes)
    short = find_attractor(p, state_at(p, 600.0))
    long = find_attractor(p, state_at(p, 4800.0))
    assert short.converged and long.converged
    for key in ("mean_speed", "period", "amplitude", "net_work"):
        a, b = getattr(short, key), getattr(long, key)
        assert abs(a - b) <= 1e-6 * abs(b), (key, a, b)


def test_agrees_with_a_long_brute_force_reference_run() -> None:
    p = Parameters()
    brute = summarize(solve(p, RunSettings(t_end=1200.0, sample_dt=1.0), method="reference"))
    found = find_attractor(p)
    assert found.converged and found.method == "shooting" and found.stable
    # The window average over [600, 1200] still carries the decaying transient (leading
    # multiplier 0.93 per cycle), a few 1e-7 here.
    assert found.mean_speed == pytest.approx(brute.mean_speed, rel=1e-6)
    assert found.period == pytest.approx(brute.period, rel=1e-6)
    assert found.amplitude == pytest.approx(brute.amplitude, rel=1e-6)


def test_fixed_point_and_net_work_balance() -> None:
    p = Parameters()
    found = find_attractor(p)
    pmap = ReturnMap(p)

    z = np.array(found.section)
    pz = pmap.image(SectionPoint(found.direction, found.section))
    assert pz is not None
    assert relative_residual(z, pz) <= TOLERANCE
    # On the limit cycle the net work of the driving torque pays the rolling resistance exactly.
    rolling = p.stiction_torque * 2 * math.pi / p.tube_count
    assert found.net_work == pytest.approx(rolling, rel=1e-8)


def test_leading_multiplier_matches_the_contraction_of_the_returns() -> None:
    p = Parameters()
    found = find_attractor(p)
    pmap = ReturnMap(p)

    fixed = np.array(found.section)
    point = SectionPoint(found.direction, tuple(fixed + 1e-4 * np.abs(fixed)))
    distances = []
    for _ in range(8):
        c = pmap(point)
        assert c.end is not None
        point = c.end
        distances.append(float(np.max(np.abs(point.vector - fixed))))
    ratio = distances[-1] / distances[-2]
    assert ratio == pytest.approx(found.spectral_radius, rel=2e-3)


def test_return_map_is_the_trajectory_itself() -> None:
    """P built on the section (tube 0 entering, θ = 0) reproduces the run's own next return."""
    p = Parameters()
    pmap = ReturnMap(p)
    first = pmap.advance(WheelState.initial(p))
    second = pmap.advance(first.final)
    assert first.end is not None and second.end is not None
    via_section = pmap(first.end)
    assert via_section.end is not None
    assert np.allclose(via_section.end.vector, second.end.vector, rtol=1e-9, atol=1e-12)
    assert via_section.period == pytest.approx(second.period, rel=1e-9)


def test_static_case_converges_to_rest() -> None:
    found = find_attractor(Parameters().replace(limit_temperature=0.0))
    assert found.converged and found.pattern is Pattern.STATIC
    assert found.mean_speed == 0.0 and found.method == "rest"


def test_bistable_case_depends_on_the_start() -> None:
    p = Parameters().replace(limit_temperature=0.5)
    rolling = find_attractor(p)
    rest = find_attractor(p.replace(initial_angle=0.5 * p.illumination_angle, initial_angular_velocity=0.0))
    assert rolling.pattern is Pattern.SELF_PROPULSION and rolling.converged and rolling.stable
    assert rest.pattern is Pattern.STATIC and rest.converged


def test_not_converged_is_reported_with_its_residual_and_no_numbers() -> None:
    p = Parameters().replace(gravity=1.0)
    found = find_attractor(p, budget=SearchBudget(warmup_returns=1, max_newton=0, max_returns=5))
    assert not found.converged and found.pattern is Pattern.UNDETERMINED
    assert math.isfinite(found.residual) and found.residual > TOLERANCE
    assert math.isnan(found.mean_speed) and math.isnan(found.amplitude) and math.isnan(found.period)
    d = found.as_dict()
    assert d["mean_speed"] is None and d["converged"] is False and d["residual"] == found.residual


def test_fallback_returns_converge_without_newton() -> None:
    """With shooting disabled, iterating the returns reaches the same orbit (slowly)."""
    p = Parameters().replace(damping=0.1)
    by_returns = find_attractor(p, budget=SearchBudget(max_newton=0, max_returns=3000))
    by_shooting = find_attractor(p)
    assert by_returns.converged and by_returns.method == "returns"
    assert by_returns.mean_speed == pytest.approx(by_shooting.mean_speed, rel=1e-7)


def test_second_iterate_composes_two_cycles() -> None:
    p = Parameters().replace(gravity=5.0)
    found = find_attractor(p)
    point = SectionPoint(found.direction, found.section)
    once, twice = ReturnMap(p)(point), ReturnMap(p, power=2)(point)
    assert once.end is not None and twice.end is not None
    assert twice.period == pytest.approx(2 * once.period, rel=1e-9)
    assert twice.dtheta == pytest.approx(2 * once.dtheta, rel=1e-12)
    assert np.allclose(twice.end.vector, point.vector, rtol=1e-8)
    # A period-1 orbit's multipliers for P² are the squares of those for P.
    from lce_car_ros.core.limit_cycle import multipliers

    squared = multipliers(ReturnMap(p, power=2), point)
    assert abs(squared[0]) == pytest.approx(found.spectral_radius**2, rel=1e-4)


def test_a_non_finite_start_is_not_converged_not_a_crash() -> None:
    p = Parameters()
    bad = WheelState(0.0, math.nan, 1.0, (0.0, 0.0), (True, False), True, 1.0)
    found = find_attractor(p, bad)
    assert not found.converged and "not a finite state" in found.reason


def test_the_search_stops_at_its_returns_budget_and_has_no_clock() -> None:
    p = Parameters().replace(wheel_radius=64.0)  # decays over ~1e5 τ: thousands of returns
    found = find_attractor(p, budget=SearchBudget(max_newton=0, max_returns=40))
    assert not found.converged and "within 40 returns" in found.reason
    again = find_attractor(p, budget=SearchBudget(max_newton=0, max_returns=40))
    assert again.as_dict() == found.as_dict()  # the same answer, however long it took
    assert "max_seconds" not in {f.name for f in dataclasses.fields(SearchBudget)}
