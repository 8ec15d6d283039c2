"""The FMU's C step (lce_car_ros/export/c/lce_car_model.c) against the package's rk4 kernel: bit for bit.

The C file is compiled as the FMU compiles it (the same flags) into a test library; ctypes runs
it step by step and every state of every step is compared with ``rk4_kernel``'s samples.
"""

from __future__ import annotations

import ctypes
import math
import subprocess

import numpy as np
import pytest

from lce_car_ros.core.model import pack
from lce_car_ros.core.schema import Parameters
from lce_car_ros.core.solvers.rk4 import rk4_kernel
from lce_car_ros.export.build import C_DIR, CFLAGS, compiler

MAX_TUBES = 64


class Params(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("t0_lit", "zone", "gain", "gravity", "damping", "offset", "inertia",
                                               "stiction")] + [("n", ctypes.c_int)]


class StepSize(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("h", "half_h", "sixth_h", "decay_half", "decay_full")]


class State(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("moving", ctypes.c_int)] + [
        (n, ctypes.c_double) for n in ("theta", "omega", "w_drive", "w_damp", "w_roll", "direction")] + [
        ("phases", ctypes.c_double * MAX_TUBES), ("temps", ctypes.c_double * MAX_TUBES),
        ("lit", ctypes.c_int * MAX_TUBES)]


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    out = tmp_path_factory.mktemp("model") / "lce_car_model.so"
    flags = [f for f in CFLAGS if f != "-fvisibility=hidden"]  # the test calls lce_step itself
    subprocess.run([compiler(), *flags, "-Werror", "-o", str(out), str(C_DIR / "lce_car_model.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    lib.lce_step.restype = ctypes.c_int
    lib.lce_driving_torque.restype = ctypes.c_double
    lib.lce_damping_torque.restype = ctypes.c_double
    lib.lce_py_mod.restype = ctypes.c_double
    lib.lce_py_mod.argtypes = [ctypes.c_double, ctypes.c_double]
    lib.lce_state_init.argtypes = [ctypes.POINTER(State), ctypes.POINTER(Params), ctypes.c_double, ctypes.c_double]
    lib.lce_step_size_init.argtypes = [ctypes.POINTER(StepSize), ctypes.c_double]
    return lib


def c_params(p: Parameters) -> Params:
    packed = pack(p)
    return Params(*(float(packed[i]) for i in range(8)), p.tube_count)


CASES = {
    "base case": {},
    "three tubes, wide zone, backwards start": {"tube_count": 3, "illumination_angle": 4.0,
                                                "initial_angular_velocity": -0.7},
    "stops (static)": {"rolling_resistance": 0.03, "initial_angular_velocity": 0.2},
    "starts from rest": {"initial_angular_velocity": 0.0, "limit_temperature": 2.0, "initial_angle": 0.3},
    "stiff and hot, seven tubes": {"tube_count": 7, "limit_temperature": 3.0, "gravity": 40.0, "damping": 0.05},
}


@pytest.mark.parametrize("values", CASES.values(), ids=CASES.keys())
def test_every_step_is_the_packages_bit_for_bit(model: ctypes.CDLL, values: dict[str, float]) -> None:
    p = Parameters.from_mapping(values)
    dt, steps = 1e-3, 30_000
    samples, _, _, _ = rk4_kernel(pack(p), p.initial_angle, p.initial_angular_velocity, np.zeros(p.tube_count),
                                  dt, steps, 1)
    params, state, size = c_params(p), State(), StepSize()
    model.lce_state_init(ctypes.byref(state), ctypes.byref(params), p.initial_angle, p.initial_angular_velocity)
    model.lce_step_size_init(ctypes.byref(size), dt)
    got = np.empty_like(samples)
    got[0] = samples[0]
    flags = 0
    n = p.tube_count
    for k in range(1, steps + 1):
        flags |= model.lce_step(ctypes.byref(state), ctypes.byref(params), ctypes.byref(size))
        got[k, :6] = (k * dt, state.theta, state.omega, state.w_drive, state.w_damp, state.w_roll)
        got[k, 6:] = state.temps[:n]
    assert got.tobytes() == samples.tobytes()
    assert flags != 0  # zones changed (and, in the stopping cases, the wheel stopped or started)


def test_the_cases_stop_and_start(model: ctypes.CDLL) -> None:
    """The bit comparison covers the stop and the breakaway branches, not only sliding."""
    for values, wanted in ((CASES["stops (static)"], 2), (CASES["starts from rest"], 1)):
        p = Parameters.from_mapping(values)
        params, state, size = c_params(p), State(), StepSize()
        model.lce_state_init(ctypes.byref(state), ctypes.byref(params), p.initial_angle, p.initial_angular_velocity)
        model.lce_step_size_init(ctypes.byref(size), 1e-3)
        flags = 0
        for _ in range(30_000):
            flags |= model.lce_step(ctypes.byref(state), ctypes.byref(params), ctypes.byref(size))
        assert flags & wanted, values


def test_python_float_modulo(model: ctypes.CDLL) -> None:
    for a, b in ((7.5, 2 * math.pi), (-0.1, 2 * math.pi), (-2 * math.pi, 2 * math.pi), (0.0, 2 * math.pi),
                 (-0.0, 2 * math.pi), (1e300, 2 * math.pi), (-1e-320, 2 * math.pi)):
        got = model.lce_py_mod(a, b)
        assert math.copysign(1.0, got) == math.copysign(1.0, a % b) and (got == a % b), (a, b)
