"""ROS parameters of the twin: descriptors from the schema, validation, change records.

Each schema parameter is declared on its owner node only, with a descriptor built from its
:class:`~lce_car_ros.core.schema.ParameterSpec`. Changes go through the node's
pre-set callback (an exact integer for a float parameter becomes a float), rclpy's
descriptor checks (type, read-only, range) and the on-set callback (the schema's own
validation, open bounds and cross-parameter rules included). An accepted change becomes a
change record (rcl_interfaces/msg/ParameterEvent on /lce_car/parameter_changes) that names
the exchange from which every node applies it.

Before any of that, :func:`guard_parameter_services` checks each request of the node's
``set_parameters`` and ``set_parameters_atomically`` services (:func:`request_refusal`): an
unknown ParameterValue type, an empty or malformed name, or an attempt to undeclare a
parameter is refused with a reason, where rclpy would raise in the executor and end the node.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping, Set
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterEvent,
    ParameterType,
    ParameterValue,
    SetParametersResult,
)
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from lce_car_ros.core.errors import ParameterError, shown
from lce_car_ros.core.schema import SCHEMA, Kind, Node, Parameters, ParameterSpec, owned_by, spec

EXCHANGE_KEY = "lce_car.exchange"
REVISION_KEY = "lce_car.revision"
NAME_MAX_CHARS = 255
# A parameter name: ASCII letters, digits, '_', '.' and '/' (rclpy's qos_overrides./topic...),
# not starting with a digit, '.' or '/'.
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_./]*")
_VALUE_TYPES = {getattr(ParameterType, n) for n in dir(ParameterType) if n.startswith("PARAMETER_")}


def descriptor(s: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of one schema parameter (range, unit, read-only)."""
    d = ParameterDescriptor()
    d.name = s.name
    d.description = f"{s.symbol} [{s.unit}] {s.description}"
    d.additional_constraints = f"{s.allowed_text()}" + ("; read-only once the twin has started" if s.read_only else "")
    d.read_only = s.read_only
    # Dynamic for the declaration only: a parameter file's value of another type (an integer for a
    # float, a string) reaches the schema's own check (spec.coerce) and its message, where rclpy
    # would raise. Once declared, :func:`static_types` makes the type static: with dynamic typing,
    # rclpy's _apply_descriptor stores the new value's type in the descriptor before the on-set
    # callback can refuse the value, and `ros2 param describe` said "Type: string" after a refused
    # `ros2 param set /lce_engine damping foo` (issue 21).
    d.dynamic_typing = True
    if s.kind is Kind.INT:
        d.type = ParameterType.PARAMETER_INTEGER
        d.integer_range = [IntegerRange(from_value=int(s.allowed.low), to_value=int(s.allowed.high), step=1)]
    else:
        d.type = ParameterType.PARAMETER_DOUBLE
        d.floating_point_range = [FloatingPointRange(from_value=float(s.allowed.low), to_value=float(s.allowed.high),
                                                     step=0.0)]
    return d


def static_types(node: Any, names: Iterable[str]) -> None:
    """Give each schema parameter in ``names``, declared on ``node`` with :func:`descriptor`, its
    schema type for good: the descriptor becomes static (``dynamic_typing`` false, ``type`` the
    schema's) and a declared value of another type (an exact integer for a float, from a parameter
    file) becomes the schema's. Call it after the declarations and before any on-set callback is
    added. Read-only parameters keep their descriptor (rclpy refuses a set before it looks at a
    type, and refuses a new descriptor for them)."""
    for name in names:
        s = spec(name)
        if s.read_only:
            continue
        static = descriptor(s)
        static.dynamic_typing = False
        value = s.coerce(node.get_parameter(name).value)
        node.set_descriptor(name, static, to_value_msg(value))


def declare_schema(node: Any) -> Parameters:
    """Declare every schema group on ``node`` (a node outside the lockstep: the stand-in car, the
    tracker), each with its descriptor and its type fixed (:func:`static_types`); their values."""
    for s in SCHEMA:
        node.declare_parameter(s.name, s.default, descriptor(s))
    static_types(node, (s.name for s in SCHEMA))
    return Parameters.from_mapping({s.name: node.get_parameter(s.name).value for s in SCHEMA})


