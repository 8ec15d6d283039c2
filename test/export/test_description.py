"""modelDescription.xml and the sources: FMPy's validation, and the variables against the schema."""

from __future__ import annotations

import math
import re
import zipfile
from pathlib import Path

import fmpy
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu

from lce_car_ros.core.schema import SCHEMA, Parameters
from lce_car_ros.export.description import MODEL_SOURCES
from lce_car_ros.export.variables import INPUTS, UNITS, markdown_table, variable_table
from test.export.conftest import MakeFmu

SI_SCALES = {"time_scale": {"s": 1}, "length_scale": {"m": 1}, "ball_mass": {"kg": 1}, "ambient_temperature": {"K": 1}}
CSV_OUTPUTS = ("theta", "omega", "speed", "work_drive", "work_damping", "work_rolling",
               "temperature_0", "temperature_1", "displacement_0", "displacement_1")


def test_fmpy_validate_reports_nothing(base_fmu: Path) -> None:
    assert validate_fmu(str(base_fmu)) == []


def test_every_schema_group_is_a_variable_with_the_schemas_start_unit_range_and_description(base_fmu: Path) -> None:
    md = fmpy.read_model_description(str(base_fmu), validate=True)
    by_name = {v.name: v for v in md.modelVariables}
    defaults = Parameters()
    for s in SCHEMA:
        v = by_name[s.name]
        assert v.causality == ("input" if s.name in INPUTS else "parameter"), s.name
        if v.causality == "parameter":
            assert v.variability == ("fixed" if s.read_only else "tunable"), s.name
        assert float(v.start) == getattr(defaults, s.name), s.name
        assert s.description in v.description and s.symbol in v.description
        if s.name == "tube_count":
            assert v.type == "Integer" and int(v.min) == int(v.max) == defaults.tube_count
            continue
        assert v.unit == s.unit
        assert float(v.min) == s.allowed.low and float(v.max) == s.allowed.high, s.name
        assert s.allowed_text() in v.description


def test_units_are_declared_in_si(base_fmu: Path) -> None:
    md = fmpy.read_model_description(str(base_fmu))
    units = {u.name: u for u in md.unitDefinitions}
    used = {v.unit for v in md.modelVariables if v.unit}
    assert used <= set(units)
    for name, unit in units.items():
        base = unit.baseUnit
        assert base is not None, name
        exponents = {b: getattr(base, b) for b in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(base, b)}
        assert exponents == dict(UNITS[name].exponents), name
    by_name = {v.name: v for v in md.modelVariables}
    for name, exponents in SI_SCALES.items():
        assert dict(UNITS[by_name[name].unit].exponents) == exponents
    for name, unit in (("speed_si", "m/s"), ("omega_si", "rad/s"), ("theta", "rad"), ("temperature_0_si", "K"),
                       ("displacement_1_si", "m"), ("driving_torque_si", "N.m"), ("damping_torque_si", "N.m")):
        assert by_name[name].unit == unit and by_name[name].causality == "output"
    # the paper's groups are pure numbers: declared dimensionless
    assert UNITS["L_i/τ²"].dimensionless and UNITS["T_e"].dimensionless


def test_outputs_carry_the_csv_names_and_dt_is_a_parameter(base_fmu: Path) -> None:
    md = fmpy.read_model_description(str(base_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    for name in CSV_OUTPUTS:
        assert by_name[name].causality == "output", name
    assert by_name["dt"].causality == "parameter" and float(by_name["dt"].start) == 1e-3
    assert md.outputs[0].variable.name == "theta"
    assert md.coSimulation is not None and md.modelExchange is None
    assert md.coSimulation.canHandleVariableCommunicationStepSize


def test_set_values_are_the_start_values_and_tube_count_shapes_the_outputs(make_fmu: MakeFmu) -> None:
    path = make_fmu(tube_count=3, gravity=9.5)
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    names = [v.name for v in md.modelVariables]
    assert [n for n in names if re.fullmatch(r"temperature_\d", n)] == ["temperature_0", "temperature_1",
                                                                        "temperature_2"]
    assert float(next(v for v in md.modelVariables if v.name == "gravity").start) == 9.5


def test_sources_are_shipped_with_a_build_description_and_the_guid_binds_them(base_fmu: Path) -> None:
    md = fmpy.read_model_description(str(base_fmu))
    with zipfile.ZipFile(base_fmu) as z:
        names = set(z.namelist())
        header = z.read("sources/lce_car_variables.h").decode()
        for source in MODEL_SOURCES:  # the package's own C files, unchanged
            assert z.read(f"sources/{source}") == (Path("lce_car_ros/export/c") / source).read_bytes()
    assert {"binaries/linux64/lce_car.so", "sources/buildDescription.xml", "sources/lce_car_model.h"} <= names
    assert f'#define LCE_GUID "{md.guid}"' in header
    (config,) = read_build_description(str(base_fmu), validate=True)  # FMI 3.0 schema, as FMI 2.0.4 allows
    assert config.modelIdentifier == "lce_car"
    assert config.sourceFileSets[0].sourceFiles == list(MODEL_SOURCES)
    assert md.buildConfigurations[0].sourceFileSets[0].sourceFiles == list(MODEL_SOURCES)


def test_the_header_holds_the_same_variables_as_the_xml(base_fmu: Path) -> None:
    md = fmpy.read_model_description(str(base_fmu))
    with zipfile.ZipFile(base_fmu) as z:
        header = z.read("sources/lce_car_variables.h").decode()
    rows = re.findall(r'^\s*\{"(\w+)", LCE_TYPE_(\w+), LCE_ROLE_(\w+), ([^,]+),', header, flags=re.M)
    assert [r[0] for r in rows] == [v.name for v in md.modelVariables]
    for (name, _, _, start), v in zip(rows, md.modelVariables, strict=True):
        if v.start is not None:
            assert float(start) == float(v.start), name


def test_the_variable_table_is_the_schemas() -> None:
    table = markdown_table(variable_table(Parameters()))
    for s in SCHEMA:
        assert f"`{s.name}`" in table
    assert table.count("\n") == 2 + len(variable_table(Parameters()).variables)
    assert not any(math.isnan(float(x)) for x in re.findall(r"\| (-?[\d.e+-]+) \|", table))
