"""Basins and hysteresis at the bistable T0 = 0.5."""

from __future__ import annotations

import math

import pytest

from lce_car_ros.analysis.bistability import (
    basin_map,
    fine_window,
    hysteresis,
    last_rolling,
    plot_basin,
    plot_hysteresis,
)
from lce_car_ros.core.limit_cycle import Attractor
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.schema import Parameters


def test_basin_map_holds_both_attractors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    p = Parameters().replace(limit_temperature=0.5)
    # θ(0) = 1.75π: the paper's angle; 0.75π: no tube lit (n = 2, θ0 = π/2).
    m = basin_map(p, [0.75 * math.pi, 1.75 * math.pi], [0.0, 1.0])
    assert m.codes[0][0] == 0  # at rest with no lit tube: static
    assert m.codes[1][1] == 1  # the paper's initial condition rolls
    assert m.rolling_speed == pytest.approx(0.5769, abs=1e-4)
    out = plot_basin(m, tmp_path / "basin.png")
    assert out.stat().st_size > 5_000


def test_hysteresis_down_then_up(tmp_path) -> None:  # type: ignore[no-untyped-def]
    h = hysteresis(Parameters(), "limit_temperature", [0.6, 0.5, 0.4])
    patterns = [a.pattern for _, a in h.forward]
    assert patterns == [Pattern.SELF_PROPULSION, Pattern.SELF_PROPULSION, Pattern.STATIC]
    # Coming back from rest, the wheel stays at rest: both are attractors at 0.5 and 0.6.
    assert set(h.bistable_values()) == {0.6, 0.5}
    assert all(a.converged for _, a in (*h.forward, *h.backward))
    assert plot_hysteresis(h, tmp_path / "h.png").stat().st_size > 5_000


def test_fine_window_and_last_rolling() -> None:
    coarse = [0.8, 0.6, 0.4]
    fine = [0.43752, 0.43751, 0.4375, 0.43749]
    assert fine_window(coarse) is None
    assert fine_window([*coarse[:2], *fine, 0.4]) == (0.43749, 0.43752)
    rolling = Attractor(Pattern.SELF_PROPULSION, True, "shooting", 1e-12, (0.5 + 0j,), 0.2, 0.06, 25.0, 1.0, 0.5,
                        0.5, 0.01, 1.0, (0.1, 0.0, 0.0), 20)
    static = Attractor(Pattern.STATIC, True, "rest", 0.0, (), 0.0, 0.0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, (), 1)
    leg = [(0.5, rolling), (0.45, rolling), (0.44, static), (0.43, rolling)]
    assert last_rolling(leg) == 0.45  # the last before the first static one
    assert last_rolling([(0.5, rolling)]) == 0.5
    assert last_rolling([(0.5, static)]) is None
