"""Continuation of the rolling orbit in one parameter: folds, touch points, the static branch.

* **Rolling branch**: pseudo-arclength continuation of the fixed point of the return map
  (:mod:`.limit_cycle`) in X = (z, q), q = (value − start)/(stop − start) the parameter
  scaled to the range: predictor along the tangent (the null vector of D[P(z; q) − z],
  finite differences), corrector by Newton on [P(z; q) − z; t·(X − X_pred)] = 0, step
  adapted to the corrector's work. Each point carries its Floquet multipliers (eigenvalues of
  D_zP), so stable and unstable parts are told apart.
* **Fold** (saddle-node of cycles): dq/ds changes sign along the branch; the value is the
  vertex of the parabola through the three points around it.
* **Touch**: the orbit's smallest ω reaches 0, where stiction can catch the wheel; located by
  bisection in the parameter (the orbit re-solved by shooting at each trial value) to
  :data:`CHANGE_TOLERANCE`, and reported only where a converged orbit that touches was seen
  (a corrector that fails is not a touch).
* **Static branch**: a wheel at rest at angle θ, its ropes settled (lit T0, dark 0), stays at
  rest while |M_F(θ)| ≤ 2 g δ M. The branch exists where some θ satisfies this; its
  ``holding`` fraction is the share of rest angles in a cycle that do.
* **Flip / torus**: a real multiplier through −1 (period doubling) or a complex pair through
  the unit circle, bisected in the parameter to :data:`CHANGE_TOLERANCE` (relative).
* **Lost** (after a flip or torus): the attractor that takes over is followed from the stable
  orbit at the flip in steps of :data:`FOLLOW_STEP` · |flip − start|, each searched from the
  previous one's state (period 1 or 2), and its end bracketed by :data:`FOLLOW_BISECTIONS`
  halvings. The end is classified (:class:`EndKind`): *subcritical* (nothing rolling is found
  past the flip: the end is the flip), *touch* (the last rolling orbit stops within its
  cycle), *fold* (the wheel rests past the end although the orbit never reached ω = 0) or
  *cascade* (no 1- or 2-cycle attractor converges past it). The steps depend on the start and
  the flip, never on the stop: any stop past the end gives the same end.
* **Critical value**: the first fold, touch or flip met when following the stable rolling
  branch from the rolling end of the range, i.e. where the stable rolling orbit is lost; it
  depends on neither initial conditions nor run length. (Near T0's threshold the flip comes
  3e-5 before the touch; for θ0 the flip is the only bifurcation before the branch is lost.)
  The **bistable range** is where the stable rolling orbit and the static state coexist.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from lce_car_ros.core.errors import LceCarError, ParameterError
from lce_car_ros.core.limit_cycle import (
    TOLERANCE,
    Attractor,
    ReturnMap,
    SearchBudget,
    SectionPoint,
    find_attractor,
    multipliers,
    relative_residual,
    settled_state,
    shoot,
)
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.model import TWO_PI, FloatArray
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.reference import WheelState

FD_STEP = 1.0e-6  # relative finite-difference step in z; q steps by FD_STEP absolute
DEFAULT_STEP = 0.02  # initial arclength step (in the scaled variables)
MAX_STEP = 0.08
MIN_STEP = 1.0e-5
MAX_CORRECTOR = 8
DEFAULT_MAX_POINTS = 200
STATIC_ANGLES = 2048
FOLLOW_STEP = 1e-3  # past a flip, the attractor is followed in steps of this share of |flip − start|
FOLLOW_STEPS = 100
FOLLOW_BISECTIONS = 10  # the end of the followed attractor is bracketed to FOLLOW_STEP·|flip − start| / 2**10
CHANGE_TOLERANCE = 1e-7  # relative: a change of stability (flip, torus) is bisected to this share of its value
# Near a flip the returns contract slowly (a multiplier near −1): an attractor that has not
# converged within this budget counts as lost, so LOST may fall slightly early, never late.
FOLLOW_BUDGET = SearchBudget(max_returns=150, retry_every=25)


class BifurcationKind(enum.Enum):
    FOLD = "fold"  # saddle-node of cycles: a real multiplier through +1, or dq/ds changes sign
    FLIP = "flip"  # period doubling: a real multiplier through −1
    TORUS = "torus"  # a complex pair through the unit circle
    TOUCH = "touch"  # the orbit's smallest ω reaches 0
    LOST = "lost"  # past a flip or torus: the rolling attractor, followed as it changes, ends here


@dataclass(frozen=True)
class BranchPoint:
    """One orbit of the rolling branch: ``value`` of the parameter and the orbit's values."""

    value: float
    section: tuple[float, ...]
    mean_speed: float
    amplitude: float
    period: float
    min_speed: float
    multipliers: tuple[complex, ...]

    @property
    def stable(self) -> bool:
        return all(abs(m) < 1.0 for m in self.multipliers)

    def as_dict(self) -> dict[str, object]:
        return {
            "value": self.value, "mean_speed": self.mean_speed, "amplitude": self.amplitude,
            "period": self.period, "min_speed": self.min_speed, "stable": self.stable,
            "multipliers": [[m.real, m.imag] for m in self.multipliers], "section": list(self.section),
        }


