"""Choosing the mass ratio M and ball offset L0 the paper leaves open, fitted and then tested.

* **Fit (in sample)**: for each (M, L0) of a grid, the critical values of section 4 come from
  continuation (:mod:`.thresholds`; T0, α, k_l, k_s through the x_max collapse) and each claimed
  critical value is scored (:func:`~lce_car_ros.analysis.thresholds.critical_claims`: within
  25 %, θ0 within 0.125π, R inside [2, 3], rolling on the paper's side). The best point has the
  most agreeing claims, ties broken by the mean |log(model / claim)|.
* **Leave one out**: for each critical claim, the point chosen on all the *other* critical claims,
  and whether the left-out claim agrees there. This is the honest measure of how far the fit
  predicts a claim it was not fitted on.
* **Out of sample**: the claims the fit never saw — Table 3's 18 trend directions, Fig. 2's two
  patterns, Fig. 3's net work and the limit cycles the paper draws — scored at the chosen point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from lce_car_ros.analysis.critical import CLAIMED, PI
from lce_car_ros.analysis.pool import Pool, Runner
from lce_car_ros.analysis.sweeps import TrendRow, table3
from lce_car_ros.analysis.thresholds import (
    DIRECTIONS,
    Claim,
    branch_job,
    claim_thresholds,
    critical_claims,
    evaluate_rolling_claims,
)
from lce_car_ros.core.continuation import CriticalBranches
from lce_car_ros.core.errors import ParameterError
from lce_car_ros.core.limit_cycle import Attractor
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.schema import Parameters

__all__ = ["Claim"]

NET_WORK_CLAIM = 0.236
NET_WORK_REL = 0.10
# The fit's grid, fixed before the fit was run on it (issue 18 item 6) by a rule that knows
# nothing of the defaults: M = M_wheel/m_ball, which the paper never gives, on a doubling grid
# around equal masses; L0 on Table 1's range 2–4 (0.04–0.08 m over L_i = 0.02 m), its ends and
# middle. The defaults (M = 1.5, L0 = 2.5) are not on it and no point was moved to reach them;
# the previous grid had had L0 = 3 replaced by 2.5 to contain them.
DEFAULT_MASS_RATIOS = (0.5, 1.0, 2.0, 4.0)
DEFAULT_OFFSETS = (2.0, 3.0, 4.0)
MAX_GRID = 400
# Continued at every grid point; α, k_l and k_s follow from T0 (the x_max collapse).
FIT_NAMES = ("gravity", "limit_temperature", "wheel_radius", "damping", "rolling_resistance", "illumination_angle")
GRID_STATIC_POINTS = 21


def trend_claims(rows: Sequence[TrendRow]) -> list[Claim]:
    out = []
    for r in rows:
        out.append(Claim(f"trend:{r.name}:v", f"v̄ {r.paper_speed} with {r.name}", r.speed.text, r.speed_agrees))
        out.append(
            Claim(f"trend:{r.name}:A", f"A {r.paper_amplitude} with {r.name}", r.amplitude.text, r.amplitude_agrees)
        )
    return out


def fig2_cases(base: Parameters) -> list[Parameters]:
    return [base.replace(limit_temperature=0.0), base.replace(limit_temperature=1.0)]


def fig2_claims(summaries: Sequence[Attractor]) -> list[Claim]:
    dark, lit = summaries
    return [
        Claim("fig2:T0=0", "T0 = 0: static pattern (Fig. 2a,b)", dark.pattern.value, dark.pattern is Pattern.STATIC),
        Claim(
            "fig2:T0=1", "T0 = 1: self-propulsion pattern (Fig. 2c,d)", lit.pattern.value,
            lit.pattern is Pattern.SELF_PROPULSION and lit.converged,
        ),
    ]


def net_work_claim(lit: Attractor) -> Claim:
    """Net work of the driving torque over damping per cycle (2π/n) of the Fig. 2c case."""
    w = lit.net_work
    ok = math.isfinite(w) and abs(w - NET_WORK_CLAIM) <= NET_WORK_REL * NET_WORK_CLAIM
    err = abs(math.log(w / NET_WORK_CLAIM)) if math.isfinite(w) and w > 0 else math.inf
    distance = f"{abs(w / NET_WORK_CLAIM - 1):.1%}" if math.isfinite(w) else "–"
    return Claim("fig3:net_work", "net work per cycle 0.236 (Fig. 3)", f"{w:.4g}", ok, distance,
                 f"±{NET_WORK_REL:.0%}", err)


def net_work_mass_ratio(base: Parameters, per: str = "cycle") -> float:
    """The M at which the limit-cycle net work equals 0.236.

    On a limit cycle the net work of drive minus damping balances the rolling resistance:
    W_net = 2 g δ M Δθ, with Δθ = 2π/n per cycle or 2π per revolution; it does not depend on L0.
    """
    span = 2 * PI / base.tube_count if per == "cycle" else 2 * PI
    return NET_WORK_CLAIM / (2.0 * base.gravity * base.rolling_resistance * span)


@dataclass(frozen=True)
class GridPoint:
    """The critical-value claims (the fit's data) at one (M, L0)."""

    mass_ratio: float
    ball_offset: float
    claims: tuple[Claim, ...]

    @property
    def score(self) -> int:
        return sum(c.agrees for c in self.claims)

    @property
    def log_error(self) -> float:
        errs = [c.log_error for c in self.claims if not math.isnan(c.log_error)]
        return sum(errs) / len(errs) if errs else math.inf

    def without(self, key: str) -> GridPoint:
        return GridPoint(self.mass_ratio, self.ball_offset, tuple(c for c in self.claims if c.key != key))

    def claim(self, key: str) -> Claim:
        return next(c for c in self.claims if c.key == key)

    def as_dict(self) -> dict[str, object]:
        return {
            "mass_ratio": self.mass_ratio,
            "ball_offset": self.ball_offset,
            "score": self.score,
            "claims": len(self.claims),
            "mean_log_error_critical": self.log_error,
            "detail": [c.as_dict() for c in self.claims],
        }


def claims_total() -> int:
    """How many critical-value claims a grid point is fitted on."""
    return sum(len(v) for k, v in CLAIMED.items() if k != "wheel_radius") + 1


def check_grid(mass_ratios: Sequence[float], offsets: Sequence[float]) -> None:
    if not mass_ratios or not offsets:
        raise ParameterError("grid", (tuple(mass_ratios), tuple(offsets)), "at least one mass ratio and one offset")
    if len(mass_ratios) * len(offsets) > MAX_GRID:
        raise ParameterError(
            "grid", f"{len(mass_ratios)} × {len(offsets)}", f"at most {MAX_GRID} points (each costs ~8 continuations)"
        )
    base = Parameters()
    for m in mass_ratios:
        base.replace(mass_ratio=m)
    for x in offsets:
        base.replace(ball_offset=x)


def calibrate(
    base: Parameters,
    mass_ratios: Sequence[float] = DEFAULT_MASS_RATIOS,
    offsets: Sequence[float] = DEFAULT_OFFSETS,
    pool: Pool | None = None,
) -> list[GridPoint]:
    """The critical-value claims at every (M, L0), continuations run on ``pool`` (default: here)."""
    check_grid(mass_ratios, offsets)
    grid = [(m, x, base.replace(mass_ratio=m, ball_offset=x)) for m in mass_ratios for x in offsets]
    jobs = [(p, name, DIRECTIONS[name], GRID_STATIC_POINTS) for _, _, p in grid for name in FIT_NAMES]
    if pool is None:
        with Pool(workers=0, progress=False) as own:
            branches = own.map_function(branch_job, jobs, label="calibrate")
    else:
        branches = pool.map_function(branch_job, jobs, label="calibrate")
    points = []
    for k, (m, x, p) in enumerate(grid):
        got: dict[str, CriticalBranches] = {
            name: branches[k * len(FIT_NAMES) + j] for j, name in enumerate(FIT_NAMES)
        }
        points.append(GridPoint(m, x, tuple(critical_claims(claim_thresholds(p, got)))))
    return points


def best(points: Sequence[GridPoint]) -> GridPoint:
    return sorted(points, key=lambda g: (-g.score, g.log_error))[0]


@dataclass(frozen=True)
class LeftOut:
    """One leave-one-out round: the claim left out, the point chosen without it, the verdict there."""

    key: str
    mass_ratio: float
    ball_offset: float
    agrees: bool

    def as_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def leave_one_out(points: Sequence[GridPoint]) -> list[LeftOut]:
    out = []
    for c in points[0].claims:
        chosen = best([g.without(c.key) for g in points])
        full = next(g for g in points if (g.mass_ratio, g.ball_offset) == (chosen.mass_ratio, chosen.ball_offset))
        out.append(LeftOut(c.key, chosen.mass_ratio, chosen.ball_offset, full.claim(c.key).agrees))
    return out


def agreement(points: Sequence[GridPoint]) -> dict[str, tuple[tuple[float, float], ...]]:
    """For each fitted claim, the grid points (M, L0) where it agrees (the leave-one-out's data)."""
    return {c.key: tuple((g.mass_ratio, g.ball_offset) for g in points if g.claim(c.key).agrees)
            for c in points[0].claims}


def is_rolls_check(c: Claim) -> bool:
    """A ``rolls:`` check (the paper draws a limit cycle there): one-sided, and passed by the base
    case almost whatever M and L0 are, so it is reported apart from the scored claims."""
    return c.key.startswith("rolls:")


def out_of_sample(p: Parameters, runner: Runner, trend_count: int = 11) -> list[Claim]:
    """The claims the fit never used, at ``p``: trends, Fig. 2, Fig. 3's net work, the drawn limit cycles."""
    trends = table3(p, runner, count=trend_count)
    fig2 = runner(fig2_cases(p))
    return [*trend_claims(trends), *fig2_claims(fig2), net_work_claim(fig2[1]), *evaluate_rolling_claims(p, runner)]
