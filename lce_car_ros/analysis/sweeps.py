"""Figs. 6–14: v̄ and A against one parameter, limit cycles, and Table 3's trend directions.

A sweep evaluates ``count`` evenly spaced values of one parameter over the base case.
The trend of v̄ and of A is computed from the self-propelling points of the sweep over the
paper's Table 2 range of that parameter (:data:`TREND_RANGES`) and named by
:func:`classify_trend`:

* ``constant``: the total spread (max − min) is below ``flat`` (2 %) of the mean,
* ``increases`` / ``decreases``: every step goes one way (steps within 0.2 % of the mean
  count as either way),
* ``increases then decreases`` / ``decreases then increases``: an interior extreme that
  exceeds both ends by more than ``flat`` of the mean,
* ``non-monotonic`` otherwise.

A monotone trend carries two qualifiers: *slightly* when the total change is under 25 % of
the mean, *then stabilizes* when the last third of the range holds under 10 % of the total
change.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lce_car_ros.analysis.critical import PI, resolve_name
from lce_car_ros.analysis.pool import Runner, default_runner
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.limit_cycle import Attractor, orbit_trajectory
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import Trajectory

# Sweep ranges of the figures (a wide view that contains Table 2's range and the claimed
# critical values) and the Table 2 ranges the trends are judged on.
FIGURE_RANGES: dict[str, tuple[float, float]] = {
    "gravity": (0.5, 12.0),
    "limit_temperature": (0.2, 1.5),
    "thermal_contraction": (0.05, 0.35),
    "wheel_radius": (1.5, 3.5),
    "damping": (0.0, 0.25),
    "rolling_resistance": (0.0, 0.04),
    "lce_stiffness": (1.0, 100.0),
    "spring_stiffness": (1.0, 70.0),
    "illumination_angle": (0.25 * PI, 1.95 * PI),
}
TREND_RANGES: dict[str, tuple[float, float]] = {
    "gravity": (1.0, 10.0),
    "limit_temperature": (1.0, 1.5),
    "thermal_contraction": (0.1, 0.35),
    "wheel_radius": (2.0, 3.0),
    "damping": (0.01, 0.2),
    "rolling_resistance": (0.0, 0.03),
    "lce_stiffness": (10.0, 100.0),
    "spring_stiffness": (1.0, 50.0),
    "illumination_angle": (0.5 * PI, 1.5 * PI),
}
# The limit-cycle values of the (a) panels, where the text names them.
LIMIT_CYCLE_VALUES: dict[str, tuple[float, ...]] = {
    "gravity": (1.0, 5.0, 10.0),
    "limit_temperature": (0.5, 1.0, 1.2, 1.4),
    "thermal_contraction": (0.1, 0.2, 0.3),
    "wheel_radius": (2.0, 2.5, 3.0),
    "damping": (0.05, 0.1, 0.2),
    "rolling_resistance": (0.0, 0.01, 0.03),
    "lce_stiffness": (10.0, 30.0, 50.0),
    "spring_stiffness": (10.0, 30.0, 50.0),
    "illumination_angle": (0.5 * PI, PI, 1.5 * PI, 1.75 * PI),
}
# Table 3 of the paper: (v̄ trend, A trend).
TABLE3: dict[str, tuple[str, str]] = {
    "gravity": ("increases", "decreases then stabilizes"),
    "limit_temperature": ("increases", "increases"),
    "thermal_contraction": ("increases", "increases"),
    "wheel_radius": ("decreases", "increases"),
    "damping": ("decreases", "constant"),
    "rolling_resistance": ("decreases", "constant"),
    "lce_stiffness": ("increases slightly", "increases slightly"),
    "spring_stiffness": ("decreases", "decreases"),
    "illumination_angle": ("increases then decreases", "increases then decreases"),
}
FLAT = 0.02
STEP_NOISE = 0.002
SLIGHT = 0.25
STABLE = 0.10
MAX_COUNT = 100_000


@dataclass(frozen=True)
class Sweep:
    """v̄ and A (and the pattern) at each value of ``name``."""

    name: str
    values: tuple[float, ...]
    summaries: tuple[Attractor, ...]

    @property
    def speeds(self) -> tuple[float, ...]:
        return tuple(s.mean_speed for s in self.summaries)

    @property
    def amplitudes(self) -> tuple[float, ...]:
        return tuple(s.amplitude for s in self.summaries)

    def as_dict(self) -> dict[str, object]:
        return {
            "name": self.name,
            "points": [
                {"value": v, **s.as_dict()} for v, s in zip(self.values, self.summaries, strict=True)
            ],
        }


def check_range(start: float, stop: float, count: int) -> None:
    """Refuse empty or reversed ranges and bad counts with a :class:`ParameterError`."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1 or count > MAX_COUNT:
        raise ParameterError("COUNT", count, f"an integer in [1, {MAX_COUNT}]")
    for label, v in (("START", start), ("STOP", stop)):
        if not math.isfinite(v):
            raise ParameterError(label, v, "a finite number")
    if count > 1 and not stop > start:
        raise ParameterError("STOP", stop, f"a number > START = {start!r} (the range is empty or reversed)")
    if count == 1 and stop != start:
        raise ParameterError("COUNT", count, "an integer >= 2 when START != STOP")


