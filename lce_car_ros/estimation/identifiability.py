"""Which freed groups θ(t) can identify, and which combinations it identifies instead.

The rope temperature relaxes to T0 (lit) or 0 (dark) at rate 1 whatever T0 is, so T = T0 u(t)
with u fixed by the wheel's path, and x = x_max u with x_max = k_l α T0 / (k_s + k_l): T0, α,
k_l and k_s enter only through x_max. Dividing eq. (17) by the inertia 3 M R², the wheel obeys

    dω/dt = A Σ cos(θ0/2 − θ − φ_i) u_i − E Σ (u_i + C)² ω − D sgn ω,

with A = g x_max / (3 M R²), E = β x_max² / (3 M R²), C = L0 / x_max, D = 2 g δ / (3 R²).
θ(t) depends on the model groups only through A, E, C, D, θ0 (and n, τ, the initial state).
So besides the x_max family there is a second symmetry: (M, L0, T0, β) → (λM, λL0, λT0, β/λ)
leaves θ(t) unchanged exactly (checked to 5e-13 rad over 600 τ in
``test/estimation/test_identifiability.py``): M, L0, β and T0 cannot all be fitted together.

In log coordinates the combinations are linear in the log groups: :func:`analyse` takes the
rank of that matrix over the freed groups, keeps a maximal independent subset of them (in the
order given) to fit, and answers the rest with the combinations that the data do identify.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from lce_car_ros.core.schema import Parameters

FloatArray = npt.NDArray[np.float64]

# Groups that enter θ(t) only through the combinations below.
COMBINED = ("limit_temperature", "thermal_contraction", "lce_stiffness", "spring_stiffness", "gravity", "damping",
            "wheel_radius", "rolling_resistance", "mass_ratio", "ball_offset")
RANK_TOLERANCE = 1.0e-9


@dataclass(frozen=True)
class Combination:
    """A named combination of groups: its formula."""

    name: str
    formula: str


COMBINATIONS: tuple[Combination, ...] = (
    Combination("x_max", "lce_stiffness*thermal_contraction*limit_temperature/(spring_stiffness+lce_stiffness)"),
    Combination("drive_rate", "gravity*x_max/(3*mass_ratio*wheel_radius^2)"),
    Combination("damping_rate", "damping*x_max^2/(3*mass_ratio*wheel_radius^2)"),
    Combination("offset_ratio", "ball_offset/x_max"),
    Combination("rolling_rate", "2*gravity*rolling_resistance/(3*wheel_radius^2)"),
)


def values(p: Parameters) -> dict[str, float]:
    """The combinations' values at ``p``."""
    x = p.displacement_gain * p.limit_temperature
    inertia = 3.0 * p.mass_ratio * p.wheel_radius**2
    return {
        "x_max": x,
        "drive_rate": p.gravity * x / inertia,
        "damping_rate": p.damping * x * x / inertia,
        "offset_ratio": p.ball_offset / x if x > 0 else float("inf"),
        "rolling_rate": 2.0 * p.gravity * p.rolling_resistance / (3.0 * p.wheel_radius**2),
    }


def log_jacobian(p: Parameters) -> FloatArray:
    """∂ log(combination) / ∂ log(group): rows :data:`COMBINATIONS`, columns :data:`COMBINED`."""
    kl, ks = p.lce_stiffness, p.spring_stiffness
    dx = {"limit_temperature": 1.0, "thermal_contraction": 1.0, "lce_stiffness": ks / (ks + kl),
          "spring_stiffness": -ks / (ks + kl)}
    rows = []
    for combo in COMBINATIONS:
        row = dict.fromkeys(COMBINED, 0.0)
        if combo.name == "x_max":
            row.update(dx)
        elif combo.name == "drive_rate":
            row.update(dx)
            row.update(gravity=1.0, mass_ratio=-1.0, wheel_radius=-2.0)
        elif combo.name == "damping_rate":
            row.update({k: 2.0 * v for k, v in dx.items()})
            row.update(damping=1.0, mass_ratio=-1.0, wheel_radius=-2.0)
        elif combo.name == "offset_ratio":
            row.update({k: -v for k, v in dx.items()})
            row.update(ball_offset=1.0)
        else:
            row.update(gravity=1.0, rolling_resistance=1.0, wheel_radius=-2.0)
        rows.append([row[name] for name in COMBINED])
    return np.asarray(rows)


@dataclass(frozen=True)
class Identifiability:
    """``fitted``: the freed groups the fit moves (a maximal independent subset; the others are
    held at their given values); ``not_identifiable``: the freed groups on a direction θ(t) cannot
    see (never reported alone); ``combinations``: what the data identify instead."""

    fitted: tuple[str, ...]
    not_identifiable: tuple[str, ...]
    combinations: tuple[Combination, ...]

    @property
    def reported(self) -> tuple[str, ...]:
        """The freed groups estimated on their own."""
        return tuple(n for n in self.fitted if n not in self.not_identifiable)


def _rank(matrix: FloatArray) -> int:
    if matrix.size == 0:
        return 0
    s = np.linalg.svd(matrix, compute_uv=False)
    return int(np.sum(s > RANK_TOLERANCE * max(1.0, float(s[0]))))


def analyse(freed: Sequence[str], p: Parameters) -> Identifiability:
    """The identifiable part of ``freed`` at ``p`` (freed groups outside :data:`COMBINED` are kept)."""
    jac = log_jacobian(p)
    ident = jac[1:]  # A, E, C, D: what θ(t) sees (x_max is a name for reporting, not itself seen)
    column = {name: i for i, name in enumerate(COMBINED)}
    combined = [name for name in freed if name in column]
    kept: list[str] = []
    for name in combined:  # greedy: a group stays if it adds rank
        trial = [*kept, name]
        if _rank(ident[:, [column[n] for n in trial]]) == len(trial):
            kept.append(name)
    if len(kept) == len(combined):
        return Identifiability(tuple(freed), (), ())
    sub = jac[:, [column[n] for n in combined]]
    _, s, vt = np.linalg.svd(ident[:, [column[n] for n in combined]])
    null = vt[int(np.sum(s > RANK_TOLERANCE * max(1.0, float(s[0])))):]  # rows: directions θ(t) cannot see
    involved = [n for j, n in enumerate(combined) if np.abs(null[:, j]).max() > 1e-9]
    chosen: list[int] = []
    cols = [column[n] for n in involved]
    for i, _combo in enumerate(COMBINATIONS):
        row = sub[i]
        if np.abs(row @ null.T).max() > 1e-9 or np.abs(jac[i, cols]).max() < 1e-12:
            continue  # not invariant, or does not involve the groups in question
        if not chosen or _rank(jac[[*chosen, i]][:, cols]) > _rank(jac[chosen][:, cols]):
            chosen.append(i)
    fitted = tuple(n for n in freed if n not in combined or n in kept)
    return Identifiability(fitted, tuple(involved), tuple(COMBINATIONS[i] for i in chosen))
