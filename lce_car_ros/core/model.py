"""The model's equations (MODEL.md; paper eqs. 3, 6–7, 13–17), dimensionless throughout.

All functions are numba-compiled scalar kernels over a packed parameter vector so that the
solvers (fixed-step, event-accurate and batch) evaluate exactly the same arithmetic.

State: wheel angle θ [rad], angular velocity ω [1/τ], rope temperature rises T_i [T_e],
i = 0..n−1 for tube i at phase φ_i = 2π i / n.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.jit import njit
from lce_car_ros.core.schema import Parameters

FloatArray = npt.NDArray[np.float64]

TWO_PI = 2.0 * math.pi

# Layout of the packed parameter vector.
P_LIMIT_TEMPERATURE = 0
P_ZONE_ANGLE = 1
P_GAIN = 2  # k_l α / (k_s + k_l)
P_GRAVITY = 3
P_DAMPING = 4
P_OFFSET = 5
P_INERTIA = 6  # 3 M R²
P_STICTION = 7  # 2 g δ M
P_TUBES = 8
P_RADIUS = 9
PACKED_SIZE = 10


def pack(parameters: Parameters) -> FloatArray:
    """The packed parameter vector (shape ``(PACKED_SIZE,)``) the kernels read."""
    packed = np.empty(PACKED_SIZE)
    packed[P_LIMIT_TEMPERATURE] = parameters.limit_temperature
    packed[P_ZONE_ANGLE] = parameters.illumination_angle
    packed[P_GAIN] = parameters.displacement_gain
    packed[P_GRAVITY] = parameters.gravity
    packed[P_DAMPING] = parameters.damping
    packed[P_OFFSET] = parameters.ball_offset
    packed[P_INERTIA] = parameters.inertia
    packed[P_STICTION] = parameters.stiction_torque
    packed[P_TUBES] = parameters.tube_count
    packed[P_RADIUS] = parameters.wheel_radius
    return packed


@njit(cache=True)
def tube_phase(i: int, n: int) -> float:
    """φ_i = 2π i / n for 0-based tube index ``i``."""
    return TWO_PI * i / n


@njit(cache=True)
def zone_position(theta: float, phase: float) -> float:
    """ψ = mod(θ + φ, 2π) ∈ [0, 2π)."""
    psi = (theta + phase) % TWO_PI
    return psi if psi < TWO_PI else 0.0


@njit(cache=True)
def is_lit(theta: float, phase: float, zone_angle: float) -> bool:
    """The paper's rule: lit when 0 ≤ mod(θ + φ, 2π) ≤ θ0."""
    return zone_position(theta, phase) <= zone_angle


@njit(cache=True)
def gravity_torque(theta: float, displacement: FloatArray, packed: FloatArray) -> float:
    """Σ g cos(θ0/2 − θ − φ_i) x_i: the driving part of M_F (eq. 3)."""
    n = displacement.shape[0]
    half_zone = 0.5 * packed[P_ZONE_ANGLE]
    total = 0.0
    for i in range(n):
        total += math.cos(half_zone - theta - tube_phase(i, n)) * displacement[i]
    return float(packed[P_GRAVITY] * total)


@njit(cache=True)
def damping_coefficient(displacement: FloatArray, packed: FloatArray) -> float:
    """β Σ (x_i + L0)²: M_F's damping part is minus this times ω (eq. 3)."""
    total = 0.0
    for i in range(displacement.shape[0]):
        r = displacement[i] + packed[P_OFFSET]
        total += r * r
    return float(packed[P_DAMPING] * total)


@njit(cache=True)
def phased_gravity_torque(
    theta: float, displacement: FloatArray, phases: FloatArray, half_zone: float, gravity: float
) -> float:
    """:func:`gravity_torque` with φ_i (``phases``, from :func:`tube_phase`) and θ0/2 precomputed.

    The same operations in the same order, so the same result to the last bit.
    """
    total = 0.0
    for i in range(displacement.shape[0]):
        total += math.cos(half_zone - theta - phases[i]) * displacement[i]
    return float(gravity * total)


@njit(cache=True)
def sliding_rates(
    omega: float, direction: float, drive: float, damp: float, inertia: float, stiction: float
) -> tuple[float, float, float, float]:
    """d/dt of (ω, W_drive, W_damping, W_rolling) from the driving torque and damping coefficient.

    ``direction`` is sgn(ω) of the current sliding phase (±1); eq. (17):
    dω/dt = M_F / (3 M R²) − 2 g δ / (3 R²) · sgn(ω); ``inertia`` = 3 M R²,
    ``stiction`` = 2 g δ M.
    """
    return (
        (drive - damp * omega - stiction * direction) / inertia,
        drive * omega,
        damp * omega * omega,
        stiction * direction * omega,
    )


