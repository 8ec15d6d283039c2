"""The ensemble Kalman filter against a car whose truth is known (ROS-free; the live test is
test/nodes/test_tracker.py)."""

from __future__ import annotations

import math

from lce_car_ros.core.schema import Parameters
from lce_car_ros.estimation.filter import EnsembleFilter, InnovationMonitor
from lce_car_ros.estimation.sensor import Encoder, effective_variance
from lce_car_ros.estimation.synthetic import EncoderCar, tracker_after_lead

ENC = Encoder()
NOISE = math.sqrt(effective_variance(ENC.noise_rad, ENC.resolution_rad))


def _run(change: dict[str, float] | None, free: tuple[str, ...] = (), until_s: float = 25.0,
         change_s: float = 12.0) -> tuple[float, list[tuple[float, str]], EnsembleFilter]:
    p = Parameters()
    car = EncoderCar(p, ENC, seed=5)
    f = tracker_after_lead(car, NOISE, free)  # the car runs 2 s before the tracker starts
    monitor = InnovationMonitor()
    level, alarms, worst = "OK", [], 0.0
    settled_after = f.t_s + 10 * p.time_scale  # the first reading the filter took
    while car.t_s < until_s:
        if change and abs(car.t_s - change_s) < 1e-9:
            car.set_parameters(p.replace(**change))
        t, y = car.read()
        f.predict_to(t)
        nu, s = f.update(y)
        new = monitor.add(nu, s)
        if new != level:
            alarms.append((t, new))
            level = new
        if t >= settled_after and not change:
            truth, est = car.truth(), f.estimates()
            worst = max(worst, *(abs(est[k][0] - truth[k]) for k in ("temperature_1", "temperature_2")))
    return worst, alarms, f


def test_settles_and_raises_no_alarm_on_an_unchanged_car() -> None:
    worst, alarms, _ = _run(None, until_s=22.0)  # 200 τ tracked
    assert worst <= 0.05 * Parameters().limit_temperature
    assert alarms == []


def test_light_off_raises_an_alarm_within_5_tau() -> None:
    _, alarms, _ = _run({"limit_temperature": 0.0}, until_s=14.0)
    assert alarms and alarms[0][1] in ("WARN", "ERROR")
    assert 12.0 <= alarms[0][0] <= 12.0 + 5 * Parameters().time_scale


def test_stiffness_drop_raises_an_alarm_within_5_tau() -> None:
    _, alarms, _ = _run({"lce_stiffness": 7.0}, until_s=14.0)
    assert alarms and alarms[0][1] in ("WARN", "ERROR")
    assert 12.0 <= alarms[0][0] <= 12.0 + 5 * Parameters().time_scale


def test_freed_stiffness_is_re_estimated_within_5_percent() -> None:
    _, _, f = _run({"lce_stiffness": 7.0}, free=("lce_stiffness",), until_s=40.0)
    value, _sd = f.estimates()["lce_stiffness"]
    assert abs(value - 7.0) <= 0.05 * 7.0


def test_a_wheel_that_stops_is_tracked_at_rest() -> None:
    """The light goes off (the filter's model still has it on): once the real wheel has stopped,
    the tracked ω is 0, not the ~0.3 rad/s that members kept sliding by the model gave before
    the zero-velocity update; a running car is never taken for one at rest."""
    p = Parameters()
    car = EncoderCar(p, ENC, seed=5)
    f = tracker_after_lead(car, NOISE)
    stopped_at = math.inf
    worst_after, rest_while_running = 0.0, 0
    while car.t_s < 26.0:
        if abs(car.t_s - 12.0) < 1e-9:
            car.set_parameters(p.replace(limit_temperature=0.0))
        t, y = car.read()
        f.predict_to(t)
        f.update(y)
        truth = car.truth()
        if truth["omega_rad_s"] != 0.0:
            stopped_at = math.inf
            rest_while_running += f.at_rest and abs(truth["omega_rad_s"]) > 0.05
        elif stopped_at == math.inf:
            stopped_at = t
        if t >= stopped_at + 1.0:  # the rest test looks at the last 0.5 s of readings
            worst_after = max(worst_after, abs(f.estimates()["omega_rad_s"][0]))
            assert f.at_rest
    assert stopped_at < 24.0  # the car did stop, with time left to look
    assert worst_after <= 1.0e-3
    assert rest_while_running == 0