class EndKind(enum.Enum):
    """How the rolling attractor followed past a flip ends (:data:`BifurcationKind.LOST`)."""

    SUBCRITICAL = "subcritical"  # nothing rolling takes over past the flip: the wheel comes to rest there
    TOUCH = "touch"  # its orbit stops within a cycle (ω_min = 0), and past the end stiction holds the wheel
    FOLD = "fold"  # past the end the wheel rests, though the orbit never reached ω = 0 (a fold of cycles)
    # past the end no 1- or 2-cycle attractor converges within FOLLOW_BUDGET (further doublings,
    # chaos, or convergence too slow to tell): named, not hidden
    CASCADE = "cascade"


@dataclass(frozen=True)
class Bifurcation:
    kind: BifurcationKind
    value: float
    mean_speed: float
    end: EndKind | None = None  # for LOST: what happens there
    cycles: int = 1  # for LOST: the followed attractor's cycles (2 after a flip) at the end


@dataclass(frozen=True)
class StaticBranch:
    """Where stiction holds a settled wheel: ``holding[i]`` of the rest angles at ``values[i]``."""

    values: tuple[float, ...]
    holding: tuple[float, ...]

    def exists_at(self, value: float) -> bool:
        i = int(np.argmin(np.abs(np.array(self.values) - value)))
        return self.holding[i] > 0.0


@dataclass(frozen=True)
class Branch:
    """The result of one continuation (see the module doc)."""

    name: str
    start: float
    stop: float
    points: tuple[BranchPoint, ...]
    bifurcations: tuple[Bifurcation, ...]
    static: StaticBranch
    end_reason: str

    @property
    def critical(self) -> Bifurcation | None:
        """Where the stable rolling orbit is lost, on the way from the rolling end (None: not in the range).

        The first bifurcation met when it is a fold or touch (the orbit ends); when it is a flip
        (or torus), the period-1 orbit only loses stability there, and the critical value is where
        the rolling attractor that takes over (period 2 after a flip), followed as the parameter
        moves on, ends (``LOST``; the flip itself if that could not be followed).
        """
        if not self.bifurcations:
            return None
        first = self.bifurcations[0]
        if first.kind in (BifurcationKind.FLIP, BifurcationKind.TORUS):
            return next((b for b in self.bifurcations if b.kind is BifurcationKind.LOST), first)
        return first

    @property
    def bistable_range(self) -> tuple[float, float] | None:
        """The values where a stable rolling orbit and the static state coexist (within the range)."""
        stable = [pt.value for pt in self.points if pt.stable and self.static.exists_at(pt.value)]
        if not stable:
            return None
        lo, hi = min(stable), max(stable)
        c = self.critical
        if c is not None:
            lo, hi = min(lo, c.value), max(hi, c.value)
        return lo, hi

    def as_dict(self) -> dict[str, object]:
        c = self.critical
        bistable = self.bistable_range
        return {
            "name": self.name, "start": self.start, "stop": self.stop,
            "critical": None if c is None else {"kind": c.kind.value, "value": c.value,
                                                "end": None if c.end is None else c.end.value},
            "bifurcations": [{"kind": b.kind.value, "value": b.value, "mean_speed": b.mean_speed,
                              "end": None if b.end is None else b.end.value, "cycles": b.cycles}
                             for b in self.bifurcations],
            "bistable_range": None if bistable is None else list(bistable),
            "end_reason": self.end_reason,
            "points": [pt.as_dict() for pt in self.points],
            "static": {"values": list(self.static.values), "holding": list(self.static.holding)},
        }