@njit(cache=True)
def wheel_rates(
    theta: float, omega: float, direction: float, displacement: FloatArray, packed: FloatArray, out: FloatArray
) -> None:
    """Write d/dt of (θ, ω, W_drive, W_damping, W_rolling) into ``out`` (shape (5,)).

    ``direction`` is sgn(ω) of the current sliding phase (±1); eq. (17):
    dω/dt = M_F / (3 M R²) − 2 g δ / (3 R²) · sgn(ω). The work integrals satisfy
    d/dt(3/2 M R² ω²) = W_drive' − W_damping' − W_rolling'.
    """
    drive = gravity_torque(theta, displacement, packed)
    damp = damping_coefficient(displacement, packed)
    out[0] = omega
    out[1], out[2], out[3], out[4] = sliding_rates(
        omega, direction, drive, damp, packed[P_INERTIA], packed[P_STICTION]
    )


def kinetic_energy(omega: FloatArray | float, parameters: Parameters) -> FloatArray | float:
    """E = 3/2 M R² ω², the energy whose balance eq. (17) expresses."""
    return 0.5 * parameters.inertia * np.square(omega)


def displacement(temperature: FloatArray | float, parameters: Parameters) -> FloatArray | float:
    """Ball displacement x_i = k_l α T_i / (k_s + k_l) (eq. 6), in L_i."""
    return parameters.displacement_gain * np.asarray(temperature)


def rope_length(temperature: FloatArray | float, parameters: Parameters) -> FloatArray | float:
    """Current LCE rope length L/L_i = 1 − x_i: the ball moves out by x_i as the rope shortens."""
    return 1.0 - parameters.displacement_gain * np.asarray(temperature)


def rope_tension(temperature: FloatArray | float, parameters: Parameters) -> FloatArray | float:
    """Rope tension F_l = k_s x_i (eq. 4–5: it balances the spring), in m L_i / τ²."""
    return parameters.spring_stiffness * parameters.displacement_gain * np.asarray(temperature)


@njit(cache=True)
def packed_breakaway_delay(theta: float, temperature: FloatArray, target: FloatArray, packed: FloatArray,
                           phases: FloatArray) -> float:
    """Time [τ] until a wheel at rest at ``theta`` breaks free, ``inf`` if it never does, 0 if it
    is free now; ``target`` is each T_i's relaxation target (T0 lit, 0 dark), shapes ``(n,)``.

    At rest, every T_i relaxes with rate 1 towards its target, so the driving torque is exactly
    A + B e^(−s); it breaks free when |A + B e^(−s)| exceeds 2 g δ M.
    """
    half_zone = 0.5 * packed[P_ZONE_ANGLE]
    a = 0.0
    b = 0.0
    for i in range(temperature.shape[0]):
        w = packed[P_GRAVITY] * packed[P_GAIN] * math.cos(half_zone - theta - phases[i])
        a += w * target[i]
        b += w * (temperature[i] - target[i])
    threshold = packed[P_STICTION]
    if abs(a + b) > threshold:
        return 0.0
    if abs(a) <= threshold or b == 0.0:
        return math.inf
    decay = (math.copysign(threshold, a) - a) / b  # e^(−s) at breakaway, in (0, 1)
    return -math.log(decay) if 0.0 < decay < 1.0 else math.inf


def breakaway_delay(
    theta: float, temperature: FloatArray, lit: npt.NDArray[np.bool_], parameters: Parameters
) -> float:
    """:func:`packed_breakaway_delay` with each tube's zone given by ``lit`` (shape ``(n,)``)."""
    n = temperature.shape[0]
    phases = TWO_PI * np.arange(n) / n
    target = np.where(lit, parameters.limit_temperature, 0.0)
    return float(packed_breakaway_delay(float(theta), np.ascontiguousarray(temperature, dtype=np.float64),
                                        target, pack(parameters), phases))


@njit(cache=True)
def hermite_stop(theta0: float, omega0: float, theta1: float, omega1: float, h: float) -> tuple[float, float]:
    """Where a step of length h from (θ0, ω0) to (θ1, ω1) stops: the fraction s ∈ [0, 1] at which
    the cubic Hermite θ(s) has zero slope, and θ there."""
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