def sweep_cases(name: str, start: float, stop: float, count: int, base: Parameters) -> list[Parameters]:
    """The validated parameter set of every point (bad values raise before anything runs)."""
    name = resolve_name(name, any_parameter=True)
    check_range(start, stop, count)
    return [base.replace(**{name: float(x)}) for x in np.linspace(start, stop, count)]


def sweep(name: str, start: float, stop: float, count: int, base: Parameters, runner: Runner | None = None) -> Sweep:
    """Evaluate ``count`` values of ``name`` in [start, stop] over ``base``."""
    name = resolve_name(name, any_parameter=True)
    cases = sweep_cases(name, start, stop, count, base)
    summaries = (runner or default_runner())(cases)
    return Sweep(name, tuple(float(getattr(c, name)) for c in cases), tuple(summaries))


@dataclass(frozen=True)
class Trend:
    """A computed trend: its name, qualifiers, relative total change, and the points used."""

    direction: str
    slightly: bool
    stabilizes: bool
    relative_change: float
    points: int

    @property
    def text(self) -> str:
        if self.direction in ("increases", "decreases"):
            words = self.direction + (" slightly" if self.slightly else "")
            return words + (" then stabilizes" if self.stabilizes else "")
        return self.direction


def classify_trend(xs: Sequence[float], ys: Sequence[float]) -> Trend:
    """The trend of ``ys`` against increasing ``xs`` (finite points only; see module doc)."""
    pairs = sorted((x, y) for x, y in zip(xs, ys, strict=True) if math.isfinite(y))
    if len(pairs) < 3:
        return Trend("undetermined", False, False, math.nan, len(pairs))
    y = np.array([p[1] for p in pairs])
    mean = float(np.mean(np.abs(y))) or 1e-300
    spread = float(y.max() - y.min()) / mean
    total = float(y[-1] - y[0])
    rel = abs(total) / mean
    if spread < FLAT:
        return Trend("constant", False, False, spread, len(pairs))
    steps = np.diff(y) / mean
    if np.all(steps >= -STEP_NOISE) or np.all(steps <= STEP_NOISE):
        direction = "increases" if total > 0 else "decreases"
        third = y[min((2 * len(y)) // 3, len(y) - 2) :]  # at least two points
        late = float(abs(third[-1] - third[0]))
        stabilizes = abs(total) > 0 and late < STABLE * abs(total)
        return Trend(direction, rel < SLIGHT, stabilizes, rel, len(pairs))
    i_max, i_min = int(np.argmax(y)), int(np.argmin(y))
    if 0 < i_max < len(y) - 1 and (y[i_max] - max(y[0], y[-1])) / mean > FLAT:
        return Trend("increases then decreases", False, False, spread, len(pairs))
    if 0 < i_min < len(y) - 1 and (min(y[0], y[-1]) - y[i_min]) / mean > FLAT:
        return Trend("decreases then increases", False, False, spread, len(pairs))
    return Trend("non-monotonic", False, False, spread, len(pairs))


def trend_agrees(paper: str, computed: Trend) -> bool:
    """Whether a computed trend matches the paper's wording (Table 3)."""
    if paper in ("increases", "decreases"):
        return computed.direction == paper
    if paper.endswith(" slightly"):
        return computed.direction == paper.split(maxsplit=1)[0] and computed.slightly
    if paper.endswith(" then stabilizes"):
        return computed.direction == paper.split(maxsplit=1)[0] and computed.stabilizes
    return computed.direction == paper


@dataclass(frozen=True)
class TrendRow:
    name: str
    speed: Trend
    amplitude: Trend
    paper_speed: str
    paper_amplitude: str

    @property
    def speed_agrees(self) -> bool:
        return trend_agrees(self.paper_speed, self.speed)

    @property
    def amplitude_agrees(self) -> bool:
        return trend_agrees(self.paper_amplitude, self.amplitude)


def trend_of(s: Sweep) -> TrendRow:
    """Table 3's row for a sweep over (at least) the trend range of its parameter."""
    lo, hi = TREND_RANGES[s.name]
    eps = 1e-12 * max(1.0, abs(hi))
    keep = [
        (x, q) for x, q in zip(s.values, s.summaries, strict=True)
        if lo - eps <= x <= hi + eps and q.pattern is Pattern.SELF_PROPULSION
    ]
    xs = [x for x, _ in keep]
    speed = classify_trend(xs, [q.mean_speed for _, q in keep])
    amplitude = classify_trend(xs, [q.amplitude for _, q in keep])
    paper_v, paper_a = TABLE3[s.name]
    return TrendRow(s.name, speed, amplitude, paper_v, paper_a)


def table3(base: Parameters, runner: Runner | None = None, count: int = 11) -> list[TrendRow]:
    """Every Table 3 row, each from a ``count``-point sweep over its Table 2 range."""
    rows = []
    run = runner or default_runner()
    names = list(TREND_RANGES)
    cases: list[Parameters] = []
    spans = []
    for name in names:
        lo, hi = TREND_RANGES[name]
        c = sweep_cases(name, lo, hi, count, base)
        spans.append((len(cases), len(cases) + len(c)))
        cases += c
    summaries = run(cases)
    for name, (a, b) in zip(names, spans, strict=True):
        values = tuple(float(getattr(c, name)) for c in cases[a:b])
        rows.append(trend_of(Sweep(name, values, tuple(summaries[a:b]))))
    return rows


def limit_cycles(
    name: str, values: Sequence[float], base: Parameters, runner: Runner | None = None, sample_dt: float = 0.01,
) -> list[tuple[float, Trajectory]]:
    """For the (a) panels: the converged rolling orbit at each value, one revolution sampled
    (values whose attractor is static or did not converge are left out)."""
    return limit_cycle_panel(name, values, base, runner, sample_dt)[0]


def limit_cycle_panel(
    name: str, values: Sequence[float], base: Parameters, runner: Runner | None = None, sample_dt: float = 0.01,
) -> tuple[list[tuple[float, Trajectory]], list[tuple[float, Attractor]]]:
    """The (a) panel's orbits (as :func:`limit_cycles`) and the values left out with their
    attractor (static, or not converged), so the panel can say which drawn values it lacks."""
    name = resolve_name(name, any_parameter=True)
    cases = [base.replace(**{name: float(v)}) for v in values]
    found = (runner or default_runner())(cases)
    drawn, absent = [], []
    for v, p, a in zip(values, cases, found, strict=True):
        tr = orbit_trajectory(p, a, sample_dt=sample_dt)
        if tr is not None:
            drawn.append((float(v), tr))
        else:
            absent.append((float(v), a))
    return drawn, absent
