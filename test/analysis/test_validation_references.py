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
from lce_car_ros.core.solvers import RunSettings, get_solver

SHIPPED = references.shipped_directory()


def test_every_case_is_shipped():
    for c in references.CASES:
        ref = references.load(SHIPPED / f"{c.name}.json")
        assert ref.parameters == c.parameters() and ref.t_end == references.T_END


def test_regeneration_reproduces_the_shipped_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    assert main(["references", "--regenerate", str(tmp_path)]) == 0
    capsys.readouterr()
    for c in references.CASES:
        new, old = references.load(tmp_path / f"{c.name}.json"), references.load(SHIPPED / f"{c.name}.json")
        for field in ("stretch", "coarse", "events"):
            a, b = getattr(new, field), getattr(old, field)
            assert a.shape == b.shape, (c.name, field)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10, err_msg=f"{c.name}.{field}")
        assert new.summary.keys() == old.summary.keys()
        for key, value in old.summary.items():
            if isinstance(value, float):
                assert new.summary[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (c.name, key)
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
