"""The FMU's variables, declared from the parameter schema (:mod:`lce_car_ros.core.schema`).

* Every schema parameter is an FMU variable with the schema's start value (the parameter set
  exported), unit, description and allowed range. The light's two parameters,
  ``limit_temperature`` and ``illumination_angle``, are **inputs** (a controller may change
  them at any communication point); the other sixteen are **parameters**: tunable where the
  running twin lets them change (not read-only in the schema), fixed otherwise.
  ``tube_count`` fixes the outputs' shape, so its one allowed value is the exported one.
* ``dt``: the rk4 step in τ, a fixed parameter.
* Outputs: the columns of ``lce-car simulate --csv`` under the same names and in the same
  (paper's) units (``theta``, ``omega``, ``speed``, ``work_*``, ``temperature_i``,
  ``displacement_i``), the driving and damping torques, the time in τ, and SI companions
  (``*_si``: rad/s, m/s, K, m, N·m), plus ``moving``.

Units are declared in SI (FMI ``BaseUnit`` exponents): the paper's dimensionless groups keep
the schema's notation as their unit's name and are declared dimensionless, which they are
(``L_i/τ²`` names the number g τ²/L_i); the scale parameters and the ``*_si`` outputs carry
their SI dimensions.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass

from lce_car_ros.core.errors import LceCarError
from lce_car_ros.core.schema import SCHEMA, Interval, Kind, Parameters

DT_ALLOWED = Interval(0.0, 1.0, low_open=True)  # τ; stability is checked against the parameters too
DEFAULT_DT = 1.0e-3  # τ, as `lce-car simulate --dt`
INPUTS = ("limit_temperature", "illumination_angle")


class ExportError(LceCarError):
    """The FMU cannot be written as asked (a unit without an SI declaration, no compiler, ...)."""


class VarType(enum.Enum):
    """FMI 2.0 type element of a ScalarVariable (and the C header's LCE_TYPE_*)."""

    REAL = "Real"
    INTEGER = "Integer"
    BOOLEAN = "Boolean"


class Role(enum.Enum):
    """What an importer may do with a variable; value: (causality, variability)."""

    FIXED = ("parameter", "fixed")
    TUNABLE = ("parameter", "tunable")
    INPUT = ("input", "continuous")
    OUTPUT = ("output", "continuous")
    DISCRETE_OUTPUT = ("output", "discrete")

    @property
    def causality(self) -> str:
        return self.value[0]

    @property
    def variability(self) -> str:
        return self.value[1]

    @property
    def is_output(self) -> bool:
        return self in (Role.OUTPUT, Role.DISCRETE_OUTPUT)


# SI base-unit exponents of FMI 2.0's BaseUnit element.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    """A unit as FMI declares it: its name and its SI base-unit exponents (none: dimensionless)."""

    name: str
    exponents: tuple[tuple[str, int], ...] = ()

    @property
    def dimensionless(self) -> bool:
        return not self.exponents


def _unit(name: str, **exponents: int) -> Unit:
    return Unit(name, tuple((b, exponents[b]) for b in BASE_UNITS if b in exponents))


# Every unit the FMU uses. The paper's groups (T_e, L_i, τ, m: the ball mass) are pure numbers.
UNITS: Mapping[str, Unit] = {
    u.name: u
    for u in (
        _unit("1"), _unit("T_e"), _unit("1/T_e"), _unit("L_i"), _unit("L_i/τ"), _unit("L_i/τ²"), _unit("m/τ"),
        _unit("m/τ²"), _unit("1/τ"), _unit("τ"), _unit("m L_i²/τ²"),
        _unit("rad", rad=1), _unit("rad/s", rad=1, s=-1), _unit("s", s=1), _unit("m", m=1), _unit("m/s", m=1, s=-1),
        _unit("kg", kg=1), _unit("K", K=1), _unit("N.m", kg=1, m=2, s=-2),
    )
}


@dataclass(frozen=True)
class Variable:
    """One FMU variable. ``allowed`` is what fmi2Set accepts (the schema's closed or open range);
    FMI's ``min``/``max`` are ``allowed``'s ends."""

    name: str
    value_reference: int
    type: VarType
    role: Role
    description: str
    unit: str | None = None
    start: float | int | bool | None = None  # None for the calculated outputs
    allowed: Interval | None = None
    allowed_text: str = ""
    series: str | None = None  # a per-tube output: its series (``temperature_si``), ``tube`` its index
    tube: int | None = None

    @property
    def macro(self) -> str:
        """The C header's name for this variable's value reference (a series': its tube 0's, ``..._BASE``)."""
        if self.series is not None:
            return f"LCE_VR_{self.series.upper()}_BASE"
        return f"LCE_VR_{self.name.upper()}"


@dataclass(frozen=True)
class VariableTable:
    """The FMU's variables in value-reference order, for one exported parameter set."""

    parameters: Parameters
    dt: float
    variables: tuple[Variable, ...]

    def by_name(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    @property
    def tubes(self) -> int:
        return self.parameters.tube_count

    def units(self) -> tuple[Unit, ...]:
        """The units the variables use, in first-use order."""
        seen: dict[str, Unit] = {}
        for v in self.variables:
            if v.unit is not None and v.unit not in seen:
                seen[v.unit] = UNITS[v.unit]
        return tuple(seen.values())


def _check_unit(name: str, unit: str) -> str:
    if unit not in UNITS:
        raise ExportError(f"parameter {name!r}: unit {unit!r} has no SI declaration; allowed: one of "
                          f"{', '.join(UNITS)}")
    return unit


def _schema_variables(parameters: Parameters) -> list[Variable]:
    out: list[Variable] = []
    for s in SCHEMA:
        value = getattr(parameters, s.name)
        if s.name == "tube_count":
            role = Role.FIXED
            allowed = Interval(value, value)
            allowed_text = f"the integer {value} (fixed when the FMU is written: lce-car fmu --set tube_count=N)"
            note = (f" Fixed when the FMU is written (lce-car fmu --set tube_count=N): the outputs temperature_i "
                    f"and displacement_i exist for i < {value}.")
        else:
            role = Role.INPUT if s.name in INPUTS else (Role.FIXED if s.read_only else Role.TUNABLE)
            allowed, allowed_text, note = s.allowed, s.allowed_text(), ""
        out.append(Variable(
            name=s.name, value_reference=len(out),
            type=VarType.INTEGER if s.kind is Kind.INT else VarType.REAL, role=role,
            description=f"{s.symbol} [{s.unit}]: {s.description} Allowed: {allowed_text}.{note}",
            unit=None if s.kind is Kind.INT else _check_unit(s.name, s.unit),
            start=value, allowed=allowed, allowed_text=allowed_text,
        ))
    return out


def _outputs(first: int, tubes: int) -> list[Variable]:
    rows: list[tuple[str, str, str, str | None, int | None]] = [(n, u, d, None, None) for n, u, d in (
        ("theta", "rad", "Wheel angle θ, clockwise positive (lce-car simulate --csv: theta)."),
        ("omega", "1/τ", "Angular velocity ω in the paper's units (csv: omega)."),
        ("speed", "L_i/τ", "Speed of the car v = ω R (csv: speed)."),
        ("omega_si", "rad/s", "Angular velocity ω / τ."),
        ("speed_si", "m/s", "Speed of the car ω R L_i / τ."),
        ("work_drive", "m L_i²/τ²", "Work of the driving torque since t = 0 (csv: work_drive)."),
        ("work_damping", "m L_i²/τ²", "Work of the damping torque since t = 0 (csv: work_damping)."),
        ("work_rolling", "m L_i²/τ²", "Work of rolling resistance since t = 0 (csv: work_rolling)."),
        ("driving_torque", "m L_i²/τ²", "Driving (gravity) torque Σ g cos(θ0/2 − θ − φ_i) x_i."),
        ("damping_torque", "m L_i²/τ²", "Damping torque −β Σ (x_i + L0)² ω."),
        ("driving_torque_si", "N.m", "Driving torque in SI (m L_i² / τ² per unit)."),
        ("damping_torque_si", "N.m", "Damping torque in SI."),
        ("time_tau", "τ", "The FMU's time since its start, in the paper's units τ (seconds / time_scale)."),
    )]
    rows += [(f"temperature_{i}", "T_e", f"Temperature rise T_{i} of rope {i} over ambient (csv: temperature_{i}).",
              "temperature", i) for i in range(tubes)]
    rows += [(f"temperature_{i}_si", "K", f"Temperature of rope {i}, T_e (1 + T_{i}).", "temperature_si", i)
             for i in range(tubes)]
    rows += [(f"displacement_{i}", "L_i",
              f"Ball displacement x_{i} = k_l α T_{i} / (k_s + k_l) (csv: displacement_{i}).", "displacement", i)
             for i in range(tubes)]
    rows += [(f"displacement_{i}_si", "m", f"Ball displacement x_{i} L_i.", "displacement_si", i)
             for i in range(tubes)]
    out = [Variable(name=n, value_reference=first + k, type=VarType.REAL, role=Role.OUTPUT, description=d, unit=u,
                    series=series, tube=tube)
           for k, (n, u, d, series, tube) in enumerate(rows)]
    out.append(Variable(name="moving", value_reference=first + len(rows), type=VarType.BOOLEAN,
                        role=Role.DISCRETE_OUTPUT, description="The wheel slides (true) or rests under stiction."))
    return out


def variable_table(parameters: Parameters, dt: float = DEFAULT_DT) -> VariableTable:
    """The variables of an FMU of ``parameters`` with the rk4 step ``dt`` (in τ)."""
    if not (math.isfinite(dt) and dt in DT_ALLOWED):
        raise ExportError(f"dt: got {dt!r}; allowed: a finite number in {DT_ALLOWED} (τ)")
    variables = _schema_variables(parameters)
    variables.append(Variable(
        name="dt", value_reference=len(variables), type=VarType.REAL, role=Role.FIXED, unit="τ", start=dt,
        description=(f"Step of the rk4 scheme in τ; fmi2DoStep takes steps of dt (a last, shorter one to land on "
                     f"the communication point). Allowed: a finite number in {DT_ALLOWED}, stable for the "
                     f"parameters (dt · max(damping rate, swing frequency) ≤ 2)."),
        allowed=DT_ALLOWED, allowed_text=f"a finite number in {DT_ALLOWED}",
    ))
    variables += _outputs(len(variables), parameters.tube_count)
    return VariableTable(parameters, dt, tuple(variables))


def markdown_table(table: VariableTable) -> str:
    """The variables as a Markdown table (docs/fmu.md holds this output)."""
    rows = ["| vr | name | causality | variability | type | unit | start | min | max | description |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for v in table.variables:
        low, high = ("", "") if v.allowed is None else (_num(v.allowed.low), _num(v.allowed.high))
        start = "" if v.start is None else _num(v.start)
        rows.append(f"| {v.value_reference} | `{v.name}` | {v.role.causality} | {v.role.variability} | "
                    f"{v.type.value} | {v.unit or ''} | {start} | {low} | {high} | {v.description} |")
    return "\n".join(rows) + "\n"


def _num(x: float | int | bool) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(int(x)) if isinstance(x, int) or (float(x).is_integer() and abs(x) < 1e15) else repr(float(x))
