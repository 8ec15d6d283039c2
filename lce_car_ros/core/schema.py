"""The one parameter schema.

Every parameter of the twin is declared exactly once, as a field of :class:`Parameters`
whose metadata is a :class:`ParameterSpec`. The YAML loader, the CLI (``--set``), the ROS
parameter descriptors and all validation read this schema; nothing restates it by hand.

Model parameters are the paper's dimensionless groups (section 2.3). The four scale
parameters (``time_scale``, ``length_scale``, ``ball_mass``, ``ambient_temperature``) are SI
and only map the dimensionless state to SI on the wire (see :mod:`lce_car_ros.core.units`).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from lce_car_ros.core.errors import ParameterError, UnknownParameterError


class Node(enum.Enum):
    """The twin's nodes; each parameter has exactly one owner among them."""

    LIGHT_SOURCE = "light_source"
    LCE_ENGINE = "lce_engine"
    VEHICLE_ODOMETRY = "vehicle_odometry"


class Kind(enum.Enum):
    """Value type of a parameter."""

    FLOAT = "float"
    INT = "int"


class Group(enum.Enum):
    """What a parameter describes."""

    MODEL = "model"  # a dimensionless group of the paper's eq. (17)
    INITIAL = "initial"  # an initial condition, eq. (18)
    SCALE = "scale"  # an SI scale factor for output only


