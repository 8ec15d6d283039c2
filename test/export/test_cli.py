"""`lce-car fmu`: writes an FMU, prints the variable table, refuses bad input with one line and exit 2."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

REPO = Path(__file__).resolve().parents[2]


def lce_car(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "fmu", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=120, check=False)


def test_writes_a_valid_fmu_with_the_set_values(tmp_path: Path) -> None:
    done = lce_car("car.fmu", "--set", "gravity=9.5", "--set", "tube_count=3", "--dt", "2e-3", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "car.fmu: FMI 2.0 co-simulation FMU" in done.stdout and done.stderr == ""
    path = tmp_path / "car.fmu"
    assert validate_fmu(str(path)) == []
    starts = {v.name: v.start for v in read_model_description(str(path)).modelVariables}
    assert float(starts["gravity"]) == 9.5 and float(starts["dt"]) == 2e-3 and "temperature_2" in starts
    with zipfile.ZipFile(path) as z:
        assert "binaries/linux64/lce_car.so" in z.namelist()


def test_prints_the_variable_table(tmp_path: Path) -> None:
    done = lce_car("--variables", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("| vr | name |") and "`limit_temperature` | input" in done.stdout


def test_docs_hold_the_current_table(tmp_path: Path) -> None:
    table = lce_car("--variables", cwd=tmp_path).stdout
    assert table in (REPO / "docs" / "fmu.md").read_text(encoding="utf-8")


@pytest.mark.parametrize(("args", "words"), [
    (("x.fmu", "--fmi", "3"), "--fmi: got '3'; allowed: 2"),
    (("x.fmu", "--set", "gravity=-1"), "parameter 'gravity': got -1; allowed: a finite number in (0, 1000]"),
    (("x.fmu", "--dt", "0"), "dt: got 0.0; allowed: a finite number in (0, 1]"),
    (("x.fmu", "--dt", "0.9", "--set", "gravity=1000", "--set", "mass_ratio=0.001"), "is unstable"),
    (("x.txt",), "x.txt: allowed: a path ending in .fmu"),
    ((), "no OUT.fmu given"),
    (("x.fmu", "--variables"), "--variables prints the table"),
    (("missing/x.fmu",), "does not exist"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: tuple[str, ...], words: str) -> None:
    done = lce_car(*args, cwd=tmp_path)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert done.stderr.count("\n") == 1 and words in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "x.fmu").exists()


def test_an_existing_file_is_not_overwritten(tmp_path: Path) -> None:
    (tmp_path / "car.fmu").write_text("mine")
    done = lce_car("car.fmu", cwd=tmp_path)
    assert done.returncode == 2 and "already exists" in done.stderr
    assert (tmp_path / "car.fmu").read_text() == "mine"
