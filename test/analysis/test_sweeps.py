"""Sweeps and Table 3's trends: every direction is computed from the simulated numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lce_car_ros.analysis import sweeps
from lce_car_ros.analysis.pool import default_runner
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import RunSettings

SHORT = RunSettings(t_end=200.0, dt=2e-3, sample_dt=1.0)


@pytest.mark.parametrize(
    ("ys", "text"),
    [
        ([1.0, 2.0, 3.0, 4.0], "increases"),
        ([4.0, 3.0, 2.0, 1.0], "decreases"),
        ([1.0, 1.001, 0.999, 1.0], "constant"),
        ([1.0, 2.0, 3.0, 2.0, 1.0], "increases then decreases"),
        ([3.0, 1.0, 3.0], "decreases then increases"),
        ([1.0, 1.05, 1.1, 1.15], "increases slightly"),
        ([4.0, 2.0, 1.1, 1.05, 1.04, 1.04], "decreases then stabilizes"),
        ([1.0, 2.0, 1.5, 2.5], "non-monotonic"),
    ],
)
def test_classify_trend(ys: list[float], text: str) -> None:
    assert sweeps.classify_trend(range(len(ys)), ys).text == text


def test_classify_ignores_missing_points_and_needs_three() -> None:
    assert sweeps.classify_trend([0, 1, 2, 3], [1.0, math.nan, 2.0, 3.0]).text == "increases"
    assert sweeps.classify_trend([0, 1], [1.0, 2.0]).direction == "undetermined"


def test_trend_wording_agreement() -> None:
    up = sweeps.classify_trend([0, 1, 2], [1.0, 2.0, 3.0])
    slight = sweeps.classify_trend([0, 1, 2], [1.0, 1.05, 1.1])
    assert sweeps.trend_agrees("increases", up) and sweeps.trend_agrees("increases", slight)
    assert sweeps.trend_agrees("increases slightly", slight) and not sweeps.trend_agrees("increases slightly", up)
    assert not sweeps.trend_agrees("decreases", up)


def test_simulated_trends_follow_the_simulated_numbers() -> None:
    """T0 and k_s sweeps: the reported direction is the direction of the simulated v̄ and A."""
    base = Parameters()
    run = default_runner(SHORT)
    for name, lo, hi in (("T0", 1.0, 1.5), ("k_s", 1.0, 50.0)):
        s = sweeps.sweep(name, lo, hi, 4, base, run)
        row = sweeps.trend_of(s)
        for values, trend in ((s.speeds, row.speed), (s.amplitudes, row.amplitude)):
            steps = np.diff(values)
            expected = "increases" if np.all(steps > 0) else "decreases" if np.all(steps < 0) else None
            assert expected is not None
            assert trend.direction == expected
        assert row.paper_speed == sweeps.TABLE3[s.name][0]


@pytest.mark.parametrize(
    ("start", "stop", "count", "what"),
    [(1.0, 1.0, 5, "STOP"), (1.5, 1.0, 5, "STOP"), (0.0, 1.0, 0, "COUNT"), (0.0, 1.0, 1, "COUNT"),
     (0.0, math.inf, 3, "STOP")],
)
def test_bad_ranges_are_refused(start: float, stop: float, count: int, what: str) -> None:
    with pytest.raises(ParameterError, match=what):
        sweeps.sweep_cases("T0", start, stop, count, Parameters())


def test_unknown_name_and_out_of_range_values_are_refused() -> None:
    with pytest.raises(ParameterError, match="NAME"):
        sweeps.sweep_cases("nope", 0.0, 1.0, 3, Parameters())
    with pytest.raises(ParameterError, match="wheel_radius"):
        sweeps.sweep_cases("R", -1.0, 1.0, 3, Parameters())
    assert len(sweeps.sweep_cases("mass_ratio", 1.0, 2.0, 3, Parameters())) == 3
