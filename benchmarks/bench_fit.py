"""Benchmark and acceptance check of ``lce-car fit`` (issue 19): 5 synthetic encoder records.

Each set draws the five groups mass_ratio, ball_offset, damping, rolling_resistance and
limit_temperature up to ±30 % off their defaults, records ``--duration`` s (default 60) at
100 Hz from a 4096-count encoder (``--noise`` counts of white noise, default 0.5) of that car
(the event-accurate kernel at 2.5e-4 τ, finer than the fit's 0.01 τ), and fits from the
defaults:

A. ``--free`` the five groups, as the issue asks: θ(t) cannot identify them together
   ((M, L0, T0, β) → (λM, λL0, λT0, β/λ) leaves θ(t) unchanged), so the fit answers with
   rolling_resistance and the combinations it identifies (drive_rate, damping_rate,
   offset_ratio); the table gives their errors.
B. limit_temperature known (held at its true value), the other four freed.

Prints per set and quantity: the relative error, the error in standard errors, whether the
truth is inside the 95 % interval, the relative standard error that the Fisher information at
the truth predicts for this record (``--fisher``), and the wall time of each fit.
``--optimum`` also refits from the truth (Levenberg–Marquardt over the whole record) and
prints the fit's cost minus that cost, in units of the noise variance: about 0 or below means
the fit reached the optimum, so an error larger than 0.5 % is the record's information and not
the optimiser. Run:
``.venv/bin/python benchmarks/bench_fit.py [--sets 5] [--duration 60] [--noise 0.5] [--variants AB]
[--fisher] [--optimum]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from lce_car_ros.core.schema import Parameters
from lce_car_ros.estimation import identifiability as ident
from lce_car_ros.estimation.fit import FitResult, _local, _Problem, fit
from lce_car_ros.estimation.measured import Measurement
from lce_car_ros.estimation.sensor import Encoder, effective_variance
from lce_car_ros.estimation.synthetic import record

FIVE = ("mass_ratio", "ball_offset", "damping", "rolling_resistance", "limit_temperature")
FOUR = FIVE[:4]
Z95 = 1.959963984540054
Row = tuple[str, int, str, float, float, float, float]  # variant, set, name, value, se, truth, Fisher rel. se


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sets", type=int, default=5)
    parser.add_argument("--first-set", type=int, default=0, help="the first set's index (sets are seeded by index)")
    parser.add_argument("--duration", type=float, default=60.0, help="record length [s]")
    parser.add_argument("--noise", type=float, default=0.5, help="white noise [counts, 1σ]")
    parser.add_argument("--variants", default="AB", help="which fits: A, B or AB")
    parser.add_argument("--fisher", action="store_true", help="print the Fisher-predicted standard errors")
    parser.add_argument("--optimum", action="store_true", help="refit from the truth and compare the costs")
    args = parser.parse_args()
    d = Parameters()
    encoder0 = Encoder(noise_counts=args.noise)
    variance = effective_variance(encoder0.noise_rad, encoder0.resolution_rad)
    print(f"cores: {os.cpu_count()}; record: {args.duration:g} s at 100 Hz, 4096 counts, {args.noise:g} count noise")
    rows: list[Row] = []
    times: list[float] = []
    for k in range(args.first_set, args.first_set + args.sets):
        rng = np.random.default_rng(100 + k)
        truth = d.replace(**{n: getattr(d, n) * (1 + rng.uniform(-0.3, 0.3)) for n in FIVE})
        encoder = Encoder(noise_counts=args.noise, offset_rad=float(rng.uniform(-3, 3)))
        data = record(truth, encoder, args.duration, seed=k)
        z_truth = _truth_z(truth, encoder)
        fisher = _fisher(data, truth, z_truth, variance) if args.fisher else {}
        true_combo = ident.values(truth)
        if "A" in args.variants:
            started = time.perf_counter()
            a = fit(data, FIVE, d)
            times.append(time.perf_counter() - started)
            print(f"set {k}: A (5 freed) {a.message}; {times[-1]:.1f} s; not identifiable: "
                  f"{', '.join(a.not_identifiable)}")
            e = a.estimates["rolling_resistance"]
            checks = [("rolling_resistance", e.value, e.stderr, truth.rolling_resistance)]
            checks += [(c.combination.name, c.estimate.value, c.estimate.stderr, true_combo[c.combination.name])
                       for c in a.combinations]
            for name, value, se, true in checks:
                rows.append(("A", k, name, value, se, true, fisher.get(name, float("nan"))))
                _line(rows[-1])
            if args.optimum:
                lam = d.limit_temperature / truth.limit_temperature  # the truth on A's held T0
                za = z_truth.copy()
                za[:4] *= (lam, lam, 1.0 / lam, 1.0)
                _optimum(data, a, d, za, variance)
        if "B" in args.variants:
            base_b = d.replace(limit_temperature=truth.limit_temperature)
            started = time.perf_counter()
            b = fit(data, FOUR, base_b)
            times.append(time.perf_counter() - started)
            print(f"set {k}: B (4 freed, T0 known) {b.message}; {times[-1]:.1f} s; residual RMS "
                  f"{b.residual_rms_rad:.3g} rad, noise {b.noise_rad:.3g} rad, Ljung-Box p {b.whiteness.p_value:.2f}")
            group_fisher = {"mass_ratio": fisher.get("drive_rate", np.nan),
                            "ball_offset": fisher.get("offset_ratio", np.nan),
                            "rolling_resistance": fisher.get("rolling_resistance", np.nan),
                            "damping": fisher.get("damping", np.nan)}
            for name in FOUR:
                e = b.estimates[name]
                rows.append(("B", k, name, e.value, e.stderr, getattr(truth, name), group_fisher[name]))
                _line(rows[-1])
            if args.optimum:
                _optimum(data, b, base_b, z_truth, variance)
    print(f"\nsummary ({args.duration:g} s, {args.noise:g} count noise): per fit and quantity, sets within 0.5 % / "
          "sets with the truth in the 95 % interval / largest relative error / largest relative stderr "
          "(the fit's; the Fisher prediction at the truth)")
    for variant in ("A", "B"):
        for name in sorted({r[2] for r in rows if r[0] == variant}):
            sel = [r for r in rows if r[0] == variant and r[2] == name]
            within = sum(abs(r[3] - r[5]) <= 0.005 * abs(r[5]) for r in sel)
            inside = sum(abs(r[3] - r[5]) <= Z95 * r[4] for r in sel)
            err = max(abs(r[3] - r[5]) / abs(r[5]) for r in sel)
            se = max(r[4] / abs(r[5]) for r in sel)
            predicted = max(r[6] for r in sel)
            print(f"  {variant} {name:20s} within 0.5 %: {within}/{len(sel)}   truth in 95 % CI: {inside}/{len(sel)}"
                  f"   max rel.err {err:.2e}   max rel.se {se:.2e} (Fisher {predicted:.2e})")
    if times:
        print(f"fit wall time: median {np.median(times):.1f} s, max {max(times):.1f} s "
              f"(limit 60 s for 60 s at 100 Hz)")


def _truth_z(truth: Parameters, encoder: Encoder) -> np.ndarray:
    return np.array([*(float(getattr(truth, n)) for n in FOUR), truth.initial_angle,
                     truth.initial_angular_velocity, encoder.offset_rad])


def _fisher(data: Measurement, truth: Parameters, z: np.ndarray, variance: float) -> dict[str, float]:
    """Relative standard errors that the Fisher information at the truth predicts (T0 held)."""
    problem = _Problem(data, truth, FOUR)
    jac = problem.jacobian(z, data.t_s.size)
    cov = np.linalg.inv(jac.T @ jac) * variance
    grads = {"drive_rate": {0: -1.0}, "damping_rate": {0: -1.0, 2: 1.0}, "offset_ratio": {1: 1.0},
             "rolling_resistance": {3: 1.0}, "damping": {2: 1.0}}  # ∂ log q / ∂ log group
    out = {}
    for name, parts in grads.items():
        g = np.zeros(z.size)
        for i, v in parts.items():
            g[i] = v / z[i]
        out[name] = float(np.sqrt(g @ cov @ g))
    return out


def _optimum(data: Measurement, result: FitResult, base: Parameters, z_truth: np.ndarray, variance: float) -> None:
    problem = _Problem(data, base, FOUR)  # A fits these four too (T0 held at its default)
    n = data.t_s.size
    lo, hi = problem.bounds(z_truth)
    _z, cost, _ok = _local(problem, z_truth, n, lo, hi, max_nfev=100, method="lm")
    fit_cost = float(result.residuals @ result.residuals)
    truth_cost = float(np.sum(problem.residuals(z_truth, n) ** 2))
    print(f"    optimum check: cost(fit) - cost(refit from truth) = {(fit_cost - cost) / variance:+.3g} σ²; "
          f"cost(truth) - cost(fit) = {(truth_cost - fit_cost) / variance:+.3g} σ² (χ²₇ at the optimum: mean 7)")


def _line(row: Row) -> None:
    _variant, _k, name, value, se, true, predicted = row
    inside = abs(value - true) <= Z95 * se
    print(f"    {name:20s} est {value:.6g} true {true:.6g} rel.err {(value - true) / true:+.2e} "
          f"({(value - true) / se:+.2f} se) {'in' if inside else 'OUT of'} 95 % CI; rel.se {se / abs(true):.2e}"
          f" (Fisher {predicted:.2e})")


if __name__ == "__main__":
    main()
