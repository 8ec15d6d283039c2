"""The error of the paper's rk4 scheme against the event-accurate reference, as a function of dt.

Both solvers run the same short case (t_end = 50 τ by default) and the error is measured on:

* the state at t_end: max over (θ [rad], ω [1/τ], T_1..T_n [T_e]) of |rk4 − reference|;
* v̄ (:func:`~lce_car_ros.core.metrics.summarize`, whole cycles of the run's second half),
  relative to the reference's v̄.

The observed order is the least-squares slope of log(error) against log(dt). rk4 decides each
tube's zone from θ at the step start, so every zone switch comes up to one step late: the scheme
is first order in dt, not fourth (measured at the defaults: state order 0.84 over
dt = 4e-3 … 2.5e-4; 0.78–1.09 over t_end = 30–70 and four parameter sets). Without switching
(T0 = 0, before the wheel stops) the same scheme is exact to about 1e-13 at these steps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from lce_car_ros.analysis.figures import check_new, pyplot, save_png
from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import COL_OMEGA, COL_TEMPERATURE, COL_THETA, RunSettings, get_solver

DEFAULT_STEPS = (4.0e-3, 2.0e-3, 1.0e-3, 5.0e-4, 2.5e-4)
DEFAULT_T_END = 50.0
_STATE = [COL_THETA, COL_OMEGA]


@dataclass(frozen=True)
class StepError:
    """rk4 at one step ``dt`` [τ] against the reference."""

    dt: float
    state_error: float  # max |Δ| over θ, ω, T_i at t_end
    speed_error: float  # |v̄_rk4 − v̄_ref| / v̄_ref
    speed: float  # v̄ of rk4 [L_i/τ]
    state: tuple[float, ...]  # θ, ω, T_1..T_n of rk4 at t_end
    compute_s: float = field(default=0.0, compare=False)


@dataclass(frozen=True)
class ConvergenceStudy:
    """rk4's error for each step, the reference's values and the fitted orders (slopes)."""

    parameters: Parameters
    t_end: float  # τ
    reference_speed: float  # v̄ [L_i/τ]
    reference_state: tuple[float, ...]  # θ, ω, T_1..T_n at t_end
    rows: tuple[StepError, ...]  # in the order of the steps asked for
    state_order: float
    speed_order: float

    @property
    def steps(self) -> tuple[float, ...]:
        return tuple(r.dt for r in self.rows)

    def at(self, dt: float) -> StepError:
        """The row of step ``dt``; :class:`LceCarError` if the study has none."""
        for r in self.rows:
            if math.isclose(r.dt, dt, rel_tol=1e-12):
                return r
        allowed = ", ".join(f"{s:g}" for s in self.steps)
        raise LceCarError(f"dt: got {str(dt)[:20]}; allowed: one of the study's steps {allowed}")

    def halving_estimate(self, dt: float) -> tuple[float, float]:
        """(state, relative v̄) change from ``dt`` to ``dt``/2: the "halve the step" estimate of
        the error at ``dt``, which for a first-order scheme is about half the real error."""
        coarse, fine = self.at(dt), self.at(0.5 * dt)
        state = float(np.max(np.abs(np.subtract(coarse.state, fine.state))))
        return state, abs(coarse.speed - fine.speed) / self.reference_speed

    def summary_line(self, dt: float) -> str:
        """One sentence for the report: the real error of rk4 at ``dt`` (and, where the study
        has dt/2, how much the "halve the step" estimate understates it)."""
        r = self.at(dt)
        text = (f"rk4 at dt = {r.dt:g}: error {r.state_error:.2e} in the state at t = {self.t_end:g} "
                f"(max over θ, ω, T against the event-accurate reference), {r.speed_error:.1e} relative in v̄")
        try:
            estimate = self.halving_estimate(dt)[0]
        except LceCarError:
            return text + "."
        return text + (f"; halving the step would have estimated {estimate:.2e}, "
                       f"{r.state_error / estimate:.2g}x too small.")

    def as_dict(self) -> dict[str, object]:
        return {
            "t_end": self.t_end,
            "reference_speed": self.reference_speed,
            "reference_state": list(self.reference_state),
            "state_order": self.state_order,
            "speed_order": self.speed_order,
            "rows": [{"dt": r.dt, "state_error": r.state_error, "speed_error": r.speed_error, "speed": r.speed}
                     for r in self.rows],
        }


def fit_order(steps: npt.ArrayLike, errors: npt.ArrayLike) -> float:
    """Least-squares slope of log(error) against log(step); needs 2+ distinct steps, errors > 0."""
    x = np.log(np.asarray(steps, dtype=np.float64))
    e = np.asarray(errors, dtype=np.float64)
    if x.shape != e.shape or x.size < 2 or np.unique(x).size < 2:
        raise LceCarError(f"steps: got {x.size} for {e.size} errors; allowed: at least 2 distinct steps, "
                          "one error each")
    if not np.all(np.isfinite(e) & (e > 0)):
        raise LceCarError("errors: got one that is zero, negative or not finite; allowed: errors > 0 "
                          "(the order of an exact result is undefined)")
    slope = np.polyfit(x, np.log(e), 1)[0]
    return float(slope)


def _final_state(samples: np.ndarray) -> tuple[float, ...]:
    last = samples[-1]
    return tuple(float(v) for v in (*last[_STATE], *last[COL_TEMPERATURE:]))


def convergence_study(
    parameters: Parameters | None = None,
    steps: Sequence[float] = DEFAULT_STEPS,
    t_end: float = DEFAULT_T_END,
) -> ConvergenceStudy:
    """rk4 at every step in ``steps`` [τ] against the reference, over ``t_end`` [τ].

    Every step must divide ``t_end`` (so both end at the same time), and the case must roll
    (v̄ > 0 in the reference), else :class:`LceCarError`.
    """
    p = parameters or Parameters()
    if len(steps) < 2:
        raise LceCarError(f"steps: got {len(steps)}; allowed: at least 2 steps to fit an order")
    for dt in steps:
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < t_end:
            raise LceCarError(f"steps: got {str(dt)[:20]}; allowed: numbers in (0, t_end = {t_end:g})")
        count = round(t_end / dt)
        if abs(count * dt - t_end) > 1e-9 * t_end:
            raise LceCarError(f"steps: got {dt:g}; allowed: steps that divide t_end = {t_end:g}")
    settings = RunSettings(t_end=t_end, dt=min(steps), sample_dt=t_end / 10)
    ref = get_solver("reference").solve(p, settings)
    ref_summary = summarize(ref)
    if not (math.isfinite(ref_summary.mean_speed) and ref_summary.mean_speed > 0):
        raise LceCarError(f"parameters: the reference run is {ref_summary.pattern.value} (no whole cycle in its "
                          f"second half up to t_end = {t_end:g}); allowed: a case that rolls")
    ref_state = _final_state(ref.samples)
    rows = []
    for dt in steps:
        started = time.perf_counter()
        tr = get_solver("rk4").solve(p, RunSettings(t_end=t_end, dt=float(dt), sample_dt=t_end / 10))
        elapsed = time.perf_counter() - started
        state = _final_state(tr.samples)
        speed = summarize(tr).mean_speed
        rows.append(StepError(
            dt=float(dt),
            state_error=float(np.max(np.abs(np.subtract(state, ref_state)))),
            speed_error=abs(speed - ref_summary.mean_speed) / ref_summary.mean_speed,
            speed=speed,
            state=state,
            compute_s=elapsed,
        ))
    return ConvergenceStudy(
        parameters=p,
        t_end=t_end,
        reference_speed=ref_summary.mean_speed,
        reference_state=ref_state,
        rows=tuple(rows),
        state_order=fit_order(steps, [r.state_error for r in rows]),
        speed_order=fit_order(steps, [r.speed_error for r in rows]),
    )


SMOOTH_STEPS = (0.4, 0.2, 0.1, 0.05)
SMOOTH_T_END = 30.0


@dataclass(frozen=True)
class SmoothOrder:
    """rk4 against the reference where nothing switches: θ0 = 2π (each tube's two edges coincide,
    its zone never changes), over a time in which the wheel does not stop: RK4's own order."""

    steps: tuple[float, ...]
    errors: tuple[float, ...]  # max |Δ| over θ, ω, T at t_end
    order: float
    stops: int  # stops in the reference run (0: nothing but the smooth ODE was integrated)


