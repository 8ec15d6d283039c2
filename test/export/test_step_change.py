"""A step of the limit_temperature input at t = 100 τ: the FMU against the twin's parameter change.

The twin (`lce-car sim`, three nodes over DDS) is paused at exchange 1998, its light's
limit_temperature set through the standard SetParameters service (as `ros2 param set` does),
so that by the parameter-change protocol (docs/twin.md) the change applies from exchange
j = 1998 + 2 = 2000, t_j = 100 τ; then it runs on to 200 τ, recorded. The FMU gets the same
step as an input signal at 100 τ (FMPy applies it from that communication point on).

The schemes differ: the twin predicts each zone switch (its error ~1e-8 in v̄, docs/twin.md,
"Accuracy"), the FMU's rk4 decides the zones at each step start (first order in dt). So the
FMU converges to the twin like dt: the test asks the first-order convergence of the stepped
runs (the error shrinks about tenfold from dt = 1e-4 to 1e-5 and is ≤ 2e-3 rad at 1e-5 over
200 τ), and that a step 5 τ late is far outside that (the test can fail).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import simulate_fmu

from lce_car_ros.core.coupling import CoupledRun
from lce_car_ros.core.schema import Parameters
from test.export.conftest import MakeFmu

EXCHANGE_DT = 0.05  # τ, the twin's default Δ
J = 2000  # the change's exchange: t_j = 100 τ
T_STEP = J * EXCHANGE_DT
T_END = 200.0
N = round(T_END / EXCHANGE_DT)
T0_AFTER = 1.5
TAU = Parameters().time_scale
FIRST_ORDER_TOLERANCE = 2e-3  # rad over 200 τ at dt = 1e-5 (measured: 5.3e-4; 5.5e-3 at 1e-4; 5 τ late: 1.0)


def fmu_theta(path: Path, t_step: float) -> np.ndarray:
    signal = np.array([(0.0, 1.0), (t_step * TAU, 1.0), (t_step * TAU, T0_AFTER), (T_END * TAU, T0_AFTER)],
                      dtype=[("time", float), ("limit_temperature", float)])
    r = simulate_fmu(str(path), stop_time=T_END * TAU, output_interval=EXCHANGE_DT * TAU, input=signal,
                     output=["theta", "time_tau"])
    assert np.allclose(r["time_tau"], np.arange(N + 1) * EXCHANGE_DT, rtol=1e-12, atol=1e-9)
    return np.asarray(r["theta"])


@pytest.fixture(scope="module")
def twin_in_process() -> np.ndarray:
    """θ(t_k) of CoupledRun with the change at exchange J: the DDS twin's numbers (test/nodes/test_twin.py)."""
    run = CoupledRun(Parameters(), exchange_dt=EXCHANGE_DT, changes=[(J, {"limit_temperature": T0_AFTER})])
    return np.asarray(run.run(N).samples[:, 1])


def test_the_fmu_step_converges_to_the_twins_change(make_fmu: MakeFmu, twin_in_process: np.ndarray) -> None:
    unchanged = CoupledRun(Parameters(), exchange_dt=EXCHANGE_DT).run(N).samples[:, 1]
    assert np.max(np.abs(twin_in_process - unchanged)) > 1.0  # the change matters
    error = {dt: float(np.max(np.abs(fmu_theta(make_fmu(dt=dt), T_STEP) - twin_in_process))) for dt in (1e-4, 1e-5)}
    late = float(np.max(np.abs(fmu_theta(make_fmu(dt=1e-4), T_STEP + 5.0) - twin_in_process)))
    assert error[1e-5] <= FIRST_ORDER_TOLERANCE, error
    assert 5.0 <= error[1e-4] / error[1e-5] <= 20.0, error  # first order: tenfold per decade of dt
    assert late >= 10 * error[1e-4], (late, error)


# ---------------------------------------------------------------- the live twin


@pytest.fixture
def probe(ros_domain: int) -> Iterator[Any]:
    pytest.importorskip("simulation_interfaces")
    from test.nodes.test_sim_control_twin import Probe

    p = Probe()
    try:
        yield p
    finally:
        p.close()


@pytest.mark.ros
def test_a_live_param_set_at_exchange_2000_is_the_fmu_step_at_100_tau(probe: Any, tmp_path: Path,
                                                                      make_fmu: MakeFmu,
                                                                      twin_in_process: np.ndarray) -> None:
    from simulation_interfaces.msg import Result, SimulationState
    from simulation_interfaces.srv import StepSimulation
    from std_msgs.msg import Float64MultiArray

    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.nodes import topics
    from test.nodes.test_sim_control_twin import start_sim, stop_sim

    p = probe
    seen: dict[str, int] = {"wheel": -1, "schedule": -1}

    def watch(key: str) -> Callable[[Any], None]:
        return lambda m: seen.__setitem__(key, max(seen[key], int(m.data[0])))

    for key, topic in (("wheel", topics.WHEEL_STEP), ("schedule", topics.SCHEDULE)):
        p.node.create_subscription(Float64MultiArray, topic.ros_name, watch(key), topic.qos())
    bag = tmp_path / "bag"
    sim = start_sim("--rtf", "0.5", "--bag", str(bag))
    try:
        p.wait_playing()
        # the first wheel step seen before the pause: an idle fresh-clone run paused before the probe's
        # subscription had any (held = -1), and from there the steps to J - 2 are not known
        p.settle(lambda: seen["wheel"] >= 0, timeout_s=60.0)
        assert p.set_state(SimulationState.STATE_PAUSED).result == Result.RESULT_OK
        p.spin(0.5)
        held = seen["wheel"]
        assert 0 <= held < J - 2, f"paused at wheel step {held}: too late to set the change at exchange {J}"
        assert p.set_param("vehicle_odometry", "rtf", 0.0)
        # StepSimulation answers once the steps are out (tens of seconds on a loaded machine: longer than
        # Probe.call waits), so the request goes out and the test watches the steps come
        stepper = p.node.create_client(StepSimulation, "/sim_control/step_simulation")
        assert stepper.wait_for_service(timeout_sec=30.0)
        answer = stepper.call_async(StepSimulation.Request(steps=J - 2 - held))
        # wheel step J - 2 is out and the light has processed exchange J - 2; step J - 1 is held
        p.settle(lambda: seen["schedule"] >= J - 2 and answer.done(), timeout_s=300.0)
        assert answer.result().result.result == Result.RESULT_OK
        p.spin(0.3)
        assert seen["wheel"] == J - 2 and seen["schedule"] == J - 2, seen
        assert p.set_param("light_source", "limit_temperature", T0_AFTER)
        assert p.set_state(SimulationState.STATE_PLAYING).result == Result.RESULT_OK
        p.settle(lambda: seen["wheel"] >= N, timeout_s=300.0)
        assert p.set_state(SimulationState.STATE_PAUSED).result == Result.RESULT_OK
        p.spin(0.3)
    finally:
        stop_sim(sim)
    run = load_run(bag)
    assert [(j, dict(v)) for j, v in run.changes] == [(J, {"limit_temperature": T0_AFTER})]
    theta = run.trajectory.samples[: N + 1, 1]
    assert len(theta) == N + 1
    # the live twin is the in-process run bit for bit ...
    assert theta.tobytes() == np.ascontiguousarray(twin_in_process).tobytes()
    # ... and the FMU's step at 100 τ follows it to the rk4 scheme's first-order accuracy
    error = float(np.max(np.abs(fmu_theta(make_fmu(dt=1e-5), T_STEP) - theta)))
    assert error <= FIRST_ORDER_TOLERANCE and math.isfinite(error), error
