"""One cycle of the return map at compiled speed: the slide integrated in the wheel angle.

Between zone edges a sliding wheel's θ is monotone, so θ can be the independent variable:
y(θ) = (t, ω, W_drive, W_damping, W_rolling) with

    dt/dθ = 1/ω,  dω/dθ = ω̇/ω,  dW_drive/dθ = M_drive,  dW_damping/dθ = c_β ω,  dW_rolling/dθ = 2gδM·sgn ω,

where ω̇ is eq. (17), M_drive = Σ g cos(θ0/2 − θ − φ_i) x_i, c_β = β Σ (x_i + L0)², and every
temperature is the exact exponential of t from the segment's start (the zones are fixed
inside a segment). The next zone edge is a fixed end point in θ, so an adaptive Dormand–Prince
5(4) integration at rtol = atol = 1e-12 lands on it exactly: edges are located without any
root finding, as in the event-accurate ``reference`` solver. The method needs ω bounded away
from 0 (1/ω); when ω·sgn ω falls below ``omega_floor`` the kernel returns
:data:`STATUS_FALLBACK` and the caller integrates that cycle with the ``reference`` solver,
which handles stops and stiction.

Tested against the reference solver's return map (``test/core/test_cycle_kernel.py``).
"""

from __future__ import annotations

import math

import numpy as np

from lce_car_ros.core.jit import njit
from lce_car_ros.core.model import (
    P_DAMPING,
    P_GAIN,
    P_GRAVITY,
    P_INERTIA,
    P_LIMIT_TEMPERATURE,
    P_OFFSET,
    P_STICTION,
    P_ZONE_ANGLE,
    TWO_PI,
    FloatArray,
)

STATUS_SECTION = 0  # reached the next zone entry
STATUS_FALLBACK = 1  # ω came too close to 0: integrate this cycle with the reference solver
STATUS_NO_ENTRY = 2  # no zone entry within the edge budget
TOLERANCE = 1e-12  # rtol = atol of the adaptive steps, as the reference solver's
MAX_STEPS = 20_000  # accepted or rejected steps per segment before handing the cycle back
EDGE_TOLERANCE = 1e-10  # rad: zone edges closer than this are one edge (both solvers)


@njit(cache=True)
def _rates(theta: float, y: FloatArray, out: FloatArray, phases: FloatArray, target: FloatArray,
           start_temps: FloatArray, t_start: float, packed: FloatArray, direction: float) -> None:
    decay = math.exp(-(y[0] - t_start))
    gain = packed[P_GAIN]
    half = 0.5 * packed[P_ZONE_ANGLE]
    offset = packed[P_OFFSET]
    drive = 0.0
    spread = 0.0
    for i in range(phases.shape[0]):
        x = gain * (target[i] + (start_temps[i] - target[i]) * decay)
        drive += math.cos(half - theta - phases[i]) * x
        r = x + offset
        spread += r * r
    drive *= packed[P_GRAVITY]
    damp = packed[P_DAMPING] * spread
    omega = y[1]
    stiction = packed[P_STICTION] * direction
    inv = 1.0 / omega
    out[0] = inv
    out[1] = (drive - damp * omega - stiction) / packed[P_INERTIA] * inv
    out[2] = drive
    out[3] = damp * omega
    out[4] = stiction


@njit(cache=True)
def next_edge(theta: float, direction: float, zone: float, phases: FloatArray, hitting: np.ndarray) -> float:
    """The nearest zone edge strictly ahead of θ; ``hitting[i]``: how many of tube i's two edges
    it is (2 when they coincide, θ0 = 2π: the tube's zone then does not change)."""
    n = phases.shape[0]
    best = math.inf
    cands = np.empty(2 * n)
    for i in range(n):
        for k in range(2):
            base = (0.0 if k == 0 else zone) - phases[i]
            if direction > 0:
                b = base + TWO_PI * (math.floor((theta - base) / TWO_PI) + 1)
                if b - theta < EDGE_TOLERANCE:
                    b += TWO_PI
            else:
                b = base + TWO_PI * (math.ceil((theta - base) / TWO_PI) - 1)
                if theta - b < EDGE_TOLERANCE:
                    b -= TWO_PI
            cands[2 * i + k] = b
            best = min(best, direction * b)
    nearest = direction * best
    for i in range(n):
        hitting[i] = int(abs(cands[2 * i] - nearest) <= EDGE_TOLERANCE) + int(
            abs(cands[2 * i + 1] - nearest) <= EDGE_TOLERANCE)
    return nearest