def smooth_order(parameters: Parameters | None = None, steps: Sequence[float] = SMOOTH_STEPS,
                 t_end: float = SMOOTH_T_END) -> SmoothOrder:
    """The order of rk4 away from events: the same model with θ0 = 2π (no zone switch) over
    ``t_end`` [τ], every step dividing ``t_end``."""
    p = (parameters or Parameters()).replace(illumination_angle=2.0 * math.pi)
    ref = get_solver("reference").solve(p, RunSettings(t_end=t_end, dt=min(steps), sample_dt=t_end / 10))
    ref_state = _final_state(ref.samples)
    errors = []
    for dt in steps:
        tr = get_solver("rk4").solve(p, RunSettings(t_end=t_end, dt=float(dt), sample_dt=t_end / 10))
        errors.append(float(np.max(np.abs(np.subtract(_final_state(tr.samples), ref_state)))))
    stops = int(np.sum(ref.events[:, 1] == 2)) if ref.events.size else 0  # EventKind.STOP
    return SmoothOrder(tuple(float(v) for v in steps), tuple(errors), fit_order(steps, errors), stops)


@dataclass(frozen=True)
class EventTiming:
    """rk4's zone switches against the reference's exact edge times, at one step ``dt``."""

    dt: float
    matched: int  # zone events compared (the same tube and kind, in order)
    max_delay: float  # max |t_rk4 − t_ref| [τ] over them
    mean_delay: float


