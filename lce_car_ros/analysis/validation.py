"""Validating a recorded run against the core: the comparison logic, ROS-free.

Three groups of checks, each with a stated tolerance (:class:`Tolerances`):

1. **replica**: the bag against the same coupling scheme run in-process
   (:class:`~lce_car_ros.core.coupling.CoupledRun`, with the recorded parameters and every
   recorded change at its exchange): every sample (t, θ, ω, works, T_i) and the count of zone
   events, over everything the bag holds. The DDS twin equals it bit for bit, so any lost,
   reordered or corrupted message shows here. Tolerance 1e-12 (absolute).
2. **pointwise**: the bag against the reference trajectory over the first stretch
   (``stretch`` τ, default 20): max |Δθ| [rad], |Δω| [1/τ] and |ΔT_i| [T_e] at the common
   sample times. Tolerance 1e-4 each (the twin's coupling error at Δ = 0.05 is ≤ 3e-6 on
   the paper's cases).
   Also: no exchange whose wheel step or torque law the bag holds twice with different
   contents (a foreign message that carried the run's id, or corruption; a fail), and the
   recorder's count of messages of another run that it did not write (a mark: the result is
   then not ``clean``).
3. **invariants**: over the whole recorded run [0, T]: the same pattern, and relative
   differences of v̄ ≤ 0.5 %, A ≤ 1 %, period ≤ 0.5 %, net work per cycle ≤ 1 % (issue 3's
   accuracy goals); a quantity that exists on one side only is a mismatch. Nothing passes on
   nothing (issue 20): an undetermined pattern (no whole cycle in the window) and a non-finite
   invariant fail their checks; a static pattern has no period or work per cycle to compare.

The reference is the core's ``reference`` solver run with the recorded parameters to the
bag's last sample time, or a reference file (:mod:`lce_car_ros.analysis.references`; refused
when it ends before the run or its stretch before the run's first stretch), whose
invariants are recomputed over the same [0, T] (T on its 1 τ grid; the bag is cut there
too). When the run had parameter changes, the reference solver (one parameter set) cannot
follow them: then the in-process coupled run is the reference, and the report says so.

A bag that starts at a snapshot of exchange k0 (:attr:`RecordedRun.start`, a recorder started
late) is replayed from it: the replica restores the three roles from the snapshot and must
equal the bag from k0 on. The reference is then the in-process coupled run from exchange 0
(the uninterrupted run, which the twin equals bit for bit; the reference solver's coupling
error over [0, t_k0] would exceed the pointwise tolerances on a long run): pointwise over
[t_k0, t_k0 + stretch], invariants over [t_k0, T]; a reference file gives the parameter check
and the invariants over the same window.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from lce_car_ros.analysis.bag_series import Foreign, RecordedRun
from lce_car_ros.analysis.references import Reference
from lce_car_ros.core.coupling import CoupledRun, RoleStates
from lce_car_ros.core.errors import BagError, LceCarError, SolverError
from lce_car_ros.core.metrics import Pattern, Summary, summarize
from lce_car_ros.core.schema import Group, Parameters
from lce_car_ros.core.solvers import RunSettings, get_solver
from lce_car_ros.core.solvers.base import COL_TEMPERATURE, EV_KIND, EventKind, Trajectory


@dataclass(frozen=True)
class Tolerances:
    replica_abs: float = 1e-12
    stretch: float = 20.0  # τ
    theta_abs: float = 1e-4  # rad
    omega_abs: float = 1e-4  # 1/τ
    temperature_abs: float = 1e-4  # T_e
    mean_speed_rel: float = 0.005
    amplitude_rel: float = 0.01
    period_rel: float = 0.005
    net_work_rel: float = 0.01


@dataclass(frozen=True)
class Check:
    group: str
    name: str
    passed: bool
    value: float | str | None
    tolerance: float | str | None
    detail: str = ""


@dataclass
class ValidationReport:
    bag: str
    reference: str
    coverage: dict[str, object]
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    bag_summary: dict[str, object] = field(default_factory=dict)
    reference_summary: dict[str, object] = field(default_factory=dict)
    foreign: Foreign = field(default_factory=Foreign)
    start_exchange: int = 0  # k0 of the snapshot the bag (and the replica) starts at; 0: from the start

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    @property
    def clean(self) -> bool:
        """No sign of another participant: passed can be True while this is False (the recorder
        ignored foreign messages; the bag's lockstep topics hold only the run's own)."""
        return self.foreign.clean

    def as_dict(self) -> dict[str, object]:
        return {
            "bag": self.bag, "reference": self.reference, "passed": self.passed, "clean": self.clean,
            "foreign_messages": self.foreign.ignored + self.foreign.conflicts, "foreign": self.foreign.as_dict(),
            "coverage": self.coverage, "checks": [asdict(c) for c in self.checks], "notes": self.notes,
            "bag_summary": self.bag_summary, "reference_summary": self.reference_summary,
            "from_snapshot": self.start_exchange > 0, "start_exchange": self.start_exchange,
        }


def _rel(a: float, b: float) -> float:
    if not (math.isfinite(a) and math.isfinite(b)):
        return 0.0 if (not math.isfinite(a) and not math.isfinite(b)) else math.inf
    return abs(a - b) / abs(b) if b != 0.0 else abs(a - b)


def _cut(trajectory: Trajectory, t_end: float) -> Trajectory:
    samples = trajectory.samples[trajectory.samples[:, 0] <= t_end + 1e-9]
    events = trajectory.events[trajectory.events[:, 0] <= float(samples[-1, 0]) + 1e-12]
    return Trajectory(trajectory.parameters, trajectory.method, samples, events,
                      moving_at_end=bool(samples[-1, 2] != 0.0), steps=samples.shape[0])


def _window(trajectory: Trajectory, t_from: float) -> Trajectory:
    """The samples and events of ``trajectory`` from ``t_from`` on (τ)."""
    samples = trajectory.samples[trajectory.samples[:, 0] >= t_from - 1e-9]
    events = trajectory.events[trajectory.events[:, 0] >= t_from - 1e-12]
    return Trajectory(trajectory.parameters, trajectory.method, samples, events,
                      moving_at_end=trajectory.moving_at_end, steps=samples.shape[0])


def _zone_events(trajectory: Trajectory) -> int:
    kinds = trajectory.events[:, EV_KIND]
    return int(np.count_nonzero((kinds == EventKind.ENTER) | (kinds == EventKind.EXIT)))


def _coupled_run(run: RecordedRun, start: RoleStates | None) -> Trajectory:
    """The in-process coupled run of ``run``'s parameters and changes up to its last recorded
    exchange, from the roles of ``start`` (None: from exchange 0)."""
    last = run.start_exchange + run.coverage.exchanges - 1
    return CoupledRun(run.parameters, exchange_dt=run.exchange_dt, substep=run.substep,
                      changes=[(j, v) for j, v in run.changes], start=start).run(max(last, 0))


def replica_checks(run: RecordedRun, tol: Tolerances) -> tuple[list[Check], Trajectory]:
    """The bag against the in-process coupled run, from exchange 0 or from the bag's snapshot."""
    try:
        coupled = _coupled_run(run, run.start)
    except ValueError as exc:  # a snapshot state that does not fit the roles
        raise BagError(f"{run.path}: the snapshot of exchange {run.start_exchange} cannot be restored: {exc}") \
            from None
    ours, theirs = run.trajectory.samples, coupled.samples[: run.trajectory.samples.shape[0]]
    checks = []
    if ours.shape != theirs.shape:
        checks.append(Check("replica", "samples", False, f"{ours.shape} vs {theirs.shape}", "equal shapes"))
    else:
        diff = float(np.max(np.abs(ours - theirs))) if ours.size else 0.0
        checks.append(Check("replica", "max |Δsample|", diff <= tol.replica_abs, diff, tol.replica_abs,
                            f"{ours.shape[0]} exchanges against the in-process coupled run"
                            + (f" from the snapshot of exchange {run.start_exchange}" if run.start else "")))
    n_ours, n_theirs = _zone_events(run.trajectory), _zone_events(_cut(coupled, float(ours[-1, 0])))
    checks.append(Check("replica", "zone events", n_ours == n_theirs, float(n_ours), float(n_theirs)))
    return checks, coupled


