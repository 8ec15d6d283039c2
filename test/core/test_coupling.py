"""The coupling scheme (ROS-free): its pieces, and its accuracy against the reference solver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.twin_accuracy import AMPLITUDE_TOL, CASES, SPEED_TOL, rel
from lce_car_ros.core.coupling import (
    DEFAULT_EXCHANGE_DT,
    Codec,
    CoupledRun,
    law_coefficients,
    lit_by_rule,
    predicted_switches,
)
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.model import damping_coefficient, gravity_torque, is_lit, pack
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, solve

T_END = 100.0


def test_codec_round_trips_closely_and_scales_as_documented() -> None:
    p = Parameters()
    c = Codec.of(p)
    assert c.rad_per_s(1.0) == pytest.approx(10.0)  # τ = 0.1 s
    assert c.newton_metres(1.0) == pytest.approx(0.01 * 0.02**2 / 0.1**2)
    assert c.celsius(0.0) == pytest.approx(20.0)
    assert c.nms(1.0) == pytest.approx(c.newton_metres(1.0) * 0.1)
    for x in (0.3, 2.5, -7.25, 1e-9):
        assert c.from_rad_per_s(c.rad_per_s(x)) == pytest.approx(x, rel=1e-15)
        assert c.from_celsius(c.celsius(x)) == pytest.approx(x, rel=1e-12, abs=1e-13)
        assert c.from_nms(c.nms(x)) == pytest.approx(x, rel=1e-15)


def test_rule_matches_the_core_kernel() -> None:
    rng = np.random.default_rng(3)
    for theta in rng.uniform(-20, 20, 200):
        for i in range(3):
            assert lit_by_rule(theta, i, 3, 0.5 * math.pi) == is_lit(theta, 2 * math.pi * i / 3, 0.5 * math.pi)


def test_law_reproduces_the_core_torques() -> None:
    """(C0 + C1 e^−u) cos θ + (S0 + S1 e^−u) sin θ and D0 + D1 e^−u + D2 e^−2u equal eq. (3)."""
    p = Parameters().replace(tube_count=3)
    packed = pack(p)
    temps, targets = [0.2, 0.9, 0.0], [1.0, 0.0, 1.0]
    c0, c1, s0, s1, d0, d1, d2 = law_coefficients(targets, temps, p)
    for u in (0.0, 0.03, 0.7):
        x = np.array([p.displacement_gain * (a + (t - a) * math.exp(-u)) for a, t in zip(targets, temps, strict=True)])
        for theta in (0.1, 2.0, -4.0):
            e = math.exp(-u)
            law = (c0 + c1 * e) * math.cos(theta) + (s0 + s1 * e) * math.sin(theta)
            assert law == pytest.approx(gravity_torque(theta, x, packed), rel=1e-12, abs=1e-14)
        assert d0 + d1 * e + d2 * e * e == pytest.approx(damping_coefficient(x, packed), rel=1e-12)


def test_predicted_switches_hit_the_edges() -> None:
    zone = 0.5 * math.pi
    theta, omega, accel = -0.01, 1.0, 0.5
    switches = predicted_switches(theta, omega, accel, 2.5, 2, zone)
    predicted = [theta + omega * s + 0.5 * accel * s * s for s in switches]
    # tube 0 enters at 0 and leaves at θ0; tube 1 (φ = π) enters at π ... all within 2.5 τ
    assert predicted == pytest.approx([0.0, zone, math.pi][: len(predicted)], abs=1e-12)
    assert len(switches) == 3
    assert predicted_switches(1.0, 0.0, 0.0, 1.0, 2, zone) == []
    # a wheel turning back inside the step crosses the same edge twice
    back = predicted_switches(-0.001, 0.1, -1.0, 1.0, 2, zone)
    assert len(back) == 2


def test_parameter_change_changes_the_in_process_run_from_that_exchange() -> None:
    base = CoupledRun(Parameters(), exchange_dt=0.1)
    base.run(100)
    changed = CoupledRun(Parameters(), exchange_dt=0.1, changes=((40, {"damping": 0.05}),))
    changed.run(100)
    def b(data: tuple[float, ...]) -> bytes:
        return np.array(data).tobytes()

    assert [b(s.data) for s in changed.wheel_steps[:41]] == [b(s.data) for s in base.wheel_steps[:41]]
    assert b(changed.laws[39].data) == b(base.laws[39].data)
    assert b(changed.laws[40].data) != b(base.laws[40].data)
    assert b(changed.wheel_steps[41].data) != b(base.wheel_steps[41].data)


@pytest.mark.parametrize(("label", "changes"), CASES, ids=[c[0] for c in CASES])
def test_accuracy_against_reference(label: str, changes: dict[str, float]) -> None:
    p = Parameters().replace(**changes)
    ref = summarize(solve(p, RunSettings(t_end=T_END), method="reference"))
    run = CoupledRun(p, exchange_dt=DEFAULT_EXCHANGE_DT)
    twin = summarize(run.run(round(T_END / DEFAULT_EXCHANGE_DT)))
    assert twin.pattern is ref.pattern, label
    assert rel(twin.mean_speed, ref.mean_speed) <= SPEED_TOL, (twin.mean_speed, ref.mean_speed)
    assert rel(twin.amplitude, ref.amplitude) <= AMPLITUDE_TOL, (twin.amplitude, ref.amplitude)
