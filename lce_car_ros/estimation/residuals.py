"""Residual diagnostics: is the model adequate for these data?

The residuals of an adequate fit are white with the sensor's variance. :func:`diagnose` gives
their RMS, the Ljung–Box portmanteau statistic over the first ``lags`` autocorrelations with
its p-value (χ² with ``lags`` degrees of freedom) and the verdict at ``alpha``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import stats

FloatArray = npt.NDArray[np.float64]

DEFAULT_LAGS = 20
DEFAULT_ALPHA = 0.01


@dataclass(frozen=True)
class Whiteness:
    rms: float
    lags: int
    ljung_box_q: float
    p_value: float
    white: bool  # p ≥ alpha: no evidence against white residuals


def autocorrelation(r: FloatArray, lags: int) -> FloatArray:
    x = np.asarray(r, dtype=np.float64) - float(np.mean(r))
    denominator = float(np.dot(x, x))
    if denominator == 0.0:
        return np.zeros(lags)
    return np.array([float(np.dot(x[:-k], x[k:])) / denominator for k in range(1, lags + 1)])


def diagnose(residuals: FloatArray, lags: int = DEFAULT_LAGS, alpha: float = DEFAULT_ALPHA) -> Whiteness:
    r = np.asarray(residuals, dtype=np.float64)
    n = r.size
    lags = max(1, min(lags, n - 2))
    rho = autocorrelation(r, lags)
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    p = float(stats.chi2.sf(q, lags))
    return Whiteness(math.sqrt(float(np.mean(r * r))), lags, q, p, p >= alpha)
