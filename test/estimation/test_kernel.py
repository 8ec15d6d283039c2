"""The event-accurate kernel against the core's reference solver, and its smoothness in the parameters."""

from __future__ import annotations

import numpy as np

from lce_car_ros.core import solvers
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings
from lce_car_ros.estimation.forward import predict


def test_matches_the_reference_solver() -> None:
    for p in (Parameters(), Parameters().replace(rolling_resistance=0.03, limit_temperature=0.8)):
        ref = solvers.solve(p, RunSettings(t_end=200.0, sample_dt=0.1), method="reference")
        mine = predict(p, ref.t * p.time_scale)
        assert np.abs(mine.theta - ref.theta).max() < 1e-6
        assert np.abs(mine.omega_rad_s * p.time_scale - ref.omega).max() < 1e-5


def test_smooth_in_a_parameter() -> None:
    """Doubling a small parameter change doubles the change of θ (to second order): no step-grid jumps."""
    p = Parameters()
    t = np.arange(0.0, 60.0, 0.01)
    base = predict(p, t).theta
    for rel in (1e-7, 1e-5):
        d1 = predict(p.replace(mass_ratio=p.mass_ratio * (1 + rel)), t).theta - base
        d2 = predict(p.replace(mass_ratio=p.mass_ratio * (1 + 2 * rel)), t).theta - base
        assert np.abs(d2 - 2 * d1).max() < 1e-3 * np.abs(d1).max()
