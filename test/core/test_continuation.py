"""Continuation of the rolling orbit: folds and touch points, the static branch, bistability."""

from __future__ import annotations

import itertools
import math

import pytest

from lce_car_ros.analysis.critical import dynamic_critical
from lce_car_ros.analysis.pool import default_runner
from lce_car_ros.core.continuation import (
    BifurcationKind,
    ContinuationError,
    EndKind,
    continue_orbit,
    static_holding,
)
from lce_car_ros.core.limit_cycle import ReturnMap, SectionPoint, find_attractor, shoot
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.schema import Parameters


@pytest.fixture(scope="module")
def t0_branch():  # type: ignore[no-untyped-def]
    return continue_orbit(Parameters(), "limit_temperature", 1.0, 0.2)


def test_t0_branch_ends_at_a_touch_or_fold(t0_branch) -> None:  # type: ignore[no-untyped-def]
    c = t0_branch.critical
    assert c is not None and c.kind in (BifurcationKind.FOLD, BifurcationKind.TOUCH, BifurcationKind.LOST)
    assert 0.40 < c.value < 0.47
    above = [pt for pt in t0_branch.points if pt.value > c.value + 0.01]
    assert above and all(pt.stable for pt in above)
    speeds = [pt.mean_speed for pt in sorted(t0_branch.points, key=lambda pt: pt.value)]
    assert speeds[-1] == pytest.approx(find_attractor(Parameters()).mean_speed, rel=1e-8)
    assert all(b >= a for a, b in itertools.pairwise(speeds))


def test_below_the_critical_value_every_start_ends_static(t0_branch) -> None:  # type: ignore[no-untyped-def]
    c = t0_branch.critical.value
    below = Parameters().replace(limit_temperature=c - 0.005)
    assert find_attractor(below).pattern is Pattern.STATIC
    # Even shooting from the last orbit of the branch finds no rolling orbit there.
    last = min(t0_branch.points, key=lambda pt: pt.value)
    shot = shoot(ReturnMap(below), SectionPoint(1.0, last.section))
    assert not shot.converged
    above = Parameters().replace(limit_temperature=c + 0.005)
    shot = shoot(ReturnMap(above), SectionPoint(1.0, last.section))
    assert shot.converged


def test_bisection_from_either_start_lands_in_the_bistable_range(t0_branch) -> None:  # type: ignore[no-untyped-def]
    lo, hi = t0_branch.bistable_range
    c = t0_branch.critical.value
    results = dynamic_critical(["T0"], Parameters(), initials=("paper", "rest"), runner=default_runner(),
                               ranges={"limit_temperature": (0.2, 1.0)}, scan=9, tolerance=2e-3)
    for r in results:
        assert r.transitions, r.initial
        for t in r.transitions:
            assert t.value >= c - t.half_width - 1e-9, (r.initial, t.value, c)
            assert lo - t.half_width <= t.value <= hi + t.half_width


def test_static_branch_holding_fraction() -> None:
    # T0 = 0: nothing drives, every rest angle holds.
    assert static_holding(Parameters().replace(limit_temperature=0.0)) == 1.0
    # Base case (n = 2, θ0 = π/2): only the angles with no lit tube hold (the lit torque exceeds 2gδM).
    assert static_holding(Parameters()) == pytest.approx(1 - 0.5 * math.pi / math.pi, abs=2e-3)


def test_no_rolling_orbit_at_either_end_is_one_clear_error() -> None:
    with pytest.raises(ContinuationError, match="no converged rolling orbit"):
        continue_orbit(Parameters(), "limit_temperature", 0.0, 0.1)


def test_the_end_does_not_depend_on_the_range_asked_for(t0_branch) -> None:  # type: ignore[no-untyped-def]
    """Issue 18: from the same start, any stop past the end gives the same flip and end (the flip is
    bisected to CHANGE_TOLERANCE, the followed attractor stepped by a share of |flip − start|)."""
    other = continue_orbit(Parameters(), "limit_temperature", 1.0, 0.4)
    for a, b in ((t0_branch, other), (other, t0_branch)):
        assert a.bifurcations[0].kind is BifurcationKind.FLIP
        assert a.critical is not None and a.critical.kind is BifurcationKind.LOST
        assert a.bifurcations[0].value == pytest.approx(b.bifurcations[0].value, rel=2e-7)
    step = 1e-3 * (1.0 - t0_branch.bifurcations[0].value) / 2**10
    assert abs(t0_branch.critical.value - other.critical.value) <= 2 * step
    # the followed attractor is lost past the flip, where a fine hysteresis sweep (1e-5 steps,
    # each from the previous converged attractor) last rolls at 0.43731 and is static at 0.43730
    assert 0.43729 < t0_branch.critical.value < 0.43732 < t0_branch.bifurcations[0].value
    # the period-2 orbit that takes over stops within its cycle, and stiction then holds the wheel
    assert t0_branch.critical.end is EndKind.TOUCH and t0_branch.critical.cycles == 2


def test_the_damping_end_is_found_and_named() -> None:
    """Issue 18: the rolling orbit at β = 0.1898 was reported static (a missed zone entry) and the
    end a "touch" at 0.18973 by a 5 % heuristic; an independent model rolls at 0.1900 and rests at
    0.1902. Now: the flip near 0.19015, past which nothing rolling takes over (the wheel rests)."""
    branch = continue_orbit(Parameters(), "damping", 0.01, 0.3)
    c = branch.critical
    assert c is not None and c.kind is BifurcationKind.LOST
    assert abs(c.value - 0.1901) < 2e-4
    assert branch.bifurcations[0].kind is BifurcationKind.FLIP
    assert c.end is EndKind.SUBCRITICAL
