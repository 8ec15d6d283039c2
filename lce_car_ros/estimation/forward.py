"""The forward model: parameters and measurement times in, predicted wheel angle out.

Times are seconds on the measurements' clock from the first sample; the model's own time is
t / τ (``time_scale``), so τ may itself be freed. The run starts at the first sample from
the initial state of the parameters (``initial_angle``, ``initial_angular_velocity``) with
every rope at ambient temperature: a record is expected to begin when the light goes on.
The model is integrated by the event-accurate RK4 kernel of :mod:`.kernel` on a grid of
``dt`` τ and sampled every ``sample_every`` steps; θ between grid points is the cubic Hermite
of θ and ω = dθ/dt (h⁴ θ/384: below 1e-9 rad at the default spacing of 0.01 τ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.model import pack
from lce_car_ros.core.schema import Parameters
from lce_car_ros.estimation.kernel import C_DIRECTION, C_MOVING, C_OMEGA, C_THETA, CARRY_SIZE, advance

FloatArray = npt.NDArray[np.float64]

# τ. With every event located inside its step, RK4 at 0.01 τ is within 5e-9 rad of the same
# kernel at 2.5e-4 τ over 600 τ of the base case (6e-11 at 1e-3 τ, where the core rk4, which
# rounds events to the step grid, is 0.16 rad off the reference solver).
DEFAULT_DT = 1.0e-2
DEFAULT_SAMPLE_EVERY = 1


@dataclass(frozen=True)
class Prediction:
    """θ [rad] and ω [rad/s] at the measurement times, the rope temperatures [T_e] at them."""

    theta: FloatArray
    omega_rad_s: FloatArray
    temperature: FloatArray  # shape (N, n): linear interpolation on the grid


def initial_carry(parameters: Parameters) -> FloatArray:
    carry = np.zeros(CARRY_SIZE)
    carry[C_THETA] = parameters.initial_angle
    carry[C_OMEGA] = parameters.initial_angular_velocity
    carry[C_MOVING] = 1.0 if parameters.initial_angular_velocity != 0.0 else 0.0
    carry[C_DIRECTION] = 1.0 if parameters.initial_angular_velocity >= 0.0 else -1.0
    return carry


def grid(parameters: Parameters, t_end_tau: float, dt: float = DEFAULT_DT,
         sample_every: int = DEFAULT_SAMPLE_EVERY) -> tuple[FloatArray, FloatArray]:
    """(t [τ], rows θ, ω [1/τ], T_1..T_n) on the sample grid from 0 to at least ``t_end_tau``."""
    spacing = dt * sample_every
    rows = int(np.ceil(t_end_tau / spacing)) + 1
    out = np.empty((rows, 2 + parameters.tube_count))
    carry = initial_carry(parameters)
    temps = np.zeros(parameters.tube_count)
    out[0, 0] = carry[C_THETA]
    out[0, 1] = carry[C_OMEGA]
    out[0, 2:] = temps
    if rows > 1:
        advance(pack(parameters), carry, temps, dt, (rows - 1) * sample_every, sample_every, out[1:])
    times: FloatArray = np.arange(rows, dtype=np.float64) * float(spacing)
    return times, out


def predict(parameters: Parameters, t_s: FloatArray, dt: float = DEFAULT_DT,
            sample_every: int = DEFAULT_SAMPLE_EVERY) -> Prediction:
    """The model at times ``t_s`` (seconds since the first sample, ascending, from 0)."""
    tau = parameters.time_scale
    t = np.asarray(t_s, dtype=np.float64) / tau
    times, rows = grid(parameters, float(t[-1]) if t.size else 0.0, dt, sample_every)
    h = times[1] - times[0] if times.size > 1 else 1.0
    k = np.clip(np.floor(t / h).astype(np.int64), 0, max(times.size - 2, 0))
    if times.size == 1:
        theta = np.full(t.shape, rows[0, 0])
        return Prediction(theta, np.full(t.shape, rows[0, 1] / tau), np.repeat(rows[:1, 2:], t.size, axis=0))
    s = (t - times[k]) / h
    th0, th1 = rows[k, 0], rows[k + 1, 0]
    om0, om1 = rows[k, 1] * h, rows[k + 1, 1] * h
    s2 = s * s
    s3 = s2 * s
    theta = (2 * s3 - 3 * s2 + 1) * th0 + (s3 - 2 * s2 + s) * om0 + (-2 * s3 + 3 * s2) * th1 + (s3 - s2) * om1
    dtheta = ((6 * s2 - 6 * s) * th0 + (3 * s2 - 4 * s + 1) * om0
              + (-6 * s2 + 6 * s) * th1 + (3 * s2 - 2 * s) * om1) / h
    temps = rows[k, 2:] * (1 - s)[:, None] + rows[k + 1, 2:] * s[:, None]
    return Prediction(theta, dtheta / tau, temps)
