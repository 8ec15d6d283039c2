"""Profile-likelihood intervals for the quantities whose cost is not quadratic over their
Jacobian interval (the nearly flat L0–β valley of a short record).

For a quantity q (a fitted group, or a combination of fitted groups) the profile is
Δ(q) = [min over the other coordinates of Σ r² with q held] − Σ r̂², in units of the residual
variance. Its 95 % interval is where Δ ≤ χ²₁(0.95) = 3.84 (Wilks). q is held by slaving one
fitted coordinate j that enters it with exponent a_j ≠ 0: after the others move, z_j is set
by the fixed point z_j ← z_j (q*/q(z))^(1/a_j) (exact in one step for a monomial of the
groups, which every combination of :mod:`.identifiability` is when only mass_ratio, ball_offset,
damping, rolling_resistance, limit_temperature, gravity, wheel_radius and thermal_contraction
are fitted). Each side is searched in log q from the Jacobian's end: doubled until Δ exceeds
3.84, then located by regula falsi on √Δ (which is linear in q for a quadratic cost), at
most a factor e^:data:`MAX_LOG_STEP` from the estimate. Every minimisation is
Levenberg–Marquardt over the whole record, started from the last point moved along the
quadratic model's profile path: δt = C_t g (gᵀ C_t g)⁻¹ δ log q, in log coordinates for the
groups and linear ones for the nuisance state (C_t the Gauss–Newton covariance there, g the
exponents). Started from the last point alone, the minimiser does not travel the curved L0–β
valley (β L0² nearly fixed) and the profile comes out far too narrow (measured: Δ = 2055
instead of −0.02 at 7 % from the estimate); along the path, a log-linear valley is followed
exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from lce_car_ros.core.errors import ParameterError

FloatArray = npt.NDArray[np.float64]

CHI2_95 = 3.841458820694124  # χ²₁ 95 % quantile
MAX_EXPANSIONS = 8
MAX_REFINEMENTS = 5
ROOT_TOLERANCE = 0.02  # |√Δ − 1.96|
INNER_NFEV = 40
SLAVE_ITERATIONS = 20
Z95_LOG_FLOOR = 1.0e-6  # the first step in log q is never below this
MAX_LOG_STEP = 3.0  # the search ends at q̂ e^(±3): an interval wider is reported open there


@dataclass(frozen=True)
class ProfileInterval:
    """The 95 % profile interval; ``lo_open``/``hi_open``: the schema's range (or the search)
    ended before the profile reached 3.84, so the interval extends at least that far."""

    lo: float
    hi: float
    lo_open: bool
    hi_open: bool
    evaluations: int
    lowest_delta: float  # the lowest Δ met (below 0: the profile found a better fit than the optimum)


@dataclass(frozen=True)
class Quantity:
    """q(z) > 0 and its exponents ∂ log q / ∂ log z_i over the coordinates (0 for those it does not involve)."""

    name: str
    value: Callable[[FloatArray], float]
    exponents: FloatArray


class Profiler:
    """Profiles of quantities of a least-squares problem at its optimum ``z_hat``."""

    def __init__(self, residuals: Callable[[FloatArray], FloatArray], jacobian: Callable[[FloatArray], FloatArray],
                 z_hat: FloatArray, variance: float, covariance: FloatArray, log_coordinates: int) -> None:
        """``covariance``: the Gauss–Newton covariance at ``z_hat``; the first ``log_coordinates``
        coordinates are positive groups (moved in log along the path), the rest linear."""
        self.residuals = residuals
        self.jacobian = jacobian
        self.z_hat = z_hat
        self.variance = variance
        self.logs = (np.arange(z_hat.size) < log_coordinates) & (z_hat > 0)
        scale = np.where(self.logs, z_hat, 1.0)
        self.cov_t = covariance / np.outer(scale, scale)
        r = residuals(z_hat)
        self.cost_hat = float(r @ r)
        self.rows = r.size

    def interval(self, q: Quantity, stderr: float) -> ProfileInterval:
        q_hat = q.value(self.z_hat)
        candidates = [i for i in np.flatnonzero(q.exponents) if self.z_hat[i] > 0]
        if not candidates or q_hat <= 0 or not math.isfinite(stderr) or stderr <= 0:
            raise ValueError(f"{q.name}: cannot be profiled (value {q_hat!r}, stderr {stderr!r})")
        j = int(max(candidates, key=lambda i: abs(q.exponents[i])))
        step0 = max(Z95_LOG_FLOOR, 1.959963984540054 * stderr / q_hat)
        g = np.where(self.logs, q.exponents, 0.0)
        path = self.cov_t @ g
        curvature = float(g @ path)
        path = path / curvature if curvature > 0 else np.zeros_like(path)
        path[j] = 0.0  # z_j is set by the slave
        count = 0
        lowest = 0.0
        ends: list[tuple[float, bool]] = []
        for sign in (-1.0, 1.0):
            z = self.z_hat.copy()
            inside, outside = (0.0, 0.0), (math.inf, math.inf)  # (step in log q, Δ)
            step = min(step0, MAX_LOG_STEP)
            for _ in range(MAX_EXPANSIONS):
                delta, z_new = self._delta(q, j, q_hat * math.exp(sign * step), z, path)
                count += 1
                lowest = min(lowest, delta)
                if delta >= CHI2_95:
                    outside = (step, delta)
                    break
                inside, z = (step, delta), z_new if z_new is not None else z
                if step >= MAX_LOG_STEP:
                    break
                step = min(2.0 * step, MAX_LOG_STEP)
            open_end = not math.isfinite(outside[0])
            if not open_end:
                for _ in range(MAX_REFINEMENTS):
                    a, b = inside, outside
                    if math.isfinite(b[1]):
                        ra, rb = math.sqrt(max(a[1], 0.0)), math.sqrt(b[1])
                        frac = (math.sqrt(CHI2_95) - ra) / (rb - ra) if rb > ra else 0.5
                        frac = min(0.9, max(0.1, frac))
                    else:
                        frac = 0.5  # past the schema's range: bisect
                    trial = a[0] + frac * (b[0] - a[0])
                    delta, z_new = self._delta(q, j, q_hat * math.exp(sign * trial), z, path)
                    count += 1
                    lowest = min(lowest, delta)
                    if delta >= CHI2_95:
                        outside = (trial, delta)
                    else:
                        inside, z = (trial, delta), z_new if z_new is not None else z
                    if math.isfinite(delta) and abs(math.sqrt(max(delta, 0.0)) - math.sqrt(CHI2_95)) < ROOT_TOLERANCE:
                        break
                if not math.isfinite(outside[1]):
                    open_end = True
                a, b = inside, outside
                if math.isfinite(b[1]) and b[1] > a[1]:
                    ra, rb = math.sqrt(max(a[1], 0.0)), math.sqrt(b[1])
                    final = a[0] + (math.sqrt(CHI2_95) - ra) / (rb - ra) * (b[0] - a[0])
                else:
                    final = a[0]
            else:
                final = inside[0]
            ends.append((q_hat * math.exp(sign * final), open_end))
        (lo, lo_open), (hi, hi_open) = ends
        return ProfileInterval(lo, hi, lo_open, hi_open, count, lowest)

    def _delta(self, q: Quantity, j: int, target: float, previous: FloatArray, path: FloatArray
               ) -> tuple[float, FloatArray | None]:
        """Δ at q = ``target`` (inf where the schema refuses the parameters), and the minimiser,
        started from ``previous`` moved along ``path``."""
        others = np.array([i for i in range(previous.size) if i != j])
        shift = path * (math.log(target) - math.log(q.value(previous)))
        start = previous.copy()
        start[self.logs] *= np.exp(shift[self.logs])
        start[~self.logs] += shift[~self.logs]

        def full(x: FloatArray) -> FloatArray:
            z = start.copy()
            z[others] = x
            return self._slave(q, j, target, z)

        def fun(x: FloatArray) -> FloatArray:
            try:
                return self.residuals(full(x))
            except (ParameterError, ValueError, OverflowError):
                return np.full(self.rows, 1.0e3)

        def jac(x: FloatArray) -> FloatArray:
            try:
                z = full(x)
                jz = self.jacobian(z)
            except (ParameterError, ValueError, OverflowError):
                return np.zeros((self.rows, others.size))
            # z_j = z_j(x): ∂z_j/∂z_i = −(a_i / a_j) z_j / z_i
            dj = np.zeros(others.size)
            for k, i in enumerate(others):
                if q.exponents[i] != 0.0 and z[i] != 0.0:
                    dj[k] = -q.exponents[i] / q.exponents[j] * z[j] / z[i]
            out: FloatArray = jz[:, others] + np.outer(jz[:, j], dj)
            return out

        try:
            z0 = full(start[others])
            self.residuals(z0)
        except (ParameterError, ValueError, OverflowError):
            return math.inf, None
        found = least_squares(fun, start[others], jac=jac, method="lm", x_scale="jac", max_nfev=INNER_NFEV,
                              ftol=1e-10, xtol=1e-10, gtol=1e-10)
        try:
            z = full(np.asarray(found.x))
            r = self.residuals(z)
        except (ParameterError, ValueError, OverflowError):
            return math.inf, None
        return (float(r @ r) - self.cost_hat) / self.variance, z

    @staticmethod
    def _slave(q: Quantity, j: int, target: float, z: FloatArray) -> FloatArray:
        for _ in range(SLAVE_ITERATIONS):
            now = q.value(z)
            if not (now > 0 and math.isfinite(now)):
                raise ValueError(f"{q.name} = {now!r}")
            ratio = target / now
            if abs(ratio - 1.0) < 1e-13:
                break
            z[j] *= ratio ** (1.0 / q.exponents[j])
        return z