def type_refusal(node: Any, p: Any) -> str | None:
    """Why the value of ``p`` (an ``rcl_interfaces/msg/Parameter`` for a parameter ``node``
    declares) has a type the parameter cannot take, in the schema's words for a schema parameter;
    else None. An integer for a double parameter passes (the pre-set callback converts an exact one)."""
    declared = node.describe_parameter(p.name)
    given = p.value.type
    if declared.dynamic_typing or given == declared.type or (
            given == ParameterType.PARAMETER_INTEGER and declared.type == ParameterType.PARAMETER_DOUBLE):
        return None
    value = from_value_msg(p.value)
    if p.name in Parameters.SPECS:
        try:
            spec(p.name).coerce(value)
        except ParameterError as exc:
            return str(exc)
    names = {getattr(ParameterType, n): n.removeprefix("PARAMETER_").lower()
             for n in dir(ParameterType) if n.startswith("PARAMETER_")}
    return (f"parameter {shown(p.name)}: got {shown(value)} of type {names.get(given, given)}; "
            f"allowed: a {names.get(declared.type, declared.type)} value")


def as_float_if_exact(parameters: list[Parameter], float_names: Set[str] = frozenset()) -> list[Parameter]:
    """Pre-set callback: an integer given for a float parameter (a float schema parameter, or
    one named in ``float_names``) becomes that float when the conversion is exact; anything
    else is passed on unchanged (and refused later)."""
    out = []
    for p in parameters:
        s = Parameters.SPECS.get(p.name)
        is_float = p.name in float_names or (s is not None and s.kind is Kind.FLOAT)
        if is_float and p.type_ == Parameter.Type.INTEGER:
            value = p.value
            if abs(value) < 2**1023 and int(float(value)) == value:
                out.append(ros_parameter(p.name, float(value)))
                continue
        out.append(p)
    return out


def ros_parameter(name: str, value: object) -> Any:
    """An rclpy Parameter (typed from ``value``); rclpy's constructor is untyped."""
    return Parameter(name, value=value)  # type: ignore[no-untyped-call]


def same_value(a: object, b: object) -> bool:
    """Whether ``a`` and ``b`` are one value to the twin: equal, of one type, and floats of the
    same sign (so ``-0.0`` differs from ``0.0``; ``nan`` equals ``nan``)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
    return a == b


def changed_values(changes: Iterable[Parameter], known: Mapping[str, object]) -> tuple[tuple[str, Any], ...]:
    """(name, value) of the schema parameters in ``changes`` whose value differs from ``known``:
    a set or load of the current value makes no change record."""
    return tuple((p.name, p.value) for p in changes
                 if p.name in Parameters.SPECS and not same_value(p.value, known.get(p.name)))


def validate(changes: Mapping[str, object], known: Parameters) -> Parameters:
    """The parameter set with ``changes`` over ``known``; :class:`ParameterError` if refused."""
    checked = {name: spec(name).coerce(value) for name, value in changes.items()}
    return Parameters.from_mapping(checked, base=known)


def to_value_msg(value: float | int | bool) -> ParameterValue:
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))


def from_value_msg(v: ParameterValue) -> object:
    if v.type == ParameterType.PARAMETER_DOUBLE:
        return v.double_value
    if v.type == ParameterType.PARAMETER_INTEGER:
        return v.integer_value
    if v.type == ParameterType.PARAMETER_BOOL:
        return v.bool_value
    if v.type == ParameterType.PARAMETER_STRING:
        return v.string_value
    return None


@dataclass(frozen=True)
class ChangeRecord:
    """One accepted change (or the start values) of one owner: applies from exchange ``exchange``."""

    owner: Node
    revision: int  # 1 = the start values, then 2, 3, ... per owner
    exchange: int
    values: tuple[tuple[str, float | int], ...]

    def to_msg(self, stamp_s: float) -> ParameterEvent:
        msg = ParameterEvent()
        sec = math.floor(stamp_s)
        msg.stamp.sec = int(sec)
        msg.stamp.nanosec = min(999_999_999, round((stamp_s - sec) * 1e9))
        msg.node = "/" + self.owner.value
        msg.new_parameters = [
            ParameterMsg(name=EXCHANGE_KEY, value=to_value_msg(self.exchange)),
            ParameterMsg(name=REVISION_KEY, value=to_value_msg(self.revision)),
        ]
        msg.changed_parameters = [ParameterMsg(name=n, value=to_value_msg(v)) for n, v in self.values]
        return msg

    @classmethod
    def from_msg(cls, msg: ParameterEvent) -> ChangeRecord | None:
        """The record a message carries, or None if it is not one of the twin's."""
        meta = {p.name: from_value_msg(p.value) for p in msg.new_parameters}
        owner = next((n for n in Node if "/" + n.value == msg.node), None)
        if owner is None or EXCHANGE_KEY not in meta or REVISION_KEY not in meta:
            return None
        values = []
        for p in msg.changed_parameters:
            v = from_value_msg(p.value)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                values.append((p.name, v))
        revision, exchange = meta[REVISION_KEY], meta[EXCHANGE_KEY]
        if not isinstance(revision, int) or not isinstance(exchange, int):
            return None
        return cls(owner, revision, exchange, tuple(values))


