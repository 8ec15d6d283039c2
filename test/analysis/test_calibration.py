"""Calibration: scoring rules, the net-work finding, and a tiny grid end to end."""

from __future__ import annotations

import math

import pytest

from lce_car_ros.analysis import calibration as cal
from lce_car_ros.analysis.critical import CriticalResult, Transition
from lce_car_ros.analysis.pool import default_runner
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import RunSettings

SHORT = RunSettings(t_end=150.0, dt=2e-3, sample_dt=1.0)


def _result(name: str, values: tuple[float, ...], claimed: tuple[float, ...]) -> CriticalResult:
    return CriticalResult(
        name=name, initial="paper", lo=0.0, hi=10.0, tolerance=1e-3,
        transitions=tuple(Transition(v, v, False) for v in values), scan=(), analytic=(), printed=(), claimed=claimed,
    )


def test_critical_claim_rules() -> None:
    near, far, none = (
        cal.critical_claims([_result("damping", v, (0.2,))])[0] for v in ((0.24,), (0.26,), ())
    )
    assert near.agrees and not far.agrees and not none.agrees
    assert near.log_error == pytest.approx(math.log(1.2))
    (r,) = cal.critical_claims([_result("wheel_radius", (1.5, 2.4), (2.0, 3.0))])
    assert r.agrees
    (r,) = cal.critical_claims([_result("wheel_radius", (), (2.0, 3.0))])
    assert not r.agrees
    lo, hi = cal.critical_claims([_result("illumination_angle", (0.6 * math.pi,), (0.5 * math.pi, 1.75 * math.pi))])
    assert lo.agrees and not hi.agrees


def test_net_work_equals_rolling_work_on_the_limit_cycle() -> None:
    """W_net per cycle = 2 g δ M · 2π/n: the M that gives 0.236 does, for any L0."""
    base = Parameters()
    m = cal.net_work_mass_ratio(base, "cycle")
    assert m == pytest.approx(0.236 / (2 * 10 * 0.01 * math.pi))
    run = default_runner(RunSettings(t_end=300.0, dt=2e-3, sample_dt=1.0))
    for offset in (2.0, 4.0):
        (s,) = run([base.replace(mass_ratio=m, ball_offset=offset)])
        assert s.net_work == pytest.approx(0.236, rel=2e-3)
        assert cal.net_work_claim(s).agrees
    # the defaults settle more slowly (heavier wheel): a longer run for their limit cycle
    (s,) = default_runner(RunSettings(t_end=1000.0, dt=2e-3, sample_dt=1.0))([base])
    assert s.net_work == pytest.approx(2 * base.gravity * base.rolling_resistance * base.mass_ratio * math.pi, rel=2e-3)
    assert not cal.net_work_claim(s).agrees


def test_tiny_calibration_grid_scores_every_claim() -> None:
    points = cal.calibrate(
        Parameters(), (1.0,), (3.0,), default_runner(SHORT), scan=5, tolerance=0.02, trend_count=4
    )
    (g,) = points
    assert len(g.claims) == cal.claims_total()
    assert g.score == sum(c.agrees for c in g.claims)
    keys = {c.key for c in g.claims}
    assert {"fig2:T0=0", "fig2:T0=1", "fig3:net_work", "critical:R"} <= keys
    by = {c.key: c for c in g.claims}
    assert by["fig2:T0=0"].agrees and by["fig2:T0=1"].agrees
    assert cal.best(points) is g


def test_grid_is_checked_before_running() -> None:
    with pytest.raises(ParameterError):
        cal.check_grid((), (3.0,))
    with pytest.raises(ParameterError, match="at most"):
        cal.check_grid(tuple(range(1, 30)), tuple(range(1, 30)))
    with pytest.raises(ParameterError, match="mass_ratio"):
        cal.check_grid((-1.0,), (3.0,))
