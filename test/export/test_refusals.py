"""fmi2Set* refuses bad values with a logged reason and fmi2Error; nothing is applied, no NaN goes on."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error

from lce_car_ros.core.schema import Parameters
from test.export.fmu_slave import Slave

TAU = Parameters().time_scale
OUTPUTS = ("theta", "omega", "speed", "temperature_0", "driving_torque", "damping_torque")

REFUSED = [
    ({"gravity": 2000.0}, "parameter 'gravity': got 2000; allowed: a finite number in (0, 1000]"),
    ({"gravity": 0.0}, "parameter 'gravity': got 0; allowed: a finite number in (0, 1000]"),
    ({"limit_temperature": math.nan}, "parameter 'limit_temperature': got nan; allowed: a finite number in [0, 10]"),
    ({"damping": math.inf}, "parameter 'damping': got inf"),
    ({"limit_temperature": 4.0}, "thermal_contraction x limit_temperature < 1"),  # 0.3 × 4 ≥ 1
    ({"theta": 1.0}, "theta: an output; allowed: setting parameters and inputs"),
    ({"time_scale": 1.0}, "time_scale: a fixed parameter, set in step mode; allowed: before fmi2ExitInit"),
    ({"gravity": 9.0, "damping": -1.0}, "parameter 'damping': got -1"),  # one bad value refuses the whole call
]


@pytest.mark.parametrize(("values", "reason"), REFUSED, ids=[r for _, r in REFUSED])
def test_a_refused_set_is_logged_returns_error_and_changes_nothing(base_fmu: Path, tmp_path: Path,
                                                                   values: dict[str, float], reason: str) -> None:
    slave = Slave(base_fmu, tmp_path)
    try:
        for _ in range(100):
            slave.step(0.05 * TAU)
        before = slave.get(*OUTPUTS, "gravity", "limit_temperature", "damping")
        with pytest.raises(FMICallException) as refused:
            slave.set(**values)
        assert refused.value.status == fmi2Error
        assert any(status == fmi2Error and reason in message for status, message in slave.log), slave.log
        assert slave.get(*OUTPUTS, "gravity", "limit_temperature", "damping") == before
        # the run goes on as if nothing had been asked: finite, and equal to a run never asked
        for _ in range(100):
            slave.step(0.05 * TAU)
        after = slave.get(*OUTPUTS)
        assert all(math.isfinite(x) for x in after)
    finally:
        slave.close()
    clean = Slave(base_fmu, tmp_path / "clean")
    try:
        for _ in range(200):
            clean.step(0.05 * TAU)
        assert clean.get(*OUTPUTS) == after
    finally:
        clean.close()


def test_an_unstable_dt_and_another_tube_count_are_refused(base_fmu: Path, tmp_path: Path) -> None:
    slave = Slave(base_fmu, tmp_path, start=False)
    try:
        with pytest.raises(FMICallException):
            slave.set(dt=0.9, gravity=1000.0, mass_ratio=0.001)  # dt·Ω ≫ 2
        assert any("is unstable for these parameters" in m for _, m in slave.log)
        with pytest.raises(FMICallException):
            slave.fmu.setInteger([slave.vr["tube_count"]], [3])
        assert any("parameter 'tube_count': got 3; allowed: the integer 2" in m for _, m in slave.log)
        slave.set(dt=2e-3, initial_angle=1.0)  # allowed before the start
        slave.start()
        assert slave.get("theta") == [1.0]
    finally:
        slave.close()


def test_a_good_tunable_change_and_input_apply_from_the_next_step(base_fmu: Path, tmp_path: Path) -> None:
    slave = Slave(base_fmu, tmp_path)
    try:
        for _ in range(20):
            slave.step(0.05 * TAU)
        slave.set(damping=0.02, limit_temperature=1.5)
        assert slave.get("damping", "limit_temperature") == [0.02, 1.5]
        assert slave.log == []
    finally:
        slave.close()


def test_do_step_checks_its_arguments(base_fmu: Path, tmp_path: Path) -> None:
    slave = Slave(base_fmu, tmp_path)
    try:
        with pytest.raises(FMICallException):
            slave.fmu.doStep(currentCommunicationPoint=1.0, communicationStepSize=0.01)  # the FMU is at 0
        with pytest.raises(FMICallException):
            slave.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=-0.01)
        assert any("allowed: the FMU's time 0" in m for _, m in slave.log)
        assert any("communicationStepSize -0.01; allowed: a finite number > 0" in m for _, m in slave.log)
    finally:
        slave.close()
