"""The FMU needs no Python package of this project: it runs from a fresh virtual environment that has
FMPy (pinned in requirements.lock, from pip's cache or PyPI) and not lce_car_ros."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from lce_car_ros.core.schema import Parameters

REPO = Path(__file__).resolve().parents[2]
TAU = Parameters().time_scale
SCRIPT = """
import importlib.util, sys
import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
assert importlib.util.find_spec("lce_car_ros") is None, "lce_car_ros is importable here"
assert validate_fmu(sys.argv[1]) == []
r = simulate_fmu(sys.argv[1], stop_time=float(sys.argv[2]), output_interval=float(sys.argv[3]), output=["theta"])
np.save(sys.argv[4], r["theta"])
"""


def pinned(name: str) -> str:
    for line in (REPO / "requirements.lock").read_text().splitlines():
        if line.lower().startswith(f"{name}=="):
            return line
    raise AssertionError(f"{name} is not pinned in requirements.lock")


def test_the_fmu_runs_where_only_fmpy_is_installed(base_fmu: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=180)
    python = venv / "bin" / "python"
    # the lock as constraints: FMPy and its dependencies at the versions the project pins
    done = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                           "--no-input", "-c", str(REPO / "requirements.lock"), pinned("fmpy")],
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    out = tmp_path / "theta.npy"
    stop, interval = 100 * TAU, 0.05 * TAU
    # -I: no PYTHONPATH, no user site, no current directory on sys.path; cwd outside the repository
    run = subprocess.run([str(python), "-I", "-c", SCRIPT, str(base_fmu), str(stop), str(interval), str(out)],
                         capture_output=True, text=True, timeout=300, check=False, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    here = simulate_fmu(str(base_fmu), stop_time=stop, output_interval=interval, output=["theta"])
    theta = np.load(out)
    assert len(theta) == 2001 and theta.tobytes() == np.ascontiguousarray(here["theta"]).tobytes()
