"""The shipped reference trajectories: regeneration reproduces them; their invariants are
the reference solver's; truncation recomputes invariants over any [0, T]."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lce_car_ros.analysis import references
from lce_car_ros.cli.main import main
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, get_solver
from lce_car_ros.core.solvers.base import COL_OMEGA, EV_KIND, EV_STATE, EventKind, Trajectory

SHIPPED = references.shipped_directory()


def test_every_case_is_shipped():
    for c in references.CASES:
        ref = references.load(SHIPPED / f"{c.name}.json")
        assert ref.parameters == c.parameters() and ref.t_end == references.T_END


# The shipped files were computed on another CPU and libm, so regeneration is not compared bit for
# bit (bit-equality is asserted only within one machine: a run and its replay). The tolerance is
# derived from the reference solver's own (reference.py: DOP853, rtol = atol = 1e-12):
#
# * every accepted step keeps its local error within atol + rtol·|y| (|y| ≤ Y, the largest state
#   magnitude in the case's arrays), and on a run that settles to a stable cycle (or rest) the local
#   errors add up without growing (the phase direction is neutral, the others contract), so each
#   machine's ODE state is within N·(atol + rtol·Y) of the exact one, N the number of steps;
#   DOP853 evaluates the right-hand side 12 times per step (accepted or rejected), so N ≤ nfev / 12;
# * a zone edge is a fixed angle: the event time is off by the θ error over the crossing speed,
#   δt ≤ δθ / |ω_edge|; the temperatures are exact exponentials from those times with
#   |dT/dt| ≤ 1 (T, T* in [0, 1]), so δT ≤ δt;
# * two machines differ by at most twice one machine's error.
#
#   tolerance = 2·N·(atol + rtol·Y) / min(1, min |ω_edge|)
#
# e.g. fig13_spring_stiffness_30: nfev 9200, Y = 109.5 (θ at 200 τ), min |ω_edge| = 0.286: 5.9e-7, where an EPYC
# and this project's CI differ by 1.6e-10 (the test asserted 1e-10 before and failed there). The
# summary's floats are differences and quotients of those entries over spans ≥ 1 τ, so they are
# compared within 2·tolerance, absolute and relative.
SOLVER_RTOL = SOLVER_ATOL = 1e-12
DOP853_EVALUATIONS_PER_STEP = 12


def regeneration_tolerance(ref: references.Reference, evaluations: int) -> float:
    """The bound above for one case, from the shipped arrays and the regenerating run's nfev."""
    steps = evaluations / DOP853_EVALUATIONS_PER_STEP
    y_max = max(float(np.max(np.abs(a[:, 1:]))) for a in (ref.stretch, ref.coarse, ref.events) if a.size)
    edges = ref.events[np.isin(ref.events[:, EV_KIND], (EventKind.ENTER, EventKind.EXIT))]
    crossing = float(np.min(np.abs(edges[:, EV_STATE + COL_OMEGA - 1]))) if edges.size else 1.0
    return 2.0 * steps * (SOLVER_ATOL + SOLVER_RTOL * y_max) / min(1.0, crossing)


def test_the_derived_tolerance_is_the_solvers_own():
    """The bound is the formula above (fig13's numbers) and far below any model difference."""
    ref = references.load(SHIPPED / "fig13_spring_stiffness_30.json")
    tol = regeneration_tolerance(ref, 9200)
    assert tol == pytest.approx(2 * 9200 / 12 * (1e-12 + 1e-12 * 109.48179555377926) / 0.28626152197631427, rel=1e-6)
    assert 1e-10 < tol < 1e-5


def test_regeneration_reproduces_the_shipped_files(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch):
    evaluations: dict[str, int] = {}
    solver = references.get_solver

    class Counting:
        """The reference solver, recording each run's right-hand-side evaluations by case."""

        def __init__(self, name: str) -> None:
            self.inner = solver(name)

        def solve(self, parameters: Parameters, settings: RunSettings) -> Trajectory:
            trajectory = self.inner.solve(parameters, settings)
            name = next(c.name for c in references.CASES if c.parameters() == parameters)
            evaluations[name] = trajectory.steps
            return trajectory

    monkeypatch.setattr(references, "get_solver", Counting)
    assert main(["references", "--regenerate", str(tmp_path)]) == 0
    capsys.readouterr()
    for c in references.CASES:
        new, old = references.load(tmp_path / f"{c.name}.json"), references.load(SHIPPED / f"{c.name}.json")
        tol = regeneration_tolerance(old, evaluations[c.name])
        for field in ("stretch", "coarse", "events"):
            a, b = getattr(new, field), getattr(old, field)
            assert a.shape == b.shape, (c.name, field)
            if field == "events":  # the kind and tube of every event are exact
                np.testing.assert_array_equal(a[:, EV_KIND:EV_STATE], b[:, EV_KIND:EV_STATE], err_msg=c.name)
            np.testing.assert_allclose(a, b, rtol=0, atol=tol, err_msg=f"{c.name}.{field} (tolerance {tol:.2e})")
        assert new.summary.keys() == old.summary.keys()
        for key, value in old.summary.items():
            if isinstance(value, float):
                assert new.summary[key] == pytest.approx(value, rel=2 * tol, abs=2 * tol), (c.name, key, tol)
            else:
                assert new.summary[key] == value, (c.name, key)
        assert json.loads((tmp_path / f"{c.name}.json").read_text())["parameters"] == old.parameters.as_dict()
    assert main(["references", "--regenerate", str(tmp_path)]) == 2  # never overwrites


def test_truncation_matches_a_direct_solve():
    ref = references.load(SHIPPED / "fig2c_self_propulsion.json")
    assert summarize(ref.truncated(ref.t_end)).as_dict() == ref.summary
    direct = get_solver("reference").solve(ref.parameters, RunSettings(t_end=60.0, sample_dt=0.05))
    a, b = summarize(ref.truncated(60.0)), summarize(direct)
    assert a.pattern is b.pattern and a.cycles == b.cycles
    assert a.mean_speed == pytest.approx(b.mean_speed, rel=1e-12)
    assert a.amplitude == pytest.approx(b.amplitude, rel=1e-9)
    assert a.net_work == pytest.approx(b.net_work, rel=1e-9)


def test_static_case_is_static_and_base_case_self_propels():
    assert references.load(SHIPPED / "fig2a_static.json").summary["pattern"] == "static"
    base = references.load(SHIPPED / "fig2c_self_propulsion.json").summary
    assert base["pattern"] == "self-propulsion"
    ref = references.load(SHIPPED / "fig2c_self_propulsion.json")
    rk4 = summarize(get_solver("rk4").solve(ref.parameters, RunSettings(t_end=ref.t_end)))
    assert base["mean_speed"] == pytest.approx(rk4.mean_speed, rel=1e-3)  # the paper's scheme agrees
