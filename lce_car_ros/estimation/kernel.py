"""An RK4 kernel whose output is smooth in the parameters: zone crossings, stops and
breakaways are located inside a step, never rounded to the step grid.

Why not the core's ``rk4_kernel``: it decides each tube's zone from θ at the step start (the
paper's rule), so a zone crossing moves by whole steps as a parameter changes. θ(t) is then
piecewise constant in the parameters at the 1e-5 relative scale, with jumps of about 1e-2 rad
over 600 τ (measured: ``M`` × (1 + 1e-5) moves θ by 0.0098 rad, ``M`` × (1 + 1e-6) by 1.4e-6).
A maximum-likelihood fit needs derivatives at exactly that scale (the standard errors are
1e-5 relative), so its forward model must be event-accurate. The equations, stage for stage,
are the core's (:func:`~lce_car_ros.core.model.phased_gravity_torque`,
:func:`~lce_car_ros.core.model.damping_coefficient`, :func:`~lce_car_ros.core.model.sliding_rates`).

Inside a step of length ``r``: one RK4 trial; if θ passed a tube's next zone edge, or ω changed
sign, the cubic Hermite of the trial gives the fraction at which it happened, and the step is
redone to that instant (θ set to the edge, or ω to 0), the zone toggled (or the wheel stuck),
and the rest of the step follows. At rest the driving torque is A + B e^(−s) exactly (every
rope relaxes with rate 1), so the breakaway instant is closed-form.

State carried between calls (``carry``): θ, ω, moving (1/0), direction (±1); temperatures in
``temps`` (updated in place).
"""

from __future__ import annotations

import math

import numpy as np

from lce_car_ros.core.jit import njit
from lce_car_ros.core.model import (
    P_GAIN,
    P_GRAVITY,
    P_INERTIA,
    P_LIMIT_TEMPERATURE,
    P_STICTION,
    P_ZONE_ANGLE,
    TWO_PI,
    FloatArray,
    damping_coefficient,
    hermite_stop,
    packed_breakaway_delay,
    phased_gravity_torque,
    sliding_rates,
    tube_phase,
    zone_position,
)

C_THETA, C_OMEGA, C_MOVING, C_DIRECTION = range(4)
CARRY_SIZE = 4
MAX_EVENTS_PER_STEP = 64  # a step never holds more crossings than this (guards a loop that makes no progress)


@njit(cache=True)
def _hermite_root(theta0: float, omega0: float, theta1: float, omega1: float, h: float, edge: float) -> float:
    """The fraction s ∈ [0, 1] at which the cubic Hermite of a step reaches ``edge``."""
    span = theta1 - theta0
    s = (edge - theta0) / span if span != 0.0 else 1.0
    s = min(1.0, max(0.0, s))
    for _ in range(8):
        s2 = s * s
        s3 = s2 * s
        f = ((2 * s3 - 3 * s2 + 1) * theta0 + (s3 - 2 * s2 + s) * h * omega0
             + (-2 * s3 + 3 * s2) * theta1 + (s3 - s2) * h * omega1 - edge)
        df = ((6 * s2 - 6 * s) * theta0 + (3 * s2 - 4 * s + 1) * h * omega0
              + (-6 * s2 + 6 * s) * theta1 + (3 * s2 - 2 * s) * h * omega1)
        if df == 0.0:
            break
        step = f / df
        s -= step
        if abs(step) < 1e-15:
            break
    return min(1.0, max(0.0, s))


@njit(cache=True)
def _next_edges(theta: float, direction: float, lit: np.ndarray, phases: FloatArray, zone: float,
                edges: FloatArray) -> None:
    """The absolute θ of each tube's next zone edge in the direction of motion."""
    for i in range(phases.shape[0]):
        psi = zone_position(theta, phases[i])
        if direction > 0.0:
            edges[i] = theta + ((zone - psi) if lit[i] else (TWO_PI - psi))
        else:
            edges[i] = theta - (psi if lit[i] else (psi - zone))


@njit(cache=True)
def _rk4(theta: float, omega: float, direction: float, temps: FloatArray, target: FloatArray, r: float,
         packed: FloatArray, phases: FloatArray, xs: FloatArray) -> tuple[float, float]:
    """One classical RK4 step of length ``r`` of (θ, ω) with sgn(ω) = ``direction`` and the zones fixed."""
    n = temps.shape[0]
    gain = packed[P_GAIN]
    gravity = packed[P_GRAVITY]
    inertia = packed[P_INERTIA]
    stiction = packed[P_STICTION]
    half_zone = 0.5 * packed[P_ZONE_ANGLE]
    dh = math.exp(-0.5 * r)
    d1 = math.exp(-r)
    for i in range(n):
        xs[0, i] = gain * temps[i]
        xs[1, i] = gain * (target[i] + (temps[i] - target[i]) * dh)
        xs[2, i] = gain * (target[i] + (temps[i] - target[i]) * d1)
    damp0 = damping_coefficient(xs[0], packed)
    damph = damping_coefficient(xs[1], packed)
    damp1 = damping_coefficient(xs[2], packed)
    half = 0.5 * r
    om1 = omega
    a1 = sliding_rates(om1, direction, phased_gravity_torque(theta, xs[0], phases, half_zone, gravity),
                       damp0, inertia, stiction)[0]
    om2 = omega + half * a1
    a2 = sliding_rates(om2, direction, phased_gravity_torque(theta + half * om1, xs[1], phases, half_zone, gravity),
                       damph, inertia, stiction)[0]
    om3 = omega + half * a2
    a3 = sliding_rates(om3, direction, phased_gravity_torque(theta + half * om2, xs[1], phases, half_zone, gravity),
                       damph, inertia, stiction)[0]
    om4 = omega + r * a3
    a4 = sliding_rates(om4, direction, phased_gravity_torque(theta + r * om3, xs[2], phases, half_zone, gravity),
                       damp1, inertia, stiction)[0]
    return (theta + r / 6.0 * (om1 + 2.0 * om2 + 2.0 * om3 + om4),
            omega + r / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))


