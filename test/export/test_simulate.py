"""The FMU run by FMPy against `lce-car simulate --method rk4`, and the co-simulation contract."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from lce_car_ros.core.schema import SCHEMA, Parameters
from test.export.fmu_slave import Slave

REPO = Path(__file__).resolve().parents[2]
TAU = Parameters().time_scale
T_END = 600.0  # τ


def simulate_csv(tmp_path: Path, *args: str) -> np.ndarray:
    out = tmp_path / "simulate.csv"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "simulate", "--method", "rk4", "--dt", "1e-3",
                    "--t-end", str(T_END), "--sample-dt", "0.01", "--csv", str(out), "--json", *args],
                   check=True, capture_output=True, env=env, timeout=300)
    return np.genfromtxt(out, delimiter=",", names=True)


def test_600_tau_equal_lce_car_simulate_rk4(base_fmu: Path, tmp_path: Path) -> None:
    expected = simulate_csv(tmp_path)
    result = simulate_fmu(str(base_fmu), stop_time=T_END * TAU, output_interval=0.01 * TAU,
                          output=["theta", "omega", "speed", "time_tau", "temperature_0", "displacement_1"])
    assert len(result) == len(expected) == 60_001
    assert np.allclose(result["time"] / TAU, expected["t"], rtol=1e-12, atol=1e-9)
    for name in ("theta", "omega", "speed", "temperature_0", "displacement_1"):
        scale = np.maximum(np.abs(expected[name]), 1.0)
        assert np.max(np.abs(result[name] - expected[name]) / scale) <= 1e-9, name
    assert expected["theta"][-1] - expected["theta"][0] > 100.0  # it rolled: a constant could not pass
    # in fact the same numbers: the C step is the package's arithmetic (test_model_c.py)
    assert result["theta"].tobytes() == np.ascontiguousarray(expected["theta"]).tobytes()


def test_si_outputs_are_the_paper_outputs_scaled(base_fmu: Path) -> None:
    p = Parameters()
    r = simulate_fmu(str(base_fmu), stop_time=20 * TAU, output_interval=0.1 * TAU,
                     output=["omega", "omega_si", "speed", "speed_si", "temperature_1", "temperature_1_si",
                             "displacement_0", "displacement_0_si", "driving_torque", "driving_torque_si", "time_tau"])
    assert np.allclose(r["omega_si"], r["omega"] / p.time_scale, rtol=1e-15)
    assert np.allclose(r["speed_si"], r["speed"] * p.length_scale / p.time_scale, rtol=1e-15)
    assert np.allclose(r["temperature_1_si"], p.ambient_temperature * (1 + r["temperature_1"]), rtol=1e-15)
    assert np.allclose(r["displacement_0_si"], r["displacement_0"] * p.length_scale, rtol=1e-15)
    unit = p.ball_mass * p.length_scale**2 / p.time_scale**2
    assert np.allclose(r["driving_torque_si"], r["driving_torque"] * unit, rtol=1e-15)
    assert np.allclose(r["time_tau"], r["time"] / p.time_scale, rtol=1e-12)
    assert np.ptp(r["driving_torque"]) > 0.0


def test_any_communication_step_is_sub_stepped(base_fmu: Path) -> None:
    """Steps that are not a whole number of dt (0.0137 τ) end with a shorter step: the state is at the
    communication point, and the run is the grid run to the scheme's first-order accuracy."""
    on_grid = simulate_fmu(str(base_fmu), stop_time=100 * TAU, output_interval=0.01 * TAU, output=["theta"])
    odd = simulate_fmu(str(base_fmu), stop_time=100 * TAU, output_interval=0.0137 * TAU, output=["theta", "time_tau"])
    assert np.allclose(odd["time_tau"][1:4], [0.0137, 0.0274, 0.0411], rtol=1e-12)
    theta = np.interp(odd["time"], on_grid["time"], on_grid["theta"])
    # first-order scheme at dt = 1e-3: the zone switches move by up to a step (0.06 rad over 300 τ against
    # the twin at this dt, docs/fmu.md), so 0.05 rad over 100 τ
    assert np.max(np.abs(odd["theta"] - theta)[1:]) < 0.05
    assert np.max(np.abs(odd["theta"] - theta)[1:]) > 0.0  # and not the same numbers: the grid did move


@pytest.mark.parametrize("name", [s.name for s in SCHEMA if not s.read_only or s.name.startswith("initial")])
def test_every_model_parameter_changes_the_run(base_fmu: Path, name: str) -> None:
    """Each schema parameter reaches the C model (none is declared but ignored)."""
    spec = next(s for s in SCHEMA if s.name == name)
    default = float(spec.default)
    other = default * 0.9 if default != 0 else 0.05
    outputs = ["theta", "omega", "temperature_0", "displacement_0", "driving_torque", "damping_torque"]
    base = simulate_fmu(str(base_fmu), stop_time=30 * TAU, output_interval=0.5 * TAU, output=outputs)
    changed = simulate_fmu(str(base_fmu), stop_time=30 * TAU, output_interval=0.5 * TAU, output=outputs,
                           start_values={name: other})
    assert any(not np.array_equal(base[o], changed[o]) for o in outputs), name


@pytest.mark.parametrize(("name", "output"), [("time_scale", "omega_si"), ("length_scale", "speed_si"),
                                              ("ball_mass", "driving_torque_si"),
                                              ("ambient_temperature", "temperature_0_si")])
def test_every_scale_changes_its_si_output(base_fmu: Path, name: str, output: str) -> None:
    spec = next(s for s in SCHEMA if s.name == name)
    base = simulate_fmu(str(base_fmu), output=[output], stop_time=2.0, output_interval=0.01)
    changed = simulate_fmu(str(base_fmu), output=[output], stop_time=2.0, output_interval=0.01,
                           start_values={name: float(spec.default) * 2})
    assert not np.array_equal(base[output], changed[output]), name


def test_fmu_state_restores_the_run_bit_for_bit(base_fmu: Path, tmp_path: Path) -> None:
    slave = Slave(base_fmu, tmp_path)
    try:
        for _ in range(500):
            slave.step(0.01 * TAU)
        state = slave.fmu.getFMUstate()
        blob = slave.fmu.serializeFMUstate(state)
        saved_time = slave.time
        first = [slave.step(0.01 * TAU) or slave.get("theta", "omega") for _ in range(300)]
        slave.fmu.setFMUstate(slave.fmu.deSerializeFMUstate(blob))
        slave.time = saved_time
        again = [slave.step(0.01 * TAU) or slave.get("theta", "omega") for _ in range(300)]
        assert first == again and first[0] != first[-1]
        slave.fmu.freeFMUstate(state)
    finally:
        slave.close()
