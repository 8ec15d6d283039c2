"""``reference``: an event-accurate solution of the same model.

The run is split into segments at every zone entry and exit of every tube and at every
stop (ω = 0). Inside a segment the zone of every tube and sgn(ω) are fixed, so:

* each temperature is an exact exponential, T(t) = T* + (T_s − T*) e^(−(t − t_s));
* (θ, ω, W_drive, W_damping, W_rolling) obey a smooth ODE, integrated with DOP853 at
  ``rtol``/``atol`` (default 1e-12);
* the segment's ODE holds while sgn(ω)·ω ≥ 0 (sgn(ω) is frozen in it), θ is monotone there,
  and the next zone edge ahead is a fixed angle.

**No crossing can be missed, whatever the step.** A crossing is decided on the step's 7th-order
DOP853 interpolant as a whole, never on the signs at the step's ends (which miss a θ that
overshoots an edge and comes back, or an ω that dips through 0 and back, inside one step):

1. *Stop first.* s(t) = sgn(ω)·ω on the step is a polynomial of degree 7 in x = (t − t_old)/h.
   The roots of s′ in (0, 1) (with 1) cut [0, 1] into pieces on which s is monotone, so s < 0
   somewhere in the step iff s < 0 at one of those points, and its first zero t_stop lies in
   the first such piece (:func:`_first_stop`, brentq there). The step is cut at t_stop.
2. *Then the edge.* On [t_old, t_cut] (t_cut = t_stop, or the step's end) s ≥ 0, so θ is
   monotone: the edge lies in that interval iff sgn(ω)·(θ(t_cut) − edge) ≥ 0, found by brentq.
   An edge before the stop ends the segment there (the stop is found in the next segment).
3. *Skipping the analysis only where it cannot matter.* With D, c from
   :func:`~lce_car_ros.core.cycle_kernel.brake_bound`, sgn(ω)·ω̇ ≥ −(D + c s), so the exact s
   cannot reach 0 sooner than s0 / (D + c s0) after the step's start (comparison with
   v′ = −(D + c v): (1/c) ln(1 + c s0/D) ≥ s0/(D + c s0)). A shorter step that ends with s > 0
   needs no interpolant; every other step is analysed as in 1.

Each decision is thus exact for the interpolant whatever h is; the step size only enters
through the interpolant's own error, which the rtol/atol control bounds (crossings closer
than that to tangency are the only ones the tolerance decides). Stops inside a step, ω through
0 and back, and reversals (a stop with |drive| above stiction restarts the other way from ω = 0,
s(0) = 0 and rising) are all case 1; zone edges in either direction are case 2.

At rest, the driving torque is exactly A + B e^(−s) (every T relaxes with rate 1), so the
breakaway time is closed-form (:func:`~lce_car_ros.core.model.breakaway_delay`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.polynomial import polynomial

from lce_car_ros.core.cycle_kernel import brake_bound
from lce_car_ros.core.errors import SolverError
from lce_car_ros.core.model import (
    TWO_PI,
    FloatArray,
    breakaway_delay,
    gravity_torque,
    pack,
    wheel_rates,
)
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import EventKind, RunSettings, Trajectory, register
from lce_car_ros.core.solvers.compiled import kernels

_EPS = float(np.finfo(float).eps)
_BRAKE_BOUND: Any = getattr(brake_bound, "py_func", brake_bound)  # a few numbers per segment: no numba needed


def _next_edge(theta: float, direction: float, zone: float, phases: FloatArray) -> tuple[float, list[int]]:
    """The nearest zone edge strictly ahead of ``theta`` and the tubes whose edge it is
    (the compiled cycle kernel's own rule, :func:`lce_car_ros.core.cycle_kernel.next_edge`)."""
    hitting = np.zeros(phases.shape[0], dtype=np.int64)
    nearest = kernels().next_edge(theta, direction, zone, phases, hitting)
    return float(nearest), [int(i) for i in range(phases.shape[0]) for _ in range(int(hitting[i]))]


def zones_at(parameters: Parameters, theta: float) -> tuple[bool, ...]:
    """Each tube's zone at angle θ by the paper's rule (on an edge: lit)."""
    n = parameters.tube_count
    return tuple(bool(kernels().is_lit(theta, TWO_PI * i / n, parameters.illumination_angle)) for i in range(n))


def zones_ahead(parameters: Parameters, theta: float, direction: float) -> tuple[bool, ...]:
    """The zones a wheel leaving θ in ``direction`` is in: those at the midpoint between θ and the
    next edge ahead (:func:`_next_edge`, which skips an edge within EDGE_TOLERANCE of θ), so that
    they agree with the edges the solver will cross, on an edge or near one."""
    n = parameters.tube_count
    edge, _ = _next_edge(theta, direction, parameters.illumination_angle, TWO_PI * np.arange(n) / n)
    return zones_at(parameters, 0.5 * (theta + edge))


def _unit_polynomial(dense: Any, component: int) -> FloatArray:
    """The step's DOP853 interpolant of one component as ascending coefficients in x = (t − t_old)/h."""
    poly: Any = np.zeros(1)
    for i, f in enumerate(dense.F[::-1, component]):
        poly = polynomial.polyadd(poly, [float(f)])
        poly = polynomial.polymul(poly, [0.0, 1.0] if i % 2 == 0 else [1.0, -1.0])
    return np.asarray(polynomial.polyadd(poly, [float(dense.y_old[component])]), dtype=float)


def _first_stop(dense: Any, direction: float) -> float | None:
    """The first time in the step at which the interpolated direction·ω goes from ≥ 0 to < 0, or None.

    The candidates are the real parts of all roots of the derivative in (0, 1), and 1: between two
    consecutive candidates the polynomial is monotone, so it is negative somewhere in the step iff
    it is negative at a candidate, and its first zero lies in the first such bracket. "Negative"
    is below the rounding of the polynomial's values: a start from rest (s = 0 and ṡ = 0 at the
    breakaway) must not read as an immediate stop."""
    poly = direction * _unit_polynomial(dense, 1)
    roots = polynomial.polyroots(polynomial.polyder(poly)) if poly.shape[0] > 2 else np.empty(0)
    candidates = sorted({float(r.real) for r in np.atleast_1d(roots) if 0.0 < r.real < 1.0} | {1.0})
    noise = 16.0 * _EPS * float(np.sum(np.abs(poly)))  # the rounding of a value of the polynomial
    before = 0.0
    for x in candidates:
        if float(polynomial.polyval(x, poly)) < -noise:
            s = _root(lambda u: float(polynomial.polyval(u, poly)), before, x, rising=False)
            return float(dense.t_old + s * (dense.t - dense.t_old))
        before = x
    return None


def _distance_to(dense: Any, direction: float, edge: float) -> Any:
    """direction · (θ(t) − edge) on the step's interpolant."""
    return lambda s: direction * (float(dense(s)[0]) - edge)


def _root(fn: Any, a: float, b: float, rising: bool = True) -> float:
    """The zero of ``fn`` in [a, b], fn(a) < 0 ≤ fn(b) (``rising``) or fn(a) ≥ 0 > fn(b); brentq
    at the tolerances of ``solve_ivp``'s event location."""
    fa = fn(a)
    if (fa >= 0.0) if rising else (fa <= 0.0):
        return a
    from scipy.optimize import brentq  # noqa: PLC0415 (lazy, as scipy.integrate)

    return float(brentq(fn, a, b, xtol=4 * _EPS, rtol=4 * _EPS))


@dataclass(frozen=True)
class WheelState:
    """A complete state of the model, from which the reference solver can resume.

    ``t`` [τ], ``theta`` [rad], ``omega`` [1/τ], ``temperature`` (n,) [T_e], ``lit`` (n,): each
    tube's zone (needed on an edge, where θ alone does not tell), ``moving``: sliding (else at
    rest, ω = 0), ``direction``: sgn(ω) of the slide (±1).
    """

    t: float
    theta: float
    omega: float
    temperature: tuple[float, ...]
    lit: tuple[bool, ...]
    moving: bool
    direction: float

    @classmethod
    def initial(cls, parameters: Parameters) -> WheelState:
        """The parameters' initial condition (eq. 18), zones as the solvers decide them at t = 0."""
        omega = float(parameters.initial_angular_velocity)
        theta = float(parameters.initial_angle)
        moving = omega != 0.0
        direction = 1.0 if omega >= 0.0 else -1.0
        n = parameters.tube_count
        lit = zones_ahead(parameters, theta, direction) if moving else zones_at(parameters, theta)
        return cls(0.0, theta, omega, (0.0,) * n, lit, moving, direction)


class ReferenceSolver:
    """Event-accurate solver; converged to about 1e-9 relative at the default tolerances."""

    name = "reference"

    def __init__(self, rtol: float = 1e-12, atol: float = 1e-12) -> None:
        self.rtol = rtol
        self.atol = atol

    def solve(self, parameters: Parameters, settings: RunSettings) -> Trajectory:
        started = time.perf_counter()
        run = ReferenceRun(parameters, settings, self.rtol, self.atol)
        run.integrate()
        return Trajectory(
            parameters=parameters,
            method=self.name,
            samples=np.array(run.samples),
            events=np.array(run.events).reshape(-1, 8 + parameters.tube_count),
            moving_at_end=run.moving,
            steps=run.rhs_evaluations,
            compute_s=time.perf_counter() - started,
        )


class ReferenceRun:
    """Mutable state of one reference integration."""

    def __init__(
        self, parameters: Parameters, settings: RunSettings, rtol: float, atol: float,
        start: WheelState | None = None, samples: bool = True,
    ) -> None:
        """Integrate from ``start`` (default: the initial condition) to ``settings.t_end``.

        With a ``start``, ``settings.t_end`` is the end time on the same clock as ``start.t``;
        ``samples=False`` stores only the first sample (events are always stored).
        """
        self.p = parameters
        self.packed = pack(parameters)
        self.rtol = rtol
        self.atol = atol
        self.t_end = float(settings.t_end)
        n = parameters.tube_count
        self.phases: FloatArray = TWO_PI * np.arange(n) / n
        self.zone = parameters.illumination_angle
        state = start or WheelState.initial(parameters)
        self.t = float(state.t)
        self.theta = float(state.theta)
        self.omega = float(state.omega)
        self.temps: FloatArray = np.array(state.temperature, dtype=float)
        self.work: FloatArray = np.zeros(3)
        self.moving = bool(state.moving)
        self.direction = float(state.direction)
        self.lit = np.array(state.lit, dtype=bool)
        t0 = self.t
        count = math.floor((self.t_end - t0) / settings.sample_dt + 1e-9) if samples else 0
        grid = t0 + settings.sample_dt * np.arange(1, count + 1)
        grid = grid[grid < self.t_end * (1 - 1e-12)]
        self.sample_times: FloatArray = np.append(grid, self.t_end) if samples else np.array([self.t_end])
        self.next_sample = 0
        self.samples: list[FloatArray] = [self._row(self.t, self.theta, self.omega, self.work, self.temps)]
        self.events: list[FloatArray] = []
        self.rhs_evaluations = 0

    @staticmethod
    def _row(t: float, theta: float, omega: float, work: FloatArray, temps: FloatArray) -> FloatArray:
        return np.concatenate(([t, theta, omega], work, temps))

    def _targets(self) -> FloatArray:
        return np.where(self.lit, self.p.limit_temperature, 0.0)

    def _event(self, kind: EventKind, tube: int) -> None:
        self.events.append(
            np.concatenate(([self.t, float(kind), float(tube), self.theta, self.omega], self.work, self.temps))
        )

    def _drive_now(self) -> float:
        return float(gravity_torque(self.theta, self.p.displacement_gain * self.temps, self.packed))

    def state(self) -> WheelState:
        """The current state, to resume from."""
        return WheelState(
            self.t, self.theta, self.omega, tuple(float(v) for v in self.temps),
            tuple(bool(v) for v in self.lit), self.moving, self.direction,
        )

    def at_rest_for_good(self) -> bool:
        """At rest, and the torque can never break the wheel free (every T relaxes to its target)."""
        return not self.moving and math.isinf(breakaway_delay(self.theta, self.temps, self.lit, self.p))

    def step_segment(self) -> None:
        """Advance by one segment: to the next zone edge, stop, breakaway or ``t_end``."""
        if self.moving:
            self._slide()
        else:
            self._rest()

    def integrate(self) -> None:
        while self.t < self.t_end:
            if self.moving:
                self._slide()
            else:
                self._rest()

    def _rest(self) -> None:
        target = self._targets()
        delay = breakaway_delay(self.theta, self.temps, self.lit, self.p)
        t_next = min(self.t + delay, self.t_end)
        start_temps = self.temps.copy()
        while self.next_sample < len(self.sample_times) and self.sample_times[self.next_sample] <= t_next:
            ts = float(self.sample_times[self.next_sample])
            temps = target + (start_temps - target) * math.exp(-(ts - self.t))
            self.samples.append(self._row(ts, self.theta, 0.0, self.work, temps))
            self.next_sample += 1
        self.temps = target + (start_temps - target) * math.exp(-(t_next - self.t))
        self.t = t_next
        if t_next < self.t_end:
            drive = self._drive_now()
            self.moving = True
            self.direction = 1.0 if drive > 0.0 else -1.0
            self._event(EventKind.START, -1)
            self._zones_ahead()

    def _zones_ahead(self) -> None:
        """Starting to move from rest: each tube takes the zone ahead (:func:`zones_ahead`), with its
        ENTER or EXIT event where that differs (only on an edge, where the angle alone does not
        decide and the wheel may leave it either way)."""
        self._set_zones(zones_ahead(self.p, self.theta, self.direction))

    def _set_zones(self, zones: tuple[bool, ...]) -> None:
        """Each tube to ``zones``, with an ENTER or EXIT event where that changes it. At rest the
        paper's rule holds (:func:`zones_at`: on an edge, lit); a wheel that stuck exactly on an
        edge it had just left the zone of gets it back (only there do the two rules differ)."""
        for i, lit in enumerate(zones):
            if lit != bool(self.lit[i]):
                self.lit[i] = lit
                self._event(EventKind.ENTER if lit else EventKind.EXIT, i)

    def _slide(self) -> None:
        """Slide from the current state to the next zone edge, stop or ``t_end`` (module doc:
        how no crossing can be missed, whatever the step)."""
        t_start = self.t
        target = self._targets()
        start_temps = self.temps.copy()
        gain = self.p.displacement_gain
        packed = self.packed
        direction = self.direction
        edge, hitting = _next_edge(self.theta, direction, self.zone, self.phases)
        rates = np.empty(5)
        drag, damp_rate = _BRAKE_BOUND(start_temps, target, packed)

        def rhs(s: float, y: FloatArray) -> FloatArray:
            x = gain * (target + (start_temps - target) * math.exp(-(s - t_start)))
            wheel_rates(y[0], y[1], direction, x, packed, rates)
            return rates.copy()

        y0 = np.concatenate(([self.theta, self.omega], self.work))
        from scipy.integrate import DOP853  # noqa: PLC0415 (lazy: scipy costs ~0.3 s of CLI start-up)

        solver = DOP853(rhs, t_start, y0, self.t_end, rtol=self.rtol, atol=self.atol)
        which, t_hit = -1, self.t_end
        y_hit: FloatArray = y0
        while solver.status == "running":
            solver.step()
            if solver.status == "failed":
                self.rhs_evaluations += int(solver.nfev)
                raise SolverError(f"reference: integration failed at t = {solver.t!r}: step size too small")
            t_old, t_new = float(solver.t_old), float(solver.t)
            dense: Any = None
            t_cut = t_new
            speed_old = direction * float(solver.y_old[1])
            # no stop possible in the step: sgn(ω)·ω cannot reach 0 sooner than s0 / (D + c s0)
            safe = speed_old > 0.0 and t_new - t_old < speed_old / (drag + damp_rate * speed_old)
            if not (safe and direction * float(solver.y[1]) > 0.0):
                dense = solver.dense_output()
                stop_at = _first_stop(dense, direction)
                if stop_at is not None:
                    which, t_cut = 1, stop_at
            y_cut = solver.y if t_cut == t_new else dense(t_cut)
            if direction * (float(y_cut[0]) - edge) >= 0.0:  # θ is monotone up to t_cut: crossed iff past it there
                if dense is None:
                    dense = solver.dense_output()
                t_cut = _root(_distance_to(dense, direction, edge), t_old, t_cut)
                which = 0
            if which >= 0:
                t_hit, y_hit = t_cut, np.asarray(dense(t_cut), dtype=float)
            elif t_new >= self.t_end:
                t_hit, y_hit = t_new, np.asarray(solver.y, dtype=float)
            self._sample(t_hit if which >= 0 else t_new, dense, solver, target, start_temps, t_start)
            if which >= 0:
                break
        self.rhs_evaluations += int(solver.nfev)
        self.t = t_hit
        self.theta = float(y_hit[0])
        self.omega = float(y_hit[1])
        self.work = np.array(y_hit[2:], dtype=float)
        self.temps = target + (start_temps - target) * math.exp(-(t_hit - t_start))
        if which < 0:
            return
        if which == 0:
            self.theta = edge
            for i in hitting:
                self.lit[i] = not self.lit[i]
                self._event(EventKind.ENTER if self.lit[i] else EventKind.EXIT, i)
        else:
            self.omega = 0.0
            drive = self._drive_now()
            self._event(EventKind.STOP, -1)
            if abs(drive) > self.p.stiction_torque:
                self.direction = 1.0 if drive > 0.0 else -1.0
                self._event(EventKind.START, -1)
                self._zones_ahead()
            else:
                self.moving = False
                self._set_zones(zones_at(self.p, self.theta))

    def _sample(self, t_to: float, dense: Any, solver: Any, target: FloatArray,
                start_temps: FloatArray, t_start: float) -> None:
        """Store the samples due up to ``t_to`` (within the last step) from the step's dense output."""
        j = self.next_sample
        while j < len(self.sample_times) and self.sample_times[j] <= t_to:
            j += 1
        if j == self.next_sample:
            return
        if dense is None:
            dense = solver.dense_output()
        for sample_t in self.sample_times[self.next_sample : j]:
            ts = float(sample_t)
            y = dense(ts) if ts != float(solver.t) else solver.y
            temps = target + (start_temps - target) * math.exp(-(ts - t_start))
            self.samples.append(self._row(ts, float(y[0]), float(y[1]), np.asarray(y[2:], dtype=float), temps))
        self.next_sample = j


register(ReferenceSolver())
