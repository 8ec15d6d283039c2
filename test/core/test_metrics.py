import math

import numpy as np
import pytest

from lce_car_ros.core.metrics import Pattern, summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, solve
from lce_car_ros.core.solvers.base import COL_TEMPERATURE, EventKind


@pytest.fixture(scope="module")
def base():
    return solve(Parameters(), RunSettings(t_end=600.0, sample_dt=0.05), "reference")


def test_speed_period_and_cycle_are_consistent(base):
    s = summarize(base)
    p = base.parameters
    assert s.pattern is Pattern.SELF_PROPULSION
    # one cycle turns the wheel by 2π/n, so v̄ = R (2π/n) / period on a forward limit cycle
    assert s.mean_speed == pytest.approx(p.wheel_radius * 2 * math.pi / p.tube_count / s.period, rel=1e-12)
    assert s.cycles >= 50


def test_amplitude_is_the_stroke_read_off_the_samples(base):
    s = summarize(base)
    p = base.parameters
    window = base.samples[base.t >= 300.0][:, COL_TEMPERATURE:]
    sampled = p.displacement_gain * float(np.max(np.ptp(window, axis=0)))
    # events hold the exact extremes, so the summary is at least the sampled stroke
    assert sampled <= s.amplitude <= sampled * 1.01
    assert s.amplitude < p.displacement_gain * p.limit_temperature


def test_summary_json_replaces_missing_values():
    s = summarize(solve(Parameters().replace(limit_temperature=0.0), RunSettings(t_end=100.0), "rk4"))
    d = s.as_dict()
    assert d["pattern"] == "static"
    assert d["period"] is None and d["net_work"] is None


def test_undetermined_when_too_short_to_tell():
    s = summarize(solve(Parameters(), RunSettings(t_end=2.0), "rk4"))
    assert s.pattern is Pattern.UNDETERMINED
    assert math.isnan(s.mean_speed)


def test_events_alternate_enter_exit_per_tube(base):
    for tube in range(base.parameters.tube_count):
        kinds = base.events[base.events[:, 2] == tube][:, 1]
        assert np.all(np.diff(kinds) != 0)  # never two entries (or exits) in a row
        assert set(kinds) <= {EventKind.ENTER, EventKind.EXIT}
