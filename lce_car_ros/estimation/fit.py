"""The maximum-likelihood fit of the freed groups to a measured run.

Likelihood: the sensor model of :mod:`.sensor` (white noise plus quantisation, one variance
estimated), so the estimate is the least-squares fit of θ_meas − θ_off − θ_model(t) over the
freed groups and the nuisance state (``initial_angle``, ``initial_angular_velocity``, the
encoder offset θ_off).

Method (the cost of a limit cycle over a long record is full of local minima, one per
revolution of phase error):

1. Identifiability first (:mod:`.identifiability`): groups on a direction θ(t) cannot see are
   not fitted alone; a maximal independent subset is fitted and the rest held.
2. A global stage on a short window (:data:`FIRST_WINDOW_TAU`): the initial angle on a grid of
   :data:`ANGLE_GRID` values over 2π/n (n tubes evenly spaced, all at ambient at the start, make
   θ → θ + 2π/n a symmetry, so the initial angle and the offset are known modulo 2π/n), the
   offset from the first reading, ω(0) from the first readings' slope; the best few are refined
   by Gauss–Newton and the lowest kept.
3. Short to long: the window doubles until it covers the record, each fit (trust-region
   least squares, forward-difference Jacobian: the forward model of :mod:`.kernel` is smooth
   in the parameters) starting from the last. A window's phase error at the optimum is mostly
   far below a revolution, so the next window starts inside the right basin; a window whose
   residual RMS comes out more than :data:`LOST_BASIN` times the last one's is taken to have
   slipped a turn, and is retried with a smaller growth (down to :data:`MIN_GROWTH`).
4. A last Levenberg–Marquardt fit over the whole record (MINPACK's, unbounded: the trust-region
   reflective method crawls along the nearly flat L0–β valley and stopped at its evaluation
   limit in one of the benchmark's five sets, where LM converges in 19 s).
5. At the optimum over the whole record: the Gauss–Newton covariance (:mod:`.uncertainty`),
   a curvature check per coordinate, the correlation matrix, the residual diagnostics
   (:mod:`.residuals`) and the identified combinations with their delta-method errors.
6. Intervals (``intervals``): "auto" takes the Jacobian's (± 1.96 se) where the curvature check
   trusts the quadratic model over the interval, and the profile likelihood's
   (:mod:`.profile`) for a group whose check fails, or a combination that involves such a
   group; "jacobian" never profiles, "profile" profiles every reported group and combination.
   Each estimate says which method gave its interval. A profile that meets a lower cost than
   the optimum (by :data:`PROFILE_BETTER` noise variances) means the fit stopped short: the
   result is then not converged.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from lce_car_ros.core.errors import LceCarError, ParameterError
from lce_car_ros.core.schema import Group, Parameters, spec
from lce_car_ros.estimation import identifiability as ident
from lce_car_ros.estimation.forward import predict
from lce_car_ros.estimation.measured import Measurement
from lce_car_ros.estimation.profile import Profiler, Quantity
from lce_car_ros.estimation.residuals import Whiteness, diagnose
from lce_car_ros.estimation.sensor import inferred_resolution, white_noise
from lce_car_ros.estimation.uncertainty import Z95, Covariance, Estimate, curvature_ratio, gauss_newton

FloatArray = npt.NDArray[np.float64]

FIRST_WINDOW_TAU = 15.0
GROWTH = 2.0  # each window this many times the last
FINAL_NFEV = 300  # evaluations of the last fit over the whole record
MIN_GROWTH = 1.1
LOST_BASIN = 3.0  # a window whose residual RMS exceeds this many times the last one's lost the basin
ANGLE_GRID = 24
GLOBAL_KEEP = 4
SEARCH_FACTOR = 3.0  # a freed group is searched within [start / 3, start × 3] (and its schema range)
FD_RELATIVE = 1.0e-7
NUISANCE = ("initial_angle", "initial_angular_velocity", "encoder_offset")
CURVATURE_TRUSTED = (0.8, 1.25)
FITTABLE_GROUPS = (Group.MODEL,)
FITTABLE_EXTRA = ("time_scale",)
INTERVAL_MODES = ("auto", "jacobian", "profile")
PROFILE_BETTER = 0.5  # noise variances: a profile point this far below the optimum's cost


WORKERS = 2


@functools.cache
def _pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=WORKERS, thread_name_prefix="fit-jacobian")


class FitError(LceCarError):
    """A fit that cannot be set up (a group that cannot be freed)."""


@dataclass(frozen=True)
class CombinationEstimate:
    combination: ident.Combination
    estimate: Estimate
    groups: tuple[str, ...]


@dataclass(frozen=True)
class FitResult:
    parameters: Parameters  # the best fit (held groups at their given values)
    estimates: dict[str, Estimate]
    curvature: dict[str, float]
    not_identifiable: tuple[str, ...]
    combinations: tuple[CombinationEstimate, ...]
    names: tuple[str, ...]  # order of the correlation matrix
    correlation: FloatArray
    residuals: FloatArray
    whiteness: Whiteness
    noise_rad: float
    resolution_rad: float
    converged: bool
    message: str
    compute_s: float
    windows: tuple[float, ...] = field(default=())

    @property
    def residual_rms_rad(self) -> float:
        return self.whiteness.rms

    def as_json(self) -> dict[str, object]:
        return {
            "estimates": {k: v.as_json() for k, v in self.estimates.items()},
            "not_identifiable": list(self.not_identifiable),
            "combinations": {c.combination.name: {**c.estimate.as_json(), "formula": c.combination.formula,
                                                  "groups": list(c.groups)} for c in self.combinations},
            "residual_rms_rad": self.residual_rms_rad,
            "noise_rad": self.noise_rad,
            "converged": self.converged,
            "resolution_rad": self.resolution_rad,
            "correlation": {"names": list(self.names), "matrix": self.correlation.tolist()},
            "whiteness": {"ljung_box_q": self.whiteness.ljung_box_q, "lags": self.whiteness.lags,
                          "p_value": self.whiteness.p_value, "white": self.whiteness.white},
            "curvature_ratio": self.curvature,
            "windows_tau": list(self.windows),
            "message": self.message,
            "compute_s": self.compute_s,
        }


def check_freed(names: Sequence[str]) -> tuple[str, ...]:
    out: list[str] = []
    for name in names:
        declared = spec(name)  # UnknownParameterError for a name the schema lacks
        if name in NUISANCE:
            continue  # always fitted
        if (declared.group not in FITTABLE_GROUPS and name not in FITTABLE_EXTRA) or declared.kind.value == "int":
            raise FitError(f"--free: {name!r} cannot be fitted; allowed: a model group (float) or time_scale")
        if name not in out:
            out.append(name)
    if not out:
        raise FitError("--free: no group named; allowed: one or more model groups, e.g. mass_ratio,damping")
    return tuple(out)


class _Problem:
    """The residual function over coordinates z = (fitted groups, θ(0), ω(0), θ_off)."""

    def __init__(self, data: Measurement, base: Parameters, fitted: Sequence[str]) -> None:
        self.data = data
        self.base = base
        self.fitted = tuple(fitted)
        self.names = (*self.fitted, *NUISANCE)
        self.n = data.t_s.size
        self.sims = 0

    def parameters(self, z: FloatArray) -> Parameters:
        values = {name: float(z[i]) for i, name in enumerate(self.fitted)}
        values["initial_angle"] = float(z[-3])
        values["initial_angular_velocity"] = float(z[-2])
        return Parameters.from_mapping(values, base=self.base)

    def residuals(self, z: FloatArray, count: int) -> FloatArray:
        self.sims += 1
        p = self.parameters(z)
        model = predict(p, self.data.t_s[:count]).theta
        out: FloatArray = self.data.theta_rad[:count] - z[-1] - model
        return out

    def jacobian(self, z: FloatArray, count: int, r0: FloatArray | None = None) -> FloatArray:
        """Forward differences, the columns in :data:`WORKERS` threads (the kernel releases the GIL)."""
        base = self.residuals(z, count) if r0 is None else r0
        jac = np.empty((count, z.size))

        def column(j: int) -> None:
            h = FD_RELATIVE * max(abs(z[j]), 1e-3)
            zj = z.copy()
            zj[j] += h
            jac[:, j] = (self.residuals(zj, count) - base) / h

        list(_pool().map(column, range(z.size - 1)))
        jac[:, -1] = -1.0
        return jac

    def bounds(self, start: FloatArray) -> tuple[FloatArray, FloatArray]:
        lo = np.empty(start.size)
        hi = np.empty(start.size)
        for i, name in enumerate(self.fitted):
            allowed = spec(name).allowed
            a, b = start[i] / SEARCH_FACTOR, start[i] * SEARCH_FACTOR
            if start[i] == 0.0:
                a, b = allowed.low, min(allowed.high, 1.0)
            lo[i] = max(a, allowed.low + (1e-12 if allowed.low_open else 0.0))
            hi[i] = min(b, allowed.high - (1e-12 if allowed.high_open else 0.0))
        angle = spec("initial_angle").allowed
        omega = spec("initial_angular_velocity").allowed
        lo[-3:] = (angle.low, omega.low, -np.inf)
        hi[-3:] = (angle.high, omega.high, np.inf)
        return lo, hi


def _safe(problem: _Problem, count: int) -> tuple[object, object]:
    """Residual and Jacobian callables that answer a parameter set the schema refuses with a large residual."""
    penalty = 1.0e3

    def fun(z: FloatArray) -> FloatArray:
        try:
            return problem.residuals(z, count)
        except ParameterError:
            return np.full(count, penalty)

    def jac(z: FloatArray) -> FloatArray:
        try:
            return problem.jacobian(z, count)
        except ParameterError:
            return np.zeros((count, z.size))

    return fun, jac


def _local(problem: _Problem, z: FloatArray, count: int, lo: FloatArray, hi: FloatArray,
           max_nfev: int, method: str = "trf") -> tuple[FloatArray, float, bool]:
    fun, jac = _safe(problem, count)
    if method == "lm":  # unbounded; a parameter set the schema refuses costs the penalty
        found = least_squares(fun, z, jac=jac, method="lm", x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12,
                              max_nfev=max_nfev)
        return np.asarray(found.x), float(2.0 * found.cost), bool(found.success)
    with np.errstate(invalid="ignore"):
        inner_lo = np.where(np.isfinite(lo), lo + 1e-12 * np.abs(lo) + 1e-300, lo)
        inner_hi = np.where(np.isfinite(hi), hi - 1e-12 * np.abs(hi) - 1e-300, hi)
    z = np.clip(z, inner_lo, inner_hi)
    result = least_squares(fun, z, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                           ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=max_nfev)
    return np.asarray(result.x), float(2.0 * result.cost), bool(result.success)


def _start(problem: _Problem, base: Parameters) -> FloatArray:
    data = problem.data
    z = np.array([float(getattr(base, name)) for name in problem.fitted] + [0.0, 0.0, 0.0])
    k = min(5, data.t_s.size - 1)
    slope = (data.theta_rad[k] - data.theta_rad[0]) / (data.t_s[k] - data.t_s[0])
    z[-2] = float(np.clip(slope * base.time_scale, -999.0, 999.0))
    return z


def _global(problem: _Problem, z0: FloatArray, count: int, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """The initial angle on a grid over one turn (offset from the first reading); the best refined."""
    trials = []
    theta_first = float(problem.data.theta_rad[0])
    # n evenly spaced tubes that start alike make θ → θ + 2π/n a symmetry: one sector is enough
    for angle in np.linspace(0.0, 2.0 * math.pi / problem.base.tube_count, ANGLE_GRID, endpoint=False):
        z = z0.copy()
        z[-3] = angle
        z[-1] = theta_first - angle
        try:
            cost = float(np.sum(problem.residuals(z, count) ** 2))
        except ParameterError:
            continue
        trials.append((cost, z))
    trials.sort(key=lambda item: item[0])
    best: tuple[float, FloatArray] | None = None
    for _, z in trials[:GLOBAL_KEEP]:
        zz, cost, _ok = _local(problem, z, count, lo, hi, max_nfev=30)
        if best is None or cost < best[0]:
            best = (cost, zz)
    assert best is not None
    return best[1]


def fit(data: Measurement, free: Sequence[str], base: Parameters | None = None,
        first_window_tau: float = FIRST_WINDOW_TAU, intervals: str = "auto") -> FitResult:
    """The maximum-likelihood fit of ``free`` (over ``base``, default the defaults) to ``data``;
    ``intervals``: one of :data:`INTERVAL_MODES` (step 6 above)."""
    if intervals not in INTERVAL_MODES:
        raise FitError(f"--intervals: got {intervals!r}; allowed: {', '.join(INTERVAL_MODES)}")
    started = time.perf_counter()
    base = base or Parameters()
    freed = check_freed(free)
    answer = ident.analyse(freed, base)
    problem = _Problem(data, base, answer.fitted)
    z = _start(problem, base)
    lo, hi = problem.bounds(z)
    t_tau = data.t_s / base.time_scale
    windows: list[float] = []
    window = first_window_tau
    count = int(np.searchsorted(t_tau, window, side="right"))
    count = max(min(count, data.t_s.size), min(data.t_s.size, len(z) + 2))
    z = _global(problem, z, count, lo, hi)
    windows.append(float(t_tau[count - 1]))
    rms = math.sqrt(float(np.mean(problem.residuals(z, count) ** 2)))
    ok = True
    growth = GROWTH
    while count < data.t_s.size:
        trial_window = window * growth
        trial_count = min(data.t_s.size, int(np.searchsorted(t_tau, trial_window, side="right")))
        trial, cost, trial_ok = _local(problem, z, trial_count, lo, hi, max_nfev=40)
        trial_rms = math.sqrt(cost / trial_count)
        if trial_rms > LOST_BASIN * rms and growth > MIN_GROWTH:
            growth = max(MIN_GROWTH, math.sqrt(growth))  # the phase slipped a turn: grow more slowly
            continue
        z, ok, window, count = trial, trial_ok, trial_window, trial_count
        rms = max(rms, trial_rms)
        windows.append(float(t_tau[count - 1]))
    z, _cost, ok = _local(problem, z, count, lo, hi, max_nfev=FINAL_NFEV, method="lm")
    return _summarise(problem, z, ok, answer, started, tuple(windows), intervals)


def _summarise(problem: _Problem, z: FloatArray, ok: bool, answer: ident.Identifiability, started: float,
               windows: tuple[float, ...], intervals: str = "auto") -> FitResult:
    data = problem.data
    n = data.t_s.size
    r = problem.residuals(z, n)
    jac = problem.jacobian(z, n, r)
    dof = max(1, n - z.size)
    variance = float(r @ r) / dof
    covariance: Covariance = gauss_newton(jac, variance)
    se = covariance.stderr
    names = problem.names
    reported = set(answer.reported) | set(NUISANCE)
    estimates = {name: Estimate(float(z[i]), float(se[i])) for i, name in enumerate(names) if name in reported}
    curvature: dict[str, float] = {}  # every fitted coordinate's; the reported ones are reported
    for j, name in enumerate(names[:-1]):
        if not math.isfinite(se[j]) or se[j] == 0:
            continue
        zj = z.copy()
        zj[j] += Z95 * se[j]
        try:
            rj = problem.residuals(zj, n)
        except ParameterError:
            continue
        curvature[name] = curvature_ratio(jac, variance, Z95 * se[j], j, float(rj @ rj - r @ r) / variance)
    resolution = inferred_resolution(data.theta_rad)
    whiteness = diagnose(r)
    fitted = problem.parameters(z)
    combos = _combinations(answer, fitted, problem, covariance, z)
    converged = ok and bool(np.all(np.isfinite(se))) and covariance.condition < 1e12
    untrusted = {name for name, v in curvature.items() if not CURVATURE_TRUSTED[0] <= v <= CURVATURE_TRUSTED[1]}
    lowest = 0.0
    if converged and intervals != "jacobian":
        estimates, combos, lowest = _profiled(problem, z, variance, covariance, estimates, combos, untrusted,
                                              intervals)
    if lowest < -PROFILE_BETTER:
        converged = False
        message = f"not converged: a profile met a cost {-lowest:.3g} noise variances below the fit's"
    elif not converged:
        message = "not converged: the optimiser stopped or the curvature is singular"
    elif untrusted & set(estimates) and intervals == "jacobian":
        message = "converged; the curvature is not quadratic over some 95 % interval (see curvature_ratio)"
    elif untrusted:
        message = "converged; profile-likelihood intervals where the curvature is not quadratic (interval_method)"
    else:
        message = "converged"
    curvature = {name: v for name, v in curvature.items() if name in reported}
    keep = [i for i, name in enumerate(names) if name in reported]
    return FitResult(
        parameters=fitted, estimates=estimates, curvature=curvature, not_identifiable=answer.not_identifiable,
        combinations=combos, names=tuple(names[i] for i in keep),
        correlation=covariance.correlation[np.ix_(keep, keep)], residuals=r, whiteness=whiteness,
        noise_rad=white_noise(whiteness.rms, resolution), resolution_rad=resolution, converged=converged,
        message=message, compute_s=time.perf_counter() - started, windows=windows,
    )


def _profiled(problem: _Problem, z: FloatArray, variance: float, covariance: Covariance,
              estimates: dict[str, Estimate],
              combos: tuple[CombinationEstimate, ...], untrusted: set[str], intervals: str
              ) -> tuple[dict[str, Estimate], tuple[CombinationEstimate, ...], float]:
    """Profile-likelihood intervals for the groups whose curvature is untrusted and the combinations
    that involve one (every reported one with ``intervals="profile"``); the lowest Δ met."""
    n = problem.n
    profiler = Profiler(lambda x: problem.residuals(x, n), lambda x: problem.jacobian(x, n), z, variance,
                        covariance.matrix, len(problem.fitted))
    lowest = 0.0
    index = {name: i for i, name in enumerate(problem.names)}

    def run(q: Quantity, e: Estimate) -> Estimate:
        nonlocal lowest
        try:
            found = profiler.interval(q, e.stderr)
        except ValueError:
            return e  # not a positive quantity of positive groups: the Jacobian's interval stays
        lowest = min(lowest, found.lowest_delta)
        ends = tuple(side for side, is_open in (("lo", found.lo_open), ("hi", found.hi_open)) if is_open)
        return Estimate(e.value, e.stderr, "profile", (found.lo, found.hi), ends)

    out = dict(estimates)
    for name, e in estimates.items():
        if name in NUISANCE or (intervals == "auto" and name not in untrusted):
            continue
        j = index[name]
        exponents = np.zeros(z.size)
        exponents[j] = 1.0
        out[name] = run(Quantity(name, _coordinate(j), exponents), e)
    if not combos:
        return out, combos, lowest
    fitted_p = problem.parameters(z)
    jac = ident.log_jacobian(fitted_p)
    row_of = {c.name: i for i, c in enumerate(ident.COMBINATIONS)}
    column = {name: i for i, name in enumerate(ident.COMBINED)}
    new_combos = []
    for c in combos:
        exponents = np.zeros(z.size)
        for i, name in enumerate(problem.fitted):
            if name in column:
                exponents[i] = jac[row_of[c.combination.name], column[name]]
        involved = {problem.fitted[i] for i in np.flatnonzero(exponents)}
        if intervals == "auto" and not involved & untrusted:
            new_combos.append(c)
            continue

        def value(x: FloatArray, combo: str = c.combination.name) -> float:
            return ident.values(problem.parameters(x))[combo]

        estimate = run(Quantity(c.combination.name, value, exponents), c.estimate)
        new_combos.append(CombinationEstimate(c.combination, estimate, c.groups))
    return out, tuple(new_combos), lowest


def _coordinate(j: int) -> Callable[[FloatArray], float]:
    def value(x: FloatArray) -> float:
        return float(x[j])

    return value


def _combinations(answer: ident.Identifiability, fitted: Parameters, problem: _Problem, covariance: Covariance,
                  z: FloatArray) -> tuple[CombinationEstimate, ...]:
    if not answer.combinations:
        return ()
    values = ident.values(fitted)
    jac = ident.log_jacobian(fitted)
    row_of = {c.name: i for i, c in enumerate(ident.COMBINATIONS)}
    column = {name: i for i, name in enumerate(ident.COMBINED)}
    out = []
    for combo in answer.combinations:
        value = values[combo.name]
        gradient = np.zeros(z.size)
        for i, name in enumerate(problem.fitted):
            if name in column:
                gradient[i] = value * jac[row_of[combo.name], column[name]] / z[i]
        groups = tuple(n for n in ident.COMBINED if abs(jac[row_of[combo.name], column[n]]) > 0)
        out.append(CombinationEstimate(combo, Estimate(value, covariance.of_function(gradient)), groups))
    return tuple(out)


def parameters_with(base: Parameters, values: Mapping[str, float]) -> Parameters:
    return Parameters.from_mapping(dict(values), base=base)
