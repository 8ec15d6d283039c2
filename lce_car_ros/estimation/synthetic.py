"""Synthetic records: what an encoder on a car with known parameters would have measured
(for tests, the benchmark and the docs; the fit never sees the parameters)."""

from __future__ import annotations

import math

import numpy as np

from lce_car_ros.core.model import pack
from lce_car_ros.core.schema import Parameters
from lce_car_ros.estimation.filter import EnsembleFilter
from lce_car_ros.estimation.forward import initial_carry, predict
from lce_car_ros.estimation.kernel import C_OMEGA, C_THETA, advance
from lce_car_ros.estimation.measured import Measurement, checked
from lce_car_ros.estimation.sensor import Encoder

TRUTH_DT = 2.5e-4  # τ: finer than the fit's 1e-3, so that the fit does not meet its own discretisation


def record(truth: Parameters, encoder: Encoder, duration_s: float, seed: int, start_s: float = 0.0,
           dt: float = TRUTH_DT) -> Measurement:
    """Readings at ``encoder.rate_hz`` over ``duration_s`` of a car started at the first reading."""
    n = round(duration_s * encoder.rate_hz) + 1
    t = np.arange(n) / encoder.rate_hz
    every = max(1, round(0.01 / dt))
    theta = predict(truth, t, dt=dt, sample_every=every).theta
    readings = encoder.read(theta, np.random.default_rng(seed))
    return checked(t + start_s, readings, f"synthetic(seed={seed})")


class EncoderCar:
    """A car read by an encoder, one reading at a time; its parameters may change between readings
    (the stand-in car node's model, ROS-free). ``truth()`` gives the hidden state after the last reading."""

    def __init__(self, parameters: Parameters, encoder: Encoder, seed: int = 0, dt: float = TRUTH_DT) -> None:
        self.parameters = parameters
        self.encoder = encoder
        self.rng = np.random.default_rng(seed)
        self.dt = dt
        self.carry = initial_carry(parameters)
        self.temps = np.zeros(parameters.tube_count)
        self.packed = pack(parameters)
        self.k = 0
        self._out = np.empty((1, 2 + parameters.tube_count))

    def set_parameters(self, parameters: Parameters) -> None:
        self.parameters = parameters
        self.packed = pack(parameters)

    @property
    def t_s(self) -> float:
        """Sensor time of the next reading."""
        return self.k / self.encoder.rate_hz

    def read(self) -> tuple[float, float]:
        """(t [s], reading [rad]) of the next reading; the car advances by one interval first (not before the first)."""
        if self.k > 0:
            span = 1.0 / self.encoder.rate_hz / self.parameters.time_scale
            steps = max(1, math.ceil(span / self.dt))
            advance(self.packed, self.carry, self.temps, span / steps, steps, steps + 1, self._out)
        t = self.t_s
        reading = float(self.encoder.read(np.array([self.carry[C_THETA]]), self.rng)[0])
        self.k += 1
        return t, reading

    def truth(self) -> dict[str, float]:
        out = {"theta_rad": float(self.carry[C_THETA]),
               "omega_rad_s": float(self.carry[C_OMEGA]) / self.parameters.time_scale}
        for i, temperature in enumerate(self.temps):
            out[f"temperature_{i + 1}"] = float(temperature)
        return out


def tracker_after_lead(car: EncoderCar, noise_rad: float, free: tuple[str, ...] = (),
                       lead_readings: int = 199) -> EnsembleFilter:
    """An ensemble filter on ``car``'s parameters, started after ``lead_readings`` readings it never
    sees (the car runs ahead of the tracker) at the next two: from the second, with ω guessed from
    both (rad/s → 1/τ). ``noise_rad``: the reading noise the filter assumes, rad."""
    for _ in range(lead_readings):
        car.read()
    t0, y0 = car.read()
    t1, y1 = car.read()
    p = car.parameters
    return EnsembleFilter(p, y1, t1, noise_rad=noise_rad, free=free, omega_guess=(y1 - y0) / (t1 - t0) * p.time_scale)
