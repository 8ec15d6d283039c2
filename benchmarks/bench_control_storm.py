"""A storm of simulator-control calls against a running twin: how long each waits for its answer.

    python benchmarks/bench_control_storm.py [--calls 200] [--seconds 8] [--processes]

Starts ``lce-car sim --duration 0 --rtf 5 --bag <tmp>`` (a recording twin; ``--rtf`` to change), then sends ``--calls``
random pause, play, step (1 to 50) and reset calls through the standard's services in
``--seconds`` seconds without waiting for answers (issue 20 item 5: 201 such calls left 85
unanswered after 30 s), and prints per kind the count, the result codes and the latency from
send to answer (median, max), and the count still unanswered 30 s after the last send. The goal
is every call answered within 1 s, done or refused with a code (busy: RESULT_INCORRECT_STATE).
:func:`storm` is also what test/nodes/test_sim_control_twin.py drives (it bounds only a hang).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
KINDS = ("pause", "play", "step", "reset")


@dataclass
class Call:
    kind: str
    sent: float
    answered: float | None = None
    code: int | None = None
    message: str = ""

    @property
    def latency_s(self) -> float | None:
        return None if self.answered is None else self.answered - self.sent


def storm(prefix: str = "", calls: int = 200, seconds: float = 8.0, seed: int = 1, wait_s: float = 30.0,
          *, fresh_clients: bool = False) -> list[Call]:
    """Send ``calls`` random control calls to the twin under ``prefix`` (a namespace) in
    ``seconds``, without waiting; return every call once all are answered or ``wait_s`` has passed
    after the last one. ``fresh_clients``: each call from a new client with the default service
    QoS that waits for the service first, as one ``ros2 service call`` each would."""
    import rclpy  # noqa: PLC0415
    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
    from rclpy.qos import QoSProfile  # noqa: PLC0415
    from simulation_interfaces.msg import SimulationState  # noqa: PLC0415
    from simulation_interfaces.srv import ResetSimulation, SetSimulationState, StepSimulation  # noqa: PLC0415

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("control_storm", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deep = QoSProfile(depth=1000)  # this client's answers must not be dropped either
    clients = {
        "state": node.create_client(SetSimulationState, f"{prefix}/sim_control/set_simulation_state", qos_profile=deep),
        "step": node.create_client(StepSimulation, f"{prefix}/sim_control/step_simulation", qos_profile=deep),
        "reset": node.create_client(ResetSimulation, f"{prefix}/sim_control/reset_simulation", qos_profile=deep),
    }
    rng = random.Random(seed)
    out: list[Call] = []
    try:
        for client in clients.values():
            assert client.wait_for_service(timeout_sec=30.0), client.srv_name

        def client(key: str) -> Any:
            if not fresh_clients:
                return clients[key]
            fresh = node.create_client(clients[key].srv_type, clients[key].srv_name)
            fresh.wait_for_service(timeout_sec=10.0)
            return fresh

        def send(kind: str) -> None:
            if kind in ("pause", "play"):
                target = SimulationState.STATE_PAUSED if kind == "pause" else SimulationState.STATE_PLAYING
                future = client("state").call_async(SetSimulationState.Request(state=SimulationState(state=target)))
            elif kind == "step":
                future = client("step").call_async(StepSimulation.Request(steps=rng.randint(1, 50)))
            else:
                future = client("reset").call_async(ResetSimulation.Request())
            call = Call(kind, time.monotonic())
            out.append(call)

            def done(f: Any, call: Call = call) -> None:
                call.answered = time.monotonic()
                result = f.result().result
                call.code, call.message = int(result.result), str(result.error_message)

            future.add_done_callback(done)

        gap = seconds / calls
        start = time.monotonic()
        for i in range(calls):
            send(rng.choice(KINDS))
            while time.monotonic() < start + (i + 1) * gap:
                executor.spin_once(timeout_sec=0.005)
        end = time.monotonic() + wait_s
        while any(c.answered is None for c in out) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return out


def summary(calls: list[Call]) -> str:
    lines = []
    for kind in KINDS:
        mine = [c for c in calls if c.kind == kind]
        latencies = [c.latency_s for c in mine if c.latency_s is not None]
        codes: dict[int | None, int] = {}
        for c in mine:
            codes[c.code] = codes.get(c.code, 0) + 1
        spread = (f"median {statistics.median(latencies) * 1e3:.1f} ms, max {max(latencies) * 1e3:.1f} ms"
                  if latencies else "none answered")
        lines.append(f"{kind:5s} {len(mine):3d} calls, codes {dict(sorted(codes.items(), key=str))}, {spread}")
    unanswered = sum(c.answered is None for c in calls)
    slowest = max((c.latency_s for c in calls if c.latency_s is not None), default=float("nan"))
    lines.append(f"all   {len(calls):3d} calls, {unanswered} unanswered, slowest answer {slowest * 1e3:.1f} ms "
                 f"(goal: 0 unanswered, every answer within 1000 ms)")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=200)
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--processes", action="store_true")
    parser.add_argument("--rtf", type=float, default=5.0, help="the twin's real-time factor (default 5)")
    parser.add_argument("--fresh-clients", action="store_true", help="a new client per call, as ros2 service call")
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--rtf", str(args.rtf),
               "--bag", str(Path(tmp) / "bag"), *(["--processes"] if args.processes else [])]
        sim = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            time.sleep(5.0)
            calls = storm(calls=args.calls, seconds=args.seconds, fresh_clients=args.fresh_clients)
        finally:
            sim.send_signal(signal.SIGINT)
            sim.wait(timeout=60)
    print(summary(calls))
    return 0


if __name__ == "__main__":
    sys.exit(main())
