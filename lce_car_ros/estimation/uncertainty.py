"""Uncertainty at the optimum: the Gauss–Newton covariance s² (JᵀJ)⁻¹ of the weighted residuals,
standard errors, 95 % intervals and the correlation matrix, and the delta method for functions
of the estimates.

The intervals are the asymptotic ones (estimate ± 1.96 se). They are trusted where the cost is
quadratic over the interval: :func:`curvature_ratio` compares the rise of the cost actually
measured at +1.96 se along one coordinate with the quadratic model's prediction (1 when exact).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

Z95 = 1.959963984540054


@dataclass(frozen=True)
class Estimate:
    """``interval``: "jacobian" (estimate ± 1.96 se) or "profile" (the profile likelihood's
    interval ``profile_ci95``; ``open_ends``: the sides on which the search reached the schema's
    range or its limit before the profile rose by 3.84, so the interval extends at least there)."""

    value: float
    stderr: float
    interval: str = "jacobian"
    profile_ci95: tuple[float, float] | None = None
    open_ends: tuple[str, ...] = ()

    @property
    def ci95(self) -> tuple[float, float]:
        if self.profile_ci95 is not None:
            return self.profile_ci95
        return (self.value - Z95 * self.stderr, self.value + Z95 * self.stderr)

    def as_json(self) -> dict[str, object]:
        lo, hi = self.ci95
        out: dict[str, object] = {"value": self.value, "stderr": self.stderr, "ci95": [lo, hi],
                                  "interval_method": self.interval}
        if self.open_ends:
            out["ci95_open"] = list(self.open_ends)
        return out


@dataclass(frozen=True)
class Covariance:
    matrix: FloatArray
    condition: float

    @property
    def stderr(self) -> FloatArray:
        out: FloatArray = np.sqrt(np.clip(np.diag(self.matrix), 0.0, None))
        return out

    @property
    def correlation(self) -> FloatArray:
        se = self.stderr
        scale = np.outer(se, se)
        with np.errstate(invalid="ignore", divide="ignore"):
            out: FloatArray = np.where(scale > 0, self.matrix / scale, 0.0)
        return out

    def of_function(self, gradient: FloatArray) -> float:
        """Standard error of f(estimates) with ∂f/∂estimates = ``gradient``."""
        return float(np.sqrt(max(0.0, float(gradient @ self.matrix @ gradient))))


def gauss_newton(jacobian: FloatArray, variance: float) -> Covariance:
    """Covariance of the estimates from the Jacobian of the residuals [rad per unit] and their variance."""
    _, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    condition = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    inv = np.where(s > 0, 1.0 / np.where(s > 0, s, 1.0) ** 2, np.inf)
    matrix = (vt.T * inv) @ vt * variance
    return Covariance(matrix, condition)


def curvature_ratio(jacobian: FloatArray, variance: float, step: float, j: int, rise: float) -> float:
    """Measured cost rise ``rise`` (Σ r² / variance) at ``step`` along coordinate ``j``, over the
    quadratic model's (J_j · J_j) step² / variance."""
    predicted = float(jacobian[:, j] @ jacobian[:, j]) * step * step / variance
    return rise / predicted if predicted > 0 else float("nan")
