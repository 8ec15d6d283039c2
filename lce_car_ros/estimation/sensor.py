"""The sensor model: an encoder with white noise, then quantisation.

A reading is y = q · round((θ + θ_off) / q + e), e ~ N(0, σ_c²) white, with q = 2π / counts the
resolution [rad] and σ = σ_c q the white noise [rad]. The fit treats y − θ_off − θ as white
Gaussian with variance σ² + q²/12 (the quantisation error is nearly uniform and white once
σ ≳ q/4, or once the wheel moves by more than q between samples), and estimates that
variance; the white part it reports is σ = √(max(0, s² − q²/12)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.errors import LceCarError

FloatArray = npt.NDArray[np.float64]


class SensorError(LceCarError):
    """An encoder that cannot exist."""


@dataclass(frozen=True)
class Encoder:
    """``counts`` per turn, white noise ``noise_counts`` [counts, 1σ], ``rate_hz``, zero at ``offset_rad``."""

    counts: int = 4096
    noise_counts: float = 0.5
    rate_hz: float = 100.0
    offset_rad: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.counts, bool) or not isinstance(self.counts, int) or not 1 <= self.counts <= 2**31:
            raise SensorError(f"counts: got {self.counts!r}; allowed: an integer from 1 to 2^31")
        if not (math.isfinite(self.noise_counts) and 0.0 <= self.noise_counts <= 1.0e6):
            raise SensorError(f"noise: got {self.noise_counts!r}; allowed: a number of counts in [0, 1e6]")
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 1.0e4):
            raise SensorError(f"rate: got {self.rate_hz!r}; allowed: a rate in Hz in (0, 1e4]")
        if not math.isfinite(self.offset_rad):
            raise SensorError(f"offset: got {self.offset_rad!r}; allowed: a finite angle in rad")

    @property
    def resolution_rad(self) -> float:
        return 2.0 * math.pi / self.counts

    @property
    def noise_rad(self) -> float:
        return self.noise_counts * self.resolution_rad

    def read(self, theta: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Readings of the true angles ``theta``."""
        q = self.resolution_rad
        noise = self.noise_counts * rng.standard_normal(np.shape(theta))
        counts = np.round((np.asarray(theta) + self.offset_rad) / q + noise)
        out: FloatArray = counts * q
        return out


def effective_variance(noise_rad: float, resolution_rad: float) -> float:
    """σ² + q²/12: the variance of one reading about the true angle."""
    return noise_rad**2 + resolution_rad**2 / 12.0


def white_noise(residual_rms: float, resolution_rad: float) -> float:
    """σ from the residuals' RMS, the quantisation's share removed."""
    return math.sqrt(max(0.0, residual_rms**2 - resolution_rad**2 / 12.0))


def inferred_resolution(theta: FloatArray, max_divisor: int = 4096) -> float:
    """The quantum q of readings that all lie on one lattice θ_0 + k q, else 0.

    A wheel that moves many counts between readings never shows q itself as a difference, so q
    is sought as the smallest positive difference divided by m = 1, 2, ... ``max_divisor``: the
    first m for which every reading lies within 1e-6 q of the lattice.
    """
    values = np.unique(np.asarray(theta, dtype=np.float64))
    if values.size < 3:
        return 0.0
    gaps = np.diff(values)
    smallest = float(gaps[gaps > 0].min())
    scale = max(1.0, float(np.abs(values).max()))
    offsets = values - values[0]
    for m in range(1, max_divisor + 1):
        q = smallest / m
        if q <= 1.0e-12 * scale:
            break
        k = offsets / q
        if float(np.abs(k - np.round(k)).max()) < 1.0e-6:
            return q
    return 0.0
