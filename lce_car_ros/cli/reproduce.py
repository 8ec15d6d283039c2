"""``lce-car reproduce --out DIR``: every check of sections 3–4, as a Markdown report with PNGs.

Writes ``DIR/report.md``, ``DIR/results.json`` and the figures; ``DIR`` is created and must
not already hold a report. Every number in the report is that of a converged attractor (limit
cycle by shooting, or the static state), of a continuation, or is marked as not converged.
``--quick`` uses coarser scans and a smaller calibration grid.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from lce_car_ros.analysis import calibration as cal
from lce_car_ros.analysis.bifurcation import plot_branches, plot_collapse
from lce_car_ros.analysis.bistability import basin_map, hysteresis, last_rolling, plot_basin, plot_hysteresis
from lce_car_ros.analysis.collapse import GROUP, collapse, collapse_table, spread
from lce_car_ros.analysis.convergence import (
    SMOOTH_T_END,
    convergence_study,
    convergence_table,
    event_timing,
    plot_convergence,
    smooth_order,
)
from lce_car_ros.analysis.critical import (
    INITIAL_CONDITIONS,
    PARAMETER_NAMES,
    PI,
    SEARCH_RANGES,
    CriticalResult,
    analytic_critical,
    dynamic_critical,
)
from lce_car_ros.analysis.figures import write_paper_figures
from lce_car_ros.analysis.phase import PhaseDiagram, phase_diagram
from lce_car_ros.analysis.pool import Pool, Runner
from lce_car_ros.analysis.report import calibration_table, plot_phase, plot_sweep, trend_table, write_markdown
from lce_car_ros.analysis.sweeps import FIGURE_RANGES, LIMIT_CYCLE_VALUES, limit_cycle_panel, sweep, table3
from lce_car_ros.analysis.thresholds import (
    Claim,
    Threshold,
    branch_job,
    claim_thresholds,
    claims_table,
    critical_claims,
    evaluate_rolling_claims,
)
from lce_car_ros.cli._common import UsageError, json_ready, output_directory, parameters_from
from lce_car_ros.cli.sweep import add_run_options, make_pool, run_settings
from lce_car_ros.core.continuation import CriticalBranches
from lce_car_ros.core.limit_cycle import Attractor
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, get_solver

HYSTERESIS_FINE = 1e-5  # the hysteresis step near the T0 end
HYSTERESIS_SPAN = 2e-4  # ... over this either side of the continuation's critical value
HYSTERESIS_APPROACH = (5e-3, 2.5e-3, 1.5e-3, 7e-4)  # values above it, from the coarse step down to the fine span
QUICK_MASS_RATIOS = (0.5, 1.0, 2.0)  # a subset of the fixed grid (calibration.DEFAULT_*)
QUICK_OFFSETS = (2.0, 4.0)
FIGURE_SETTINGS = RunSettings(t_end=2400.0, dt=1e-3, sample_dt=0.01)
ANIMATION_TAU = 30.0
ANIMATION_SECONDS = 6.0

Section = tuple[str, str]


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser("reproduce", help="run every check of the paper and write a report")
    p.add_argument("--out", metavar="DIR", required=True, help="new directory for report.md, results.json, PNGs")
    p.add_argument("--quick", action="store_true", help="coarser scans and a 3 × 2 calibration grid")
    add_run_options(p, plots=False)
    p.set_defaults(handler=run)


def _prepare(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    for name in ("report.md", "results.json"):
        if (out / name).exists():
            raise UsageError(f"--out {out}: already holds {name}; refusing to overwrite it (choose a new DIR)")
    output_directory(out)


def run(args: argparse.Namespace) -> int:
    base = parameters_from(args)
    settings = run_settings(args)
    out = Path(args.out)
    _prepare(out)
    started = time.perf_counter()
    with make_pool(args) as pool:
        job = _Reproduction(base, settings, pool, out, quick=args.quick)
        job.run()
        evaluated = pool.evaluated
        backend = pool.backend
    wall = time.perf_counter() - started
    timing = ", ".join(f"{k} {v:.0f} s" for k, v in job.timings.items())
    job.sections.append(("Cost", f"{wall:.0f} s wall ({timing}); {evaluated} attractor searches through the "
                         f"pool (backend {backend}), each after an rk4 warm-up of {settings.t_end:g} τ at dt = "
                         f"{settings.dt:g}; continuations and figure runs not counted."))
    job.results["wall_s"] = wall
    job.results["timings_s"] = job.timings
    write_markdown(out / "report.md", job.sections, "Reproduction of Yuan, Dai, Liu, Li (Mathematics 2024)")
    (out / "results.json").write_text(json.dumps(json_ready(job.results), indent=1, allow_nan=False),
                                      encoding="utf-8")
    summary = job.results["summary"]
    assert isinstance(summary, dict)
    print(f"report: {out / 'report.md'}")
    print(f"claims at the defaults (M={base.mass_ratio:g}, L0={base.ball_offset:g}): "
          f"{summary['agree']}/{summary['total']} agree")
    print(f"calibration best (critical values, in sample): M={summary['best_mass_ratio']:g}, "
          f"L0={summary['best_ball_offset']:g} score {summary['best_score']}/{summary['fit_total']}; "
          f"leave-one-out {summary['loo_agree']}/{summary['fit_total']}")
    print(f"wall {wall:.0f} s")
    return 0


def _f(v: float) -> str:
    return "–" if not math.isfinite(v) else f"{v:.4g}"


def _label(name: str, v: float) -> str:
    return f"{v / PI:.4g}π" if name == "illumination_angle" else f"{v:.5g}"


def hysteresis_values(critical: float | None) -> list[float]:
    """T0 from 0.8 down to 0.3 in steps of 0.05, with :data:`HYSTERESIS_FINE` steps over
    ±:data:`HYSTERESIS_SPAN` around ``critical`` (the continuation's end), so the sweep can show
    the end the continuation states."""
    coarse = [round(float(v), 6) for v in np.linspace(0.8, 0.3, 11)]
    if critical is None or not math.isfinite(critical):
        return coarse
    n = round(HYSTERESIS_SPAN / HYSTERESIS_FINE)
    fine = [round(critical + HYSTERESIS_FINE * k, 5) for k in range(n, -n - 1, -1)]
    # the approach: near the end the rolling orbit's basin shrinks, and one 0.05 step from 0.45 straight
    # to the fine span threw the wheel out of it (static at 0.4375, where the orbit is stable)
    approach = [round(critical + d, 5) for d in HYSTERESIS_APPROACH if critical + d < coarse[0]]
    return sorted({*coarse, *approach, *fine}, reverse=True)


def _next_value(part: Sequence[tuple[float, Attractor]], value: float | None) -> float | None:
    """The value after ``value`` in a hysteresis leg, if its attractor is static."""
    values = [v for v, _ in part]
    if value is None or value not in values or values.index(value) + 1 == len(values):
        return None
    v, a = part[values.index(value) + 1]
    return v if a.converged and a.pattern is Pattern.STATIC else None


def _bracketed(name: str, v: float, half_width: float) -> str:
    """A bisected value with its bracket's half-width (the bisections stop at 1e-3 of the range,
    coarser than the continuation's 1e-7 relative)."""
    if name == "illumination_angle":
        return f"{v / PI:.4g}π ± {half_width / PI:.1e}π"
    return f"{v:.5g} ± {half_width:.1e}"


def _numerics_away_from_events(base: Parameters) -> str:
    """Fourth order where nothing switches, zone timing against the exact edges, and what the
    energy residual checks (issue 18)."""
    smooth = smooth_order(base)
    smooth_t_end = SMOOTH_T_END
    errors = ", ".join(f"{e:.2e}" for e in smooth.errors)
    steps = ", ".join(f"{s:g}" for s in smooth.steps)
    timing = event_timing(base)
    rows = "\n".join(f"| {r.dt:g} | {r.matched} | {r.mean_delay:.2e} | {r.max_delay:.2e} |" for r in timing)
    table = "| dt | events | mean delay (τ) | max delay (τ) |\n|---|---|---|---|\n" + rows
    return (
        f"Away from events: with θ0 = 2π (no zone switch; {smooth.stops} stops) rk4 against the reference "
        f"over the first {smooth_t_end:g} τ, at dt = {steps}, has state errors {errors}: "
        f"order {smooth.order:.2f}, the scheme's own fourth order. The first order above is the zone "
        "timing: each switch waits for the next step start. The zone entries and exits of rk4 against "
        "the reference's exact edge times (same tube and kind, in order):\n\n" + table + "\n\n"
        "The energy residual checks the bookkeeping only: the work integrals are taken in the same RK4 "
        "stages as the motion, so they balance the kinetic energy whatever the zone timing; it cannot "
        "see an O(dt) timing error. The event-time table above can."
    )

class _Reproduction:
    """The report, section by section; each section appends its text and its results."""

    def __init__(self, base: Parameters, settings: RunSettings, pool: Pool, out: Path, *, quick: bool) -> None:
        self.base = base
        self.settings = settings
        self.pool = pool
        self.runner: Runner = pool.runner(settings, label="reproduce")
        self.out = out
        self.quick = quick
        self.sections: list[Section] = []
        self.results: dict[str, object] = {}
        self.timings: dict[str, float] = {}
        self.branches: dict[str, CriticalBranches] = {}
        self.thresholds: dict[str, Threshold] = {}

    def _timed(self, label: str, step: Callable[[], None]) -> None:
        t = time.perf_counter()
        step()
        self.timings[label] = time.perf_counter() - t

    def run(self) -> None:
        self._timed("continuation", self.continuation)
        self._timed("claims", self.claims)
        self._timed("critical values", self.critical)
        self._timed("collapse", self.collapse)
        self._timed("figures 2-3", self.figures)
        self._timed("net work", self.net_work)
        self._timed("phase diagram", self.phase)
        self._timed("sweeps", self.sweeps)
        self._timed("bistability", self.bistability)
        self._timed("numerics", self.numerics)
        self._timed("calibration", self.calibration)

    # -- sections --------------------------------------------------------------------------
    def continuation(self) -> None:
        names = list(PARAMETER_NAMES.values())
        jobs = [(self.base, name, ("down", "up"), 201) for name in names]
        found = self.pool.map_function(branch_job, jobs, label="continuation")
        self.branches = dict(zip(names, found, strict=True))
        self.thresholds = claim_thresholds(self.base, self.branches)
        for name, b in self.branches.items():
            if b.branches:
                plot_branches(b.branches, self.out / f"bifurcation_{name}.png")
        self.results["continuation"] = {
            name: {"origin": b.origin, "critical": list(b.values),
                   "branches": [br.as_dict() for br in b.branches]} for name, b in self.branches.items()
        }

    def claims(self) -> None:
        count = 7 if self.quick else 11
        trends = table3(self.base, self.runner, count=count)
        fig2 = self.runner(cal.fig2_cases(self.base))
        self.fig2 = fig2
        critical = critical_claims(self.thresholds)
        rolling = evaluate_rolling_claims(self.base, self.runner)
        others: list[Claim] = [*cal.trend_claims(trends), *cal.fig2_claims(fig2), cal.net_work_claim(fig2[1])]
        claims = [*critical, *rolling, *others]
        self.claim_list = claims
        agree = sum(c.agrees for c in claims)
        self.sections.append((
            f"Claims at the current defaults (M = {self.base.mass_ratio:g}, L0 = {self.base.ball_offset:g})",
            f"{agree} of {len(claims)} claims agree. Critical values are where the stable rolling orbit through "
            "the base case is lost (continuation: fold, touch or period-doubling flip), so they depend on no "
            "initial condition or run length; a claim agrees within the tolerance shown *and* when the model "
            "rolls on the side of the threshold the paper states. `rolls:` claims are one-sided: the paper draws "
            "a limit cycle at that value, so the model's attractor from the paper's initial condition (eq. 18) "
            "must be a converged rolling orbit. Trends as defined in `lce_car_ros/analysis/sweeps.py`, from "
            f"converged attractors only.\n\n" + claims_table(claims),
        ))
        self.results["claims"] = [c.as_dict() for c in claims]
        self.results["table3"] = [
            {"name": r.name, "paper_v": r.paper_speed, "model_v": r.speed.text, "v_agrees": r.speed_agrees,
             "paper_A": r.paper_amplitude, "model_A": r.amplitude.text, "A_agrees": r.amplitude_agrees}
            for r in trends
        ]
        self.sections.append(("Table 3: trend directions (converged attractors over Table 2's ranges)",
                              trend_table(trends)))

    def critical(self) -> None:
        names = list(PARAMETER_NAMES.values())
        scan = 9 if self.quick else 13
        bisected = dynamic_critical(names, self.base, initials=INITIAL_CONDITIONS, runner=self.runner, scan=scan,
                                    tolerance=1e-3)
        rows = ["| parameter | critical value (continuation) | eq. (21) with M | printed | bisection, paper IC "
                "| bisection, from rest | bisection inside the bistable range | paper |",
                "|---|---|---|---|---|---|---|---|"]
        checks = []
        for name in names:
            t = self.thresholds[name]
            b = self.branches[name]
            crit = ", ".join(f"{_label(name, v)} ({k})" for v, k in zip(t.values, t.kinds, strict=True)) or "none"
            by_ic = {r.initial: r for r in bisected if r.name == name}
            inside = [self._inside(b, r) for r in by_ic.values()]
            checks.extend(inside)
            lo, hi = SEARCH_RANGES[name]
            an = ", ".join(_label(name, v) for v in analytic_critical(name, self.base, lo=lo, hi=hi)) or "no root"
            pr = ", ".join(_label(name, v) for v in analytic_critical(name, self.base, printed=True, lo=lo, hi=hi))
            cells = [", ".join(_bracketed(name, tr.value, tr.half_width) for tr in by_ic[ic].transitions) or "none"
                     for ic in INITIAL_CONDITIONS]
            claimed = ", ".join(_label(name, v) for v in by_ic["paper"].claimed)
            rows.append(f"| {name} | {crit} | {an} | {pr or 'no root'} | {cells[0]} | {cells[1]} | "
                        f"{'yes' if all(inside) else '**no**'} | {claimed} |")
        self.sections.append((
            "Critical values: continuation, eq. (21) and bisection from two initial conditions",
            "Continuation follows the rolling orbit from the base value down and up each search range; its "
            "critical value is the first bifurcation of the stable orbit. Bisection classifies converged "
            "attractors (rk4 warm-up, then shooting) from the paper's initial condition (θ(0) = 1.75π, w0 = 1) "
            "and from rest with the lit ball at the zone centre (θ(0) = θ0/2, w0 = 0), brackets of 1e-3 of the "
            "range, each shown with its ± (half the final bracket). Static and rolling states coexist: a wheel "
            "at rest with no lit tube stays at rest for any "
            "parameter, so from rest the car starts only where the lit torque exceeds 2gδM (eq. 21 with M) *and* "
            "a rolling orbit exists, while from the paper's spinning start it rolls wherever the orbit's basin "
            "holds it. That is why the two bisections differ; neither can fall where no stable rolling orbit "
            f"exists, and the last column checks it ({sum(checks)}/{len(checks)} pass). Bifurcation diagrams: "
            + ", ".join(f"[{n}](bifurcation_{n}.png)" for n in names if self.branches[n].branches)
            + ".\n\n" + "\n".join(rows) + "\n\n![T0](bifurcation_limit_temperature.png)",
        ))
        self.results["bisection"] = [r.as_dict() for r in bisected]
        self.results["bisection_inside_bistable_range"] = {"pass": sum(checks), "total": len(checks)}

    @staticmethod
    def _inside(b: CriticalBranches, r: CriticalResult) -> bool:
        """Every transition lies where a stable rolling orbit exists (between the critical values, or
        on the rolling side of the one found), within the bracket."""
        lo = max((br.critical.value for br in b.branches if br is b.down and br.critical), default=-math.inf)
        hi = min((br.critical.value for br in b.branches if br is b.up and br.critical), default=math.inf)
        return all(lo - t.half_width - 1e-9 <= t.value <= hi + t.half_width + 1e-9 for t in r.transitions)

    def collapse(self) -> None:
        group = {"limit_temperature": "down", "thermal_contraction": "down", "lce_stiffness": "down",
                 "spring_stiffness": "up"}
        branches = {}
        for name, side in group.items():
            br = getattr(self.branches[name], side)
            if br is not None:
                branches[name] = br
        rows = collapse(self.base, branches)
        plot_collapse(rows, self.out / "collapse.png")
        xs = sorted(r.x_claimed for r in rows)
        self.sections.append((
            "One threshold, not four: the x_max collapse",
            "In the model T0, α, k_l and k_s enter only through the ball displacement x_i = k_l α T_i/(k_s + k_l), "
            "and T_i is proportional to T0 (the rope equations are linear and start cold), so everything depends "
            "on them only through x_max = k_l α T0/(k_s + k_l), the largest stroke of a lit ball. Their four "
            f"critical values (each from its own continuation) fall at one x_max, spread {spread(rows):.1e} "
            "(relative). The paper's four claimed thresholds, mapped the same way, sit at x_max = "
            + ", ".join(f"{x:.3g}" for x in xs) + ": they contradict each other, so no choice of M and L0 can "
            "match all four.\n\n![collapse](collapse.png)\n\n" + collapse_table(rows),
        ))
        self.results["collapse"] = {"rows": [r.as_dict() for r in rows], "spread": spread(rows)}
        assert set(GROUP) == set(group)

    def figures(self) -> None:
        rk4 = get_solver("rk4")
        rolling = rk4.solve(self.base.replace(limit_temperature=1.0), FIGURE_SETTINGS)
        static = rk4.solve(self.base.replace(limit_temperature=0.0), FIGURE_SETTINGS)
        write_paper_figures(static, rolling, self.out)
        from lce_car_ros.scene.render import animate_case  # noqa: PLC0415 - the renderer only here

        for t0, name in ((1.0, "self_propulsion.gif"), (0.0, "static.gif")):
            animate_case(self.base.replace(limit_temperature=t0), self.out / name, duration=ANIMATION_TAU,
                         seconds=ANIMATION_SECONDS)
        dark, lit = self.fig2
        self.sections.append((
            "Fig. 2 and Fig. 3: motion patterns, torques and energy",
            f"T0 = 0: {dark.pattern.value}; T0 = 1: {lit.pattern.value}, v̄ = {_f(lit.mean_speed)} L_i/τ, "
            f"A = {_f(lit.amplitude)} L_i, period {_f(lit.period)} τ per cycle of π (converged limit cycle, "
            f"residual {lit.residual:.1e}, leading Floquet multiplier {lit.spectral_radius:.4g}). The figures "
            f"are rk4 runs of {FIGURE_SETTINGS.t_end:g} τ at dt = {FIGURE_SETTINGS.dt:g}; their time series show "
            "exactly the last 4 cycles (the static run: up to a quarter past its stop) with the whole run in a "
            "strip below. The damping torque is drawn with the "
            "paper's sign, M_damping = −β ω Σ(x_i + L0)², everywhere (report, `analyze --plots`, the twin's "
            "`/lce_car/torques`).\n\n![Fig. 2](fig2.png)\n\n![Fig. 3](fig3.png)\n\n"
            "Energy: work per cycle of the driving torque, the damping and the rolling resistance, and the work "
            "loop (driving torque against θ over one cycle; the enclosed area is the net work).\n\n"
            "![energy](energy.png)\n\n![work loop](work_loop.png)\n\n"
            f"The first {ANIMATION_TAU:g} τ of both cases, from the paper's start (`lce_car_ros/scene`, "
            "tubes coloured by temperature, the lit zone shaded):\n\n"
            "![self-propulsion](self_propulsion.gif) ![static](static.gif)",
        ))
        self.results["fig2"] = {"T0=0": dark.as_dict(), "T0=1": lit.as_dict()}

    def net_work(self) -> None:
        fig = self.base.replace(limit_temperature=1.0)
        lit = self.fig2[1]
        n = fig.tube_count
        m_cycle = cal.net_work_mass_ratio(fig, "cycle")
        m_rev = cal.net_work_mass_ratio(fig, "revolution")
        checks = [fig.replace(mass_ratio=m, ball_offset=x) for m in (m_cycle, m_rev) for x in (2.0, 3.0, 4.0)]
        found = self.runner(checks)
        rows = ["| M | L0 | pattern | converged | net work per cycle (2π/n) | per revolution |",
                "|---|---|---|---|---|---|"]
        for c, q in zip(checks, found, strict=True):
            rows.append(f"| {c.mass_ratio:.4g} | {c.ball_offset:g} | {q.pattern.value} | {q.converged} | "
                        f"{_f(q.net_work)} | {_f(q.net_work * n)} |")
        definitions = [
            ("net work (drive − damping) per cycle of 2π/n", lit.net_work),
            ("net work per revolution (2π)", lit.net_work * n),
            ("drive work alone per cycle", lit.drive_work),
            ("damping work per cycle", lit.damping_work),
            ("rolling-resistance work per cycle, 2gδM·2π/n", fig.stiction_torque * 2 * PI / n),
        ]
        self.results["net_work"] = {
            "definitions": dict(definitions), "mass_ratio_for_0.236_per_cycle": m_cycle,
            "mass_ratio_for_0.236_per_revolution": m_rev,
            "checks": [{"mass_ratio": c.mass_ratio, "ball_offset": c.ball_offset, **q.as_dict()}
                       for c, q in zip(checks, found, strict=True)],
        }
        self.sections.append((
            "Fig. 3: net work per cycle (paper: 0.236)",
            f"On the converged limit cycle at the defaults (M = {fig.mass_ratio:g}, L0 = {fig.ball_offset:g}):\n\n"
            + "\n".join(f"- {k}: {v:.6g}" for k, v in definitions)
            + "\n\nOn a limit cycle the energy balance of eq. (17) makes the net work of driving minus damping "
            "torque equal the rolling-resistance work, 2gδM per radian: 2gδM·2π/n per cycle. It does not depend "
            f"on L0, and equals the paper's 0.236 only for M = {m_cycle:.4g} (per cycle of 2π/n) or "
            f"M = {m_rev:.4g} (per revolution). Converged checks at those M:\n\n" + "\n".join(rows),
        ))

    def phase(self) -> None:
        d = phase_diagram(self.base, t0_count=9 if self.quick else 13, alpha_count=7 if self.quick else 10,
                          runner=self.runner)
        plot_phase(d, self.out / "phase_diagram.png")
        x_c = self._x_critical()
        self.sections.append(("Fig. 5: phase diagram over (T0, α)", self._phase_text(d, x_c)))
        self.results["phase"] = d.as_dict()

    def _x_critical(self) -> float:
        t0 = self.thresholds["limit_temperature"]
        return self.base.displacement_gain * t0.values[0] if t0.values else math.nan

    def _phase_text(self, d: PhaseDiagram, x_c: float) -> str:
        kl, ks = self.base.lce_stiffness, self.base.spring_stiffness
        rows = ["| α | T0* eq. (21) with M | printed | x_max collapse: x_c (k_s + k_l)/(k_l α) | "
                + " | ".join(f"bisection ({k})" for k in d.simulated_t0) + " |",
                "|---|---|---|---|" + "---|" * len(d.simulated_t0)]
        for i, a in enumerate(d.alpha):
            sims = " | ".join(_f(d.simulated_t0[k][i]) for k in d.simulated_t0)
            collapsed = x_c * (ks + kl) / (kl * a)
            rows.append(f"| {a:.4g} | {_f(d.analytic_t0[i])} | {_f(d.printed_t0[i])} | {_f(collapsed)} | {sims} |")
        return ("![phase diagram](phase_diagram.png)\n\nBy the x_max collapse the boundary of the paper's "
                f"self-propulsion is the hyperbola α T0 = x_c (k_s + k_l)/k_l with x_c = {x_c:.5g} from the T0 "
                "continuation; the bisections (converged attractors) from the paper's start follow it, those "
                "from rest follow eq. (21) where it lies above it.\n\n" + "\n".join(rows))

    def sweeps(self) -> None:
        figs = []
        sweeps = {}
        count = 13 if self.quick else 21
        for name, (lo, hi) in FIGURE_RANGES.items():
            s = sweep(name, lo, hi, count, self.base, self.runner)
            cycles, absent = limit_cycle_panel(name, LIMIT_CYCLE_VALUES[name], self.base, self.runner)
            plot_sweep(s, self.out / f"sweep_{name}.png", cycles, absent)
            figs.append(f"![{name}](sweep_{name}.png)")
            sweeps[name] = s.as_dict()
            lost = sum(not q.converged for q in s.summaries)
            if lost:
                figs.append(f"{name}: {lost} of {count} points did not converge (shown as ×, no value).")
        self.results["sweeps"] = sweeps
        self.sections.append(("Figs. 6–14: sweeps and limit cycles (converged attractors)", "\n\n".join(figs)))

    def bistability(self) -> None:
        p = self.base.replace(limit_temperature=0.5)
        angles = np.linspace(0.0, 2 * PI, 16 if self.quick else 24, endpoint=False)
        speeds = np.linspace(-1.0, 2.0, 9 if self.quick else 13)
        m = basin_map(p, [float(a) for a in angles], [float(w) for w in speeds], self.runner)
        plot_basin(m, self.out / "basins.png")
        t0 = self.thresholds["limit_temperature"]
        values = hysteresis_values(t0.values[0] if t0.values else None)
        h = hysteresis(self.base, "limit_temperature", values)
        plot_hysteresis(h, self.out / "hysteresis.png")
        bistable = h.bistable_values()
        end = last_rolling(h.forward)
        doubled = [v for v, a in h.forward if a.converged and a.cycles == 2]
        self.sections.append((
            "Bistability: basins and hysteresis",
            f"At T0 = 0.5 both the static state and a rolling orbit (v̄ = {_f(m.rolling_speed)}) are attractors. "
            f"Over the grid of initial conditions, {m.share(1):.0%} roll, {m.share(0):.0%} stop, "
            f"{m.share(2):.0%} did not converge.\n\n![basins](basins.png)\n\n"
            "Hysteresis: T0 stepped from 0.8 down to 0.3 and back, each run from the previous run's attractor, "
            f"in steps of 0.05, then, after {len(HYSTERESIS_APPROACH)} values approaching it, {HYSTERESIS_FINE:g} over "
            f"±{HYSTERESIS_SPAN:g} around the continuation's "
            f"critical value ({_label('limit_temperature', t0.values[0]) if t0.values else '–'}). Going down, the "
            f"last rolling attractor is at T0 = {end if end is not None else '–'}"
            + (f" (period 2, after the flip, from {max(doubled):g} down)" if doubled else "")
            + (f", at {after:g} it is static" if (after := _next_value(h.forward, end)) is not None else "")
            + "; coming back from rest the car stays at rest, because a wheel at rest "
            "with no lit tube feels no torque. Bistable from T0 = "
            + (f"{min(bistable):g} to {max(bistable):g} ({len(bistable)} values)" if bistable else "none")
            + ".\n\n![hysteresis](hysteresis.png)",
        ))
        self.results["basins"] = m.as_dict()
        self.results["hysteresis"] = h.as_dict()

    def numerics(self) -> None:
        study = convergence_study(self.base)
        plot_convergence(study, self.out / "convergence.png")
        self.sections.append((
            "Numerics: the error of rk4 against the reference solver",
            "The limit-cycle solver (shooting on the return map) uses the event-accurate `reference` solver, so "
            "the attractor values do not carry rk4's error. rk4 (the paper's scheme, used by the twin and for "
            "the warm-ups) against it:\n\n![convergence](convergence.png)\n\n" + convergence_table(study)
            + "\n\n" + study.summary_line(self.settings.dt) + "\n\n" + _numerics_away_from_events(self.base),
        ))
        self.results["numerics"] = study.as_dict()

    def calibration(self) -> None:
        ms = QUICK_MASS_RATIOS if self.quick else cal.DEFAULT_MASS_RATIOS
        xs = QUICK_OFFSETS if self.quick else cal.DEFAULT_OFFSETS
        points = cal.calibrate(self.base, ms, xs, self.pool)
        top = cal.best(points)
        loo = cal.leave_one_out(points)
        chosen = self.base.replace(mass_ratio=top.mass_ratio, ball_offset=top.ball_offset)
        held_out = cal.out_of_sample(chosen, self.runner, trend_count=7 if self.quick else 11)
        scored = [c for c in held_out if not cal.is_rolls_check(c)]
        rolls = [c for c in held_out if cal.is_rolls_check(c)]
        total = cal.claims_total()
        on_grid = (self.base.mass_ratio, self.base.ball_offset) in {(g.mass_ratio, g.ball_offset) for g in points}
        at_defaults = [c for c in self.claim_list if c.key.startswith("critical:")]
        defaults_rolls = [c for c in self.claim_list if cal.is_rolls_check(c)]
        defaults_scored = [c for c in self.claim_list if not c.key.startswith("critical:")
                           and not cal.is_rolls_check(c)]
        where = cal.agreement(points)
        never = [k for k, v in where.items() if not v]
        loo_agree = sum(r.agrees for r in loo)
        chosen_keys = {c.key for c in top.claims if c.agrees}
        self.sections.append((
            "Calibration of M and L0: fitted, left out, and held out",
            "The grid was fixed before this fit was run, by a rule that does not know the defaults "
            "(`DEFAULT_MASS_RATIOS`, `DEFAULT_OFFSETS` in `lce_car_ros/analysis/calibration.py`): M = "
            "M_wheel/m_ball, which the paper never gives, doubling around equal masses, "
            f"{{{', '.join(f'{m:g}' for m in ms)}}}; L0 on Table 1's range, {{{', '.join(f'{x:g}' for x in xs)}}}. "
            f"The defaults (M = {self.base.mass_ratio:g}, L0 = {self.base.ball_offset:g}) were chosen before it "
            + ("and lie on it.\n\n" if on_grid else "and are not on it; no point was moved to reach them.\n\n")
            + f"Fitted (in sample) on the {total} critical-value claims, from continuation at every grid point "
            "(α, k_l, k_s mapped from T0 through the x_max collapse). **The fit chooses "
            f"M = {top.mass_ratio:g}, L0 = {top.ball_offset:g}** with {top.score}/{total}"
            f" (ties broken by the mean |log error|, {top.log_error:.4g}). The defaults score "
            f"{sum(c.agrees for c in at_defaults)}/{len(at_defaults)} on the same claims (from the claims section's "
            "continuations, not part of the fit). "
            + ("The fit chooses the defaults." if (top.mass_ratio, top.ball_offset) ==
               (self.base.mass_ratio, self.base.ball_offset) else
               "The fit does not choose the defaults; they were kept (their reference trajectories "
               "in `config/references/` and every twin test are built on them), and the tables below say how "
               "the two compare.")
            + " An in-sample score says little by itself.\n\n" + calibration_table(points, total)
            + f"\n\n**Leave one out**: choosing the point without each claim in turn, the left-out claim agrees "
            f"at the chosen point in {loo_agree} of {len(loo)} rounds.\n\n"
            "| left out | chosen M | chosen L0 | agrees there | grid points where it agrees |\n|---|---|---|---|---|\n"
            + "\n".join(f"| `{r.key}` | {r.mass_ratio:g} | {r.ball_offset:g} | {r.agrees} | "
                        + (", ".join(f"({m:g}, {x:g})" for m, x in where[r.key]) or "none") + " |" for r in loo)
            + f"\n\nWhy so few: of the {len(loo)} rounds, {len(never)} leave out a claim that agrees at no point of "
            f"the grid ({', '.join(f'`{k}`' for k in never) or 'none'}), which no choice can predict; "
            f"{len(loo) - len(never) - loo_agree} leave out a claim that agrees somewhere, but not at the point "
            f"chosen without it; {loo_agree} predict it. The claims that agree at the fit's choice are "
            f"{', '.join(f'`{k}`' for k in sorted(chosen_keys)) or 'none'}. The x_max collapse above shows why the "
            "threshold claims cannot share one best point (T0, α, k_l and k_s claim four different x_max): a "
            f"point that fits some of them fits the others worse. This is the out-of-sample figure: "
            f"{loo_agree}/{len(loo)}.\n\n"
            f"**Held out, scored**: the claims the fit never saw, at the chosen point, without the `rolls:` checks: "
            f"{sum(c.agrees for c in scored)} of {len(scored)} agree (at the defaults "
            f"{sum(c.agrees for c in defaults_scored)} of {len(defaults_scored)}).\n\n" + claims_table(scored)
            + f"\n\n**`rolls:` checks, apart**: one-sided (the model must roll where the paper draws a limit "
            f"cycle), and passed by the base case almost whatever M and L0 are, so they are not evidence for "
            f"the fit. At the chosen point {sum(c.agrees for c in rolls)} of {len(rolls)} pass (at the defaults "
            f"{sum(c.agrees for c in defaults_rolls)} of {len(defaults_rolls)}).\n\n" + claims_table(rolls),
        ))
        self.results["calibration"] = {
            "grid_mass_ratios": list(ms), "grid_offsets": list(xs), "defaults_on_grid": on_grid,
            "grid": [g.as_dict() for g in points], "leave_one_out": [r.as_dict() for r in loo],
            "agrees_at": {k: [list(p) for p in v] for k, v in where.items()},
            "held_out": [c.as_dict() for c in scored], "rolls_checks": [c.as_dict() for c in rolls],
            "defaults_critical_score": sum(c.agrees for c in at_defaults),
        }
        agree = sum(c.agrees for c in self.claim_list)
        self.results["summary"] = {
            "agree": agree, "total": len(self.claim_list), "best_mass_ratio": top.mass_ratio,
            "best_ball_offset": top.ball_offset, "best_score": top.score, "fit_total": total,
            "loo_agree": loo_agree,
            "held_out_agree": sum(c.agrees for c in scored), "held_out_total": len(scored),
            "rolls_agree": sum(c.agrees for c in rolls), "rolls_total": len(rolls),
        }