@njit(cache=True)
def brake_bound(start_temps: FloatArray, target: FloatArray, packed: FloatArray) -> tuple[float, float]:
    """(D, c) with sgn ω · dω/dt ≥ −(D + c·|ω|) over a segment whose temperatures relax from
    ``start_temps`` to ``target``: |drive| ≤ g Σ max|x_i| and β Σ (x_i + L0)² is at most its larger
    end value (each x_i is monotone in t, (x + L0)² convex). The reference solver's bound too."""
    gain = packed[P_GAIN]
    offset = packed[P_OFFSET]
    drive = 0.0
    spread = 0.0
    for i in range(start_temps.shape[0]):
        a = gain * start_temps[i]
        b = gain * target[i]
        drive += max(abs(a), abs(b))
        spread += max((a + offset) ** 2, (b + offset) ** 2)
    inertia = packed[P_INERTIA]
    return (packed[P_GRAVITY] * drive + packed[P_STICTION]) / inertia, packed[P_DAMPING] * spread / inertia


# Dormand–Prince 5(4) coefficients.
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
_E = np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])


@njit(cache=True)
def _segment(theta: float, span: float, y0: FloatArray, y: FloatArray, phases: FloatArray,
             target: FloatArray, start_temps: FloatArray, t_start: float, packed: FloatArray, direction: float,
             omega_floor: float, drag: float, damp_rate: float) -> float:
    """Dormand–Prince 5(4) in θ over ``span`` from ``y0`` into ``y``, error per step within
    rtol = atol = :data:`TOLERANCE`, the last step ending on the edge exactly. Returns the slowest
    ω·sgn ω at the steps, or −1 when it fell below ``omega_floor`` or the step budget ran out.

    No step is longer than half of s²/(2(D + c s)), s = ω·sgn ω at its start, D = ``drag``,
    c = ``damp_rate`` (:func:`brake_bound`): since sgn ω · dω/dt ≥ −(D + c s), the wheel needs at
    least that angle to stop, so the exact solution cannot stop (and θ cannot turn) inside a step,
    whatever the step controller proposes."""
    k = np.empty((7, 5))
    yk = np.empty(5)
    for c in range(5):
        y[c] = y0[c]
    slowest = y[1] * direction
    done = 0.0
    total = abs(span)
    sense = 1.0 if span > 0 else -1.0
    h = min(total, 0.05)
    _rates(theta, y, k[0], phases, target, start_temps, t_start, packed, direction)
    for _ in range(MAX_STEPS):
        if done >= total:
            return float(slowest)
        speed = y[1] * direction
        h = min(h, 0.25 * speed * speed / (drag + damp_rate * speed))
        last = done + h >= total * (1.0 - 1e-15)
        step = total - done if last else h
        hs = sense * step
        th = theta + sense * done
        for stage in range(1, 7):
            for c in range(5):
                acc = 0.0
                for q in range(stage):
                    acc += _A[stage, q] * k[q, c]
                yk[c] = y[c] + hs * acc
            if yk[1] * direction < omega_floor:
                return -1.0
            _rates(th + _C[stage] * hs, yk, k[stage], phases, target, start_temps, t_start, packed, direction)
        err = 0.0
        for c in range(5):
            e = 0.0
            for q in range(7):
                e += _E[q] * k[q, c]
            scale = TOLERANCE + TOLERANCE * max(abs(y[c]), abs(yk[c]))
            err = max(err, abs(hs * e) / scale)
        if err <= 1.0:
            for c in range(5):
                y[c] = yk[c]
            k[0] = k[6]
            done = total if last else done + step
            slowest = min(slowest, y[1] * direction)
            h = step * min(5.0, 0.9 * err ** -0.2) if err > 0 else 5.0 * step
        else:
            h = step * max(0.2, 0.9 * err ** -0.2)
    return -1.0


