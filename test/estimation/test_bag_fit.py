"""The /joint_states of a bag recorded by `lce-car sim` fits like the same record as a CSV."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lce_car_ros.cli.main import main
from lce_car_ros.estimation.measured import load, write_csv

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
HANG_S = 400.0


def test_sim_bag_fits_like_a_csv(ros_domain: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "run"
    subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "30", "--bag", str(bag),
                    "--quiet", "--set", "mass_ratio=1.8"], check=True, capture_output=True, timeout=HANG_S,
                   env={**os.environ, "PYTHONPATH": str(ROOT)})
    data = load(bag)
    csv = tmp_path / "run.csv"
    write_csv(csv, data.t_s + data.start_s, data.theta_rad)
    results = []
    for source in (bag, csv):
        assert main(["fit", str(source), "--free", "mass_ratio,rolling_resistance", "--json"]) == 0
        results.append(json.loads(capsys.readouterr().out))
    from_bag, from_csv = results
    for name in ("mass_ratio", "rolling_resistance"):
        assert from_bag["estimates"][name]["value"] == pytest.approx(from_csv["estimates"][name]["value"], rel=1e-9)
    assert from_bag["estimates"]["mass_ratio"]["value"] == pytest.approx(1.8, rel=1e-5)
    assert from_bag["estimates"]["rolling_resistance"]["value"] == pytest.approx(0.01, rel=1e-4)
    assert from_bag["residual_rms_rad"] < 1e-6  # the twin and the fit's kernel agree (no sensor noise here)
