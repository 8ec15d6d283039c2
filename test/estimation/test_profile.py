"""Profile-likelihood intervals against a problem whose profile is known in closed form."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from lce_car_ros.estimation.profile import CHI2_95, Profiler, Quantity
from lce_car_ros.estimation.uncertainty import Z95, gauss_newton

FloatArray = npt.NDArray[np.float64]

N = 400
T = np.linspace(-1.0, 1.0, N)  # Σ t = 0: the slope c and the level q² are orthogonal
HALF_WIDTH = 0.5  # 1.96 σ / √N of the level
Y_BAR = 1.0


def _problem() -> tuple[FloatArray, float]:
    rng = np.random.default_rng(1)
    e = rng.standard_normal(N)
    e -= e.mean()  # the level's estimate is exactly Y_BAR
    e -= T * (T @ e) / (T @ T)
    noise = e / math.sqrt(float(e @ e) / N) * HALF_WIDTH / Z95 * math.sqrt(N)  # σ = √N × 0.5 / 1.96
    y: FloatArray = Y_BAR + 0.3 * T + noise
    return y, float(noise @ noise) / N


def test_profile_of_a_square_root_is_exact_and_not_the_jacobians() -> None:
    """r = y − q² − c t: Δ(q) = N (ȳ − q²)² / σ², so the interval is √(ȳ ∓ 1.96 σ/√N) exactly,
    [0.7071, 1.2247]; the Jacobian's symmetric one is 1 ± 0.25."""
    y, variance = _problem()
    sd = math.sqrt(variance)

    def residuals(z: FloatArray) -> FloatArray:
        out: FloatArray = y - z[0] ** 2 - z[1] * T
        return out

    def jacobian(z: FloatArray) -> FloatArray:
        return np.column_stack([-2.0 * z[0] * np.ones(N), -T])

    z_hat = np.array([math.sqrt(Y_BAR), 0.3])
    cov = gauss_newton(jacobian(z_hat), variance)
    profiler = Profiler(residuals, jacobian, z_hat, variance, cov.matrix, 1)
    q = Quantity("q", lambda z: float(z[0]), np.array([1.0, 0.0]))
    found = profiler.interval(q, float(cov.stderr[0]))
    half = Z95 * sd / math.sqrt(N)
    assert abs(half - HALF_WIDTH) < 1e-9
    lo, hi = math.sqrt(Y_BAR - half), math.sqrt(Y_BAR + half)
    assert abs(found.lo - lo) < 2e-3 and abs(found.hi - hi) < 2e-3
    assert not found.lo_open and not found.hi_open
    assert abs(Z95 * cov.stderr[0] - 0.25) < 1e-6  # the Jacobian's: [0.75, 1.25]
    assert abs(found.lo - 0.75) > 0.04
    for end in (found.lo, found.hi):  # Δ at each end is 3.84
        delta = N * (Y_BAR - end**2) ** 2 / variance
        assert abs(delta - CHI2_95) < 0.05 * CHI2_95


def test_a_flat_direction_is_reported_open() -> None:
    """r = y − a b − ε (a + b) with ε tiny: along a b = const the cost barely rises, so the
    interval for a runs to the search's end and says so."""
    rng = np.random.default_rng(2)
    y: FloatArray = 2.0 + 0.01 * rng.standard_normal(N)
    eps = 1e-6

    def residuals(z: FloatArray) -> FloatArray:
        out: FloatArray = y - z[0] * z[1] - eps * (z[0] + z[1])
        return out

    def jacobian(z: FloatArray) -> FloatArray:
        return np.column_stack([-(z[1] + eps) * np.ones(N), -(z[0] + eps) * np.ones(N)])

    z_hat = np.asarray(least_squares(residuals, np.array([1.0, 2.0]), jac=jacobian, method="lm").x)
    r = residuals(z_hat)
    variance = float(r @ r) / (N - 2)
    cov = gauss_newton(jacobian(z_hat), variance)
    profiler = Profiler(residuals, jacobian, z_hat, variance, cov.matrix, 2)
    found = profiler.interval(Quantity("a", lambda z: float(z[0]), np.array([1.0, 0.0])), float(cov.stderr[0]))
    assert found.lo_open and found.hi_open
    assert found.lo < z_hat[0] / 10 and found.hi > z_hat[0] * 10
