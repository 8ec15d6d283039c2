"""``reference``: an event-accurate solution of the same model.

The run is split into segments at every zone entry and exit of every tube and at every
stop (ω = 0). Inside a segment the zone of every tube and sgn(ω) are fixed, so:

* each temperature is an exact exponential, T(t) = T* + (T_s − T*) e^(−(t − t_s));
* (θ, ω, W_drive, W_damping, W_rolling) obey a smooth ODE, integrated with DOP853 at
  ``rtol``/``atol`` (default 1e-12);
* θ is monotone, so the next zone edge ahead is a fixed angle; edges and the stop are
  located as terminal events (root-finding on the 7th-order dense output).

At rest, the driving torque is exactly A + B e^(−s) (every T relaxes with rate 1), so the
breakaway time is closed-form (:func:`~lce_car_ros.core.model.breakaway_delay`).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from lce_car_ros.core.errors import SolverError
from lce_car_ros.core.model import (
    TWO_PI,
    FloatArray,
    breakaway_delay,
    gravity_torque,
    is_lit,
    pack,
    wheel_rates,
)
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.base import EventKind, RunSettings, Trajectory, register

_EDGE_TOLERANCE = 1e-10  # rad: zone edges closer than this are one edge


def _next_edge(theta: float, direction: float, zone: float, phases: FloatArray) -> tuple[float, list[int]]:
    """The nearest zone edge strictly ahead of ``theta`` and the tubes whose edge it is."""
    candidates: list[tuple[float, int]] = []
    for i, phase in enumerate(phases):
        for edge in (0.0, zone):
            base = edge - phase
            if direction > 0:
                b = base + TWO_PI * (math.floor((theta - base) / TWO_PI) + 1)
                if b - theta < _EDGE_TOLERANCE:
                    b += TWO_PI
            else:
                b = base + TWO_PI * (math.ceil((theta - base) / TWO_PI) - 1)
                if theta - b < _EDGE_TOLERANCE:
                    b -= TWO_PI
            candidates.append((b, i))
    nearest = min(candidates, key=lambda c: direction * c[0])[0]
    hitting = [i for b, i in candidates if abs(b - nearest) <= _EDGE_TOLERANCE]
    return nearest, hitting


class ReferenceSolver:
    """Event-accurate solver; converged to about 1e-9 relative at the default tolerances."""

    name = "reference"

    def __init__(self, rtol: float = 1e-12, atol: float = 1e-12) -> None:
        self.rtol = rtol
        self.atol = atol

    def solve(self, parameters: Parameters, settings: RunSettings) -> Trajectory:
        started = time.perf_counter()
        run = _Run(parameters, settings, self.rtol, self.atol)
        run.integrate()
        return Trajectory(
            parameters=parameters,
            method=self.name,
            samples=np.array(run.samples),
            events=np.array(run.events).reshape(-1, 8 + parameters.tube_count),
            moving_at_end=run.moving,
            steps=run.rhs_evaluations,
            compute_s=time.perf_counter() - started,
        )


class _Run:
    """Mutable state of one reference integration."""

    def __init__(self, parameters: Parameters, settings: RunSettings, rtol: float, atol: float) -> None:
        self.p = parameters
        self.packed = pack(parameters)
        self.rtol = rtol
        self.atol = atol
        self.t_end = float(settings.t_end)
        n = parameters.tube_count
        self.phases: FloatArray = TWO_PI * np.arange(n) / n
        self.zone = parameters.illumination_angle
        self.t = 0.0
        self.theta = float(parameters.initial_angle)
        self.omega = float(parameters.initial_angular_velocity)
        self.temps: FloatArray = np.zeros(n)
        self.work: FloatArray = np.zeros(3)
        self.moving = self.omega != 0.0
        self.direction = 1.0 if self.omega >= 0.0 else -1.0
        # On an edge, a moving wheel takes the zone it is moving into.
        probe = self.theta + (self.direction * 1e-9 if self.moving else 0.0)
        self.lit = np.array([is_lit(probe, ph, self.zone) for ph in self.phases])
        count = math.floor(self.t_end / settings.sample_dt + 1e-9)
        grid = settings.sample_dt * np.arange(1, count + 1)
        grid = grid[grid < self.t_end * (1 - 1e-12)]
        self.sample_times: FloatArray = np.append(grid, self.t_end)
        self.next_sample = 0
        self.samples: list[FloatArray] = [self._row(self.t, self.theta, self.omega, self.work, self.temps)]
        self.events: list[FloatArray] = []
        self.rhs_evaluations = 0

    @staticmethod
    def _row(t: float, theta: float, omega: float, work: FloatArray, temps: FloatArray) -> FloatArray:
        return np.concatenate(([t, theta, omega], work, temps))

    def _targets(self) -> FloatArray:
        return np.where(self.lit, self.p.limit_temperature, 0.0)

    def _event(self, kind: EventKind, tube: int) -> None:
        self.events.append(
            np.concatenate(([self.t, float(kind), float(tube), self.theta, self.omega], self.work, self.temps))
        )

    def _drive_now(self) -> float:
        return float(gravity_torque(self.theta, self.p.displacement_gain * self.temps, self.packed))

    def integrate(self) -> None:
        while self.t < self.t_end:
            if self.moving:
                self._slide()
            else:
                self._rest()

    def _rest(self) -> None:
        target = self._targets()
        delay = breakaway_delay(self.theta, self.temps, self.lit, self.p)
        t_next = min(self.t + delay, self.t_end)
        start_temps = self.temps.copy()
        while self.next_sample < len(self.sample_times) and self.sample_times[self.next_sample] <= t_next:
            ts = float(self.sample_times[self.next_sample])
            temps = target + (start_temps - target) * math.exp(-(ts - self.t))
            self.samples.append(self._row(ts, self.theta, 0.0, self.work, temps))
            self.next_sample += 1
        self.temps = target + (start_temps - target) * math.exp(-(t_next - self.t))
        self.t = t_next
        if t_next < self.t_end:
            drive = self._drive_now()
            self.moving = True
            self.direction = 1.0 if drive > 0.0 else -1.0
            self._event(EventKind.START, -1)

    def _slide(self) -> None:
        t_start = self.t
        target = self._targets()
        start_temps = self.temps.copy()
        gain = self.p.displacement_gain
        packed = self.packed
        direction = self.direction
        edge, hitting = _next_edge(self.theta, direction, self.zone, self.phases)
        rates = np.empty(5)

        def rhs(s: float, y: FloatArray) -> FloatArray:
            x = gain * (target + (start_temps - target) * math.exp(-(s - t_start)))
            wheel_rates(y[0], y[1], direction, x, packed, rates)
            return rates.copy()

        def reach_edge(s: float, y: FloatArray) -> float:  # noqa: ARG001
            return float(direction * (y[0] - edge))

        def stop(s: float, y: FloatArray) -> float:  # noqa: ARG001
            return float(direction * y[1])

        events: list[Any] = [reach_edge, stop]
        for fn, sense in zip(events, (1.0, -1.0), strict=True):
            fn.terminal = True
            fn.direction = sense
        t_eval = self.sample_times[self.next_sample :]
        y0 = np.concatenate(([self.theta, self.omega], self.work))
        from scipy.integrate import solve_ivp  # noqa: PLC0415 (lazy: scipy costs ~0.3 s of CLI start-up)

        sol = solve_ivp(
            rhs,
            (t_start, self.t_end),
            y0,
            method="DOP853",
            rtol=self.rtol,
            atol=self.atol,
            events=events,
            t_eval=t_eval,
        )
        self.rhs_evaluations += int(sol.nfev)
        if sol.status < 0:
            raise SolverError(f"reference: integration failed at t = {t_start!r}: {sol.message}")
        times = np.asarray(sol.t, dtype=float)  # scipy returns a list when no t_eval point was reached
        for j in range(times.shape[0]):
            ts = float(times[j])
            temps = target + (start_temps - target) * math.exp(-(ts - t_start))
            self.samples.append(self._row(ts, sol.y[0, j], sol.y[1, j], sol.y[2:, j], temps))
        self.next_sample += times.shape[0]

        fired = [k for k in range(2) if sol.t_events[k].size]
        if not fired:
            y_end = sol.y[:, -1] if times.size else y0
            self.t = self.t_end
            self.theta, self.omega = float(y_end[0]), float(y_end[1])
            self.work = np.array(y_end[2:], dtype=float)
            self.temps = target + (start_temps - target) * math.exp(-(self.t - t_start))
            return
        which = min(fired, key=lambda k: float(sol.t_events[k][0]))
        t_hit = float(sol.t_events[which][0])
        y_hit = sol.y_events[which][0]
        self.t = t_hit
        self.theta = float(y_hit[0])
        self.omega = float(y_hit[1])
        self.work = np.array(y_hit[2:], dtype=float)
        self.temps = target + (start_temps - target) * math.exp(-(t_hit - t_start))
        if which == 0:
            self.theta = edge
            for i in hitting:
                self.lit[i] = not self.lit[i]
                self._event(EventKind.ENTER if self.lit[i] else EventKind.EXIT, i)
        else:
            self.omega = 0.0
            drive = self._drive_now()
            self._event(EventKind.STOP, -1)
            if abs(drive) > self.p.stiction_torque:
                self.direction = 1.0 if drive > 0.0 else -1.0
                self._event(EventKind.START, -1)
            else:
                self.moving = False


register(ReferenceSolver())
