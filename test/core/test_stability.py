import math

import numpy as np
import pytest

from lce_car_ros.core.errors import SolverError
from lce_car_ros.core.model import pack
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, solve
from lce_car_ros.core.solvers.rk4 import rk4_kernel
from lce_car_ros.core.stability import STABLE_STEP_PRODUCT, check_step, stiffness


def test_base_case_is_far_from_the_limit():
    bound = stiffness(Parameters())
    assert bound.largest_step > 0.1


def test_a_stiff_case_is_refused_and_a_smaller_step_runs():
    p = Parameters().replace(damping=10.0, ball_offset=100.0, wheel_radius=0.5)
    bound = stiffness(p)
    assert bound.largest_step < 1e-3
    with pytest.raises(SolverError, match="unstable"):
        check_step(p, 1e-3)
    dt = bound.largest_step / 2
    check_step(p, dt)
    traj = solve(p, RunSettings(t_end=200 * dt, dt=dt, sample_dt=dt), "rk4")
    assert np.all(np.isfinite(traj.samples))


def test_the_bound_is_where_rk4_really_goes_unstable():
    # Pure damping, no light: ω' = −λ ω − f. Just above 2.785/λ the RK4 amplification
    # factor exceeds 1 and ω grows without bound; at the accepted bound it decays.
    p = Parameters().replace(limit_temperature=0.0, damping=10.0, ball_offset=100.0, wheel_radius=0.5,
                             rolling_resistance=0.0, initial_angular_velocity=1.0)
    lam = stiffness(p).damping_rate
    assert math.isclose(stiffness(p).fastest, lam)
    ok = solve(p, RunSettings(t_end=400 * STABLE_STEP_PRODUCT / lam, dt=STABLE_STEP_PRODUCT / lam,
                              sample_dt=STABLE_STEP_PRODUCT / lam), "rk4")
    assert abs(ok.omega[-1]) < 1e-6
    bad_dt = 2.9 / lam
    with pytest.raises(SolverError, match="unstable"):
        solve(p, RunSettings(t_end=400 * bad_dt, dt=bad_dt, sample_dt=bad_dt), "rk4")
    # the kernel itself, unguarded, shows why: ω grows without bound
    samples, _, _, _ = rk4_kernel(pack(p), p.initial_angle, 1.0, np.zeros(p.tube_count), bad_dt, 400, 1)
    assert abs(samples[-1, 2]) > 1e3
