"""A source FMU: with its binary removed, FMPy rebuilds it from sources/ (cmake and the C compiler) and
the rebuilt binary runs the same numbers."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from lce_car_ros.core.schema import Parameters

TAU = Parameters().time_scale
BIN = Path(sys.executable).parent


def test_fmpy_compile_rebuilds_the_binary_from_the_sources(base_fmu: Path, tmp_path: Path) -> None:
    if shutil.which("cmake", path=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}") is None:
        pytest.skip("no cmake (the venv's cmake wheel comes with fmpy)")
    stripped = tmp_path / "source_only.fmu"
    with zipfile.ZipFile(base_fmu) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item.filename))
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = subprocess.run([str(BIN / "fmpy"), "compile", str(stripped)], capture_output=True, text=True, env=env,
                          timeout=300, check=False)
    assert done.returncode == 0, (done.stdout[-1500:], done.stderr[-1500:])
    with zipfile.ZipFile(stripped) as z:
        assert "binaries/linux64/lce_car.so" in z.namelist()
    kwargs = {"stop_time": 100 * TAU, "output_interval": 0.05 * TAU, "output": ["theta", "temperature_1"]}
    rebuilt, original = simulate_fmu(str(stripped), **kwargs), simulate_fmu(str(base_fmu), **kwargs)
    for name in ("theta", "temperature_1"):
        assert np.ascontiguousarray(rebuilt[name]).tobytes() == np.ascontiguousarray(original[name]).tobytes()
