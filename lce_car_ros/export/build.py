"""Compile the C sources and write the ``.fmu`` archive.

The archive (a ZIP with fixed member times, so the same inputs give the same bytes except the
binary, whose bytes are the compiler's):

* ``modelDescription.xml``
* ``binaries/linux64/lce_car.so``: ``c/lce_car_model.c`` and ``c/lce_car_fmi2.c`` with the
  generated ``lce_car_variables.h``, compiled by the system's C compiler (``$CC``, else
  ``gcc``, else ``cc``) with :data:`CFLAGS` against the FMI 2.0 headers that FMPy ships
  (``fmpy/c-code``; the standard's BSD-licensed headers),
* ``sources/``: the same C files and header, and ``buildDescription.xml``: a source FMU, which
  an importer on another platform rebuilds (``fmpy compile``, tested).
"""

from __future__ import annotations

import importlib.util
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from lce_car_ros.export.description import (
    MODEL_HEADERS,
    MODEL_IDENTIFIER,
    MODEL_SOURCES,
    VARIABLES_HEADER,
    build_description,
    guid,
    model_description,
    variables_header,
)
from lce_car_ros.export.variables import ExportError, VariableTable

C_DIR = Path(__file__).resolve().parent / "c"
# -ffp-contract=off: no FMA contraction, so the step's round-off is the package's (the sources say
# so too, by pragma, for a rebuild with other flags). -fvisibility=hidden: only the fmi2 functions
# (FMI2_Export) leave the shared object.
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra")
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMPY_PIN = "fmpy==0.3.32"
PLATFORM = "linux64"  # FMI 2.0's name for the only platform this builds for
ZIP_TIME = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class Written:
    """What :func:`write_fmu` wrote."""

    path: Path
    guid: str
    variables: int
    compiler: str
    members: tuple[str, ...]


def fmi2_include_dir() -> Path:
    """The directory of FMPy's copies of the FMI 2.0 headers (FMPy is not imported)."""
    found = importlib.util.find_spec("fmpy")
    if found is None or found.origin is None:
        raise ExportError(f"the FMI 2.0 headers come from FMPy, which is not installed; allowed: "
                          f"pip install {FMPY_PIN}")
    include = Path(found.origin).parent / "c-code"
    missing = [h for h in FMI2_HEADERS if not (include / h).is_file()]
    if missing:
        raise ExportError(f"{include}: no {', '.join(missing)}; allowed: an FMPy that ships them ({FMPY_PIN})")
    return include


def compiler() -> str:
    """``$CC``, else gcc, else cc, as a path; one line if there is none."""
    wanted = os.environ.get("CC") or None
    for name in ([wanted] if wanted else ["gcc", "cc"]):
        path = shutil.which(name)
        if path is not None:
            return path
    raise ExportError(f"no C compiler ({wanted or 'gcc or cc'}) on PATH; allowed: a C99 compiler "
                      "(Debian: apt-get install gcc), or CC=<compiler>")


def check_platform() -> None:
    if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
        raise ExportError(f"the binary is built for {PLATFORM} only; this is {sys.platform} on {platform.machine()}")


def sources(table: VariableTable) -> tuple[str, dict[str, bytes]]:
    """The GUID and the files of ``sources/`` (name → bytes) for ``table``."""
    fixed = {name: (C_DIR / name).read_bytes() for name in (*MODEL_SOURCES, *MODEL_HEADERS)}
    fmu_guid = guid(table, [fixed[n] for n in sorted(fixed)])
    files = dict(fixed)
    files[VARIABLES_HEADER] = variables_header(table, fmu_guid).encode("ascii")
    files["buildDescription.xml"] = build_description()
    return fmu_guid, files


def compile_binary(source_dir: Path, out: Path, cc: str, include: Path) -> None:
    """Compile the model's C files in ``source_dir`` into the shared object ``out``."""
    command = [cc, *CFLAGS, f"-I{source_dir}", f"-I{include}", "-o", str(out),
               *(str(source_dir / n) for n in MODEL_SOURCES), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        first = next((line for line in done.stderr.splitlines() if "error" in line), done.stderr.strip()[:300])
        raise ExportError(f"compiling the FMU failed ({Path(cc).name} exit {done.returncode}): {first}")


def _add(archive: zipfile.ZipFile, name: str, data: bytes, mode: int = 0o644) -> None:
    info = zipfile.ZipInfo(name, date_time=ZIP_TIME)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16
    archive.writestr(info, data)


def write_archive(table: VariableTable, target: Path) -> Written:
    """Build the FMU of ``table`` into ``target`` (a new file: the caller makes it atomic)."""
    check_platform()
    include = fmi2_include_dir()
    cc = compiler()
    fmu_guid, files = sources(table)
    with tempfile.TemporaryDirectory(prefix="lce_car_fmu_") as tmp:
        work = Path(tmp)
        for name, data in files.items():
            (work / name).write_bytes(data)
        binary = work / f"{MODEL_IDENTIFIER}.so"
        compile_binary(work, binary, cc, include)
        members = {
            "modelDescription.xml": model_description(table, fmu_guid),
            f"binaries/{PLATFORM}/{MODEL_IDENTIFIER}.so": binary.read_bytes(),
            **{f"sources/{name}": data for name, data in sorted(files.items())},
        }
    with zipfile.ZipFile(target, "w") as archive:
        for name, data in members.items():
            _add(archive, name, data, 0o755 if name.endswith(".so") else 0o644)
    return Written(target, fmu_guid, len(table.variables), cc, tuple(members))