def pointwise_checks(bag: Trajectory, reference: np.ndarray, tol: Tolerances, t_from: float = 0.0) -> list[Check]:
    """Compare ``bag`` samples with ``reference`` sample rows at the common times
    ``t_from`` ≤ t ≤ ``t_from`` + stretch."""
    def stretch(rows: np.ndarray) -> np.ndarray:
        return rows[(rows[:, 0] >= t_from - 1e-9) & (rows[:, 0] <= t_from + tol.stretch + 1e-9)]

    ref = stretch(reference)
    ours = stretch(bag.samples)
    index = {round(t / 1e-9): i for i, t in enumerate(ours[:, 0])}
    pairs = [(index[round(t / 1e-9)], j) for j, t in enumerate(ref[:, 0]) if round(t / 1e-9) in index]
    if len(pairs) < 2:
        return [Check("pointwise", "common sample times", False, float(len(pairs)), ">= 2",
                      "the bag and the reference share no sample times in the first stretch")]
    a = ours[[i for i, _ in pairs]]
    b = ref[[j for _, j in pairs]]
    span = float(a[-1, 0])
    return [
        Check("pointwise", "max |Δθ| [rad]", *_within(a[:, 1], b[:, 1], tol.theta_abs),
              f"{len(pairs)} times to t = {span:g}"),
        Check("pointwise", "max |Δω| [1/τ]", *_within(a[:, 2], b[:, 2], tol.omega_abs)),
        Check("pointwise", "max |ΔT| [T_e]", *_within(a[:, COL_TEMPERATURE:], b[:, COL_TEMPERATURE:],
                                                    tol.temperature_abs)),
    ]


