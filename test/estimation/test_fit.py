"""The fit on synthetic encoder records (the full 5-set check is benchmarks/bench_fit.py)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest

from lce_car_ros.cli.main import main
from lce_car_ros.core.schema import Parameters
from lce_car_ros.estimation import identifiability as ident
from lce_car_ros.estimation.fit import fit
from lce_car_ros.estimation.measured import write_csv
from lce_car_ros.estimation.sensor import Encoder
from lce_car_ros.estimation.synthetic import record

HANG_S = 600.0


def test_recovers_two_groups_from_20_percent_off() -> None:
    d = Parameters()
    truth = d.replace(mass_ratio=1.2 * d.mass_ratio, rolling_resistance=0.8 * d.rolling_resistance)
    data = record(truth, Encoder(offset_rad=-2.0), duration_s=20.0, seed=3, start_s=1234.5)
    started = time.perf_counter()
    result = fit(data, ["mass_ratio", "rolling_resistance"], d)
    assert time.perf_counter() - started < HANG_S
    assert result.converged
    for name in ("mass_ratio", "rolling_resistance"):
        e = result.estimates[name]
        true = getattr(truth, name)
        assert abs(e.value - true) < 0.005 * true
        assert abs(e.value - true) < 5 * e.stderr
    # n evenly spaced tubes make θ → θ + 2π/n a symmetry: the offset is known modulo π here
    wrapped = (result.estimates["encoder_offset"].value + 2.0) % math.pi
    assert min(wrapped, math.pi - wrapped) < 0.01
    assert result.whiteness.white
    enc = Encoder()
    assert 0.5 * enc.noise_rad < result.noise_rad < 1.5 * enc.noise_rad
    assert abs(result.resolution_rad - enc.resolution_rad) < 1e-12


def test_cli_json_not_identifiable(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = Parameters()
    truth = d.replace(limit_temperature=1.15)
    data = record(truth, Encoder(), duration_s=10.0, seed=4)
    path = tmp_path / "run.csv"
    write_csv(path, data.t_s, data.theta_rad)
    plots = tmp_path / "plots"
    code = main(["fit", str(path), "--free", "limit_temperature,thermal_contraction", "--json", "--plots", str(plots)])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(out) >= {"estimates", "not_identifiable", "combinations", "residual_rms_rad", "noise_rad", "converged"}
    assert out["not_identifiable"] == ["limit_temperature", "thermal_contraction"]
    assert "limit_temperature" not in out["estimates"] and "thermal_contraction" not in out["estimates"]
    x = out["combinations"]["x_max"]
    true = ident.values(truth)["x_max"]
    assert x["interval_method"] in ("jacobian", "profile")
    assert all(e["interval_method"] in ("jacobian", "profile") for e in out["estimates"].values())
    assert abs(x["value"] - true) < 0.005 * true
    assert x["ci95"][0] < true < x["ci95"][1] or abs(x["value"] - true) < 5 * x["stderr"]
    assert sorted(p.name for p in plots.iterdir()) == ["fit_corner.png", "fit_data.png"]
