"""Calibration: claim rules, the net-work finding, the fit, leave-one-out."""

from __future__ import annotations

import math

import pytest

from lce_car_ros.analysis import calibration as cal
from lce_car_ros.analysis.critical import PI
from lce_car_ros.analysis.pool import default_runner
from lce_car_ros.analysis.thresholds import PAPER_ROLLING_SIDE, Claim, Threshold, critical_claims
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.schema import Parameters


def _thresholds(**values: tuple[float, ...]) -> dict[str, Threshold]:
    out = {}
    for name, side in PAPER_ROLLING_SIDE.items():
        found = values.get(name, ())
        out[name] = Threshold(name, found, ("fold",) * len(found), "test", 1.0, side if found else "-")
    return out


def test_critical_claim_rules() -> None:
    by = {c.key: c for c in critical_claims(_thresholds(damping=(0.24,), rolling_resistance=(0.04,)))}
    assert by["critical:damping"].agrees and by["critical:damping"].distance == "20.0%"
    assert by["critical:damping"].log_error == pytest.approx(math.log(1.2))
    assert not by["critical:rolling_resistance"].agrees  # 33 % off
    assert not by["critical:gravity"].agrees and "none" in by["critical:gravity"].model
    (r,) = [c for c in critical_claims(_thresholds(wheel_radius=(1.5, 2.4))) if c.key == "critical:R"]
    assert r.agrees
    by = {c.key: c for c in critical_claims(_thresholds(illumination_angle=(0.6 * PI, 1.5 * PI)))}
    assert by["critical:illumination_angle@0.5pi"].agrees and not by["critical:illumination_angle@1.75pi"].agrees


def test_a_critical_value_on_the_wrong_side_disagrees() -> None:
    t = _thresholds(damping=(0.2,))
    t["damping"] = Threshold("damping", (0.2,), ("fold",), "test", 0.3, "above")  # rolls above it: not the paper's
    (c,) = [c for c in critical_claims(t) if c.key == "critical:damping"]
    assert not c.agrees and "paper: below" in c.model


def test_net_work_equals_rolling_work_on_the_limit_cycle() -> None:
    """W_net per cycle = 2 g δ M · 2π/n: the M that gives 0.236 does, for any L0."""
    base = Parameters()
    m = cal.net_work_mass_ratio(base, "cycle")
    assert m == pytest.approx(0.236 / (2 * 10 * 0.01 * math.pi))
    run = default_runner()
    for offset in (2.0, 4.0):
        (s,) = run([base.replace(mass_ratio=m, ball_offset=offset)])
        assert s.converged
        # The orbit closes to the shooting tolerance (1e-9 in ω): the kinetic energy it leaves over,
        # 3MR²ω·Δω, is ~1e-8 of the net work (measured 1.5e-8), so 1e-7 here.
        assert s.net_work == pytest.approx(0.236, rel=1e-7)
        assert cal.net_work_claim(s).agrees
    (s,) = run([base])
    assert s.net_work == pytest.approx(2 * base.gravity * base.rolling_resistance * base.mass_ratio * math.pi, rel=1e-7)
    assert not cal.net_work_claim(s).agrees


def test_one_point_grid_scores_every_critical_claim() -> None:
    (g,) = cal.calibrate(Parameters(), (1.5,), (2.5,))
    assert len(g.claims) == cal.claims_total()
    by = {c.key: c for c in g.claims}
    assert by["critical:damping"].agrees  # 0.1897 against 0.2
    assert by["critical:limit_temperature"].agrees  # 0.437 against 0.5
    # α, k_l and k_s come from T0 through x_max: the same threshold.
    assert "0.1312" in by["critical:thermal_contraction"].model


def test_leave_one_out_picks_the_point_without_the_claim() -> None:
    good = Claim("a", "", "", True, log_error=0.1)
    bad = Claim("a", "", "", False, log_error=1.0)
    other_good = Claim("b", "", "", True, log_error=0.1)
    other_bad = Claim("b", "", "", False, log_error=1.0)
    points = [cal.GridPoint(1.0, 2.0, (good, other_bad)), cal.GridPoint(2.0, 2.0, (bad, other_good))]
    rounds = {r.key: r for r in cal.leave_one_out(points)}
    # Without a, b chooses M = 2, where a fails; without b, a chooses M = 1, where b fails.
    assert (rounds["a"].mass_ratio, rounds["a"].agrees) == (2.0, False)
    assert (rounds["b"].mass_ratio, rounds["b"].agrees) == (1.0, False)


def test_agreement_lists_where_each_claim_agrees() -> None:
    a_yes, a_no = Claim("a", "", "", True), Claim("a", "", "", False)
    b_no = Claim("b", "", "", False)
    points = [cal.GridPoint(1.0, 2.0, (a_yes, b_no)), cal.GridPoint(2.0, 3.0, (a_no, b_no))]
    assert cal.agreement(points) == {"a": ((1.0, 2.0),), "b": ()}  # b agrees nowhere: no round can predict it


def test_the_fixed_grid_does_not_hold_the_defaults() -> None:
    # Fixed before the fit by a rule that knows nothing of the defaults (issue 18 item 6)
    assert cal.DEFAULT_MASS_RATIOS == (0.5, 1.0, 2.0, 4.0) and cal.DEFAULT_OFFSETS == (2.0, 3.0, 4.0)
    defaults = Parameters()
    assert defaults.mass_ratio not in cal.DEFAULT_MASS_RATIOS and defaults.ball_offset not in cal.DEFAULT_OFFSETS


def test_rolls_checks_are_told_apart() -> None:
    assert cal.is_rolls_check(Claim("rolls:damping=0.2", "", "", False))
    assert not cal.is_rolls_check(Claim("trend:damping:v", "", "", True))
    assert not cal.is_rolls_check(Claim("fig3:net_work", "", "", False))


def test_grid_is_checked_before_running() -> None:
    with pytest.raises(ParameterError):
        cal.check_grid((), (3.0,))
    with pytest.raises(ParameterError, match="at most"):
        cal.check_grid(tuple(range(1, 30)), tuple(range(1, 30)))
    with pytest.raises(ParameterError, match="mass_ratio"):
        cal.check_grid((-1.0,), (3.0,))