@dataclass(frozen=True)
class Interval:
    """A closed or half-open interval of allowed values."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    def __contains__(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def __str__(self) -> str:
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        return f"{left}{_fmt(self.low)}, {_fmt(self.high)}{right}"


NUMBER_MAX_CHARS = 64
NUMBER_SYNTAX = (
    "an ASCII decimal number such as 3, -0.5, .5 or 1e-3 (no spaces, underscores, hex or other "
    f"digits; at most {NUMBER_MAX_CHARS} characters)"
)
_INT_RE = re.compile(r"[+-]?[0-9]+")
_FLOAT_RE = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def parse_number(text: str) -> int | float | None:
    """``text`` as an int or a float if it has the accepted syntax (:data:`NUMBER_SYNTAX`), else None.

    Python's ``int``/``float`` also take full-width digits, ``1_0``, surrounding spaces and
    words like ``nan``; this does not.
    """
    if len(text) > NUMBER_MAX_CHARS:
        return None
    if _INT_RE.fullmatch(text):
        return int(text)
    if _FLOAT_RE.fullmatch(text):
        return float(text)
    return None


def _fmt(x: float) -> str:
    return repr(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(x)


@dataclass(frozen=True)
class ParameterSpec:
    """Declaration of one parameter: everything the YAML, CLI, ROS and validation need."""

    name: str
    symbol: str
    default: float | int
    unit: str
    allowed: Interval
    description: str
    owner: Node
    users: frozenset[Node]
    kind: Kind
    group: Group
    read_only: bool  # fixed once a twin has started (changes the state's shape)

    @property
    def nodes(self) -> frozenset[Node]:
        """Every node that needs this parameter (owner included)."""
        return self.users | {self.owner}

    def allowed_text(self) -> str:
        what = "an integer" if self.kind is Kind.INT else "a finite number"
        return f"{what} in {self.allowed}"

    def coerce(self, value: object) -> float | int:
        """Return ``value`` as this parameter's type, or raise :class:`ParameterError`.

        Floats accept ints that convert exactly; ints accept only ints; bools and strings
        are refused; NaN, infinities and values outside the range are refused.
        """
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(self.name, value, self.allowed_text())
        if self.kind is Kind.INT:
            if not isinstance(value, int):
                raise ParameterError(self.name, value, self.allowed_text())
            result: float | int = value
        else:
            if isinstance(value, int):
                as_float = float(value) if abs(value) < 2**1023 else math.inf
                if not math.isfinite(as_float) or int(as_float) != value:
                    raise ParameterError(self.name, value, "a number exactly representable as a float")
                result = as_float
            else:
                result = float(value)
            if not math.isfinite(result):
                raise ParameterError(self.name, value, self.allowed_text())
        if result not in self.allowed:
            raise ParameterError(self.name, value, self.allowed_text())
        return result

    def parse_text(self, text: str) -> float | int:
        """Parse a command-line value (``NAME=VALUE``, :data:`NUMBER_SYNTAX`), then :meth:`coerce` it."""
        value = parse_number(text)
        if value is None:
            raise ParameterError(self.name, text, f"{self.allowed_text()}, written as {NUMBER_SYNTAX}")
        if self.kind is Kind.INT and isinstance(value, float):
            raise ParameterError(self.name, text, self.allowed_text())
        return self.coerce(value)


def _param(
    symbol: str,
    default: float | int,
    unit: str,
    allowed: Interval,
    owner: Node,
    description: str,
    *,
    users: tuple[Node, ...] = (),
    group: Group = Group.MODEL,
    read_only: bool = False,
) -> Any:
    kind = Kind.INT if isinstance(default, int) else Kind.FLOAT
    draft = {
        "symbol": symbol,
        "default": default,
        "unit": unit,
        "allowed": allowed,
        "description": description,
        "owner": owner,
        "users": frozenset(users),
        "kind": kind,
        "group": group,
        "read_only": read_only,
    }
    return dataclasses.field(default=default, metadata={"spec": draft})


_TWO_PI = 2.0 * math.pi
_L, _E, _V = Node.LIGHT_SOURCE, Node.LCE_ENGINE, Node.VEHICLE_ODOMETRY


@dataclass(frozen=True)
class Parameters:
    """A complete, validated parameter set. Construct with :meth:`from_mapping`.

    Field defaults are the paper's base case (section 3.1, Fig. 2c) where the paper gives
    one; see ``docs/parameters.md`` for the choices the paper leaves open.
    """

    limit_temperature: float = _param(
        "T0", 1.0, "T_e", Interval(0.0, 10.0), _L,
        "Limit temperature rise of a lit rope, in units of the ambient temperature (eq. 14).",
    )
    illumination_angle: float = _param(
        "θ0", 0.5 * math.pi, "rad", Interval(0.0, _TWO_PI, low_open=True), _L,
        "Angular width of the illumination zone, measured from the zone's upper edge.",
        users=(_E,),
    )
    thermal_contraction: float = _param(
        "α", 0.3, "1/T_e", Interval(0.0, 1.0), _E,
        "Thermal contraction coefficient of the LCE rope: strain = −α T (eq. 7).",
    )
    gravity: float = _param(
        "g", 10.0, "L_i/τ²", Interval(0.0, 1000.0, low_open=True), _E,
        "Dimensionless gravitational acceleration g τ² / L_i.",
        users=(_V,),
    )
    damping: float = _param(
        "β", 0.01, "m/τ", Interval(0.0, 100.0), _E,
        "Damping factor of the ball motion, β τ / m (eq. 3).",
    )
    wheel_radius: float = _param(
        "R", 2.5, "L_i", Interval(0.01, 1000.0), _V,
        "Wheel (and turntable) radius R / L_i.",
    )
    lce_stiffness: float = _param(
        "k_l", 10.0, "m/τ²", Interval(0.0, 1.0e6, low_open=True), _E,
        "Elastic stiffness of the LCE rope, k_l τ² / m.",
    )
    spring_stiffness: float = _param(
        "k_s", 10.0, "m/τ²", Interval(0.0, 1.0e6), _E,
        "Elastic stiffness of the spring, k_s τ² / m.",
    )
    rolling_resistance: float = _param(
        "δ", 0.01, "L_i", Interval(0.0, 10.0), _V,
        "Rolling resistance coefficient δ / L_i; rolling torque 2 g δ M (eq. 8).",
    )
    mass_ratio: float = _param(
        "M", 1.5, "1", Interval(0.001, 1.0e6), _V,
        "Wheel mass over ball mass, M / m (eq. 17; the paper gives no value).",
    )
    ball_offset: float = _param(
        "L0", 2.5, "L_i", Interval(0.0, 1000.0), _E,
        "Distance from the ball to the turntable centre, L0 / L_i (Table 1: 2–4).",
    )
    tube_count: int = _param(
        "n", 2, "1", Interval(1, 64), _E,
        "Number of tubes, evenly spaced at φ_i = 2πi/n (i = 0..n−1).",
        users=(_L,), read_only=True,
    )
    initial_angle: float = _param(
        "θ(0)", 1.75 * math.pi, "rad", Interval(-_TWO_PI, _TWO_PI), _V,
        "Wheel angle at t = 0, clockwise positive (eq. 18: 1.75π).",
        group=Group.INITIAL, read_only=True,
    )
    initial_angular_velocity: float = _param(
        "w0", 1.0, "1/τ", Interval(-1000.0, 1000.0), _V,
        "Wheel angular velocity at t = 0 (eq. 18).",
        group=Group.INITIAL, read_only=True,
    )
    time_scale: float = _param(
        "τ", 0.1, "s", Interval(1.0e-6, 1.0e3), _V,
        "Thermal characteristic time ρc/K: one dimensionless time unit in seconds.",
        users=(_L, _E), group=Group.SCALE, read_only=True,
    )
    length_scale: float = _param(
        "L_i", 0.02, "m", Interval(1.0e-6, 1.0e3), _V,
        "Initial LCE rope length: one dimensionless length unit in metres.",
        users=(_E,), group=Group.SCALE, read_only=True,
    )
    ball_mass: float = _param(
        "m", 0.01, "kg", Interval(1.0e-9, 1.0e3), _E,
        "Mass of one ball: the mass unit, in kilograms.",
        users=(_V,), group=Group.SCALE, read_only=True,
    )
    ambient_temperature: float = _param(
        "T_e", 293.15, "K", Interval(1.0, 1.0e4), _L,
        "Ambient temperature: the temperature unit, in kelvin.",
        users=(_E,), group=Group.SCALE, read_only=True,
    )

    SPECS: ClassVar[Mapping[str, ParameterSpec]]

    def __post_init__(self) -> None:
        for declared in self.SPECS.values():
            value = declared.coerce(getattr(self, declared.name))
            object.__setattr__(self, declared.name, value)
        strain = self.thermal_contraction * self.limit_temperature
        if strain >= 1.0:
            raise ParameterError(
                "thermal_contraction",
                self.thermal_contraction,
                f"thermal_contraction × limit_temperature < 1 (a rope cannot contract by its "
                f"whole length); here {self.thermal_contraction!r} × "
                f"{self.limit_temperature!r} = {strain!r}",
            )

    @classmethod
    def from_mapping(cls, values: Mapping[str, object], base: Parameters | None = None) -> Parameters:
        """Validate ``values`` (names → values) over ``base`` (default: the defaults)."""
        start = (base or cls()).as_dict()
        for name, value in values.items():
            start[name] = spec(name).coerce(value)
        return cls(**start)  # type: ignore[arg-type]

    def replace(self, **changes: object) -> Parameters:
        """A validated copy with ``changes`` applied."""
        return Parameters.from_mapping(changes, base=self)

    def as_dict(self) -> dict[str, float | int]:
        return {name: getattr(self, name) for name in self.SPECS}

    def __iter__(self) -> Iterator[tuple[str, float | int]]:
        return iter(self.as_dict().items())

    # Derived groups of eq. (6), (17) and (21), used by every solver.
    @property
    def displacement_gain(self) -> float:
        """x_i / T_i = k_l α / (k_s + k_l) (eqs. 6–7)."""
        return self.lce_stiffness * self.thermal_contraction / (self.spring_stiffness + self.lce_stiffness)

    @property
    def stiction_torque(self) -> float:
        """Rolling-resistance torque 2 g δ M that a wheel at rest must overcome (MODEL.md item 2)."""
        return 2.0 * self.gravity * self.rolling_resistance * self.mass_ratio

    @property
    def inertia(self) -> float:
        """The effective inertia 3 M R² of eq. (17)."""
        return 3.0 * self.mass_ratio * self.wheel_radius**2


def _build_specs() -> dict[str, ParameterSpec]:
    specs: dict[str, ParameterSpec] = {}
    for f in dataclasses.fields(Parameters):
        if "spec" in f.metadata:
            specs[f.name] = ParameterSpec(name=f.name, **f.metadata["spec"])
    return specs


Parameters.SPECS = _build_specs()
SCHEMA: tuple[ParameterSpec, ...] = tuple(Parameters.SPECS.values())


def spec(name: str) -> ParameterSpec:
    """The spec of parameter ``name``; :class:`UnknownParameterError` if there is none."""
    try:
        return Parameters.SPECS[name]
    except KeyError:
        raise UnknownParameterError(name, tuple(Parameters.SPECS)) from None


def owned_by(node: Node) -> tuple[ParameterSpec, ...]:
    """The parameters whose owner is ``node``."""
    return tuple(s for s in SCHEMA if s.owner is node)


def needed_by(node: Node) -> tuple[ParameterSpec, ...]:
    """The parameters ``node`` needs (owned or used)."""
    return tuple(s for s in SCHEMA if node in s.nodes)
