"""The FMU's descriptions, written from its :class:`~.variables.VariableTable`.

* ``modelDescription.xml`` (FMI 2.0, Co-Simulation only, with its ``SourceFiles``),
* ``sources/buildDescription.xml`` (the FMI 3.0 format that FMI 2.0.4 allows in an FMI 2 FMU's
  sources, for the tools that read it),
* ``lce_car_variables.h``: the same variables for the C wrapper (value references, types,
  roles, start values and allowed ranges), so that the XML and the binary cannot disagree.

The GUID is the SHA-256 of the variables' declaration and of the C sources, so that a binary
refuses a modelDescription.xml that is not its own (fmi2Instantiate checks it).
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence

from lce_car_ros import __version__
from lce_car_ros.export.variables import Role, Variable, VariableTable, VarType

MODEL_IDENTIFIER = "lce_car"
MODEL_SOURCES = ("lce_car_model.c", "lce_car_fmi2.c")  # compiled, in this order
MODEL_HEADERS = ("lce_car_model.h",)
VARIABLES_HEADER = "lce_car_variables.h"
LOG_CATEGORIES = (
    ("logStatusError", "Refused values and calls, with the reason (always logged)."),
    ("logStatusWarning", "Warnings (always logged)."),
    ("logAll", "Everything, when debug logging is on."),
)
DEFAULT_STOP_TAU = 600.0  # DefaultExperiment: 600 τ in communication steps of 0.01 τ
DEFAULT_STEP_TAU = 0.01
C_TYPES = {VarType.REAL: "LCE_TYPE_REAL", VarType.INTEGER: "LCE_TYPE_INTEGER", VarType.BOOLEAN: "LCE_TYPE_BOOLEAN"}
C_ROLES = {Role.FIXED: "LCE_ROLE_FIXED", Role.TUNABLE: "LCE_ROLE_TUNABLE", Role.INPUT: "LCE_ROLE_INPUT",
           Role.OUTPUT: "LCE_ROLE_OUTPUT", Role.DISCRETE_OUTPUT: "LCE_ROLE_OUTPUT"}


def number(x: float | int | bool) -> str:
    """A start, min or max value as XML and C write it: the shortest text that reads back to the same double."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if not math.isfinite(x):
        raise ValueError(f"not a finite number: {x!r}")
    return repr(float(x))


def guid(table: VariableTable, sources: Sequence[bytes]) -> str:
    """``{8-4-4-4-12}`` hex of the SHA-256 over the variables and the C sources."""
    digest = hashlib.sha256()
    digest.update(__version__.encode())
    for v in table.variables:
        declared = (v.name, v.value_reference, v.type.value, v.role.value, v.unit, v.start, v.allowed)
        digest.update(repr(declared).encode())
    for text in sources:
        digest.update(len(text).to_bytes(8, "little"))
        digest.update(text)
    h = digest.hexdigest()
    return f"{{{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}}}"


def _scalar(v: Variable, parent: ET.Element) -> None:
    attrs = {"name": v.name, "valueReference": str(v.value_reference), "causality": v.role.causality,
             "variability": v.role.variability}
    if v.role in (Role.FIXED, Role.TUNABLE):
        attrs["initial"] = "exact"
    elif v.role.is_output:
        attrs["initial"] = "calculated"
    attrs["description"] = v.description
    element = ET.SubElement(parent, "ScalarVariable", attrs)
    typed: dict[str, str] = {}
    if v.unit is not None:
        typed["unit"] = v.unit
    if v.allowed is not None and v.type is not VarType.BOOLEAN:
        low, high = (v.allowed.low, v.allowed.high)
        if v.type is VarType.INTEGER:
            typed["min"], typed["max"] = str(int(low)), str(int(high))
        else:
            typed["min"], typed["max"] = number(float(low)), number(float(high))
    if v.start is not None:
        typed["start"] = number(v.start)
    ET.SubElement(element, v.type.value, typed)


