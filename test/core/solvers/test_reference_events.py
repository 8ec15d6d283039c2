"""Event location of the reference solver cannot miss a crossing, whatever its step (issue 18).

The property: from random slow states near every zone edge (both directions of travel, ω
small enough to stop, reverse and stick within the run), every sample of the reference run
lies in the zones its own events say (a crossing without its event would leave a tube's zone
wrong from then on), and the run agrees with a tiny-step rk4 of the same model. Loose
tolerances (large DOP853 steps) must keep the property: the old sign-at-the-step-ends event
location lost zone entries there.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from lce_car_ros.core.limit_cycle import ReturnMap, SectionPoint, final_state, find_attractor
from lce_car_ros.core.metrics import Pattern
from lce_car_ros.core.model import TWO_PI
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers import RunSettings, solve
from lce_car_ros.core.solvers.base import (
    COL_OMEGA,
    COL_T,
    COL_THETA,
    EV_KIND,
    EV_T,
    EV_TUBE,
    EventKind,
)
from lce_car_ros.core.solvers.reference import ReferenceRun, ReferenceSolver, WheelState

T_END = 25.0


def _edges(p: Parameters) -> list[float]:
    n = p.tube_count
    return sorted({(b - TWO_PI * i / n) % TWO_PI for i in range(n) for b in (0.0, p.illumination_angle)})


def _zones_agree_with_events(run: ReferenceRun, p: Parameters, start_lit: tuple[bool, ...]) -> None:
    """Replay the events over the samples: every sample strictly inside a zone must be in the zone
    the events say (an edge crossed without its event leaves the tube's zone wrong from then on)."""
    samples = np.array(run.samples)
    events = np.array(run.events).reshape(-1, 8 + p.tube_count)
    lit = np.array(start_lit)
    by_events = np.empty((samples.shape[0], p.tube_count), dtype=bool)
    e = 0
    for k, t in enumerate(samples[:, COL_T]):
        while e < events.shape[0] and events[e, EV_T] <= t:
            kind, tube = int(events[e, EV_KIND]), int(events[e, EV_TUBE])
            if kind in (EventKind.ENTER, EventKind.EXIT):
                lit[tube] = kind == EventKind.ENTER
            e += 1
        by_events[k] = lit
    theta = samples[:, COL_THETA]
    phases = TWO_PI * np.arange(p.tube_count) / p.tube_count
    psi = np.mod(theta[:, None] + phases[None, :], TWO_PI)
    geometric = psi <= p.illumination_angle  # the paper's rule (model.is_lit)
    edges = np.array(_edges(p))
    off_edge = np.abs((theta[:, None] - edges[None, :] + math.pi) % TWO_PI - math.pi).min(axis=1) > 1e-7
    wrong = np.flatnonzero(off_edge & np.any(geometric != by_events, axis=1))  # on an edge θ alone does not tell
    assert wrong.size == 0, (
        f"t = {samples[wrong[0], COL_T]:.6f}, θ = {theta[wrong[0]]:.9f}: zones by geometry "
        f"{geometric[wrong[0]]}, by the events {by_events[wrong[0]]}")


slow_states = st.fixed_dictionaries({
    "tubes": st.sampled_from([2, 3, 4]),
    "zone": st.floats(0.3, 1.7).map(lambda f: f * math.pi),
    "edge": st.integers(0, 7),
    # normal floats only: a subnormal ω (|ω| < 2.2e-308) is no state of a wheel, and with one the rk4
    # comparison was once seen to depend on the examples run before it in the process (open, issue 18)
    "offset": st.floats(-0.05, 0.05, allow_subnormal=False),
    "omega": st.floats(-0.08, 0.08, allow_subnormal=False),
    "damping": st.floats(0.05, 0.4),
    "rtol": st.sampled_from([1e-12, 1e-8, 1e-5, 1e-3]),
    "temperatures": st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(slow_states)
def test_no_zone_edge_is_crossed_without_its_event_whatever_the_step(case: dict[str, Any]) -> None:
    p = Parameters().replace(tube_count=int(case["tubes"]), illumination_angle=case["zone"],
                             damping=case["damping"])
    edges = _edges(p)
    theta = edges[int(case["edge"]) % len(edges)] + case["offset"]
    p = p.replace(initial_angle=theta % TWO_PI, initial_angular_velocity=case["omega"])
    heated = tuple(p.limit_temperature * t for t in case["temperatures"][: p.tube_count])
    start = replace(WheelState.initial(p), temperature=heated)
    run = ReferenceRun(p, RunSettings(t_end=T_END, dt=1.0, sample_dt=0.01), case["rtol"], case["rtol"], start=start)
    run.integrate()
    _zones_agree_with_events(run, p, start.lit)


def _rk4_gap(exact: Any, p: Parameters, dt: float) -> float:
    """The largest difference in θ or ω between the reference run and an rk4 run at ``dt``."""
    fine = solve(p, RunSettings(t_end=T_END, dt=dt, sample_dt=0.5), method="rk4")
    return float(max(np.max(np.abs(exact.samples[:, col] - fine.samples[:, col])) for col in (COL_THETA, COL_OMEGA)))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(slow_states)
# Found by a fresh-clone run: θ(0) = 2π exactly, ω(0) = 7.7e-10. rk4 at dt 2e-4 was 0.024 rad off the
# reference for a while (the same end); at 1e-4 and 5e-5 both were 4.6e-5 off it.
@example(case={"tubes": 3, "zone": 1.25 * math.pi, "edge": 0, "offset": -4.633369491778808e-81,
               "omega": 7.737662261696878e-10, "damping": 0.375, "rtol": 1e-12, "temperatures": [0.0] * 4})
def test_slow_states_near_every_edge_agree_with_a_tiny_step_rk4(case: dict[str, Any]) -> None:
    rtol = min(case["rtol"], 1e-5)  # the comparison needs an accurate reference
    p = Parameters().replace(tube_count=int(case["tubes"]), illumination_angle=case["zone"],
                             damping=case["damping"])
    edges = _edges(p)
    theta = edges[int(case["edge"]) % len(edges)] + case["offset"]
    p = p.replace(initial_angle=theta % TWO_PI, initial_angular_velocity=case["omega"])
    exact = ReferenceSolver(rtol, rtol).solve(p, RunSettings(t_end=T_END, dt=1.0, sample_dt=0.5))
    # rk4 decides zone switches at step starts (an O(dt) timing error per switch, amplified by the
    # dynamics near a stop): 1e-2 rad over 25 τ is far above that and far below a missed zone,
    # which changes the drive for the rest of the run. Near a stop that timing error can flip rk4's
    # own stick decision at one step and not at half of it; a zone the reference missed stays
    # missed at every rk4 step, so where dt = 2e-4 disagrees the oracle is rk4 at 1e-4.
    gap = _rk4_gap(exact, p, 2e-4)
    if gap >= 1e-2:
        gap = _rk4_gap(exact, p, 1e-4)
    assert gap < 1e-2


def test_a_wheel_that_reverses_inside_one_large_step_crosses_the_edge_on_the_way_back() -> None:
    # θ 0.02 rad short of tube 0's entry (θ = 0 ≡ 2π going backward is tube 0's edge), moving
    # backward slowly: it reaches the edge region, stops and reverses; with rtol = 1e-3 a
    # DOP853 step spans the whole excursion
    p = Parameters().replace(initial_angle=0.02, initial_angular_velocity=-0.05)
    start = WheelState.initial(p)
    run = ReferenceRun(p, RunSettings(t_end=T_END, dt=1.0, sample_dt=0.01), 1e-3, 1e-3, start=start)
    run.integrate()
    _zones_agree_with_events(run, p, start.lit)


@pytest.fixture(scope="module")
def near_threshold() -> Parameters:
    return Parameters().replace(damping=0.1898)


def test_damping_0_1898_rolls_on_a_converged_orbit(near_threshold: Parameters) -> None:
    """The issue's case: the attractor was reported static at θ = 3.144066 > π, past tube 1's entry."""
    trajectory = solve(near_threshold, RunSettings(t_end=4000.0), method="rk4")
    found = find_attractor(near_threshold, final_state(trajectory))
    assert found.converged and found.pattern is Pattern.SELF_PROPULSION
    assert found.stable and 0.30 < found.mean_speed < 0.32  # the rk4 trajectory's own v̄ is ≈ 0.31


def test_the_issue_section_point_finds_the_entry_of_tube_1(near_threshold: Parameters) -> None:
    """From z = (ω 0.0074202, T 1.47e-17, 1.78e-6) the cycle is a rolling one (tube 1 enters at
    θ = π after ≈ 25.5 τ): no false stop past the edge."""
    pmap = ReturnMap(near_threshold, fast=False)
    cycle = pmap(SectionPoint(1.0, (0.0074202, 1.47e-17, 1.78e-6)))
    assert cycle.end is not None and cycle.rolling and cycle.stops == 0
    assert cycle.dtheta == pytest.approx(math.pi, abs=1e-9)
    assert 25.0 < cycle.period < 26.0
    fast = ReturnMap(near_threshold)(SectionPoint(1.0, (0.0074202, 1.47e-17, 1.78e-6)))
    assert fast.end is not None and fast.rolling
    assert np.allclose(fast.end.vector, cycle.end.vector, rtol=1e-7, atol=1e-12)