def start_values(node: Node, parameters: Parameters) -> tuple[tuple[str, float | int], ...]:
    return tuple((s.name, getattr(parameters, s.name)) for s in owned_by(node))


def refusal(changes: Iterable[Parameter], known: Parameters) -> str | None:
    """None if the changes are valid over ``known``, else the one-line reason."""
    values = {p.name: p.value for p in changes if p.name in Parameters.SPECS}
    try:
        validate(values, known)
    except ParameterError as exc:
        return str(exc)
    return None


def request_refusal(p: Any) -> str | None:
    """Why one ``rcl_interfaces/msg/Parameter`` of a set request cannot even be tried, else None."""
    name = p.name
    if not name or len(name) > NAME_MAX_CHARS or not _NAME_RE.fullmatch(name):
        return (f"parameter name {shown(name)}: allowed: 1 to {NAME_MAX_CHARS} ASCII letters, digits, '_', "
                f"'.' or '/', not starting with a digit, '.' or '/'")
    kind = p.value.type
    if kind not in _VALUE_TYPES:
        return f"parameter {shown(name)}: value type {shown(kind)}; allowed: a ParameterType 0 to {max(_VALUE_TYPES)}"
    if kind == ParameterType.PARAMETER_NOT_SET:
        return f"parameter {shown(name)}: value type not_set (undeclaring a parameter); allowed: a value"
    return None


def _set_one(node: Any, msgs: list[Any]) -> SetParametersResult:
    for p in msgs:
        reason = request_refusal(p)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        if not node.has_parameter(p.name):  # rclpy's own refusal reads "undeclared parameter(s): []"
            return SetParametersResult(successful=False, reason=(
                f"unknown parameter {shown(p.name)} of {node.get_name()}; allowed: a parameter it declares "
                f"(ros2 param list {node.get_fully_qualified_name()}, or lce-car param list {node.get_name()})"))
        reason = type_refusal(node, p)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
    try:
        parameters = [Parameter.from_parameter_msg(p) for p in msgs]  # type: ignore[no-untyped-call]
        result: SetParametersResult = node.set_parameters_atomically(parameters)
    except (ParameterException, ValueError, TypeError) as exc:
        return SetParametersResult(successful=False, reason=" ".join(str(exc).split())[:200])
    return result


def guard_parameter_services(node: Any) -> None:
    """Check every set request of ``node``'s parameter services before rclpy sees it.

    Replaces the callbacks of ``/NODE/set_parameters`` and ``/NODE/set_parameters_atomically``
    (rclpy's ``ParameterService``) by ones that refuse a malformed parameter with a reason
    (:func:`request_refusal`) and turn any exception of rclpy's own checks into a refusal.
    """

    def set_each(request: Any, response: Any) -> Any:
        response.results = [_set_one(node, [p]) for p in request.parameters]
        return response

    def set_atomically(request: Any, response: Any) -> Any:
        response.result = _set_one(node, list(request.parameters))
        return response

    replacements: dict[Any, Callable[[Any, Any], Any]] = {
        SetParameters: set_each, SetParametersAtomically: set_atomically,
    }
    own = node.get_name()
    for service in node.services:
        callback = replacements.get(service.srv_type)
        suffix = "/set_parameters" if service.srv_type is SetParameters else "/set_parameters_atomically"
        if callback is not None and str(service.srv_name).endswith(own + suffix):
            service.callback = callback
