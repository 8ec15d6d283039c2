"""The fixed-step kernel (``rk4_kernel``): properties stated independently of its code.

* On a smooth stretch (θ0 = 2π: the one tube is always lit, so no zone switch and no
  stop) the scheme is classical RK4: halving dt divides the global error by about 16.
* Sampling only records: a run sampled every step and one sampled every 10th step agree
  on their common rows and events, bit for bit.
* Causality: a shorter run is a prefix of a longer one (samples and events), also across
  the growth of the event buffer (more than 64 events).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lce_car_ros.core.model import pack
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import EventKind
from lce_car_ros.core.solvers.rk4 import rk4_kernel

FloatArray = np.ndarray


def _run(parameters: Parameters, dt: float, t_end: float, sample_every: int) -> tuple[FloatArray, FloatArray, bool]:
    n_steps = round(t_end / dt)
    samples, events, count, moving = rk4_kernel(
        pack(parameters),
        parameters.initial_angle,
        parameters.initial_angular_velocity,
        np.zeros(parameters.tube_count),
        dt,
        n_steps,
        sample_every,
    )
    return samples, events[:count], moving


def test_fourth_order_convergence_on_a_smooth_stretch() -> None:
    lit_always = Parameters().replace(illumination_angle=2.0 * math.pi, tube_count=1)
    t_end = 2.0
    reference, ref_events, _ = _run(lit_always, 1e-5, t_end, round(t_end / 1e-5))
    assert ref_events.shape[0] == 0  # smooth: no zone switch, no stop
    errors = []
    for dt in (0.1, 0.05, 0.025, 0.0125):
        samples, events, moving = _run(lit_always, dt, t_end, round(t_end / dt))
        assert events.shape[0] == 0
        assert moving
        assert samples[-1, 0] == pytest.approx(t_end)
        errors.append(np.abs(samples[-1, 1:6] - reference[-1, 1:6]))  # θ, ω, W_drive, W_damping, W_rolling
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 14.0), ratios
    assert np.all(ratios < 18.0), ratios


def test_sampling_does_not_change_the_trajectory() -> None:
    base = Parameters()
    every_step, events_1, moving_1 = _run(base, 1e-3, 40.0, 1)
    every_tenth, events_10, moving_10 = _run(base, 1e-3, 40.0, 10)
    assert every_step.shape[0] == 40_001
    assert np.array_equal(every_step[::10], every_tenth)
    assert np.array_equal(events_1, events_10)
    assert moving_1 == moving_10


def test_final_state_is_sampled_when_steps_do_not_divide() -> None:
    samples, _, _ = _run(Parameters(), 1e-3, 1.005, 10)  # 1005 steps: rows at 0, 10, ..., 1000, 1005
    assert samples.shape[0] == 102
    assert samples[-1, 0] == pytest.approx(1.005)
    assert samples[-2, 0] == pytest.approx(1.0)


def test_a_shorter_run_is_a_prefix_of_a_longer_one() -> None:
    base = Parameters()
    short, short_events, _ = _run(base, 1e-3, 150.0, 10)
    long, long_events, _ = _run(base, 1e-3, 300.0, 10)
    assert long_events.shape[0] > 128  # the buffer (64 rows at first) grew at least twice
    assert np.array_equal(long[: short.shape[0]], short)
    assert np.array_equal(long_events[: short_events.shape[0]], short_events)
    assert np.all(np.diff(long_events[:, 0]) >= 0.0)  # events in time order
    for tube in range(base.tube_count):  # each tube's zone events alternate, across every growth
        kinds = long_events[long_events[:, 2] == tube, 1]
        assert kinds.shape[0] > 50
        assert np.all(kinds[1:] != kinds[:-1])
        assert set(kinds.tolist()) == {float(EventKind.ENTER), float(EventKind.EXIT)}