def _within(a: np.ndarray, b: np.ndarray, limit: float) -> tuple[bool, float, float]:
    if a.shape != b.shape:
        return False, math.inf, limit
    diff = float(np.max(np.abs(a - b))) if a.size else 0.0
    return bool(diff <= limit), diff, limit


def invariant_checks(ours: Summary, theirs: Summary, tol: Tolerances) -> list[Check]:
    """The pattern and the four invariants. No check passes on nothing: an undetermined pattern
    (the run holds no whole cycle) fails the pattern check, and an invariant that is not finite on
    either side fails its own, except the period and the work per cycle of a static pattern on
    both sides, which do not exist (no cycle) and are not compared."""
    undetermined = Pattern.UNDETERMINED in (ours.pattern, theirs.pattern)
    checks = [Check("invariants", "pattern", ours.pattern is theirs.pattern and not undetermined, ours.pattern.value,
                    theirs.pattern.value,
                    "undetermined: no whole cycle in the compared window, nothing to compare; allowed: a run long "
                    "enough for a cycle in its second half, or a static one" if undetermined else "")]
    static = ours.pattern is Pattern.STATIC and theirs.pattern is Pattern.STATIC
    for name, limit in (("mean_speed", tol.mean_speed_rel), ("amplitude", tol.amplitude_rel),
                        ("period", tol.period_rel), ("net_work", tol.net_work_rel)):
        if static and name in ("period", "net_work"):
            continue
        a, b = float(getattr(ours, name)), float(getattr(theirs, name))
        if not (math.isfinite(a) and math.isfinite(b)):
            checks.append(Check("invariants", f"{name} (relative)", False, math.nan, limit,
                                f"bag {a:.9g}, reference {b:.9g}: not finite, nothing compared"))
            continue
        rel = _rel(a, b)
        checks.append(Check("invariants", f"{name} (relative)", rel <= limit, rel, limit,
                            f"bag {a:.9g}, reference {b:.9g}"))
    return checks


