"""What the label says about a run: its pattern and v̄, found as ``lce-car analyze`` finds them.

``analyze`` searches the attractor that the motion settles on from the recorded final state
(:func:`lce_car_ros.core.limit_cycle.find_attractor`): its pattern, and its mean speed when the
search converged. The label says the same: :func:`attractor_label` from a final state, or
:func:`run_label` from a recorded run (the parameters in force at its end). Where the search did
not converge, v̄ is not given and the label says "not converged" with the search's reason.

While a run is recorded its end is not known: :func:`running_label` is v̄ so far, marked so, and
the pattern "at the run's end" (:meth:`lce_car_ros.scene.live.LiveScene.closing_records` gives
the final label when the recording ends).
"""

from __future__ import annotations

import math
from typing import Any

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.model import is_lit, tube_phase
from lce_car_ros.core.schema import Parameters
from lce_car_ros.scene.state import CarState, RunLabel

PENDING = "at the run's end"
SO_FAR = "so far"
NOT_CONVERGED = "not converged"


def running_label(mean_speed: float) -> RunLabel:
    """The label of a run still being recorded: v̄ so far [L_i/τ] (NaN if not known yet)."""
    return RunLabel(PENDING, mean_speed, SO_FAR)


def attractor_label(parameters: Parameters, state: CarState, moving: bool | None = None,
                    direction: float | None = None) -> RunLabel:
    """The attractor's pattern and v̄ from ``state`` with ``parameters`` (those in force there).

    ``moving`` and ``direction``: whether the wheel slides and which way (a wheel step's flags);
    by default from ω ≠ 0 and its sign."""
    from lce_car_ros.core.limit_cycle import find_attractor  # noqa: PLC0415 - the solver stack on use only
    from lce_car_ros.core.solvers.reference import WheelState  # noqa: PLC0415

    if len(state.temperatures) != parameters.tube_count:
        raise LceCarError(f"label: {len(state.temperatures)} temperatures; allowed: one per tube "
                          f"(tube_count = {parameters.tube_count})")
    slides = (state.omega != 0.0) if moving is None else (moving and state.omega != 0.0)
    sign = (1.0 if state.omega >= 0.0 else -1.0) if direction is None else (1.0 if direction >= 0.0 else -1.0)
    probe = state.theta + (sign * 1e-9 if slides else 0.0)
    n = parameters.tube_count
    lit = tuple(bool(is_lit(probe, tube_phase(i, n), parameters.illumination_angle)) for i in range(n))
    start = WheelState(state.t, state.theta, state.omega if slides else 0.0, state.temperatures, lit, slides, sign)
    return label_of(find_attractor(parameters, start))


def run_label(run: object) -> RunLabel:
    """The label of a recorded run (a :class:`~lce_car_ros.analysis.bag_series.RecordedRun`), as
    ``lce-car analyze`` reports it: the attractor from its final state, parameters as at its end."""
    from lce_car_ros.analysis.bag_series import RecordedRun  # noqa: PLC0415
    from lce_car_ros.core.limit_cycle import final_state, find_attractor  # noqa: PLC0415

    if not isinstance(run, RecordedRun):
        raise LceCarError(f"run_label: got a {type(run).__name__}; allowed: a RecordedRun (load_run)")
    final = run.parameters
    for _, values in run.changes:
        final = final.replace(**values)
    return label_of(find_attractor(final, final_state(run.trajectory, final)))


def label_of(attractor: Any) -> RunLabel:
    """The label of an :class:`~lce_car_ros.core.limit_cycle.Attractor`: its pattern, and v̄ if converged."""
    if attractor.converged and math.isfinite(attractor.mean_speed):
        return RunLabel(attractor.pattern.value, float(attractor.mean_speed))
    reason = f": {attractor.reason}" if attractor.reason else ""
    return RunLabel(attractor.pattern.value, math.nan, f"{NOT_CONVERGED}{reason}"[:120])
