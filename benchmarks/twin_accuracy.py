"""Accuracy of the twin's coupling scheme against the core's ``reference`` solver.

Runs the in-process :class:`~lce_car_ros.core.coupling.CoupledRun` (bit-identical to the DDS
twin) on the paper's Fig. 2 cases and at the ends of its Table 2 ranges (one parameter at a
time from the base case), for several communication steps Δ, and prints a Markdown table of
the relative errors of v̄ and A and whether the pattern matches (docs/twin.md holds its output).

    PYTHONPATH=. .venv/bin/python benchmarks/twin_accuracy.py [--t-end 200] [--dts 0.01,0.02,0.05,0.1,0.2]
"""

from __future__ import annotations

import argparse
import math
import time

from lce_car_ros.core.coupling import CoupledRun
from lce_car_ros.core.metrics import Summary, summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, solve

PI = math.pi
# (label, changes from the base case): Fig. 2 and the ends of Table 2's ranges.
CASES: tuple[tuple[str, dict[str, float]], ...] = (
    ("Fig. 2 static (T0 = 0)", {"limit_temperature": 0.0}),
    ("Fig. 2 base case", {}),
    ("T0 = 1.5", {"limit_temperature": 1.5}),
    ("g = 1", {"gravity": 1.0}),
    ("β = 0.2", {"damping": 0.2}),
    ("α = 0.1", {"thermal_contraction": 0.1}),
    ("α = 0.35", {"thermal_contraction": 0.35}),
    ("k_l = 100", {"lce_stiffness": 100.0}),
    ("k_s = 1", {"spring_stiffness": 1.0}),
    ("k_s = 50", {"spring_stiffness": 50.0}),
    ("θ0 = 1.5π", {"illumination_angle": 1.5 * PI}),
    ("R = 2", {"wheel_radius": 2.0}),
    ("R = 3", {"wheel_radius": 3.0}),
    ("δ = 0", {"rolling_resistance": 0.0}),
    ("δ = 0.03", {"rolling_resistance": 0.03}),
)
# Base-case values that are already a Table 2 end: T0 = 1, g = 10, β = 0.01, k_l = 10,
# θ0 = 0.5π are covered by the base case itself.

SPEED_TOL = 0.005
AMPLITUDE_TOL = 0.01


ZERO = 1e-9  # L_i or L_i/τ: a reference value below this is zero (a static run's A is ~1e-39)


def rel(a: float, b: float) -> float:
    """|a − b| / |b|; the absolute error when |b| < ZERO; inf when only one is not finite."""
    if not (math.isfinite(a) and math.isfinite(b)):
        return 0.0 if (math.isnan(a) and math.isnan(b)) else math.inf
    return abs(a - b) / abs(b) if abs(b) >= ZERO else abs(a - b)


def compare(twin: Summary, ref: Summary) -> tuple[float, float, bool]:
    return rel(twin.mean_speed, ref.mean_speed), rel(twin.amplitude, ref.amplitude), twin.pattern is ref.pattern


def twin_summary(parameters: Parameters, exchange_dt: float, t_end: float) -> tuple[Summary, float]:
    run = CoupledRun(parameters, exchange_dt=exchange_dt)
    summary = summarize(run.run(round(t_end / exchange_dt)))
    errs = [abs(e) for e in run.builder.switch_errors]
    return summary, max(errs) if errs else 0.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--dts", default="0.01,0.02,0.05,0.1,0.2")
    args = ap.parse_args()
    dts = [float(v) for v in args.dts.split(",")]
    started = time.perf_counter()
    print(f"t_end = {args.t_end:g} τ; cells: rel. error of v̄ / rel. error of A (pattern mismatch marked ✗)\n")
    print("| case | reference pattern, v̄, A | " + " | ".join(f"Δ = {d:g}" for d in dts) + " |")
    print("|---|---|" + "---|" * len(dts))
    worst = {d: [0.0, 0.0, True, 0.0] for d in dts}
    for label, changes in CASES:
        p = Parameters().replace(**changes)
        ref = summarize(solve(p, RunSettings(t_end=args.t_end), method="reference"))
        cells = []
        for d in dts:
            twin, switch_err = twin_summary(p, d, args.t_end)
            ev, ea, same = compare(twin, ref)
            w = worst[d]
            w[0], w[1], w[2], w[3] = max(w[0], ev), max(w[1], ea), w[2] and same, max(w[3], switch_err)
            cells.append(f"{ev:.1e} / {ea:.1e}{'' if same else ' ✗'}")
        head = f"| {label} | {ref.pattern.value}, {ref.mean_speed:.4f}, {ref.amplitude:.4f} | "
        print(head + " | ".join(cells) + " |")
    print("| **worst** | | " + " | ".join(
        f"{w[0]:.1e} / {w[1]:.1e}{'' if w[2] else ' ✗'}" for w in worst.values()) + " |")
    print("| max zone-switch angle error [rad] | | " + " | ".join(f"{w[3]:.1e}" for w in worst.values()) + " |")
    ok = {d: w[0] <= SPEED_TOL and w[1] <= AMPLITUDE_TOL and w[2] for d, w in worst.items()}
    verdicts = ", ".join(f"Δ = {d:g}: {'yes' if v else 'NO'}" for d, v in ok.items())
    print(f"\nwithin v̄ 0.5 %, A 1 %, same pattern: {verdicts}")
    print(f"({time.perf_counter() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