def _covers(run: RecordedRun, reference: Reference, t_from: float, t_end: float, tol: Tolerances) -> None:
    """Refuse a reference file that ends before the run, or whose dense stretch ends before the
    run's first stretch (it would be compared over less than the run holds)."""
    if t_end > reference.t_end + 1e-9:
        raise LceCarError(f"{reference.source}: the reference ends at {reference.t_end:g} τ, before the run "
                          f"{run.path} (t = {t_end:g} τ); allowed: a reference at least as long as the run "
                          "(lce-car references --regenerate DIR makes the shipped ones)")
    stretch_end = float(reference.stretch[-1, 0])
    needed = min(t_from + tol.stretch, t_end)
    if t_from == 0.0 and stretch_end < needed - 1e-9:
        raise LceCarError(f"{reference.source}: its stretch ends at {stretch_end:g} τ; allowed: a stretch that "
                          f"covers the run's first {needed:g} τ")


def parameter_check(recorded: Parameters, reference: Parameters) -> Check:
    """Model and initial parameters must agree exactly (scales only change SI units)."""
    differ = [n for n, s in Parameters.SPECS.items()
              if s.group is not Group.SCALE and getattr(recorded, n) != getattr(reference, n)]
    detail = ", ".join(f"{n}: bag {getattr(recorded, n)!r} vs reference {getattr(reference, n)!r}" for n in differ)
    return Check("parameters", "model parameters", not differ, "equal" if not differ else f"{len(differ)} differ",
                 "equal", detail)


def validate(run: RecordedRun, reference: Reference | None = None, tol: Tolerances | None = None) -> ValidationReport:
    """All checks of ``run`` against ``reference`` (None: computed by the core)."""
    tol = tol or Tolerances()
    t_end = float(run.trajectory.samples[-1, 0])
    if not t_end > 0.0:
        raise BagError(f"{run.path}: holds only the exchange at t = 0; allowed: a bag of at least two exchanges")
    if run.coverage.exchanges < 2:
        raise BagError(f"{run.path}: holds only the exchange {run.start_exchange} of its snapshot; allowed: a bag of "
                       "at least two exchanges")
    report = ValidationReport(str(run.path), "", run.coverage.as_dict(), start_exchange=run.start_exchange)
    note = run.start_note()
    if note is not None:
        report.notes.append(note)
    cov = run.coverage
    if not cov.complete:
        frac = cov.fraction
        how = f"{100 * frac:.1f} % of the planned {cov.planned_t_end:g} τ" if frac is not None else "an unknown share"
        report.notes.append(f"incomplete bag: validated over what it holds, t ≤ {cov.t_end:g} τ "
                            f"({cov.exchanges} exchanges, {how})" + ("; repaired" if cov.repaired else ""))
    report.checks.append(Check("replica", "no lost exchanges", not run.gaps, ", ".join(run.gaps) or "none",
                               "none", "first missing message of each lockstep topic" if run.gaps else ""))
    report.foreign = run.foreign
    report.checks.append(Check("replica", "no conflicting messages", run.foreign.conflicts == 0,
                               float(run.foreign.conflicts), 0.0,
                               ", ".join(run.foreign.conflicting) + " (foreign or corrupt)" if run.foreign.conflicts
                               else ""))
    if run.foreign.ignored:
        report.notes.append(f"not clean: the recorder ignored {run.foreign.ignored} foreign messages (another run's "
                            "id); the topics with a run id hold only the run's own")
    if run.foreign.publishers:
        report.notes.append(f"not clean: foreign publishers on {', '.join(sorted(run.foreign.publishers))} "
                            "(topics without a run id): their messages may be in the bag; the replica uses none")
    replica, coupled = replica_checks(run, tol)
    report.checks += replica
    ours = run.trajectory
    if run.start is not None:
        _against_the_whole_run(report, run, reference, tol)
        return report
    if reference is not None:
        _covers(run, reference, 0.0, t_end, tol)
        report.reference = reference.source
        report.checks.append(parameter_check(run.parameters, reference.parameters))
        if run.changes:
            report.notes.append(f"the run has {len(run.changes)} parameter change(s); a reference file holds one "
                                "parameter set")
        report.checks += pointwise_checks(ours, reference.stretch, tol)
        ref_traj = reference.truncated(t_end)
        common = float(ref_traj.samples[-1, 0])
        ours = _cut(ours, common)
    elif run.changes:
        report.reference = "in-process coupled run (the run has parameter changes; the reference solver holds one set)"
        report.notes.append(report.reference)
        ref_traj = _cut(coupled, t_end)
        report.checks += pointwise_checks(ours, ref_traj.samples, tol)
    else:
        report.reference = "core reference solver (rtol 1e-12), recorded parameters"
        try:
            settings = RunSettings(t_end=t_end, sample_dt=run.exchange_dt)
        except SolverError as exc:  # a bag longer than the reference solver's sample bound
            raise BagError(f"{run.path}: the reference over [0, {t_end:g}] τ cannot be computed: {exc}") from None
        ref_traj = get_solver("reference").solve(run.parameters, settings)
        report.checks += pointwise_checks(ours, ref_traj.samples, tol)
    ours_summary, ref_summary = summarize(ours), summarize(ref_traj)
    report.bag_summary = _clean(ours_summary.as_dict())
    report.reference_summary = _clean(ref_summary.as_dict())
    report.checks += invariant_checks(ours_summary, ref_summary, tol)
    return report


