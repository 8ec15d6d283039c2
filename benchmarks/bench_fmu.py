"""Speed of the FMU (issue 22): its doStep over 600 τ at dt 2e-3 against the C anchor.

Run:  .venv/bin/python benchmarks/bench_fmu.py

1. Writes the base case's FMU with dt = 2e-3 τ (the working tree's ``lce_car_ros.export``) and
   compiles the anchor ``benchmarks/c/rk4_loop.c`` (``cc -O2 -ffp-contract=off``, the flags of
   ``benchmarks/bench_rk4.py``) and the driver ``benchmarks/c/fmu_driver.c``.
2. Times, best of 5 each, interleaved:
   * the anchor: the same scheme in plain C, 300 000 steps of 2e-3 τ, a sample every 5 steps
     (0.01 τ), its kernel time;
   * the FMU driven from C (``fmu_driver``: dlopen, doStep as an importing tool calls it, the
     output theta read after each step) in communication steps of 0.01 τ (60 000 doSteps) and in
     one doStep of 600 τ;
   * the FMU driven from Python by FMPy (``FMU2Slave.doStep`` and ``getReal``) in steps of
     0.01 τ: reported, no goal (it measures ctypes, not the FMU).
3. Checks the final θ of every run is the anchor's, to the last bit.

Goal: the FMU's doStep over 600 τ (0.01 τ steps from C, and one step) within 2x of the anchor.
Exit status 0 when met and the results agree, 1 otherwise. The 1-minute load average is printed
first: on a loaded machine the times move, the ratios less.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the working tree's export, not a stale installed copy

from fmpy import read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from lce_car_ros.core.model import pack  # noqa: E402
from lce_car_ros.core.schema import Parameters  # noqa: E402
from lce_car_ros.export.build import write_archive  # noqa: E402
from lce_car_ros.export.variables import variable_table  # noqa: E402

DT = 2e-3
T_END = 600.0
COMM = 0.01  # τ per communication step (as a sample every 5 steps of the anchor)
ROUNDS = 5
RATIO_GOAL = 2.0


def fail(message: str) -> None:
    print(f"bench_fmu: {message}", file=sys.stderr)
    sys.exit(1)


def compile_c(source: Path, out: Path, *libs: str) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        fail("no C compiler (cc or gcc) on PATH")
    cmd = [str(cc), "-O2", "-ffp-contract=off", "-o", str(out), str(source), *libs]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        fail(f"C compile failed ({' '.join(cmd)}): {done.stderr.strip()[:300]}")
    return out


def run(cmd: list[str]) -> dict[str, float]:
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        fail(f"{Path(cmd[0]).name} failed (exit {done.returncode}): {done.stderr.strip()[-300:]}")
    return {k: float(v) for k, v in (line.split("=", 1) for line in done.stdout.splitlines() if "=" in line)}


def anchor_args(parameters: Parameters) -> list[str]:
    values = [*pack(parameters).tolist(), parameters.initial_angle, parameters.initial_angular_velocity]
    values[8] = int(values[8])
    return ["1", *(repr(v) for v in values), repr(DT), str(round(T_END / DT)), str(round(COMM / DT))]


def fmpy_loop(fmu: Path, unzipped: Path, tau: float) -> tuple[float, float]:
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped), modelIdentifier="lce_car", instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    h, steps = COMM * tau, round(T_END / COMM)
    theta = [vr["theta"]]
    started = time.perf_counter()
    value = 0.0
    for k in range(steps):
        slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        value = slave.getReal(theta)[0]
    elapsed = time.perf_counter() - started
    slave.terminate()
    slave.freeInstance()
    return elapsed, value


def main() -> int:
    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    parameters = Parameters()
    tau = parameters.time_scale
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as tmp:
        work = Path(tmp)
        fmu = work / "lce_car.fmu"
        write_archive(variable_table(parameters, DT), fmu)
        unzipped = work / "unzipped"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(unzipped)
        binary = unzipped / "binaries" / "linux64" / "lce_car.so"
        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        anchor = compile_c(ROOT / "benchmarks" / "c" / "rk4_loop.c", work / "rk4_loop", "-lm")
        driver = compile_c(ROOT / "benchmarks" / "c" / "fmu_driver.c", work / "fmu_driver", "-ldl", "-lm")

        def drive(h_tau: float) -> list[str]:
            return [str(driver), str(binary), md.guid, str(vr["dt"]), repr(DT), str(vr["theta"]), repr(h_tau * tau),
                    repr(T_END * tau), "1"]

        best = {"anchor": float("inf"), "fmu_steps": float("inf"), "fmu_one": float("inf")}
        thetas: dict[str, float] = {}
        for _ in range(ROUNDS):
            for label, cmd in (("anchor", [str(anchor), *anchor_args(parameters)]), ("fmu_steps", drive(COMM)),
                               ("fmu_one", drive(T_END))):
                out = run(cmd)
                best[label] = min(best[label], out["best_s"])
                thetas[label] = out["theta"]
        python_s, thetas["fmpy"] = fmpy_loop(fmu, unzipped, tau)

    steps = round(T_END / DT)
    print(f"case: base case, t = 0..{T_END:g} τ at dt = {DT:g} τ ({steps} steps), communication step {COMM:g} τ")
    print(f"anchor rk4_loop.c (C -O2)          {best['anchor']:.4f} s  ({steps / best['anchor']:.4g} steps/s)")
    ratios = {}
    for label, text in (("fmu_steps", f"FMU doStep x {round(T_END / COMM)} from C"),
                        ("fmu_one", "FMU one doStep of 600 τ from C")):
        ratios[label] = best[label] / best["anchor"]
        print(f"{text:<34} {best[label]:.4f} s  ({ratios[label]:.2f}x the anchor)")
    print(f"{'FMU doStep from Python (FMPy)':<34} {python_s:.4f} s  ({python_s / best['anchor']:.2f}x; ctypes calls, "
          "no goal)")
    agree = len(set(thetas.values())) == 1
    print(f"final θ: {thetas['anchor']!r} (anchor); the FMU's {'the same, bit for bit' if agree else thetas}")
    met = all(r <= RATIO_GOAL for r in ratios.values())
    print(f"goal: FMU doStep within {RATIO_GOAL:g}x of the anchor: {'met' if met else 'NOT met'}")
    return 0 if met and agree else 1


if __name__ == "__main__":
    sys.exit(main())
