"""``rk4``: the paper's scheme (section 2.3), fixed step.

Per step of length h: each tube's zone is decided from θ at the step start (the paper's
rule); its temperature is advanced exactly, T(t+s) = T* + (T − T*) e^(−s) with T* = T0 or
0; (θ, ω) and the three work integrals take one classical RK4 step with sgn(ω) frozen to
the sliding direction. A step in which ω changes sign ends the slide: the wheel stops at
the Hermite-interpolated root of ω and stays at rest while |M_F| ≤ 2 g δ M (stiction),
checked at every later step start.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from lce_car_ros.core.model import (
    P_GAIN,
    P_LIMIT_TEMPERATURE,
    P_STICTION,
    P_ZONE_ANGLE,
    TWO_PI,
    FloatArray,
    gravity_torque,
    pack,
    tube_phase,
    wheel_rates,
    zone_position,
)
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import EventKind, RunSettings, Trajectory, register

_ENTER = int(EventKind.ENTER)
_EXIT = int(EventKind.EXIT)
_STOP = int(EventKind.STOP)
_START = int(EventKind.START)


@njit(cache=True)
def _push_event(events: FloatArray, count: int, t: float, kind: int, tube: int, state: FloatArray) -> FloatArray:
    if count == events.shape[0]:
        grown = np.empty((2 * events.shape[0], events.shape[1]))
        grown[:count] = events[:count]
        events = grown
    events[count, 0] = t
    events[count, 1] = kind
    events[count, 2] = tube
    events[count, 3:] = state
    return events


@njit(cache=True)
def _crossing_fraction(psi_now: float, dtheta: float, zone_angle: float) -> float:
    """Fraction of the last step at which ψ crossed a zone edge (linear in θ)."""
    for edge in (0.0, zone_angle, TWO_PI):
        back = psi_now - edge  # how far past the edge θ moved
        if dtheta != 0.0 and 0.0 <= back / dtheta <= 1.0:
            return 1.0 - back / dtheta
    return 1.0


@njit(cache=True)
def _hermite_root(theta0: float, omega0: float, theta1: float, omega1: float, h: float) -> tuple[float, float]:
    """Fraction s ∈ [0, 1] where the cubic Hermite θ(s) has zero slope, and θ there."""
    s = omega0 / (omega0 - omega1) if omega0 != omega1 else 1.0
    a = 6.0 * (theta0 - theta1) + 3.0 * h * (omega0 + omega1)
    b = 6.0 * (theta1 - theta0) - h * (4.0 * omega0 + 2.0 * omega1)
    c = h * omega0
    for _ in range(4):  # Newton on dθ/ds = a s² + b s + c
        f = (a * s + b) * s + c
        df = 2.0 * a * s + b
        if df == 0.0:
            break
        step = f / df
        s -= step
        if abs(step) < 1e-15:
            break
    s = min(1.0, max(0.0, s))
    s2 = s * s
    s3 = s2 * s
    theta = (
        (2 * s3 - 3 * s2 + 1) * theta0
        + (s3 - 2 * s2 + s) * h * omega0
        + (-2 * s3 + 3 * s2) * theta1
        + (s3 - s2) * h * omega1
    )
    return s, theta


@njit(cache=True)
def rk4_kernel(
    packed: FloatArray,
    theta_init: float,
    omega_init: float,
    temperature_init: FloatArray,
    dt: float,
    n_steps: int,
    sample_every: int,
) -> tuple[FloatArray, FloatArray, int, bool]:
    """Integrate ``n_steps`` steps of ``dt`` from t = 0.

    Returns (samples, events, event_count, moving_at_end) in the layout of
    :class:`~lce_car_ros.core.solvers.base.Trajectory`.
    """
    n = temperature_init.shape[0]
    width = 6 + n
    zone = packed[P_ZONE_ANGLE]
    t0_lit = packed[P_LIMIT_TEMPERATURE]
    gain = packed[P_GAIN]
    stiction = packed[P_STICTION]
    decay_half = math.exp(-0.5 * dt)
    decay_full = math.exp(-dt)

    phases = np.empty(n)
    for i in range(n):
        phases[i] = tube_phase(i, n)
    temps = temperature_init.copy()
    target = np.empty(n)
    lit = np.empty(n, dtype=np.bool_)
    x0 = np.empty(n)
    xh = np.empty(n)
    x1 = np.empty(n)
    k1 = np.empty(5)
    k2 = np.empty(5)
    k3 = np.empty(5)
    k4 = np.empty(5)
    state = np.empty(width - 1)  # θ, ω, W×3, T×n: an event's state

    theta = theta_init
    omega = omega_init
    w_drive = 0.0
    w_damp = 0.0
    w_roll = 0.0
    moving = omega != 0.0
    direction = 1.0 if omega >= 0.0 else -1.0
    for i in range(n):
        lit[i] = zone_position(theta, phases[i]) <= zone

    n_samples = n_steps // sample_every + 1 + (1 if n_steps % sample_every else 0)
    samples = np.empty((n_samples, width))
    events = np.empty((64, 3 + width - 1))
    n_events = 0

    samples[0, 0] = 0.0
    samples[0, 1] = theta
    samples[0, 2] = omega
    samples[0, 3] = 0.0
    samples[0, 4] = 0.0
    samples[0, 5] = 0.0
    samples[0, 6:] = temps
    sample_row = 1
    theta_prev = theta

    for k in range(n_steps):
        t = k * dt
        if k > 0:
            dtheta = theta - theta_prev
            for i in range(n):
                psi = zone_position(theta, phases[i])
                now_lit = psi <= zone
                if now_lit != lit[i]:
                    lit[i] = now_lit
                    frac = _crossing_fraction(psi, dtheta, zone)
                    state[0] = theta
                    state[1] = omega
                    state[2] = w_drive
                    state[3] = w_damp
                    state[4] = w_roll
                    state[5:] = temps
                    events = _push_event(
                        events, n_events, t - (1.0 - frac) * dt, _ENTER if now_lit else _EXIT, i, state
                    )
                    n_events += 1
        theta_prev = theta
        for i in range(n):
            target[i] = t0_lit if lit[i] else 0.0
            x0[i] = gain * temps[i]
            xh[i] = gain * (target[i] + (temps[i] - target[i]) * decay_half)
            x1[i] = gain * (target[i] + (temps[i] - target[i]) * decay_full)

        if not moving:
            drive = gravity_torque(theta, x0, packed)
            if abs(drive) > stiction:
                moving = True
                direction = 1.0 if drive > 0.0 else -1.0
                state[0] = theta
                state[1] = omega
                state[2] = w_drive
                state[3] = w_damp
                state[4] = w_roll
                state[5:] = temps
                events = _push_event(events, n_events, t, _START, -1, state)
                n_events += 1

        if moving:
            h = dt
            wheel_rates(theta, omega, direction, x0, packed, k1)
            wheel_rates(theta + 0.5 * h * k1[0], omega + 0.5 * h * k1[1], direction, xh, packed, k2)
            wheel_rates(theta + 0.5 * h * k2[0], omega + 0.5 * h * k2[1], direction, xh, packed, k3)
            wheel_rates(theta + h * k3[0], omega + h * k3[1], direction, x1, packed, k4)
            theta_new = theta + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            omega_new = omega + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            d_drive = h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
            d_damp = h / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
            d_roll = h / 6.0 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
            if direction * omega_new <= 0.0:
                frac, theta_stop = _hermite_root(theta, omega, theta_new, omega_new, h)
                theta = theta_stop
                omega = 0.0
                w_drive += frac * d_drive
                w_damp += frac * d_damp
                w_roll += frac * d_roll
                moving = False
                for i in range(n):
                    state[5 + i] = target[i] + (temps[i] - target[i]) * math.exp(-frac * h)
                state[0] = theta
                state[1] = 0.0
                state[2] = w_drive
                state[3] = w_damp
                state[4] = w_roll
                events = _push_event(events, n_events, t + frac * h, _STOP, -1, state)
                n_events += 1
            else:
                theta = theta_new
                omega = omega_new
                w_drive += d_drive
                w_damp += d_damp
                w_roll += d_roll

        for i in range(n):
            temps[i] = target[i] + (temps[i] - target[i]) * decay_full

        if (k + 1) % sample_every == 0 or k + 1 == n_steps:
            row = samples[sample_row]
            row[0] = (k + 1) * dt
            row[1] = theta
            row[2] = omega
            row[3] = w_drive
            row[4] = w_damp
            row[5] = w_roll
            row[6:] = temps
            sample_row += 1

    return samples[:sample_row], events, n_events, moving


class Rk4Solver:
    """The paper's fixed-step RK4 scheme (``settings.dt``, default 1e-3)."""

    name = "rk4"

    def solve(self, parameters: Parameters, settings: RunSettings) -> Trajectory:
        n_steps = max(1, round(settings.t_end / settings.dt))
        sample_every = max(1, round(settings.sample_dt / settings.dt))
        packed = pack(parameters)
        temperature = np.zeros(parameters.tube_count)
        started = time.perf_counter()
        samples, events, n_events, moving = rk4_kernel(
            packed,
            parameters.initial_angle,
            parameters.initial_angular_velocity,
            temperature,
            settings.dt,
            n_steps,
            sample_every,
        )
        elapsed = time.perf_counter() - started
        return Trajectory(
            parameters=parameters,
            method=self.name,
            samples=samples,
            events=events[:n_events].copy(),
            moving_at_end=bool(moving),
            steps=n_steps,
            compute_s=elapsed,
        )


register(Rk4Solver())
