"""Step-size limits of the explicit fixed-step scheme.

RK4 is stable for dt·λ ≤ 2.785 on the negative real axis and dt·Ω ≤ 2.828 on the imaginary
axis. The wheel's fastest decay is the damping rate λ = β Σ (x_i + L0)² / (3 M R²) and its
fastest swing the pendulum frequency Ω = sqrt(g Σ x_i / (3 M R²)), both largest when every
ball is fully out (x_i = k_l α T0 / (k_s + k_l)). A step is accepted while dt·max(λ, Ω) ≤
``STABLE_STEP_PRODUCT``, which leaves a margin below both limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lce_car_ros.core.errors import SolverError
from lce_car_ros.core.schema import Parameters

STABLE_STEP_PRODUCT = 2.0


@dataclass(frozen=True)
class StiffnessBound:
    """The wheel's fastest rates [1/τ] and the largest stable step [τ]."""

    damping_rate: float
    swing_frequency: float

    @property
    def fastest(self) -> float:
        return max(self.damping_rate, self.swing_frequency)

    @property
    def largest_step(self) -> float:
        return math.inf if self.fastest == 0.0 else STABLE_STEP_PRODUCT / self.fastest


def stiffness(parameters: Parameters) -> StiffnessBound:
    n = parameters.tube_count
    x_max = parameters.displacement_gain * parameters.limit_temperature
    inertia = parameters.inertia
    damping = parameters.damping * n * (x_max + parameters.ball_offset) ** 2 / inertia
    swing = math.sqrt(parameters.gravity * n * x_max / inertia)
    return StiffnessBound(damping, swing)


def check_step(parameters: Parameters, dt: float, method: str = "rk4") -> None:
    """Raise :class:`SolverError` when ``dt`` is too large for a stable fixed-step run."""
    bound = stiffness(parameters)
    if dt > bound.largest_step:
        raise SolverError(
            f"{method}: dt = {dt!r} is unstable for these parameters (damping rate "
            f"β Σ(x+L0)²/(3MR²) = {bound.damping_rate:.4g}/τ, swing frequency {bound.swing_frequency:.4g}/τ); "
            f"allowed: dt ≤ {bound.largest_step:.3g}, or use the reference method"
        )