@njit(cache=True)
def _relax(temps: FloatArray, target: FloatArray, s: float) -> None:
    decay = math.exp(-s)
    for i in range(temps.shape[0]):
        temps[i] = target[i] + (temps[i] - target[i]) * decay


@njit(cache=True)
def _drive_at_rest(theta: float, temps: FloatArray, packed: FloatArray, phases: FloatArray) -> float:
    n = temps.shape[0]
    xs = np.empty(n)
    for i in range(n):
        xs[i] = packed[P_GAIN] * temps[i]
    return phased_gravity_torque(theta, xs, phases, 0.5 * packed[P_ZONE_ANGLE], packed[P_GRAVITY])


@njit(cache=True, nogil=True)
def advance(packed: FloatArray, carry: FloatArray, temps: FloatArray, dt: float, n_steps: int,
            sample_every: int, out: FloatArray) -> int:
    """Advance ``n_steps`` steps of ``dt`` from the carried state; every ``sample_every`` steps
    write a row θ, ω, T_1..T_n into ``out`` (rows available: ``out.shape[0]``). Returns the rows written."""
    n = temps.shape[0]
    zone = packed[P_ZONE_ANGLE]
    t0_lit = packed[P_LIMIT_TEMPERATURE]
    phases = np.empty(n)
    for i in range(n):
        phases[i] = tube_phase(i, n)
    lit = np.empty(n, dtype=np.bool_)
    target = np.empty(n)
    edges = np.empty(n)
    xs = np.empty((3, n))
    theta = carry[C_THETA]
    omega = carry[C_OMEGA]
    moving = carry[C_MOVING] != 0.0
    direction = carry[C_DIRECTION]
    for i in range(n):
        lit[i] = zone_position(theta, phases[i]) <= zone
        target[i] = t0_lit if lit[i] else 0.0
    _next_edges(theta, direction, lit, phases, zone, edges)
    row = 0
    countdown = sample_every
    for _k in range(n_steps):
        remaining = dt
        for _e in range(MAX_EVENTS_PER_STEP):
            if remaining <= 0.0:
                break
            if not moving:
                delay = packed_breakaway_delay(theta, temps, target, packed, phases)
                if delay >= remaining:
                    _relax(temps, target, remaining)
                    remaining = 0.0
                    break
                _relax(temps, target, delay)
                remaining -= delay
                moving = True
                omega = 0.0
                direction = 1.0 if _drive_at_rest(theta, temps, packed, phases) > 0.0 else -1.0
                _next_edges(theta, direction, lit, phases, zone, edges)
                continue
            th1, om1 = _rk4(theta, omega, direction, temps, target, remaining, packed, phases, xs)
            first = 1.0
            which = -1  # tube whose edge comes first; n: the stop
            for i in range(n):
                if (th1 - edges[i]) * direction >= 0.0:
                    s = _hermite_root(theta, omega, th1, om1, remaining, edges[i])
                    if s < first or which == -1:
                        first = s
                        which = i
            if direction * om1 <= 0.0:
                s, _ = hermite_stop(theta, omega, th1, om1, remaining)
                if which == -1 or s < first:
                    first = s
                    which = n
            if which == -1:
                theta = th1
                omega = om1
                _relax(temps, target, remaining)
                remaining = 0.0
                break
            part = first * remaining
            if part > 0.0:
                th_p, om_p = _rk4(theta, omega, direction, temps, target, part, packed, phases, xs)
            else:
                th_p, om_p = theta, omega
            _relax(temps, target, part)
            remaining -= part
            if which == n:
                theta = th_p
                omega = 0.0
                moving = False
                if packed_breakaway_delay(theta, temps, target, packed, phases) == 0.0:  # reverses at once
                    moving = True
                    direction = 1.0 if _drive_at_rest(theta, temps, packed, phases) > 0.0 else -1.0
                    _next_edges(theta, direction, lit, phases, zone, edges)
            else:
                theta = edges[which]
                omega = om_p
                lit[which] = not lit[which]
                target[which] = t0_lit if lit[which] else 0.0
                span = zone if lit[which] else TWO_PI - zone
                edges[which] = theta + direction * span
        countdown -= 1
        if countdown == 0:
            countdown = sample_every
            if row < out.shape[0]:
                out[row, 0] = theta
                out[row, 1] = omega
                for i in range(n):
                    out[row, 2 + i] = temps[i]
                row += 1
    carry[C_THETA] = theta
    carry[C_OMEGA] = omega
    carry[C_MOVING] = 1.0 if moving else 0.0
    carry[C_DIRECTION] = direction
    return row


@njit(cache=True, nogil=True)
def advance_ensemble(packed: FloatArray, carry: FloatArray, temps: FloatArray, dt: float, n_steps: int) -> None:
    """:func:`advance` for each member m: ``packed[m]``, ``carry[m]``, ``temps[m]`` (no samples)."""
    out = np.empty((0, 2 + temps.shape[1]))
    for m in range(packed.shape[0]):
        advance(packed[m], carry[m], temps[m], dt, n_steps, n_steps + 1, out)