class ContinuationError(LceCarError):
    """Continuation cannot start (no rolling orbit at either end of the range)."""


def static_holding(p: Parameters, angles: int = STATIC_ANGLES) -> float:
    """The share of rest angles θ ∈ [0, 2π/n) at which stiction holds the settled wheel."""
    n = p.tube_count
    theta = np.linspace(0.0, TWO_PI / n, angles, endpoint=False)
    phases = TWO_PI * np.arange(n) / n
    psi = np.mod(theta[:, None] + phases[None, :], TWO_PI)
    lit = psi <= p.illumination_angle
    x = p.displacement_gain * p.limit_temperature
    torque = p.gravity * x * np.sum(np.where(lit, np.cos(0.5 * p.illumination_angle - theta[:, None]
                                                         - phases[None, :]), 0.0), axis=1)
    return float(np.mean(np.abs(torque) <= p.stiction_torque))


class _Problem:
    """G(z, q) = P(z; p(q)) − z for one parameter over [start, stop]."""

    def __init__(self, base: Parameters, name: str, start: float, stop: float, direction: float) -> None:
        self.base = base
        self.name = name
        self.start = start
        self.stop = stop
        self.direction = direction
        self._maps: dict[float, ReturnMap] = {}

    def value(self, q: float) -> float:
        return self.start + q * (self.stop - self.start)

    def pmap(self, q: float) -> ReturnMap | None:
        if q not in self._maps:
            if len(self._maps) > 64:
                self._maps.clear()
            try:
                self._maps[q] = ReturnMap(self.base.replace(**{self.name: self.value(q)}))
            except ParameterError:
                return None
        return self._maps[q]

    def residual(self, x: FloatArray) -> FloatArray | None:
        z, q = x[:-1], float(x[-1])
        pmap = self.pmap(q)
        if pmap is None or z[0] * self.direction <= 0:
            return None
        image = pmap.image(SectionPoint(self.direction, tuple(float(v) for v in z)))
        return None if image is None else image - z

    def jacobian(self, x: FloatArray, gx: FloatArray) -> FloatArray | None:
        m = x.shape[0]
        jac = np.empty((m - 1, m))
        scale = float(np.max(np.abs(x[:-1])))
        for k in range(m):
            h = FD_STEP if k == m - 1 else max(abs(x[k]), 1e-3 * scale) * FD_STEP
            xk = x.copy()
            xk[k] += h
            g = self.residual(xk)
            if g is None:
                xk[k] -= 2 * h
                g = self.residual(xk)
                if g is None:
                    return None
                h = -h
            jac[:, k] = (g - gx) / h
        return jac


def _tangent(jac: FloatArray, previous: FloatArray | None, toward: float) -> FloatArray:
    t: FloatArray = np.linalg.svd(jac)[2][-1]
    t = t / np.linalg.norm(t)
    if previous is not None:
        return t if float(t @ previous) >= 0 else -t
    return t if t[-1] * toward >= 0 else -t


