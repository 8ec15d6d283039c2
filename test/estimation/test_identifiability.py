"""Identifiability: the symmetries of θ(t) and the answer for groups freed together."""

from __future__ import annotations

import numpy as np

from lce_car_ros.core.schema import Parameters
from lce_car_ros.estimation.forward import predict
from lce_car_ros.estimation.identifiability import analyse, values

T = np.arange(0.0, 60.0, 0.01)


def test_mass_offset_temperature_damping_scaling_leaves_theta_unchanged() -> None:
    p = Parameters()
    lam = 1.1
    q = p.replace(limit_temperature=lam * p.limit_temperature, mass_ratio=lam * p.mass_ratio,
                  ball_offset=lam * p.ball_offset, damping=p.damping / lam)
    assert np.abs(predict(p, T).theta - predict(q, T).theta).max() < 1e-9
    # and a change outside the symmetry is seen
    r = p.replace(mass_ratio=lam * p.mass_ratio)
    assert np.abs(predict(p, T).theta - predict(r, T).theta).max() > 1e-2


def test_x_max_family_is_one_group() -> None:
    p = Parameters()
    q = p.replace(limit_temperature=1.2, thermal_contraction=0.25)  # x_max unchanged
    assert abs(values(p)["x_max"] - values(q)["x_max"]) < 1e-15
    assert np.abs(predict(p, T).theta - predict(q, T).theta).max() < 1e-9


def test_limit_temperature_with_thermal_contraction() -> None:
    answer = analyse(["limit_temperature", "thermal_contraction"], Parameters())
    assert answer.not_identifiable == ("limit_temperature", "thermal_contraction")
    assert [c.name for c in answer.combinations] == ["x_max"]
    assert answer.reported == ()


def test_the_five_groups_of_the_issue() -> None:
    free = ["mass_ratio", "ball_offset", "damping", "rolling_resistance", "limit_temperature"]
    answer = analyse(free, Parameters())
    assert set(answer.not_identifiable) == {"mass_ratio", "ball_offset", "damping", "limit_temperature"}
    assert answer.reported == ("rolling_resistance",)
    assert [c.name for c in answer.combinations] == ["drive_rate", "damping_rate", "offset_ratio"]


def test_independent_groups_are_all_fitted() -> None:
    free = ["mass_ratio", "ball_offset", "damping", "rolling_resistance"]
    answer = analyse(free, Parameters())
    assert answer.not_identifiable == ()
    assert answer.reported == tuple(free)
