"""Attractors found, not waited for: the rolling motion as a fixed point of a return map.

The model is symmetric under θ → θ + 2π/n with a cyclic relabelling of the tubes (tube i at
θ + 2π/n sees what tube i + 1 sees at θ). A rolling motion is therefore a periodic orbit of
(θ mod 2π/n, ω, T_1..T_n) up to that relabelling, and one turn of 2π/n is one *cycle*.

* **Section Σ**: a tube enters the illumination zone (ψ = 0 moving forward, ψ = θ0 moving
  backward), which happens exactly once per cycle. On Σ the angle is fixed, so a point of Σ
  is z = (ω, u_0, …, u_{n−1}) with u_k = T_{(j + k) mod n} for the entering tube j.
* **Return map** P: Σ → Σ, one cycle of the event-accurate ``reference`` solver (zone edges
  and stops located exactly), from a state built on Σ to the next zone entry.
* **Shooting**: Newton on P(z) − z = 0 with a forward-difference Jacobian (relative step
  :data:`JACOBIAN_STEP`) and step halving, started from the trajectory after
  :data:`WARMUP_RETURNS` returns. Converged when |P(z) − z|∞ / |z|∞ ≤ :data:`TOLERANCE`.
* **Floquet multipliers**: the eigenvalues of DP at the fixed point (central differences,
  relative step :data:`FLOQUET_STEP`); the orbit is stable when all lie inside the unit circle.
  Σ is transverse to the flow, so the trivial multiplier 1 is not among them.
* **Reached, not just found**: a stable fixed point is taken as the attractor of the run only
  if the run's own returns were approaching it (their distance to it decreasing).
* **Fallback**: otherwise the returns are iterated until the distance to the limit, estimated
  from the contraction of successive differences (d_k ρ / (1 − ρ)), is within
  :data:`TOLERANCE`, retrying Newton every :data:`RETRY_EVERY` returns; a wheel that comes to
  rest for good ends in the static state. Where neither converges within the budget the
  result is *not converged*: its values are NaN and it carries its residual.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from lce_car_ros.core.cycle_kernel import STATUS_SECTION, cycle_kernel
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.model import TWO_PI, FloatArray, pack
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import (
    COL_OMEGA,
    COL_T,
    COL_TEMPERATURE,
    COL_THETA,
    EV_KIND,
    EV_STATE,
    EV_T,
    EV_TUBE,
    EventKind,
    RunSettings,
    Trajectory,
)
from lce_car_ros.core.solvers.compiled import kernels
from lce_car_ros.core.solvers.reference import ReferenceRun, WheelState, zones_ahead, zones_at

TOLERANCE = 1.0e-9  # relative: |P(z) − z|∞ / |z|∞ (shooting) or the extrapolated distance (returns)
JACOBIAN_STEP = 1.0e-6  # relative finite-difference step of the Newton Jacobian
FLOQUET_STEP = 1.0e-5  # relative central-difference step of the multipliers' Jacobian
WARMUP_RETURNS = 3
MAX_NEWTON = 12
MAX_RETURNS = 3000
RETRY_EVERY = 40
MAX_CYCLE_TIME = 500.0  # τ: a cycle that takes longer (without the wheel stopping for good) is not a rolling cycle
RTOL = ATOL = 1.0e-12
FAST_FLOOR = 1e-3  # the compiled kernel hands a cycle back to the reference solver when ω·sgn ω < this × |ω(0)|

_I_THETA = EV_STATE
_I_OMEGA = EV_STATE + 1
_I_WORK = EV_STATE + 2  # drive, damping, rolling
_I_TEMPERATURE = EV_STATE + 5


@dataclass(frozen=True)
class SectionPoint:
    """A point of Σ: ``z`` = (ω, u_0..u_{n−1}) (ω in 1/τ, u in T_e), moving in ``direction`` (±1)."""

    direction: float
    z: tuple[float, ...]

    @property
    def vector(self) -> FloatArray:
        return np.array(self.z, dtype=float)


@dataclass(frozen=True)
class Cycle:
    """What one application of the return map did.

    ``end`` is None when the wheel came to rest for good (``stuck``) or reached no zone entry
    within :data:`MAX_CYCLE_TIME`. Works are per cycle; temperatures are the extremes over all
    tubes (each tube's range over a full turn, by the symmetry); ``omega_min`` is the smallest
    ω seen (samples and events; NaN unless sampled).
    """

    end: SectionPoint | None
    stuck: bool
    rolling: bool  # turned by direction · 2π/n without reversing
    period: float
    dtheta: float
    drive_work: float
    damping_work: float
    rolling_work: float
    temperature_min: float
    temperature_max: float
    omega_min: float
    stops: int
    final: WheelState


@dataclass(frozen=True)
class Attractor:
    """Where a run ends up: a rolling limit cycle, the static state, or not converged.

    Values are those of the attractor (NaN where they do not exist or did not converge):
    v̄ [L_i/τ], A [L_i], period [τ per 2π/n], works per cycle [m L_i²/τ²], ``min_speed``
    (R · min ω over the cycle). ``multipliers`` are the Floquet multipliers (empty for the
    static state, whose stiction-held rest is stable). ``section`` is the fixed point on Σ.
    """

    pattern: Pattern
    converged: bool
    method: str  # "shooting", "returns", "rest", or "none" when not converged
    residual: float
    multipliers: tuple[complex, ...]
    mean_speed: float
    amplitude: float
    period: float
    drive_work: float
    damping_work: float
    net_work: float
    min_speed: float
    direction: float
    section: tuple[float, ...]
    returns: int  # return-map evaluations used
    reason: str = ""
    cycles: int = 1  # the orbit closes after this many cycles of 2π/n (2: after a period doubling)
    rest_angle: float = math.nan
    compute_s: float = field(default=0.0, compare=False)

    @property
    def stable(self) -> bool:
        return all(abs(m) < 1.0 for m in self.multipliers)

    @property
    def spectral_radius(self) -> float:
        return max((abs(m) for m in self.multipliers), default=0.0)

    def as_dict(self) -> dict[str, object]:
        def num(v: float) -> float | None:
            return v if math.isfinite(v) else None

        return {
            "pattern": self.pattern.value,
            "converged": self.converged,
            "method": self.method,
            "residual": num(self.residual),
            "multipliers": [[m.real, m.imag] for m in self.multipliers],
            "stable": self.stable if self.converged else None,
            "mean_speed": num(self.mean_speed),
            "amplitude": num(self.amplitude),
            "period": num(self.period),
            "drive_work": num(self.drive_work),
            "damping_work": num(self.damping_work),
            "net_work": num(self.net_work),
            "min_speed": num(self.min_speed),
            "direction": self.direction,
            "section": list(self.section),
            "returns": self.returns,
            "cycles": self.cycles,
            "reason": self.reason,
            "rest_angle": num(self.rest_angle),
        }


class ReturnMap:
    """P: Σ → Σ for one parameter set (see the module doc)."""

    def __init__(self, parameters: Parameters, rtol: float = RTOL, atol: float = ATOL, power: int = 1,
                 fast: bool = True) -> None:
        self.parameters = parameters
        self.packed = pack(parameters)
        self.fast = fast  # the compiled θ-stepping kernel where ω stays away from 0 (module doc)
        self.rtol = rtol
        self.atol = atol
        self.power = power  # this map is P applied ``power`` times (a period-``power`` orbit is its fixed point)
        self.n = parameters.tube_count
        self.phases = TWO_PI * np.arange(self.n) / self.n
        self.evaluations = 0

    def state_on(self, point: SectionPoint) -> WheelState:
        """The full state at ``point``, with tube 0 the one entering (θ = 0 forward, θ0 backward)."""
        direction = 1.0 if point.direction > 0 else -1.0
        theta = 0.0 if direction > 0 else float(self.parameters.illumination_angle)
        zone = self.parameters.illumination_angle
        lit = [bool(kernels().is_lit(theta + direction * 1e-9, float(ph), zone)) for ph in self.phases]
        lit[0] = True
        omega, *temps = point.z
        return WheelState(0.0, theta, float(omega), tuple(float(v) for v in temps), tuple(lit), True, direction)

    def point_at(self, event: FloatArray, direction: float) -> SectionPoint:
        j = int(event[EV_TUBE])
        temps = event[_I_TEMPERATURE : _I_TEMPERATURE + self.n]
        relabelled = (float(temps[(j + k) % self.n]) for k in range(self.n))
        return SectionPoint(direction, (float(event[_I_OMEGA]), *relabelled))

    def advance(self, state: WheelState, sample_dt: float | None = None) -> Cycle:
        """Integrate from ``state`` to the next zone entry (or to rest for good)."""
        self.evaluations += 1
        if self.fast and state.moving and state.omega * state.direction > 0:
            c = self._fast(state)
            if c is not None:
                return c
        return self._reference(state, sample_dt)

    def _fast(self, state: WheelState) -> Cycle | None:
        """The cycle by :func:`~lce_car_ros.core.cycle_kernel.cycle_kernel`; None where it hands back."""
        status, t, theta, omega, temps, lit, works, t_min, t_max, speed_min, entering = cycle_kernel(
            self.packed, state.theta, state.omega, np.array(state.temperature, dtype=float),
            np.array(state.lit, dtype=np.bool_), state.direction, FAST_FLOOR * abs(state.omega), 2 * self.n + 8,
        )
        if status != STATUS_SECTION:
            return None
        relabelled = (float(temps[(entering + k) % self.n]) for k in range(self.n))
        end = SectionPoint(state.direction, (float(omega), *relabelled))
        dtheta = float(theta) - state.theta
        final = WheelState(state.t + float(t), float(theta), float(omega), tuple(float(v) for v in temps),
                           tuple(bool(v) for v in lit), True, state.direction)
        return Cycle(
            end=end, stuck=False, rolling=abs(dtheta - state.direction * TWO_PI / self.n) < 1e-6,
            period=float(t), dtheta=dtheta, drive_work=float(works[0]), damping_work=float(works[1]),
            rolling_work=float(works[2]), temperature_min=float(t_min), temperature_max=float(t_max),
            omega_min=float(speed_min), stops=0, final=final,
        )

    def _reference(self, state: WheelState, sample_dt: float | None = None) -> Cycle:
        settings = RunSettings(t_end=state.t + MAX_CYCLE_TIME, dt=1.0, sample_dt=sample_dt or MAX_CYCLE_TIME)
        run = ReferenceRun(self.parameters, settings, self.rtol, self.atol, start=state, samples=sample_dt is not None)
        t_min, t_max = float(np.min(state.temperature)), float(np.max(state.temperature))
        stops = 0
        seen = 0
        start_theta = state.theta
        while run.t < run.t_end:
            if run.at_rest_for_good():
                return self._cycle(None, True, False, run, state, start_theta, t_min, t_max, stops)
            run.step_segment()
            for event in run.events[seen:]:
                temps = event[_I_TEMPERATURE : _I_TEMPERATURE + self.n]
                t_min = min(t_min, float(temps.min()))
                t_max = max(t_max, float(temps.max()))
                kind = int(event[EV_KIND])
                if kind == EventKind.STOP:
                    stops += 1
                elif kind == EventKind.ENTER:
                    direction = 1.0 if event[_I_OMEGA] > 0 or (event[_I_OMEGA] == 0 and run.direction > 0) else -1.0
                    end = self.point_at(event, direction)
                    dtheta = float(event[_I_THETA]) - start_theta
                    rolling = (
                        direction == state.direction
                        and abs(dtheta - direction * TWO_PI / self.n) < 1e-6
                    )
                    return self._cycle(end, False, rolling, run, state, start_theta, t_min, t_max, stops, event)
            seen = len(run.events)
        return self._cycle(None, False, False, run, state, start_theta, t_min, t_max, stops)

    def _cycle(
        self, end: SectionPoint | None, stuck: bool, rolling: bool, run: ReferenceRun, start: WheelState,
        start_theta: float, t_min: float, t_max: float, stops: int, event: FloatArray | None = None,
    ) -> Cycle:
        if event is not None:
            t_now, theta_now = float(event[EV_T]), float(event[_I_THETA])
            works = event[_I_WORK : _I_WORK + 3]
        else:
            t_now, theta_now = run.t, run.theta
            works = run.work
        omega_min = math.nan
        if len(run.samples) > 1:
            sense = start.direction
            omegas = [sense * float(row[2]) for row in run.samples if row[0] <= t_now]
            omegas += [sense * float(e[_I_OMEGA]) for e in run.events]
            omega_min = min(omegas)
        return Cycle(
            end=end, stuck=stuck, rolling=rolling, period=t_now - start.t, dtheta=theta_now - start_theta,
            drive_work=float(works[0]), damping_work=float(works[1]), rolling_work=float(works[2]),
            temperature_min=t_min, temperature_max=t_max, omega_min=omega_min, stops=stops, final=run.state(),
        )

    def __call__(self, point: SectionPoint, sample_dt: float | None = None) -> Cycle:
        """P^power from ``point``: the cycles' times, angles and works add up, extremes combine."""
        c = self.advance(self.state_on(point), sample_dt)
        for _ in range(self.power - 1):
            if c.end is None or not c.rolling:
                return c
            d = self.advance(self.state_on(c.end), sample_dt)
            c = Cycle(
                end=d.end, stuck=d.stuck, rolling=d.rolling, period=c.period + d.period, dtheta=c.dtheta + d.dtheta,
                drive_work=c.drive_work + d.drive_work, damping_work=c.damping_work + d.damping_work,
                rolling_work=c.rolling_work + d.rolling_work, temperature_min=min(c.temperature_min, d.temperature_min),
                temperature_max=max(c.temperature_max, d.temperature_max), omega_min=min(c.omega_min, d.omega_min),
                stops=c.stops + d.stops, final=d.final,
            )
        return c

    def with_power(self, power: int) -> ReturnMap:
        twin = ReturnMap(self.parameters, self.rtol, self.atol, power)
        twin.evaluations = self.evaluations
        return twin

    def image(self, point: SectionPoint) -> FloatArray | None:
        """P(z) as a vector, or None where P leaves the rolling motion (rest, reversal)."""
        c = self(point)
        return c.end.vector if c.end is not None and c.rolling else None


def relative_residual(z: FloatArray, pz: FloatArray) -> float:
    scale = max(float(np.max(np.abs(z))), 1e-300)
    return float(np.max(np.abs(pz - z))) / scale


def _steps(z: FloatArray, rel: float) -> FloatArray:
    scale = float(np.max(np.abs(z)))
    return np.maximum(np.abs(z), 1e-3 * scale) * rel


def jacobian(pmap: ReturnMap, point: SectionPoint, pz: FloatArray | None = None, *, central: bool = False,
             rel: float | None = None) -> FloatArray | None:
    """DP at ``point`` (shape (n+1, n+1)) by finite differences; None if a perturbed point fails."""
    z = point.vector
    h = _steps(z, rel if rel is not None else (FLOQUET_STEP if central else JACOBIAN_STEP))
    if pz is None and not central:
        pz = pmap.image(point)
        if pz is None:
            return None
    m = z.shape[0]
    jac = np.empty((m, m))
    for k in range(m):
        up = z.copy()
        up[k] += h[k]
        f_up = pmap.image(SectionPoint(point.direction, tuple(up)))
        if f_up is None:
            return None
        if central:
            down = z.copy()
            down[k] -= h[k]
            f_down = pmap.image(SectionPoint(point.direction, tuple(down)))
            if f_down is None:
                return None
            jac[:, k] = (f_up - f_down) / (2.0 * h[k])
        else:
            assert pz is not None
            jac[:, k] = (f_up - pz) / h[k]
    return jac


def multipliers(pmap: ReturnMap, point: SectionPoint) -> tuple[complex, ...]:
    """Floquet multipliers at a fixed point (eigenvalues of DP, largest modulus first)."""
    jac = jacobian(pmap, point, central=True)
    if jac is None:
        return ()
    eig = np.linalg.eigvals(jac)
    order = np.argsort(-np.abs(eig))
    return tuple(complex(e) for e in eig[order])


@dataclass(frozen=True)
class Shot:
    """The outcome of Newton shooting: the last iterate, its residual, whether it converged."""

    point: SectionPoint
    residual: float
    converged: bool
    iterations: int


def shoot(
    pmap: ReturnMap, start: SectionPoint, *, tolerance: float = TOLERANCE, max_iterations: int = MAX_NEWTON,
) -> Shot:
    """Newton on P(z) − z = 0 from ``start`` (step halving when a step does not reduce the residual)."""
    point = start
    pz = pmap.image(point)
    if pz is None:
        return Shot(point, math.inf, False, 0)
    z = point.vector
    res = relative_residual(z, pz)
    for it in range(max_iterations):
        if res <= tolerance:
            return Shot(point, res, True, it)
        jac = jacobian(pmap, point, pz)
        if jac is None:
            return Shot(point, res, False, it)
        try:
            step = np.linalg.solve(jac - np.eye(z.shape[0]), -(pz - z))
        except np.linalg.LinAlgError:
            return Shot(point, res, False, it)
        lam = 1.0
        for _ in range(6):
            trial_z = z + lam * step
            trial = SectionPoint(point.direction, tuple(float(v) for v in trial_z))
            if trial_z[0] * point.direction > 0:
                f = pmap.image(trial)
                if f is not None:
                    r = relative_residual(trial_z, f)
                    if r < res:
                        point, z, pz, res = trial, trial_z, f, r
                        break
            lam *= 0.5
        else:
            return Shot(point, res, False, it + 1)
    return Shot(point, res, res <= tolerance, max_iterations)


@dataclass(frozen=True)
class SearchBudget:
    """Limits of one attractor search, all counts of work (never of time: the same search gives
    the same answer on an idle machine and under load)."""

    warmup_returns: int = WARMUP_RETURNS
    max_newton: int = MAX_NEWTON
    max_returns: int = MAX_RETURNS
    retry_every: int = RETRY_EVERY
    tolerance: float = TOLERANCE


def _static(cycle: Cycle, evaluations: int, started: float) -> Attractor:
    return Attractor(
        pattern=Pattern.STATIC, converged=True, method="rest", residual=0.0, multipliers=(),
        mean_speed=0.0, amplitude=0.0, period=math.nan, drive_work=0.0, damping_work=0.0, net_work=0.0,
        min_speed=0.0, direction=0.0, section=(), returns=evaluations, rest_angle=cycle.final.theta % TWO_PI,
        compute_s=time.perf_counter() - started,
    )


def _not_converged(residual: float, reason: str, evaluations: int, started: float) -> Attractor:
    nan = math.nan
    return Attractor(
        pattern=Pattern.UNDETERMINED, converged=False, method="none", residual=residual, multipliers=(),
        mean_speed=nan, amplitude=nan, period=nan, drive_work=nan, damping_work=nan, net_work=nan,
        min_speed=nan, direction=nan, section=(), returns=evaluations, reason=reason,
        compute_s=time.perf_counter() - started,
    )


def orbit(pmap: ReturnMap, point: SectionPoint, method: str, residual: float, started: float,
          mults: tuple[complex, ...] | None = None, sample_dt: float = 0.01) -> Attractor:
    """The attractor values of the rolling orbit through the fixed point ``point``."""
    p = pmap.parameters
    mults = multipliers(pmap, point) if mults is None else mults
    c = pmap(point, sample_dt=sample_dt)
    k = pmap.power
    return Attractor(
        pattern=Pattern.SELF_PROPULSION, converged=True, method=method, residual=residual, multipliers=mults,
        mean_speed=p.wheel_radius * c.dtheta / c.period,
        amplitude=p.displacement_gain * (c.temperature_max - c.temperature_min),
        period=c.period / k, drive_work=c.drive_work / k, damping_work=c.damping_work / k,
        net_work=(c.drive_work - c.damping_work) / k, min_speed=p.wheel_radius * c.omega_min,
        direction=point.direction, section=point.z, returns=pmap.evaluations, cycles=k,
        compute_s=time.perf_counter() - started,
    )


def _distance(a: SectionPoint, b: SectionPoint) -> float:
    return float(np.max(np.abs(a.vector - b.vector)))


def _approaching(trail: list[SectionPoint], fixed: SectionPoint, tolerance: float) -> bool:
    scale = max(float(np.max(np.abs(fixed.vector))), 1e-300)
    d = [_distance(q, fixed) / scale for q in trail[-3:]]
    return d[-1] <= max(tolerance, 1e-7) or all(b < a for a, b in itertools.pairwise(d))


def settled_state(parameters: Parameters, attractor: Attractor) -> WheelState:
    """A state on ``attractor``: its orbit's section point (tube 0 entering), or, for the static
    state, the wheel at rest at its rest angle with settled ropes (lit T0, dark 0)."""
    if attractor.pattern is Pattern.SELF_PROPULSION and attractor.converged:
        return ReturnMap(parameters).state_on(SectionPoint(attractor.direction, attractor.section))
    theta = attractor.rest_angle if math.isfinite(attractor.rest_angle) else float(parameters.initial_angle)
    n = parameters.tube_count
    lit = tuple(bool(kernels().is_lit(theta, TWO_PI * i / n, parameters.illumination_angle)) for i in range(n))
    temps = tuple(parameters.limit_temperature if on else 0.0 for on in lit)
    return WheelState(0.0, theta, 0.0, temps, lit, False, 1.0)


def orbit_trajectory(parameters: Parameters, attractor: Attractor, *, revolutions: int = 1,
                     sample_dt: float = 0.01) -> Trajectory | None:
    """The converged rolling orbit sampled over ``revolutions`` turns (2π), from its section point;
    None for an attractor that is not a converged rolling orbit. Times start at 0 on Σ."""
    if not (attractor.converged and attractor.pattern is Pattern.SELF_PROPULSION):
        return None
    start = settled_state(parameters, attractor)
    t_end = attractor.period * parameters.tube_count * revolutions
    run = ReferenceRun(parameters, RunSettings(t_end=t_end, dt=min(1.0, t_end), sample_dt=sample_dt),
                       RTOL, ATOL, start=start)
    run.integrate()
    return Trajectory(
        parameters=parameters, method="reference", samples=np.array(run.samples),
        events=np.array(run.events).reshape(-1, 8 + parameters.tube_count), moving_at_end=run.moving,
        steps=run.rhs_evaluations,
    )


def final_state(trajectory: Trajectory, parameters: Parameters | None = None) -> WheelState:
    """The state at the end of a solved run (any method), to search for its attractor from.

    ``parameters``: those in force at the end, where they changed during the run (a twin bag).
    """
    p = parameters or trajectory.parameters
    row = trajectory.final
    theta, omega = float(row[COL_THETA]), float(row[COL_OMEGA])
    moving = bool(trajectory.moving_at_end) and omega != 0.0
    direction = 1.0 if omega >= 0.0 else -1.0
    lit = zones_ahead(p, theta, direction) if moving else zones_at(p, theta)
    temps = tuple(float(v) for v in row[COL_TEMPERATURE:])
    return WheelState(float(row[COL_T]), theta, omega if moving else 0.0, temps, lit, moving, direction)


def find_attractor(parameters: Parameters, start: WheelState | None = None,
                   budget: SearchBudget = SearchBudget()) -> Attractor:
    """The attractor that the motion from ``start`` (default: the initial condition) settles on."""
    return _Search(parameters, budget).run(start or WheelState.initial(parameters))


class _Search:
    """One attractor search (module doc): warm-up returns, shooting, then iterated returns."""

    def __init__(self, parameters: Parameters, budget: SearchBudget) -> None:
        self.budget = budget
        self.pmap = ReturnMap(parameters)
        self.started = time.perf_counter()
        self.trail: list[SectionPoint] = []

    def run(self, start: WheelState) -> Attractor:
        values = (start.t, start.theta, start.omega, *start.temperature)
        if not all(math.isfinite(v) for v in values) or len(start.temperature) != self.pmap.n:
            return self._fail(math.inf, "the start state is not a finite state of this model")
        ended = self._warm_up(start)
        if ended is not None:
            return ended
        if self.budget.max_newton > 0:
            found = self._shoot()
            if found is not None:
                return found
        return self._iterate_returns()

    def _warm_up(self, start: WheelState) -> Attractor | None:
        first = self.pmap.advance(start)
        if first.stuck:
            return _static(first, self.pmap.evaluations, self.started)
        if first.end is None:
            return self._fail(math.inf, f"no zone entry within {MAX_CYCLE_TIME:g} τ")
        self.trail.append(first.end)
        for _ in range(self.budget.warmup_returns):
            c = self.pmap(self.trail[-1])
            if c.stuck:
                return _static(c, self.pmap.evaluations, self.started)
            if c.end is None:
                return self._fail(math.inf, "the wheel left the rolling motion")
            self.trail.append(c.end)
        return None

    def _fail(self, residual: float, reason: str) -> Attractor:
        return _not_converged(residual, reason, self.pmap.evaluations, self.started)

    def _shoot(self, power: int = 1) -> Attractor | None:
        """Newton on P^power from the last return; accepted only if stable and approached by the run."""
        b = self.budget
        pmap = self.pmap if power == 1 else self.pmap.with_power(power)
        shot = shoot(pmap, self.trail[-1], tolerance=b.tolerance, max_iterations=b.max_newton)
        self.pmap.evaluations = pmap.evaluations
        if not shot.converged or shot.point.direction != self.trail[-1].direction:
            return None
        mults = multipliers(pmap, shot.point)
        self.pmap.evaluations = pmap.evaluations
        if not mults or not all(abs(m) < 1.0 for m in mults):
            return None
        if not _approaching(self.trail[-1 - 2 * power :: power], shot.point, b.tolerance):
            return None
        found = orbit(pmap, shot.point, "shooting", shot.residual, self.started, mults)
        return replace(found, returns=pmap.evaluations)

    def _iterate_returns(self) -> Attractor:
        """Iterate P; converged when the lag-1 (or lag-2: a period-2 orbit) differences contract to the tolerance."""
        b = self.budget
        lags = (1, 2)
        diffs: dict[int, list[float]] = {lag: [] for lag in lags}
        estimate = math.inf
        for k in range(1, b.max_returns + 1):
            c = self.pmap(self.trail[-1])
            if c.stuck:
                return _static(c, self.pmap.evaluations, self.started)
            if c.end is None or not c.rolling:
                return self._fail(estimate, "the returns left the rolling motion (reversal or no zone entry)")
            scale = max(float(np.max(np.abs(c.end.vector))), 1e-300)
            self.trail.append(c.end)
            del self.trail[:-9]
            for lag in lags:
                if len(self.trail) > lag:
                    diffs[lag].append(_distance(self.trail[-1], self.trail[-1 - lag]) / scale)
            for lag in lags:
                d = diffs[lag][-3 * lag :: lag] if len(diffs[lag]) >= 3 * lag else []
                if len(d) < 3 or d[-2] <= 0:
                    continue
                rho = max(d[-1] / d[-2], d[-2] / d[-3] if d[-3] > 0 else 0.0)
                est = d[-1] * rho / (1.0 - rho) if rho < 1.0 else math.inf
                if lag == 1:
                    estimate = est
                if d[-1] == 0.0 or est <= b.tolerance:
                    pmap = self.pmap if lag == 1 else self.pmap.with_power(lag)
                    settled = orbit(pmap, c.end, "returns", est, self.started)
                    return replace(settled, returns=pmap.evaluations)
            if b.max_newton > 0 and k % b.retry_every == 0:
                period_two = len(diffs[2]) > 4 and diffs[2][-1] < 0.1 * diffs[1][-1]
                shot = self._shoot(2 if period_two else 1)
                if shot is not None:
                    return shot
        last = estimate if math.isfinite(estimate) else (diffs[1][-1] if diffs[1] else math.inf)
        return self._fail(last, f"no periodic orbit (1 or 2 cycles) within {b.max_returns} returns")