def event_timing(parameters: Parameters | None = None, steps: Sequence[float] = DEFAULT_STEPS,
                 t_end: float = DEFAULT_T_END) -> tuple[EventTiming, ...]:
    """The accuracy check that sees zone timing: each rk4 zone entry or exit against the
    reference's at the same tube and kind (in order of occurrence). rk4 switches a zone at the
    first step start past the edge, so the delay is up to one step: O(dt), the first order of
    the state error. (The energy residual cannot see this: it checks that the work integrals
    are taken in the same stages as the motion, i.e. the bookkeeping, whatever the zone timing.)"""
    p = parameters or Parameters()
    ref = get_solver("reference").solve(p, RunSettings(t_end=t_end, dt=min(steps), sample_dt=t_end / 10))

    def zone_events(events: np.ndarray) -> list[tuple[int, int, float]]:
        return [(int(e[1]), int(e[2]), float(e[0])) for e in events if int(e[1]) in (0, 1)]  # ENTER, EXIT

    exact = zone_events(ref.events)
    rows = []
    for dt in steps:
        tr = get_solver("rk4").solve(p, RunSettings(t_end=t_end, dt=float(dt), sample_dt=t_end / 10))
        delays = []
        for a, b in zip(zone_events(tr.events), exact, strict=False):
            if a[:2] != b[:2]:
                break  # the sequences part: no later pairing means anything
            delays.append(abs(a[2] - b[2]))
        count = len(delays)
        rows.append(EventTiming(float(dt), count, max(delays, default=math.nan),
                                float(np.mean(delays)) if delays else math.nan))
    return tuple(rows)


def convergence_table(study: ConvergenceStudy) -> str:
    """Markdown: one row per step, the real errors beside the "halve the step" estimate."""
    head = (f"| dt | state error at t = {study.t_end:g} (max over θ, ω, T) | window v̄ over t ∈ "
            f"[{study.t_end / 2:g}, {study.t_end:g}] (rk4; a transient, for the error only) | its relative error "
            "| halving estimate of the state error |")
    rows = [head, "|---|---|---|---|---|"]
    for r in study.rows:
        try:
            estimate = f"{study.halving_estimate(r.dt)[0]:.2e}"
        except LceCarError:
            estimate = "–"
        rows.append(f"| {r.dt:g} | {r.state_error:.2e} | {r.speed:.7g} | {r.speed_error:.2e} | {estimate} |")
    rows.append(f"| reference | – | {study.reference_speed:.7g} | – | – |")
    rows.append("")
    rows.append("The window v̄ of these short runs still holds the transient: it measures the scheme's error, "
                "not the model's speed (that is the attractor's, in the report's other sections).")
    rows.append("")
    rows.append(f"Observed order (least-squares slope): state {study.state_order:.2f}, v̄ {study.speed_order:.2f}. "
                "About first order, not the fourth of classical RK4: each tube's zone is decided at the step "
                "start, so every zone switch comes up to one step late.")
    return "\n".join(rows)


def draw_convergence(study: ConvergenceStudy) -> object:
    """The log-log figure (not saved)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.6))
    dts = np.asarray(study.steps)
    for errors, order, marker, name in (
        ([r.state_error for r in study.rows], study.state_order, "o", rf"state at $\bar{{t}}$ = {study.t_end:g}"),
        ([r.speed_error for r in study.rows], study.speed_order, "s", r"$\bar{v}$ (relative)"),
    ):
        e = np.asarray(errors)
        line = ax.loglog(dts, e, marker + "-", label=f"{name}: observed order {order:.2f}")[0]
        fit = np.exp(np.polyfit(np.log(dts), np.log(e), 1)[1]) * dts**order
        ax.loglog(dts, fit, ":", color=line.get_color(), lw=1)
    biggest = int(np.argmax(dts))
    top = 2.0 * study.rows[biggest].state_error  # guides start above the coarsest point
    floor = 0.1 * min(min(r.state_error, r.speed_error) for r in study.rows)
    grid = np.geomspace(dts.min(), dts.max(), 50)
    ax.loglog(grid, top * (grid / dts.max()), "k--", lw=0.8, label="slope 1")
    steep = top * (grid / dts.max()) ** 4
    ax.loglog(grid[steep >= floor], steep[steep >= floor], "k-.", lw=0.8, label="slope 4 (classical RK4)")
    ax.set(xlabel=r"step $\Delta\bar{t}$ (dimensionless, unit τ)", ylabel="|rk4 − reference|",
           title="rk4 against the event-accurate reference\n(first order: zone switches decided at step starts)")
    ax.title.set_fontsize(9)
    ax.set_xticks(dts, [f"{d:g}" for d in dts])
    ax.minorticks_off()
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_convergence(study: ConvergenceStudy, path: str | Path) -> Path:
    """Write the log-log error plot of ``study`` to ``path`` (PNG, never overwritten)."""
    check_new(path)
    return save_png(draw_convergence(study), path)