def _against_the_whole_run(report: ValidationReport, run: RecordedRun, reference: Reference | None,
                           tol: Tolerances) -> None:
    """The pointwise and invariant checks of a bag that starts at a snapshot (see the module doc)."""
    ours = run.trajectory
    t_from, t_end = float(ours.samples[0, 0]), float(ours.samples[-1, 0])
    whole = _cut(_coupled_run(run, None), t_end)
    report.reference = (f"in-process coupled run from exchange 0 (the bag starts at the snapshot of exchange "
                        f"{run.start_exchange})")
    report.checks += pointwise_checks(ours, whole.samples, tol, t_from)
    ref_traj = _window(whole, t_from)
    if reference is not None:
        _covers(run, reference, t_from, t_end, tol)
        report.reference += f"; invariants against {reference.source}"
        report.checks.append(parameter_check(run.parameters, reference.parameters))
        if run.changes:
            report.notes.append(f"the run has {len(run.changes)} parameter change(s); a reference file holds one "
                                "parameter set")
        ref_traj = reference.truncated(t_end)
        common = float(ref_traj.samples[-1, 0])
        if common <= t_from:
            raise BagError(f"{run.path}: the reference file ends at {reference.t_end:g} τ, before the bag starts "
                           f"(t = {t_from:g} τ); allowed: a reference file that covers the bag")
        ref_traj = _window(ref_traj, t_from)
        ours = _cut(ours, common)
    ours_summary, ref_summary = summarize(ours), summarize(ref_traj)
    report.bag_summary = _clean(ours_summary.as_dict())
    report.reference_summary = _clean(ref_summary.as_dict())
    report.checks += invariant_checks(ours_summary, ref_summary, tol)


def _clean(d: dict[str, Any]) -> dict[str, object]:
    return dict(d)


def format_report(report: ValidationReport) -> str:
    lines = [f"bag        {report.bag}", f"reference  {report.reference}"]
    if report.start_exchange:
        lines.append(f"start      the snapshot of exchange {report.start_exchange}: the replica starts there, from "
                     "the three nodes' restored states")
    cov = report.coverage
    lines.append(f"recorded   {cov['exchanges']} exchanges, t ≤ {cov['t_end']:g} τ"
                 + (f" of {cov['planned_t_end']:g} τ planned" if cov.get("planned_t_end") is not None else "")
                 + ("" if cov.get("complete") else "  (INCOMPLETE)"))
    lines += [f"note       {n}" for n in report.notes]
    for c in report.checks:
        value = f"{c.value:.3e}" if isinstance(c.value, float) else str(c.value)
        limit = f"{c.tolerance:.1e}" if isinstance(c.tolerance, float) else str(c.tolerance)
        mark = "ok  " if c.passed else "FAIL"
        detail = f"  {c.detail}" if c.detail else ""
        lines.append(f"{mark}  {c.group:<10} {c.name:<24} {value:>14}  (allowed {limit}){detail}")
    verdict = "MATCH" if report.passed else "MISMATCH"
    if not report.clean:
        verdict += f" (NOT CLEAN: {report.foreign.summary})"
    lines.append("result     " + verdict)
    return "\n".join(lines)