def _point(problem: _Problem, x: FloatArray, jac: FloatArray) -> BranchPoint | None:
    q = float(x[-1])
    pmap = problem.pmap(q)
    assert pmap is not None
    point = SectionPoint(problem.direction, tuple(float(v) for v in x[:-1]))
    c = pmap(point, sample_dt=0.005)
    if c.end is None or not c.rolling:
        return None
    p = pmap.parameters
    dp = jac[:, :-1] + np.eye(jac.shape[0])
    eig = np.linalg.eigvals(dp)
    mults = tuple(complex(e) for e in eig[np.argsort(-np.abs(eig))])
    return BranchPoint(
        value=problem.value(q), section=point.z, mean_speed=p.wheel_radius * c.dtheta / c.period,
        amplitude=p.displacement_gain * (c.temperature_max - c.temperature_min), period=c.period,
        min_speed=p.wheel_radius * c.omega_min if c.stops == 0 else 0.0, multipliers=mults,
    )


def _correct(problem: _Problem, x_pred: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """Chord-Newton on [G(X); t·(X − X_pred)] = 0 from the prediction; the Jacobian at the result."""
    x = x_pred.copy()
    g = problem.residual(x)
    if g is None:
        return None
    jac = problem.jacobian(x, g)
    if jac is None:
        return None
    big = np.vstack([jac, t])
    for _ in range(MAX_CORRECTOR):
        h = np.concatenate([g, [float(t @ (x - x_pred))]])
        try:
            dx = np.linalg.solve(big, -h)
        except np.linalg.LinAlgError:
            return None
        x = x + dx
        g = problem.residual(x)
        if g is None:
            return None
        if relative_residual(x[:-1], x[:-1] + g) <= TOLERANCE:
            final = problem.jacobian(x, g)
            return None if final is None else (x, g, final)
    return None


def _fold_value(xs: list[FloatArray], problem: _Problem) -> float:
    """The extreme q of the parabola through the last three branch points, as a parameter value."""
    qs = [float(x[-1]) for x in xs[-3:]]
    s = [0.0]
    for a, b in zip(xs[-3:], xs[-2:], strict=False):
        s.append(s[-1] + float(np.linalg.norm(b - a)))
    coeff = np.polyfit(s, qs, 2)
    if coeff[0] == 0:
        return problem.value(qs[1])
    s_star = -coeff[1] / (2 * coeff[0])
    return problem.value(float(np.polyval(coeff, min(max(s_star, s[0]), s[-1]))))


def _stability_change(a: BranchPoint, b: BranchPoint) -> Bifurcation | None:
    """The bifurcation between two neighbouring points whose stability differs (interpolated)."""
    if a.stable == b.stable or not a.multipliers or not b.multipliers:
        return None
    ma, mb = a.multipliers[0], b.multipliers[0]
    ra, rb = abs(ma), abs(mb)
    w = (1.0 - ra) / (rb - ra) if rb != ra else 0.5
    value = a.value + w * (b.value - a.value)
    speed = a.mean_speed + w * (b.mean_speed - a.mean_speed)
    if abs(ma.imag) > 1e-9 * ra or abs(mb.imag) > 1e-9 * rb:
        kind = BifurcationKind.TORUS
    else:
        kind = BifurcationKind.FOLD if (ma.real + mb.real) > 0 else BifurcationKind.FLIP
    return Bifurcation(kind, value, speed)


def _touch_value(problem: _Problem, good: FloatArray, q_bad: float) -> tuple[float, bool]:
    """Bisect between a point whose orbit keeps ω > 0 and a value where it touches, stops or is not
    found, to :data:`CHANGE_TOLERANCE` (relative). Returns the value and whether an orbit that
    touches ω = 0 was actually seen (a converged orbit with a stop or ω_min ≤ 0): only then is
    it a touch; where the orbit is merely not found it is not called one."""
    lo_q, hi_q = float(good[-1]), q_bad
    z = good[:-1]
    seen = False
    tolerance = CHANGE_TOLERANCE * max(abs(problem.value(lo_q)), abs(problem.value(hi_q)))
    for _ in range(60):
        if abs(problem.value(hi_q) - problem.value(lo_q)) <= tolerance:
            break
        mid = 0.5 * (lo_q + hi_q)
        pmap = problem.pmap(mid)
        if pmap is None:
            hi_q = mid
            continue
        shot = shoot(pmap, SectionPoint(problem.direction, tuple(float(v) for v in z)))
        touched = True
        if shot.converged:
            c = pmap(shot.point, sample_dt=0.005)
            touched = c.end is None or c.stops > 0 or c.omega_min <= 0.0
            seen = seen or touched
        if touched:
            hi_q = mid
        else:
            lo_q, z = mid, shot.point.vector
    return problem.value(0.5 * (lo_q + hi_q)), seen


def _refine_change(problem: _Problem, stable: BranchPoint, unstable: BranchPoint,
                   kind: BifurcationKind) -> tuple[Bifurcation, BranchPoint]:
    """Bisect a change of stability between two branch points to :data:`CHANGE_TOLERANCE` (relative):
    at each trial value the orbit is re-solved by shooting from the stable side's and its
    multipliers decide. Returns the change and the stable orbit at the bracket's stable end, so
    that what follows depends on the branch's steps (and so on the range) only within the tolerance."""
    lo, hi = stable.value, unstable.value
    good = stable
    tolerance = CHANGE_TOLERANCE * max(abs(lo), abs(hi))
    while abs(hi - lo) > tolerance:
        mid = 0.5 * (lo + hi)
        try:
            pmap = ReturnMap(problem.base.replace(**{problem.name: mid}))
        except ParameterError:
            hi = mid
            continue
        shot = shoot(pmap, SectionPoint(problem.direction, good.section))
        mults = multipliers(pmap, shot.point) if shot.converged else ()
        if mults and all(abs(m) < 1.0 for m in mults):
            c = pmap(shot.point)
            lo = mid
            good = BranchPoint(
                value=mid, section=shot.point.z, mean_speed=pmap.parameters.wheel_radius * c.dtheta / c.period,
                amplitude=good.amplitude, period=c.period, min_speed=good.min_speed, multipliers=mults,
            )
        else:
            hi = mid
    return Bifurcation(kind, 0.5 * (lo + hi), good.mean_speed), good


def _follow_attractor(problem: _Problem, last: BranchPoint, *, step: float = FOLLOW_STEP,
                      max_steps: int = FOLLOW_STEPS) -> Bifurcation | None:
    """Past a flip: step the parameter on from the stable orbit at the flip, each attractor searched
    from the previous one's state, and bisect where it stops rolling (None if it never does in range).

    The steps are ``step`` · |flip − start| in the parameter: fixed by the start and the flip, not by
    the range's stop (continuing to any stop past the end gives the same end)."""
    q = (last.value - problem.start) / (problem.stop - problem.start)
    step = step * abs(q)
    p_last = problem.base.replace(**{problem.name: last.value})
    state = ReturnMap(p_last).state_on(SectionPoint(problem.direction, last.section))
    good_q, good_state = q, state
    good: Attractor | None = None
    for _ in range(max_steps):
        trial = good_q + step
        if trial > 1.0 or problem.pmap(trial) is None:
            return None
        a = _attractor_at(problem, trial, good_state)
        if not _rolls(a):
            lo_q, hi_q, bad = good_q, trial, a
            for _ in range(FOLLOW_BISECTIONS):
                mid = 0.5 * (lo_q + hi_q)
                b = _attractor_at(problem, mid, good_state)
                if not _rolls(b):
                    hi_q, bad = mid, b
                else:
                    p_mid = problem.base.replace(**{problem.name: problem.value(mid)})
                    lo_q, good_state, good = mid, settled_state(p_mid, b), b
            speed = last.mean_speed if good is None else good.mean_speed
            if not bad.converged:  # just past the end the motion may leave too slowly to tell: a step past it
                bad = a if a.converged else find_attractor(
                    problem.base.replace(**{problem.name: problem.value(trial)}), good_state)
            return Bifurcation(BifurcationKind.LOST, problem.value(0.5 * (lo_q + hi_q)), speed,
                               end=_end_kind(good, bad), cycles=1 if good is None else good.cycles)
        good_q, good = trial, a
        good_state = settled_state(problem.base.replace(**{problem.name: problem.value(trial)}), a)
    return None


def _end_kind(good: Attractor | None, bad: Attractor) -> EndKind:
    """What ends the followed attractor, from the last rolling one and the first that is not."""
    if not bad.converged:
        return EndKind.CASCADE
    if good is None:
        return EndKind.SUBCRITICAL
    if good.min_speed <= 0.0:
        return EndKind.TOUCH  # the orbit's cycle contains a stop (ω = 0 reached exactly, events)
    return EndKind.FOLD


def _rolls(a: Attractor) -> bool:
    return a.converged and a.pattern is Pattern.SELF_PROPULSION


def _attractor_at(problem: _Problem, q: float, start: WheelState) -> Attractor:
    """The attractor at q searched from ``start`` (within :data:`FOLLOW_BUDGET`)."""
    p = problem.base.replace(**{problem.name: problem.value(q)})
    return find_attractor(p, start, FOLLOW_BUDGET)


def _rolling_start(base: Parameters, name: str, value: float) -> Attractor | None:
    try:
        p = base.replace(**{name: value})
    except ParameterError:
        return None
    a = find_attractor(p)
    return a if a.converged and a.pattern is Pattern.SELF_PROPULSION else None


def continue_orbit(
    base: Parameters, name: str, start: float, stop: float, *, max_points: int = DEFAULT_MAX_POINTS,
    static_points: int = 201,
) -> Branch:
    """Follow the rolling orbit of ``name`` from the rolling end of [start, stop] (module doc)."""
    if not (math.isfinite(start) and math.isfinite(stop)) or start == stop:
        raise ParameterError("START/STOP", (start, stop), "two different finite numbers")
    first = _rolling_start(base, name, start)
    lo, hi = start, stop
    if first is None:
        first = _rolling_start(base, name, stop)
        if first is None:
            raise ContinuationError(
                f"{name}: no converged rolling orbit at {start!r} or {stop!r} from the initial condition; "
                "allowed: a range with self-propulsion at one end"
            )
        lo, hi = stop, start
    problem = _Problem(base, name, lo, hi, first.direction)
    x = np.array([*first.section, 0.0])
    g = problem.residual(x)
    jac = problem.jacobian(x, g) if g is not None else None
    if g is None or jac is None:
        raise ContinuationError(f"{name}: the return map fails at the starting orbit ({lo!r})")
    xs = [x]
    first_point = _point(problem, x, jac)
    assert first_point is not None
    points = [first_point]
    bifurcations: list[Bifurcation] = []
    t = _tangent(jac, None, 1.0)
    ds = DEFAULT_STEP
    reason = f"reached the end of the range ({hi!r})"
    while len(points) < max_points:
        corrected = _correct(problem, x + ds * t, t)
        if corrected is None:
            if ds > MIN_STEP:
                ds *= 0.5
                continue
            reason = "the corrector failed at the smallest step (the orbit stops or leaves the rolling motion)"
            if problem.pmap(float((x + ds * t)[-1])) is None:
                reason = f"reached the end of {name}'s allowed range"
                break
            q_bad = float((x + 2 * MIN_STEP * t)[-1])
            last = points[-1]
            if problem.pmap(q_bad) is not None:
                value, seen = _touch_value(problem, x, q_bad)
                if seen:  # an orbit touching ω = 0 was found there: a touch, not a guess from v̄
                    bifurcations.append(Bifurcation(BifurcationKind.TOUCH, value, last.mean_speed))
                    reason = "the orbit touches ω = 0 (stiction can catch it)"
            break
        x_new, g, jac = corrected
        pt = _point(problem, x_new, jac)
        if pt is None:
            ds *= 0.5
            if ds < MIN_STEP:
                reason = "the orbit left the rolling motion"
                break
            continue
        if pt.min_speed <= 0.0:
            value, _ = _touch_value(problem, x, float(x_new[-1]))  # x_new's orbit itself touches
            bifurcations.append(Bifurcation(BifurcationKind.TOUCH, value, points[-1].mean_speed))
            reason = "the orbit touches ω = 0 (stiction can catch it)"
            break
        t_new = _tangent(jac, t, 1.0)
        xs.append(x_new)
        change = _stability_change(points[-1], pt)
        points.append(pt)
        if change is not None:
            bifurcations.append(change)
        elif t_new[-1] * t[-1] < 0 and len(xs) >= 3:
            value = _fold_value(xs, problem)
            bifurcations.append(Bifurcation(BifurcationKind.FOLD, value, pt.mean_speed))
        x, t = x_new, t_new
        q = float(x[-1])
        if q > 1.0 or q < -0.05:
            reason = f"reached the end of the range ({hi!r})" if q > 1.0 else "returned past the start of the range"
            break
        ds = min(ds * 1.5, MAX_STEP)
    else:
        reason = f"stopped after {max_points} points"
    if bifurcations and bifurcations[0].kind in (BifurcationKind.FLIP, BifurcationKind.TORUS):
        first_change = bifurcations[0]
        stable = [pt for pt in points if pt.stable and (pt.value - first_change.value) * (hi - lo) <= 0]
        beyond = [pt for pt in points if not pt.stable and (pt.value - first_change.value) * (hi - lo) >= 0]
        if stable and beyond:
            bifurcations[0], at_change = _refine_change(problem, stable[-1], beyond[0], first_change.kind)
            lost = _follow_attractor(problem, at_change)
            if lost is not None:
                bifurcations.append(lost)
    values = np.linspace(min(start, stop), max(start, stop), static_points)
    holding = []
    for v in values:
        try:
            holding.append(static_holding(base.replace(**{name: float(v)})))
        except ParameterError:
            holding.append(0.0)
    inside = [pt for pt in points if min(start, stop) <= pt.value <= max(start, stop)]
    return Branch(
        name=name, start=start, stop=stop, points=tuple(inside),
        bifurcations=tuple(bifurcations), static=StaticBranch(tuple(float(v) for v in values), tuple(holding)),
        end_reason=reason,
    )


@dataclass(frozen=True)
class CriticalBranches:
    """The rolling orbit of ``name`` followed from ``origin`` down to ``lo`` and up to ``hi``."""

    name: str
    origin: float
    down: Branch | None
    up: Branch | None

    @property
    def values(self) -> tuple[float, ...]:
        """Every critical value (fold or touch) found, in increasing order."""
        found = [b.critical.value for b in (self.down, self.up) if b is not None and b.critical is not None]
        return tuple(sorted(found))

    @property
    def branches(self) -> tuple[Branch, ...]:
        return tuple(b for b in (self.down, self.up) if b is not None)


def critical_values(base: Parameters, name: str, lo: float, hi: float, *, scan: int = 9,
                    max_points: int = DEFAULT_MAX_POINTS, directions: tuple[str, ...] = ("down", "up"),
                    static_points: int = 201) -> CriticalBranches:
    """The critical values of ``name`` in [lo, hi]: the branch through the base value followed both ways.

    Where the base value does not roll, the rolling value of a ``scan``-point scan nearest to it
    is the origin; with no rolling value at all, there is no branch (and no critical value).
    """
    value = float(getattr(base, name))
    candidates = [value] if lo < value < hi else []
    scan_values = sorted(np.linspace(lo, hi, scan), key=lambda v: abs(v - value))
    origin = None
    for v in [*candidates, *scan_values]:
        if _rolling_start(base, name, float(v)) is not None:
            origin = float(v)
            break
    if origin is None:
        return CriticalBranches(name, math.nan, None, None)
    down = (continue_orbit(base, name, origin, lo, max_points=max_points, static_points=static_points)
            if origin > lo and "down" in directions else None)
    up = (continue_orbit(base, name, origin, hi, max_points=max_points, static_points=static_points)
          if origin < hi and "up" in directions else None)
    return CriticalBranches(name, origin, down, up)