def model_description(table: VariableTable, fmu_guid: str) -> bytes:
    """modelDescription.xml (UTF-8)."""
    tau = table.parameters.time_scale
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": MODEL_IDENTIFIER,
        "guid": fmu_guid,
        "description": ("The light-fuelled LCE-engine car of Yuan et al., Mathematics 2024, integrated by the paper's "
                        "rk4 scheme (lce_car_ros). Time in seconds; time_scale is one τ of the paper."),
        "generationTool": f"lce_car_ros {__version__} (lce-car fmu)",
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": MODEL_IDENTIFIER,
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false",
    })
    files = ET.SubElement(cs, "SourceFiles")
    for name in MODEL_SOURCES:
        ET.SubElement(files, "File", {"name": name})
    units = ET.SubElement(root, "UnitDefinitions")
    for unit in table.units():
        element = ET.SubElement(units, "Unit", {"name": unit.name})
        ET.SubElement(element, "BaseUnit", {b: str(e) for b, e in unit.exponents})
    categories = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": "0.0", "stopTime": number(DEFAULT_STOP_TAU * tau), "stepSize": number(DEFAULT_STEP_TAU * tau)})
    variables = ET.SubElement(root, "ModelVariables")
    for v in table.variables:
        _scalar(v, variables)
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for index, v in enumerate(table.variables, start=1):
        if v.role.is_output:
            ET.SubElement(outputs, "Unknown", {"index": str(index)})
            ET.SubElement(initial, "Unknown", {"index": str(index)})
    ET.indent(root, space="  ")
    body: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=False)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + body + b"\n"


def build_description() -> bytes:
    """sources/buildDescription.xml (the FMI 3.0 build description, as FMI 2.0.4 allows)."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": MODEL_IDENTIFIER})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in MODEL_SOURCES:
        ET.SubElement(files, "SourceFile", {"name": name})
    ET.SubElement(config, "Library", {"name": "m", "external": "true", "description": "the C maths library (libm)"})
    ET.indent(root, space="  ")
    body: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=False)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + body + b"\n"


def _c_string(text: str) -> str:
    if not text.isascii() or any(c in text for c in '"\\\n'):
        raise ValueError(f"not a plain ASCII C string: {text!r}")
    return f'"{text}"'


def _c_number(x: float) -> str:
    return "INFINITY" if x == math.inf else "-INFINITY" if x == -math.inf else number(float(x))


def variables_header(table: VariableTable, fmu_guid: str) -> str:
    """lce_car_variables.h: the variables for lce_car_fmi2.c."""
    lines = [
        "/* lce_car_variables.h: the FMU's variables, generated by lce-car fmu from the parameter schema",
        " * (lce_car_ros/export/variables.py); the same table as modelDescription.xml. Do not edit. */",
        "#ifndef LCE_CAR_VARIABLES_H",
        "#define LCE_CAR_VARIABLES_H",
        "#include <math.h>",
        "",
        f"#define LCE_MODEL_IDENTIFIER {_c_string(MODEL_IDENTIFIER)}",
        f"#define LCE_GUID {_c_string(fmu_guid)}",
        f"#define LCE_TUBES {table.tubes}",
        f"#define LCE_VARIABLE_COUNT {len(table.variables)}",
        "",
        "enum { LCE_TYPE_REAL = 0, LCE_TYPE_INTEGER = 1, LCE_TYPE_BOOLEAN = 2 };",
        "enum { LCE_ROLE_FIXED = 0, LCE_ROLE_TUNABLE = 1, LCE_ROLE_INPUT = 2, LCE_ROLE_OUTPUT = 3 };",
        "",
        "typedef struct {",
        "    const char *name;",
        "    int type;",
        "    int role;",
        "    double start;",
        "    double low, high;",
        "    int low_open, high_open;",
        "    const char *allowed;",
        "} lce_variable;",
        "",
    ]
    # a series by its tube 0: the others follow it (value references in tube order)
    lines += [f"#define {v.macro} {v.value_reference}" for v in table.variables if v.tube in (None, 0)]
    lines += ["", "static const lce_variable LCE_VARIABLES[LCE_VARIABLE_COUNT] = {"]
    for v in table.variables:
        start = 0.0 if v.start is None else float(v.start)
        low, high, low_open, high_open = (-math.inf, math.inf, False, False) if v.allowed is None else (
            v.allowed.low, v.allowed.high, v.allowed.low_open, v.allowed.high_open)
        lines.append(
            f"    {{{_c_string(v.name)}, {C_TYPES[v.type]}, {C_ROLES[v.role]}, {_c_number(start)}, "
            f"{_c_number(low)}, {_c_number(high)}, {int(low_open)}, {int(high_open)}, "
            f"{_c_string(v.allowed_text or 'not settable (an output)')}}},")
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)
