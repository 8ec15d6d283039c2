"""One instant of the car, the input of every scene function, and the states of a recorded run."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.units import Scales


@dataclass(frozen=True)
class RunLabel:
    """What the label says about the whole run: the pattern and v̄ [L_i/τ] (NaN if none);
    ``mean_note``, shown after v̄, where it is not the run's converged answer ("so far",
    "not converged: ...")."""

    pattern: str = "-"
    mean_speed: float = float("nan")
    mean_note: str = ""


NO_LABEL = RunLabel()


@dataclass(frozen=True)
class CarState:
    """The car at sim time ``t`` [τ]: wheel angle θ [rad] (clockwise positive), ω [1/τ], rope
    temperature rises T_i [T_e] (shape (n,)), with the parameters in force then."""

    t: float
    theta: float
    omega: float
    temperatures: tuple[float, ...]
    parameters: Parameters
    exchange: int = -1  # k of the recorded exchange, −1 when not from a recording

    def __post_init__(self) -> None:
        if len(self.temperatures) != self.parameters.tube_count:
            raise LceCarError(f"car state: {len(self.temperatures)} temperatures; allowed: one per tube "
                              f"(tube_count = {self.parameters.tube_count})")

    @property
    def displacements(self) -> tuple[float, ...]:
        """x_i = k_l α T_i / (k_s + k_l) [L_i] (eq. 6)."""
        gain = self.parameters.displacement_gain
        return tuple(gain * t for t in self.temperatures)

    @property
    def rope_lengths(self) -> tuple[float, ...]:
        """1 − x_i [L_i]."""
        return tuple(1.0 - x for x in self.displacements)

    @property
    def distance(self) -> float:
        """x = R (θ − θ(0)) [L_i] along the road from where the car started (REP 105's odom origin;
        θ(0) the parameter initial_angle, the angle of every segment's start)."""
        return self.parameters.wheel_radius * (self.theta - self.parameters.initial_angle)

    @property
    def speed(self) -> float:
        """v = R ω [L_i/τ]."""
        return self.parameters.wheel_radius * self.omega

    @property
    def stamp_ns(self) -> int:
        """Sim time t τ in ns, the stamp the twin gives this instant."""
        return round(Scales.of(self.parameters).seconds(self.t) * 1e9)


def recorded_states(run: object, exchanges: Sequence[int] | None = None) -> Iterator[CarState]:
    """The :class:`CarState` of each recorded exchange k of ``run`` (a
    :class:`~lce_car_ros.analysis.bag_series.RecordedRun`), all of them or those in ``exchanges``."""
    from lce_car_ros.analysis.bag_series import RecordedRun, parameters_by_exchange  # noqa: PLC0415 - keeps scene import light

    if not isinstance(run, RecordedRun):
        raise LceCarError(f"recorded_states: got a {type(run).__name__}; allowed: a RecordedRun (load_run)")
    series = run.series
    count = len(series["t"])
    k0 = run.start_exchange  # row k is exchange k0 + k (a bag from a snapshot starts at k0 > 0)
    params = parameters_by_exchange(run.parameters, run.changes, count, k0)
    n = run.parameters.tube_count
    temps = np.column_stack([series[f"temperature_{i}"] for i in range(n)])
    for k in range(count) if exchanges is None else exchanges:
        yield CarState(float(series["t"][k]), float(series["theta"][k]), float(series["omega"][k]),
                       tuple(float(v) for v in temps[k]), params[k], k0 + k)


def trajectory_states(trajectory: object, parameters: Parameters, rows: Sequence[int]) -> Iterator[CarState]:
    """The :class:`CarState` of sample rows ``rows`` of a core
    :class:`~lce_car_ros.core.solvers.base.Trajectory` run with ``parameters`` throughout."""
    from lce_car_ros.core.solvers.base import COL_OMEGA, COL_T, COL_TEMPERATURE, COL_THETA, Trajectory  # noqa: PLC0415

    if not isinstance(trajectory, Trajectory):
        raise LceCarError(f"trajectory_states: got a {type(trajectory).__name__}; allowed: a Trajectory")
    samples = trajectory.samples
    n = parameters.tube_count
    for k in rows:
        row = samples[k]
        yield CarState(float(row[COL_T]), float(row[COL_THETA]), float(row[COL_OMEGA]),
                       tuple(float(v) for v in row[COL_TEMPERATURE:COL_TEMPERATURE + n]), parameters, k)