def cycle_kernel(
    packed: FloatArray, theta: float, omega: float, temps_in: FloatArray, lit_in: np.ndarray, direction: float,
    omega_floor: float, max_edges: int,
) -> tuple[int, float, float, float, FloatArray, np.ndarray, FloatArray, float, float, float, int]:
    """:func:`cycle_kernel_jit`, compiled ahead of time where it was built
    (:mod:`lce_car_ros.core.solvers.compiled`), else numba's dispatcher. The arrays must be
    contiguous (float64 ``packed`` and ``temps_in``, bool ``lit_in``)."""
    from lce_car_ros.core.solvers.compiled import kernels  # noqa: PLC0415 - solvers' package imports this module

    result: tuple[int, float, float, float, FloatArray, np.ndarray, FloatArray, float, float, float, int] = (
        kernels().cycle_kernel(packed, theta, omega, temps_in, lit_in, direction, omega_floor, max_edges))
    return result


@njit(cache=True)
def cycle_kernel_jit(
    packed: FloatArray, theta: float, omega: float, temps_in: FloatArray, lit_in: np.ndarray, direction: float,
    omega_floor: float, max_edges: int,
) -> tuple[int, float, float, float, FloatArray, np.ndarray, FloatArray, float, float, float, int]:
    """Slide from (θ, ω, T, zones) at t = 0 to the next zone entry.

    Each segment (zone edge to zone edge) is one adaptive Dormand–Prince integration in θ.
    Returns (status, t, θ, ω, T (n,), zones (n,), works (3,) = drive, damping, rolling, min T,
    max T over the cycle's edges, the slowest ω·sgn ω over the steps, entering tube).
    """
    n = temps_in.shape[0]
    phases = np.empty(n)
    for i in range(n):
        phases[i] = TWO_PI * i / n
    temps = temps_in.copy()
    lit = lit_in.copy()
    zone = packed[P_ZONE_ANGLE]
    t = 0.0
    works = np.zeros(3)
    t_min = temps.min()
    t_max = temps.max()
    speed_min = omega * direction
    y0 = np.empty(5)
    fine = np.empty(5)
    target = np.empty(n)
    hitting = np.zeros(n, dtype=np.int64)
    for _ in range(max_edges):
        edge = next_edge(theta, direction, zone, phases, hitting)
        for i in range(n):
            target[i] = packed[P_LIMIT_TEMPERATURE] if lit[i] else 0.0
        start_temps = temps.copy()
        t_start = t
        span = edge - theta
        y0[0] = t
        y0[1] = omega
        y0[2] = works[0]
        y0[3] = works[1]
        y0[4] = works[2]
        drag, damp_rate = brake_bound(start_temps, target, packed)
        slow = _segment(theta, span, y0, fine, phases, target, start_temps, t_start, packed, direction, omega_floor,
                        drag, damp_rate)
        if slow < 0.0:
            return 1, t, theta, omega, temps, lit, works, t_min, t_max, speed_min, -1
        speed_min = min(speed_min, slow)
        theta = edge
        t = fine[0]
        omega = fine[1]
        works[0] = fine[2]
        works[1] = fine[3]
        works[2] = fine[4]
        decay = math.exp(-(t - t_start))
        for i in range(n):
            temps[i] = target[i] + (start_temps[i] - target[i]) * decay
            t_min = min(t_min, temps[i])
            t_max = max(t_max, temps[i])
        entering = -1
        for i in range(n):
            if hitting[i] % 2 == 1:
                lit[i] = not lit[i]
                if lit[i] and entering < 0:
                    entering = i
        if entering >= 0:
            return 0, t, theta, omega, temps, lit, works, t_min, t_max, speed_min, entering
    return 2, t, theta, omega, temps, lit, works, t_min, t_max, speed_min, -1
