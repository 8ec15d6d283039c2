"""Solvers against exact solutions, each other, and the energy balance.

Errors are scaled by the tolerance they are held to (scipy ``_ivp`` style): a check passes
when ``|error| / (atol + rtol |exact|) <= 1``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lce_car_ros.core.errors import SolverError
from lce_car_ros.core.metrics import Pattern, summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, get_solver, methods, solve
from lce_car_ros.core.solvers.base import EV_T, EventKind
from lce_car_ros.core.solvers.reference import ReferenceSolver

METHODS = ("rk4", "reference")


def scaled_error(actual, exact, rtol, atol=0.0):
    actual = np.asarray(actual, dtype=float)
    exact = np.asarray(exact, dtype=float)
    return float(np.max(np.abs(actual - exact) / (atol + rtol * np.abs(exact))))


def test_registry():
    assert set(METHODS) <= set(methods())
    with pytest.raises(SolverError, match="method: got 'euler'"):
        get_solver("euler")


@pytest.mark.parametrize(
    "settings", [{"t_end": 0.0}, {"dt": -1.0}, {"dt": math.nan}, {"sample_dt": math.inf}, {"t_end": 1.0, "dt": 2.0}]
)
def test_bad_settings(settings):
    with pytest.raises(SolverError):
        RunSettings(**settings)


# --- exact solutions ---------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
def test_temperatures_are_exact_exponentials_at_rest(method):
    # A wheel at rest, held by a large rolling resistance: a lit tube heats as
    # T0 (1 − e^−t) and a dark one stays at 0, exactly (eqs. 14–15).
    p = Parameters().replace(initial_angular_velocity=0.0, initial_angle=0.25 * math.pi, rolling_resistance=5.0)
    traj = solve(p, RunSettings(t_end=8.0, sample_dt=0.25), method)
    t = traj.t
    assert traj.events.shape[0] == 0
    assert np.all(traj.omega == 0.0)
    assert np.all(traj.theta == p.initial_angle)
    # tube 0 at ψ = 0.25π is lit, tube 1 at 1.25π is dark
    assert scaled_error(traj.temperature[1:, 0], 1.0 - np.exp(-t[1:]), rtol=1e-13) <= 1
    assert np.all(traj.temperature[:, 1] == 0.0)


def _coasting_solution(p: Parameters, t: np.ndarray):
    """T0 = 0: dω/dt = −k ω − f with k = β n L0² / (3MR²), f = 2gδM / (3MR²)."""
    k = p.damping * p.tube_count * p.ball_offset**2 / p.inertia
    f = p.stiction_torque / p.inertia
    w0 = p.initial_angular_velocity
    t_stop = math.log(1.0 + k * w0 / f) / k
    tc = np.minimum(t, t_stop)
    omega = (w0 + f / k) * np.exp(-k * tc) - f / k
    theta = p.initial_angle + (w0 + f / k) * (1.0 - np.exp(-k * tc)) / k - f / k * tc
    return t_stop, theta, omega


@pytest.mark.parametrize(("method", "rtol"), [("reference", 1e-10), ("rk4", 1e-9)])
def test_dark_wheel_decelerates_as_the_closed_form_and_stops_on_time(method, rtol):
    p = Parameters().replace(limit_temperature=0.0)
    t_stop, _, _ = _coasting_solution(p, np.array([0.0]))
    traj = solve(p, RunSettings(t_end=t_stop + 20.0, sample_dt=0.5), method)
    _, theta, omega = _coasting_solution(p, traj.t)
    assert scaled_error(traj.theta, theta, rtol) <= 1
    assert scaled_error(traj.omega, omega, rtol, atol=rtol) <= 1
    stops = traj.events_of(EventKind.STOP)
    assert stops.shape[0] == 1
    assert scaled_error(stops[0, EV_T], t_stop, rtol=1e-9 if method == "reference" else 1e-6) <= 1
    after = traj.t > stops[0, EV_T]
    assert np.all(traj.omega[after] == 0.0)  # stiction: it stays, no chatter
    assert np.ptp(traj.theta[after]) == 0.0
    assert summarize(traj).pattern is Pattern.STATIC


@pytest.mark.parametrize("method", METHODS)
def test_stiction_holds_while_torque_is_below_threshold_then_breaks_away_on_time(method):
    # At rest with tube 0 at ψ = θ0/2 (lit, full lever arm): the torque g·gain·T0(1 − e^−t)
    # crosses 2gδM at t* = −ln(1 − 2gδM / (g gain T0)).
    p = Parameters().replace(initial_angular_velocity=0.0, initial_angle=0.25 * math.pi)
    top = p.gravity * p.displacement_gain * p.limit_temperature
    p = p.replace(rolling_resistance=0.6 * top / (2 * p.gravity * p.mass_ratio))  # threshold at 60 % of the top
    t_star = -math.log(1.0 - p.stiction_torque / top)
    traj = solve(p, RunSettings(t_end=t_star + 1.0, sample_dt=0.01), method)
    starts = traj.events_of(EventKind.START)
    assert starts.shape[0] >= 1
    before = traj.t < t_star - 1e-3
    assert np.all(traj.omega[before] == 0.0)
    assert np.all(traj.theta[before] == p.initial_angle)
    tol = 1e-12 if method == "reference" else 1.0e-3  # rk4 checks at step starts only
    assert abs(starts[0, EV_T] - t_star) <= tol
    assert starts[0, EV_T] >= t_star - 1e-12
    assert traj.omega[-1] > 0.0


def test_rk4_is_fourth_order_on_a_smooth_stretch():
    # θ0 = 2π: every tube is always lit, so nothing switches and the right-hand side is smooth.
    p = Parameters().replace(illumination_angle=2 * math.pi, initial_angular_velocity=2.0)
    fine = ReferenceSolver(rtol=1e-13, atol=1e-14).solve(p, RunSettings(t_end=2.0, sample_dt=2.0))
    exact = fine.final[1:3]
    errors = []
    for dt in (0.04, 0.02, 0.01):
        traj = solve(p, RunSettings(t_end=2.0, dt=dt, sample_dt=2.0), "rk4")
        errors.append(float(np.max(np.abs(traj.final[1:3] - exact))))
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(13.0 < r < 19.0 for r in ratios), (errors, ratios)


# --- the paper's cases --------------------------------------------------------------------


@pytest.fixture(scope="module")
def base_runs():
    settings = RunSettings(t_end=1000.0, sample_dt=0.1)
    return {m: solve(Parameters(), settings, m) for m in METHODS}


def test_base_case_self_propels_and_methods_agree(base_runs):
    rk4, ref = (summarize(base_runs[m]) for m in METHODS)
    assert rk4.pattern is ref.pattern is Pattern.SELF_PROPULSION
    assert abs(rk4.mean_speed - ref.mean_speed) <= 1e-3 * abs(ref.mean_speed)
    assert abs(rk4.period - ref.period) <= 1e-3 * ref.period
    assert abs(rk4.amplitude - ref.amplitude) <= 2e-3 * ref.amplitude
    assert ref.mean_speed > 1.0


@pytest.mark.parametrize("method", METHODS)
def test_work_energy_balance(base_runs, method):
    s = summarize(base_runs[method])
    assert s.energy_residual < 1e-9
    # On the limit cycle the net work of driving minus damping pays the rolling resistance:
    p = base_runs[method].parameters
    assert s.net_work == pytest.approx(p.stiction_torque * 2 * math.pi / p.tube_count, rel=1e-4)


@pytest.mark.parametrize("method", METHODS)
def test_unlit_case_is_static(method):
    s = summarize(solve(Parameters().replace(limit_temperature=0.0), RunSettings(t_end=200.0), method))
    assert s.pattern is Pattern.STATIC
    assert s.mean_speed == 0.0


def test_reference_is_converged():
    p = Parameters()
    settings = RunSettings(t_end=300.0, sample_dt=300.0)
    a = ReferenceSolver(rtol=1e-12, atol=1e-12).solve(p, settings)
    b = ReferenceSolver(rtol=1e-13, atol=1e-13).solve(p, settings)
    assert scaled_error(a.final[1:3], b.final[1:3], rtol=1e-8) <= 1
    ea, eb = a.events, b.events
    assert ea.shape == eb.shape
    assert scaled_error(ea[:, EV_T], eb[:, EV_T], rtol=1e-9) <= 1


@pytest.mark.parametrize("tubes", [1, 3, 5])
def test_any_tube_count(tubes):
    p = Parameters().replace(tube_count=tubes)
    for method in METHODS:
        traj = solve(p, RunSettings(t_end=60.0), method)
        assert np.all(np.isfinite(traj.samples))
        assert traj.temperature.shape[1] == tubes
        assert summarize(traj).energy_residual < 1e-8
    forward = traj.events_of(EventKind.ENTER)
    if forward.shape[0] >= 2:  # successive entries are 2π/n apart in θ
        gaps = np.diff(forward[:, 3])
        np.testing.assert_allclose(gaps[gaps > 0], 2 * math.pi / tubes, rtol=1e-9)
