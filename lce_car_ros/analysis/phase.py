"""Fig. 5: the phase diagram over (T0, α), from eq. (21) and from simulation.

* Analytic boundary, eq. (21): for n = 2 and θ0 < π only the centred ball is lit, so
  M_F^max = g k_l α T0 / (k_s + k_l) and the boundary is α T0 = 2 δ M (k_s + k_l) / k_l
  (printed form: M = 1); computed generically with
  :func:`lce_car_ros.analysis.critical.analytic_critical` for any base.
* Simulated: the pattern at every grid point, for the paper's initial conditions and from
  rest, and for each α of the grid the critical T0 bisected to ``tolerance`` × (T0 range).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lce_car_ros.analysis.critical import Bracket, analytic_critical, bisect, initial_state, propels
from lce_car_ros.analysis.pool import Runner, default_runner
from lce_car_ros.core.batch import SUMMARY_BYTES
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.schema import Parameters

T0_RANGE = (0.0, 1.5)
ALPHA_RANGE = (0.01, 0.35)
MAX_POINTS = 250_000
CURVE_POINTS = 81  # α values of the drawn eq. (21) curves


@dataclass(frozen=True)
class PhaseDiagram:
    """Patterns on the grid and the boundaries; NaN where a boundary is not in range."""

    t0: tuple[float, ...]
    alpha: tuple[float, ...]
    patterns: dict[str, tuple[tuple[str, ...], ...]]  # initial -> [alpha][t0] pattern
    analytic_t0: tuple[float, ...]  # eq. (21) with M, per alpha
    printed_t0: tuple[float, ...]  # eq. (21) as printed, per alpha
    simulated_t0: dict[str, tuple[float, ...]]  # initial -> bisected critical T0 per alpha
    tolerance: float
    # eq. (21) evaluated densely (CURVE_POINTS α, geometric: denser where the boundary is steep), for the figure
    curve_alpha: tuple[float, ...] = ()
    curve_t0: tuple[float, ...] = ()
    curve_printed_t0: tuple[float, ...] = ()

    def as_dict(self) -> dict[str, object]:
        return {
            "T0": list(self.t0),
            "alpha": list(self.alpha),
            "patterns": {k: [list(r) for r in v] for k, v in self.patterns.items()},
            "boundary_T0": {
                "eq21_with_M": list(self.analytic_t0),
                "eq21_printed": list(self.printed_t0),
                **{f"simulated_{k}": list(v) for k, v in self.simulated_t0.items()},
            },
            "tolerance_T0": self.tolerance,
        }


def check_grid(t0_count: int, alpha_count: int) -> None:
    for label, n in (("T0 count", t0_count), ("alpha count", alpha_count)):
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ParameterError(label, n, "an integer >= 2")
    if t0_count * alpha_count > MAX_POINTS:
        raise ParameterError(
            "grid", f"{t0_count} × {alpha_count}", f"at most {MAX_POINTS} points "
            f"(about {MAX_POINTS * SUMMARY_BYTES / 2**20:.0f} MiB of results)",
        )


def _case(base: Parameters, t0: float, alpha: float, initial: str) -> Parameters | None:
    try:
        return initial_state(base.replace(limit_temperature=float(t0), thermal_contraction=float(alpha)), initial)
    except ParameterError:
        return None  # α T0 >= 1: a rope cannot contract by its whole length


def phase_diagram(
    base: Parameters,
    *,
    t0_count: int = 16,
    alpha_count: int = 12,
    t0_range: tuple[float, float] = T0_RANGE,
    alpha_range: tuple[float, float] = ALPHA_RANGE,
    initials: Sequence[str] = ("paper", "rest"),
    runner: Runner | None = None,
    tolerance: float = 1e-3,
) -> PhaseDiagram:
    """Evaluate the (T0, α) grid and both boundaries."""
    check_grid(t0_count, alpha_count)
    run = runner or default_runner()
    t0s = [float(x) for x in np.linspace(*t0_range, t0_count)]
    alphas = [float(x) for x in np.linspace(*alpha_range, alpha_count)]
    jobs = [
        (initial, ia, it, c)
        for initial in initials
        for ia, a in enumerate(alphas)
        for it, t in enumerate(t0s)
        if (c := _case(base, t, a, initial)) is not None
    ]
    summaries = run([c for *_, c in jobs])
    grid = {initial: [["invalid"] * len(t0s) for _ in alphas] for initial in initials}
    state = {initial: [[False] * len(t0s) for _ in alphas] for initial in initials}
    for (initial, ia, it, _), s in zip(jobs, summaries, strict=True):
        grid[initial][ia][it] = s.pattern.value
        state[initial][ia][it] = propels(s)

    brackets: list[Bracket] = []
    for initial in initials:
        for ia, a in enumerate(alphas):
            row = state[initial][ia]
            for it in range(len(t0s) - 1):
                valid = grid[initial][ia][it] != "invalid" and grid[initial][ia][it + 1] != "invalid"
                if valid and not row[it] and row[it + 1]:  # first static -> propelling change
                    brackets.append(Bracket((initial, str(a)), t0s[it], t0s[it + 1], False))
                    break
    width = tolerance * (t0_range[1] - t0_range[0])
    bisect(brackets, lambda b, m: _case(base, m, float(b.key[1]), b.key[0]), run, lambda _b: width)
    simulated = {}
    for initial in initials:
        found = {b.key[1]: 0.5 * (b.lo + b.hi) for b in brackets if b.key[0] == initial}
        simulated[initial] = tuple(found.get(str(a), math.nan) for a in alphas)

    def analytic(printed: bool, over: Sequence[float], samples: int = 401) -> tuple[float, ...]:
        out = []
        for a in over:
            roots = analytic_critical(
                "limit_temperature", base.replace(thermal_contraction=a), printed=printed,
                lo=max(t0_range[0], 0.0), hi=min(t0_range[1], 0.999999 / a), samples=samples,
            )
            out.append(roots[0] if roots else math.nan)
        return tuple(out)

    dense = [float(x) for x in np.geomspace(alpha_range[0], alpha_range[1], CURVE_POINTS)]
    return PhaseDiagram(
        t0=tuple(t0s),
        alpha=tuple(alphas),
        patterns={k: tuple(tuple(r) for r in v) for k, v in grid.items()},
        analytic_t0=analytic(False, alphas),
        printed_t0=analytic(True, alphas),
        simulated_t0=simulated,
        tolerance=width,
        curve_alpha=tuple(dense),
        curve_t0=analytic(False, dense, samples=101),
        curve_printed_t0=analytic(True, dense, samples=101),
    )
