"""FMUs written once per session (the base case and a few variants), for the export tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from lce_car_ros.core.schema import Parameters
from lce_car_ros.export.build import write_archive
from lce_car_ros.export.variables import DEFAULT_DT, variable_table

pytest.importorskip("fmpy")

MakeFmu = Callable[..., Path]


@pytest.fixture(scope="session")
def make_fmu(tmp_path_factory: pytest.TempPathFactory) -> MakeFmu:
    """``make_fmu(dt=..., **parameters)``: the FMU of those values (cached per session)."""
    made: dict[tuple[object, ...], Path] = {}

    def make(dt: float = DEFAULT_DT, **values: object) -> Path:
        key = (dt, *sorted(values.items()))
        if key not in made:
            path = tmp_path_factory.mktemp("fmu") / "lce_car.fmu"
            write_archive(variable_table(Parameters.from_mapping(values), dt), path)
            made[key] = path
        return made[key]

    return make


@pytest.fixture(scope="session")
def base_fmu(make_fmu: MakeFmu) -> Path:
    return make_fmu()
