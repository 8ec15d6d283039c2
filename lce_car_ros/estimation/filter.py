"""An ensemble Kalman filter for the hybrid stick-slip model, and its innovation monitor.

State of each member: θ [rad], ω [1/τ], the rope temperatures T_1..T_n [T_e], the sliding flag
and direction, and optionally freed groups (a random walk). Each member is propagated through
the exact hybrid model (:func:`~lce_car_ros.estimation.kernel.advance_ensemble`: zone crossings,
stops, stiction and breakaway inside the step), so the ensemble carries the non-Gaussian,
switching part of the dynamics that a linearised filter cannot. The update is the stochastic
EnKF with perturbed observations for the scalar measurement y = θ + θ_off + noise.

The filter's time is seconds on the measurements' clock; the model's is t / τ.

Departure test (:class:`InnovationMonitor`): the normalised innovation squared ν²/S of each
update is χ²(1) while the car behaves like the model; over a window of W updates their sum is
χ²(W); their sum over √W is N(0, 1). WARN when the smaller tail probability (doubled) falls
below :data:`WARN_P`, ERROR below :data:`ERROR_P`; back to OK once it is above :data:`RECOVER_P`.

A wheel at rest (zero-velocity update): the EnKF cannot move a member between the hybrid
model's discrete states (sliding, stuck), so a model that keeps driving the wheel (the light
went off and the model does not know it) would keep its members sliding while the update pulls
their θ back to a wheel that no longer turns, and the tracked ω would hover above 0. So after
each update the last :data:`REST_WINDOW` readings are tested for a wheel at rest: their spread
about their mean, Σ(y − ȳ)² / σ², is χ²(W − 1) for a still wheel; when it is below that
distribution's upper :data:`REST_P` tail (the readings move by no more than the noise: a wheel
turning at 5 mrad/s or more fails it at 100 Hz with a 4096-count encoder), every member is set
at rest (ω = 0, stuck). A member the model drives hard enough breaks away again at the next
step (the kernel's stiction rule), so the innovations still show the departure.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import stats

from lce_car_ros.core.model import P_GAIN, P_LIMIT_TEMPERATURE, P_STICTION, pack
from lce_car_ros.core.schema import Parameters, spec
from lce_car_ros.estimation.forward import initial_carry
from lce_car_ros.estimation.kernel import C_DIRECTION, C_MOVING, C_OMEGA, C_THETA, advance, advance_ensemble

FloatArray = npt.NDArray[np.float64]

DEFAULT_MEMBERS = 64
MODEL_DT = 0.01  # τ
WARN_P = 1.0e-5
ERROR_P = 1.0e-9
RECOVER_P = 1.0e-2
DEFAULT_WINDOW = 50
TEMPERATURE_DIFFUSION = 1e-5  # T_e² per τ: process noise of each rope temperature
OMEGA_DIFFUSION = 1.0e-6  # (1/τ)² per τ
PARAMETER_DIFFUSION = 1.0e-5  # relative² per τ for a freed group
PREDICTION_HORIZON_TAU = 50.0
FORECAST_DT = 0.05  # τ: the forecast's step (event-accurate RK4: ~1e-6 rad over 50 τ)
REST_WINDOW = 50  # readings tested for a wheel at rest
REST_P = 1.0e-3  # a spread below χ²(W − 1)'s upper 1e-3 tail is a wheel at rest


@dataclass(frozen=True)
class Alarm:
    t_s: float
    level: str
    message: str


@dataclass
class InnovationMonitor:
    """Two tests over the last ``window`` normalised innovations z = ν / √S: their squares sum to
    χ²(W) (the size of the innovations), and their sum over √W is N(0, 1) (their bias: a car
    that slowly departs is followed by the filter with small innovations of one sign). The
    p-value is the smaller of the two, doubled (Bonferroni)."""

    window: int = DEFAULT_WINDOW
    z: deque[float] = field(default_factory=deque)
    level: str = "OK"
    p_value: float = 1.0
    departure: str = ""

    def add(self, nu: float, s: float) -> str:
        self.z.append(nu / math.sqrt(s))
        if len(self.z) > self.window:
            self.z.popleft()
        if len(self.z) < self.window:
            self.level, self.p_value = "OK", 1.0
            return self.level
        values = np.fromiter(self.z, dtype=np.float64)
        p_size = float(stats.chi2.sf(float(values @ values), self.window))
        bias = float(values.sum()) / math.sqrt(self.window)
        p_bias = float(2.0 * stats.norm.sf(abs(bias)))
        self.p_value = min(1.0, 2.0 * min(p_size, p_bias))
        self.departure = "size" if p_size <= p_bias else "bias"
        level = "ERROR" if self.p_value < ERROR_P else "WARN" if self.p_value < WARN_P else "OK"
        if level == "OK" and self.level != "OK" and self.p_value < RECOVER_P:
            level = "WARN"  # hysteresis: back to OK only once the window is plainly consistent again
        self.level = level
        return self.level

    @property
    def mean_nis(self) -> float:
        return float(np.mean(np.square(self.z))) if self.z else 0.0

    @property
    def mean_z(self) -> float:
        return float(np.mean(self.z)) if self.z else 0.0


@dataclass(frozen=True)
class Forecast:
    mean_speed_m_s: float  # v̄ over the horizon
    horizon_s: float
    time_to_stop_s: float  # inf when it keeps rolling


class EnsembleFilter:
    """EnKF over θ, ω, T_i (and ``free`` groups) for a car with parameters ``base``."""

    def __init__(self, base: Parameters, first_reading: float, first_t_s: float, *, offset_rad: float = 0.0,
                 noise_rad: float, free: Sequence[str] = (), members: int = DEFAULT_MEMBERS, seed: int = 0,
                 omega_guess: float = 0.0) -> None:
        self.base = base
        self.free = tuple(free)
        for name in self.free:
            spec(name)
        self.n = base.tube_count
        self.m = members
        self.offset = offset_rad
        self.r = noise_rad**2
        self.rng = np.random.default_rng(seed)
        self.t_s = first_t_s
        self.tau = base.time_scale
        carry = initial_carry(base)
        self.carry = np.repeat(carry[None, :], members, axis=0)
        self.carry[:, C_THETA] = first_reading - offset_rad + math.sqrt(self.r) * self.rng.standard_normal(members)
        self.carry[:, C_OMEGA] = omega_guess * (1.0 + 0.2 * self.rng.standard_normal(members))
        self.carry[:, C_MOVING] = 1.0
        self.carry[:, C_DIRECTION] = np.where(self.carry[:, C_OMEGA] >= 0.0, 1.0, -1.0)
        self.temps = self.rng.uniform(0.0, max(base.limit_temperature, 1e-3), (members, self.n))
        self.params = np.array([[getattr(base, f) for f in self.free]] * members, dtype=np.float64).reshape(
            members, len(self.free))
        if self.free:
            self.params *= 1.0 + 0.1 * self.rng.standard_normal(self.params.shape)
        self.packed = np.repeat(pack(base)[None, :], members, axis=0)
        self._repack()
        self._recent: deque[float] = deque(maxlen=REST_WINDOW)
        self.at_rest = False  # the last readings show a wheel at rest (every member was set at rest)
        self._rest_threshold = float(stats.chi2.isf(REST_P, REST_WINDOW - 1))

    # -- parameters of each member
    def _repack(self) -> None:
        for m in range(self.m):
            if self.free:
                values = {f: float(v) for f, v in zip(self.free, self.params[m], strict=True)}
                self.packed[m] = pack(_clamped(self.base, values))

    def set_base(self, base: Parameters) -> None:
        self.base = base
        self.packed[:] = pack(base)[None, :]
        self._repack()

    # -- the two steps
    def predict_to(self, t_s: float) -> None:
        span = (t_s - self.t_s) / self.tau
        if span <= 0.0:
            return
        steps = max(1, math.ceil(span / MODEL_DT - 1e-9))
        advance_ensemble(self.packed, self.carry, self.temps, span / steps, steps)
        moving = self.carry[:, C_MOVING] != 0.0
        self.carry[moving, C_OMEGA] += math.sqrt(OMEGA_DIFFUSION * span) * self.rng.standard_normal(int(moving.sum()))
        self.temps += math.sqrt(TEMPERATURE_DIFFUSION * span) * self.rng.standard_normal(self.temps.shape)
        np.clip(self.temps, 0.0, None, out=self.temps)
        if self.free:
            self.params *= 1.0 + math.sqrt(PARAMETER_DIFFUSION * span) * self.rng.standard_normal(self.params.shape)
            self._repack()
        self.t_s = t_s

    def update(self, reading: float) -> tuple[float, float]:
        """Assimilate one reading; returns the innovation ν [rad] and its variance S [rad²]."""
        hx = self.carry[:, C_THETA] + self.offset
        mean_hx = float(hx.mean())
        d_hx = hx - mean_hx
        s = float(d_hx @ d_hx) / (self.m - 1) + self.r
        nu = reading - mean_hx
        states = self._states()
        anomalies = states - states.mean(axis=0)
        gain = (anomalies.T @ d_hx) / (self.m - 1) / s
        perturbed = reading + math.sqrt(self.r) * self.rng.standard_normal(self.m)
        states += np.outer(perturbed - hx, gain)
        self._set_states(states)
        self._recent.append(reading)
        self.at_rest = self._still()
        if self.at_rest:
            self.carry[:, C_OMEGA] = 0.0
            self.carry[:, C_MOVING] = 0.0
        return nu, s

    def _still(self) -> bool:
        """The last :data:`REST_WINDOW` readings spread by no more than the noise."""
        if len(self._recent) < REST_WINDOW:
            return False
        y = np.fromiter(self._recent, dtype=np.float64)
        d = y - y.mean()
        return float(d @ d) / self.r <= self._rest_threshold

    def _states(self) -> FloatArray:
        return np.column_stack([self.carry[:, C_THETA], self.carry[:, C_OMEGA], self.temps, self.params])

    def _set_states(self, x: FloatArray) -> None:
        self.carry[:, C_THETA] = x[:, 0]
        omega = x[:, 1]
        moving = self.carry[:, C_MOVING] != 0.0
        # a member at rest stays at rest (stiction); a moving one keeps its direction of motion
        direction = self.carry[:, C_DIRECTION]
        self.carry[:, C_OMEGA] = np.where(moving, np.where(omega * direction > 0.0, omega, 1e-9 * direction), 0.0)
        self.temps[:] = np.clip(x[:, 2:2 + self.n], 0.0, None)
        if self.free:
            self.params[:] = np.abs(x[:, 2 + self.n:])
            self._repack()

    # -- what the filter knows
    def mean_and_variance(self) -> tuple[FloatArray, FloatArray]:
        x = self._states()
        return x.mean(axis=0), x.var(axis=0, ddof=1)

    def estimates(self) -> dict[str, tuple[float, float]]:
        """name → (mean, standard deviation) of θ [rad], ω [rad/s], each rope's T [T_e] and the freed groups.

        The deviations of ω and T include the process noise of one model step: an ensemble whose
        members all stuck has no spread in ω, yet ω is not known to better than that."""
        mean, var = self.mean_and_variance()
        omega_var = var[1] + OMEGA_DIFFUSION * MODEL_DT
        out = {"theta_rad": (float(mean[0]), math.sqrt(var[0])),
               "omega_rad_s": (float(mean[1]) / self.tau, math.sqrt(omega_var) / self.tau)}
        for i in range(self.n):
            out[f"temperature_{i + 1}"] = (float(mean[2 + i]), math.sqrt(var[2 + i] + TEMPERATURE_DIFFUSION * MODEL_DT))
        for j, name in enumerate(self.free):
            out[name] = (float(mean[2 + self.n + j]), math.sqrt(var[2 + self.n + j]))
        return out

    def forecast(self, horizon_tau: float = PREDICTION_HORIZON_TAU) -> Forecast:
        """v̄ and the time to a lasting stop over ``horizon_tau`` from the ensemble mean."""
        mean, _ = self.mean_and_variance()
        carry = np.array([mean[0], mean[1], 1.0, 1.0 if mean[1] >= 0 else -1.0])
        temps = mean[2:2 + self.n].copy()
        packed = self.packed.mean(axis=0)
        packed[P_STICTION] = self.packed[:, P_STICTION].mean()
        steps = max(1, round(horizon_tau / FORECAST_DT))
        out = np.empty((steps, 2 + self.n))
        advance(packed, carry, temps, horizon_tau / steps, steps, 1, out)
        speed = (out[-1, 0] - mean[0]) / horizon_tau * self.base.wheel_radius
        stopped = bool(carry[C_MOVING] == 0.0)
        if stopped:
            moving_rows = np.flatnonzero(out[:, 1] != 0.0)
            last = int(moving_rows[-1]) + 1 if moving_rows.size else 0
            time_to_stop = last * horizon_tau / steps * self.tau
        else:
            time_to_stop = math.inf
        return Forecast(speed * self.base.length_scale / self.tau, horizon_tau * self.tau, time_to_stop)

    @property
    def x_max_lit(self) -> float:
        return float(self.packed[:, P_GAIN].mean() * self.packed[:, P_LIMIT_TEMPERATURE].mean())


def _clamped(base: Parameters, values: dict[str, float]) -> Parameters:
    safe = {}
    for name, value in values.items():
        allowed = spec(name).allowed
        low = allowed.low + (1e-9 if allowed.low_open else 0.0)
        high = allowed.high - (1e-9 if allowed.high_open else 0.0)
        safe[name] = min(max(value, low), high)
    try:
        return Parameters.from_mapping(safe, base=base)
    except ValueError:
        return base
