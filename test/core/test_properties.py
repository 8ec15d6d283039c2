"""Property tests over the whole parameter schema (hypothesis)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from lce_car_ros.core.config import parse_parameter_text
from lce_car_ros.core.errors import ConfigError, ParameterError, SolverError
from lce_car_ros.core.schema import SCHEMA, Kind, Parameters, ParameterSpec
from lce_car_ros.core.solvers import RunSettings, solve
from lce_car_ros.core.stability import stiffness


def in_range(s: ParameterSpec) -> st.SearchStrategy[float | int]:
    if s.kind is Kind.INT:
        return st.integers(int(s.allowed.low), int(s.allowed.high))
    return st.floats(
        s.allowed.low, s.allowed.high, exclude_min=s.allowed.low_open, exclude_max=s.allowed.high_open,
        allow_nan=False, allow_infinity=False,
    )


def out_of_range(s: ParameterSpec) -> st.SearchStrategy[object]:
    lo, hi = s.allowed.low, s.allowed.high
    bad_numbers: list[st.SearchStrategy[object]] = [
        st.floats(max_value=lo, exclude_max=not s.allowed.low_open, allow_nan=False, allow_infinity=False),
        st.floats(min_value=hi, exclude_min=not s.allowed.high_open, allow_nan=False, allow_infinity=False),
        st.sampled_from([math.nan, math.inf, -math.inf]),
        st.text(max_size=5),
        st.booleans(),
        st.lists(st.integers(), max_size=2),
    ]
    if s.kind is Kind.INT:
        bad_numbers.append(st.floats(lo, hi, allow_nan=False))
    return st.one_of(bad_numbers)


parameter_sets = st.fixed_dictionaries({s.name: in_range(s) for s in SCHEMA})
SLOW = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SLOW
@given(parameter_sets)
def test_every_in_range_set_simulates_finite_or_is_refused_with_a_reason(values):
    assume(values["thermal_contraction"] * values["limit_temperature"] < 1.0)
    p = Parameters.from_mapping(values)
    bound = stiffness(p)
    dt = min(1e-3, bound.largest_step)
    t_end = 200 * dt if dt < 1e-3 else 5.0
    traj = solve(p, RunSettings(t_end=t_end, dt=dt, sample_dt=t_end / 10), "rk4")
    assert np.all(np.isfinite(traj.samples))
    assert np.all(np.isfinite(traj.events))
    if dt < 1e-3:  # the default step is refused with the stable step in the message
        with pytest.raises(SolverError, match="allowed: dt ≤"):
            solve(p, RunSettings(t_end=1.0, dt=1e-3), "rk4")


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_every_bad_value_is_refused_by_the_schema_and_the_yaml_loader(data):
    s = data.draw(st.sampled_from(SCHEMA))
    value = data.draw(out_of_range(s))
    if isinstance(value, float) and s.kind is Kind.FLOAT and value in s.allowed:
        return  # float rounding at an open bound
    with pytest.raises(ParameterError) as err:
        Parameters.from_mapping({s.name: value})
    assert s.name in str(err.value)
    # a string as a YAML double-quoted scalar (JSON's escapes are YAML's): any text stays on line 3
    yaml_value = repr(value) if not isinstance(value, str) else json.dumps(value)
    if isinstance(value, float) and not math.isfinite(value):
        yaml_value = {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
    if isinstance(value, bool):
        yaml_value = "true" if value else "false"
    with pytest.raises(ConfigError) as cerr:
        parse_parameter_text(f"/**:\n  ros__parameters:\n    {s.name}: {yaml_value}\n", "case.yaml")
    assert "case.yaml:3:" in str(cerr.value)
    assert s.name in str(cerr.value) or "malformed YAML" in str(cerr.value)
