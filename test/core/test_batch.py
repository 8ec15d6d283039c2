"""The batch engine equals the single-run engine case by case, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from lce_car_ros.core import batch
from lce_car_ros.core.errors import SolverError
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import RunSettings
from lce_car_ros.core.solvers.rk4 import Rk4Solver

SETTINGS = RunSettings(t_end=120.0, dt=2e-3, sample_dt=0.5)


def _cases() -> list[Parameters]:
    base = Parameters()
    return [
        base,
        base.replace(limit_temperature=0.0),  # static (Fig. 2a)
        base.replace(limit_temperature=0.2),  # near the threshold
        base.replace(initial_angle=0.25 * np.pi, initial_angular_velocity=0.0),  # from rest, lit
        base.replace(tube_count=3, damping=0.05),  # another tube count: its own group
        base.replace(mass_ratio=2.5, ball_offset=2.0, illumination_angle=1.5 * np.pi),
    ]


def _same(a, b) -> None:  # type: ignore[no-untyped-def]
    assert a.samples.shape == b.samples.shape
    assert np.array_equal(a.samples, b.samples)
    assert np.array_equal(a.events, b.events)
    assert a.moving_at_end == b.moving_at_end
    assert a.steps == b.steps


def test_batch_equals_single_run_engine_case_by_case() -> None:
    cases = _cases()
    trajectories = batch.solve_batch(cases, SETTINGS)
    solver = Rk4Solver()
    for p, tr in zip(cases, trajectories, strict=True):
        _same(solver.solve(p, SETTINGS), tr)
    patterns = {summarize(t).pattern.value for t in trajectories}
    assert patterns >= {"static", "self-propulsion"}  # both regimes are exercised


def test_event_overflow_and_chunking_change_nothing() -> None:
    cases = _cases()
    full = batch.solve_batch(cases, SETTINGS)
    summaries, kept, stats = batch.run_batch(
        cases, SETTINGS, keep=lambda _i: True, event_capacity=3, chunk_bytes=1
    )
    assert stats.reruns > 0  # overflowing buffers were re-integrated
    assert stats.cases == len(cases)
    for i, tr in enumerate(full):
        _same(tr, kept[i])
        assert summaries[i].as_dict() == summarize(tr).as_dict()


def test_summaries_match_summarize_of_single_runs() -> None:
    cases = _cases()[:3]
    summaries, kept, _ = batch.run_batch(cases, SETTINGS, keep=lambda i: i == 1)
    assert set(kept) == {1}
    for p, s in zip(cases, summaries, strict=True):
        assert s.as_dict() == summarize(Rk4Solver().solve(p, SETTINGS)).as_dict()


def test_memory_estimate_and_refusal() -> None:
    small = batch.estimate_bytes(10, SETTINGS, keep_trajectories=True)
    big = batch.estimate_bytes(10_000, SETTINGS, keep_trajectories=True)
    assert big > 500 * small
    assert batch.estimate_bytes(10_000, SETTINGS) < big  # summaries only: one chunk in memory
    with pytest.raises(SolverError, match="available memory"):
        batch.check_memory(batch.estimate_bytes(10**9, SETTINGS, keep_trajectories=True), "batch")
