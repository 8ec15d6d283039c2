"""Fault scenarios shared by the tests (test/faults) and benchmarks/faults_report.py.

Each returns an :class:`Outcome`: what was published before the fault (an observer's view),
what the bag holds (after ``lce-car bag repair`` where it needed one), what was lost and
whether the recovered bag validates. Nothing here asserts; callers judge.
"""

from __future__ import annotations

import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from test.faults.helpers import exchanges_by_topic, gaps, kill, start_twin, wait_for_steps
from test.faults.observer import Observer


@dataclass
class Outcome:
    fault: str  # "sim" or "recorder"
    sig: str
    kill_after_s: float  # wall seconds after the first recorded exchanges
    exit_code: int | None = None
    complete: bool = False  # the bag read strictly without repair
    repaired: bool = False
    bag_steps: int = 0  # wheel steps the (repaired) bag holds
    seen_before_kill: int = 0  # wheel steps the observer had before the signal
    on_disk_before_kill: int = 0  # wheel steps in the file's complete chunks, counted just before the signal
    lost: int = 0  # of those, missing from the bag
    lost_older_than_1s: int = 0  # of those, seen more than 1 s of wall time before the signal
    lost_window_s: float = 0.0  # wall time between the signal and the oldest lost step's arrival
    monitor_exchanges: int | None = None  # what the sim's own monitor took (SIGINT/SIGTERM of the sim)
    gaps: list[str] = field(default_factory=list)
    validated: bool | None = None
    problems: list[str] = field(default_factory=list)


def _judge(out: Outcome, bag: Path, workdir: Path, observer: Observer, killed_at: float) -> Outcome:
    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.analysis.validation import validate
    from lce_car_ros.bag.reader import read_bag
    from lce_car_ros.bag.repair import repair
    from lce_car_ros.core.errors import BagError

    try:
        read_bag(bag)
        out.complete = True
        readable = bag
    except BagError as exc:
        out.problems.append(f"strict read: {exc}")
        readable = workdir / "repaired"
        repair(bag, readable)
        out.repaired = True
    ks = exchanges_by_topic(readable)
    out.gaps = gaps(ks)
    have = set(ks.get("/lce_car/wheel_step", []))
    out.bag_steps = len(have)
    with observer._lock:
        arrivals = {k: t for k, t in observer.steps if t < killed_at}
    out.seen_before_kill = len(arrivals)
    lost = {k: t for k, t in arrivals.items() if k not in have}
    out.lost = len(lost)
    out.lost_older_than_1s = sum(1 for t in lost.values() if t < killed_at - 1.0)
    out.lost_window_s = killed_at - min(lost.values()) if lost else 0.0
    try:
        out.validated = consistent(validate(load_run(readable)))
    except BagError as exc:
        out.validated = False
        out.problems.append(f"validate: {exc}")
    return out


def kill_sim(workdir: Path, sig: signal.Signals, seed: int, duration: float = 400.0) -> Outcome:
    """The whole recording ``sim`` (composed, recorder in-process) killed at a random point."""
    rng = random.Random(seed)
    delay = rng.uniform(0.3, 2.5)
    bag = workdir / "bag"
    observer = Observer()
    child = start_twin(bag, duration)
    out = Outcome("sim", sig.name, delay)
    try:
        wait_for_steps(bag / "bag_0.mcap", 20, child)
        time.sleep(delay)
        out.on_disk_before_kill = wait_for_steps(bag / "bag_0.mcap", 0, child)
        killed_at = time.monotonic()
        out.exit_code = kill(child, sig)
        stdout = child.stdout.read().decode() if child.stdout else ""
        if "exchanges" in stdout:
            out.monitor_exchanges = int(stdout.split()[1])
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
        time.sleep(0.2)
        observer.close()
    return _judge(out, bag, workdir, observer, killed_at)


def kill_recorder(workdir: Path, sig: signal.Signals, seed: int) -> Outcome:
    """The standalone recorder (``ros2 run lce_car_ros recorder``) killed while the twin runs on.

    The twin runs as three node processes and is unpaused only once the recorder has subscribed
    to every topic, so the bag starts at k = 0."""
    from test.faults.twin_procs import ProcessTwin

    rng = random.Random(seed)
    delay = rng.uniform(0.3, 2.5)
    twin = ProcessTwin(workdir, record=True)
    out = Outcome("recorder", sig.name, delay)
    assert twin.bag is not None and twin.recorder is not None
    try:
        twin.run()
        wait_for_steps(twin.bag / "bag_0.mcap", 20, twin.recorder)
        time.sleep(delay)
        out.on_disk_before_kill = wait_for_steps(twin.bag / "bag_0.mcap", 0, twin.recorder)
        killed_at = time.monotonic()
        out.exit_code = kill(twin.recorder, sig)
        twin.observer.wait_for_k(twin.observer.max_k() + 5)  # the twin runs on without its recorder
    finally:
        twin.close()
    return _judge(out, twin.bag, workdir, twin.observer, killed_at)


def consistent(report: Any) -> bool:
    """The bag is the twin's run: every replica, pointwise and parameter check passed, and the
    invariants too unless the bag is too short to hold a whole cycle (a kill at a random point
    can leave 1-15 τ; validate then says MISMATCH, undetermined: no MATCH without a check)."""
    data = [c for c in report.checks if c.group != "invariants"]
    invariants = [c for c in report.checks if c.group == "invariants"]
    short = any(c.name == "pattern" and c.value == "undetermined" for c in invariants)
    return bool(data) and all(c.passed for c in data) and (short or all(c.passed for c in invariants))


DETECT_WITHIN_S = 15.0  # a hang bound; the latency (~1 s idle) is benchmarks/faults_report.py's figure


@dataclass
class NodeKill:
    victim: str
    k_at_kill: int = -1
    k_after_stall: int = -1  # last wheel step 1 s after the kill
    k_later: int = -1  # last wheel step 2 s after the kill
    detected_s: dict[str, float] = field(default_factory=dict)  # survivor -> diagnostics latency
    logged: dict[str, bool] = field(default_factory=dict)  # survivor -> log line naming the victim
    back_s: dict[str, float] = field(default_factory=dict)  # survivor -> "peer back" latency after restart
    k_after_restart: int = -1  # last wheel step once 200 more were seen after the restart (or 20 s)
    duplicates: dict[str, int] = field(default_factory=dict)  # topic -> messages recorded twice (replay)
    replica_equal: bool = False  # every recorded wheel step bit-equal to the in-process run
    bag_complete: bool = False
    validated: bool = False
    problems: list[str] = field(default_factory=list)


def kill_node(workdir: Path, victim_name: str, seed: int) -> NodeKill:
    """SIGKILL one node of a three-process recorded twin at a random exchange; then start it again."""
    import struct

    from lce_car_ros.analysis.bag_series import load_run
    from lce_car_ros.analysis.validation import validate
    from lce_car_ros.bag.cdr import float64_array
    from lce_car_ros.bag.reader import read_bag
    from lce_car_ros.core.coupling import CoupledRun, physical_fields
    from lce_car_ros.core.schema import Node, Parameters
    from lce_car_ros.nodes._peers import STATUS_NAME
    from test.faults.twin_procs import ProcessTwin

    rng = random.Random(seed)
    victim = Node(victim_name)
    out = NodeKill(victim_name)
    twin = ProcessTwin(workdir, record=True)
    survivors = [n for n in Node if n is not victim]
    try:
        twin.run()
        twin.observer.wait_for_k(rng.randint(60, 400))
        killed_at = twin.kill(victim)
        out.k_at_kill = twin.observer.max_k()
        time.sleep(1.0)
        out.k_after_stall = twin.observer.max_k()
        time.sleep(1.0)
        out.k_later = twin.observer.max_k()
        while True:  # every survivor names the victim: waited for up to DETECT_WITHIN_S (a hang bound)
            with twin.observer._lock:
                diags = list(twin.observer.diagnostics)
            for n in survivors:
                hits = [at - killed_at for at, s in diags if s.name == STATUS_NAME and s.hardware_id == n.value
                        and s.level == b"\x02" and victim.value in s.message and at >= killed_at]
                if hits:
                    out.detected_s[n.value] = min(hits)
            if len(out.detected_s) == len(survivors) or time.monotonic() > killed_at + DETECT_WITHIN_S:
                break
            time.sleep(0.1)
        for n in survivors:
            out.logged[n.value] = any(f"peer {victim.value} missing" in line for line in twin.log(n).splitlines())
        restarted_at = time.monotonic()
        twin.start(victim, paused=False)
        try:
            twin.observer.wait_for_k(out.k_later + 200, timeout=20.0)
        except AssertionError as exc:
            out.problems.append(f"no resume: {exc}")
        out.k_after_restart = twin.observer.max_k()
        with twin.observer._lock:
            diags = list(twin.observer.diagnostics)
        for n in survivors:
            hits = [at - restarted_at for at, s in diags if s.name == STATUS_NAME and s.hardware_id == n.value
                    and s.level == b"\x00" and at > restarted_at]
            if hits:
                out.back_s[n.value] = min(hits)
        twin.stop_recorder()
    finally:
        twin.close()
    assert twin.bag is not None
    try:
        bag = read_bag(twin.bag)
        out.bag_complete = True
        from collections import Counter

        for topic in {m.topic for m in bag.messages}:
            seen = Counter((m.log_time, m.data) for m in bag.by_topic(topic))
            extra = sum(c - 1 for c in seen.values())
            if extra:
                out.duplicates[topic] = extra
        steps = {}
        for m in bag.by_topic("/lce_car/wheel_step"):
            values = float64_array(m.data)
            assert values is not None
            steps[int(values[0])] = tuple(float(v) for v in values)
        run = CoupledRun(Parameters(), exchange_dt=0.05)
        run.run(max(steps))

        def bits(data: tuple[float, ...]) -> bytes:
            f = physical_fields(data)
            return struct.pack(f"<{len(f)}d", *f)

        out.replica_equal = sorted(steps) == list(range(max(steps) + 1)) and all(
            bits(v) == bits(run.wheel_steps[k].data) for k, v in steps.items())
        out.validated = consistent(validate(load_run(twin.bag)))
    except Exception as exc:
        out.problems.append(f"{type(exc).__name__}: {exc}")
    return out


class StepKeeper(Observer):
    """An :class:`Observer` that also keeps every wheel step's array (the first one per k), per
    reset segment: ``segments[-1]`` is the one in progress, and ``new_segment()`` starts the next."""

    def __init__(self, name: str = "fault_observer") -> None:
        self.segments: list[dict[int, bytes]] = [{}]
        self.since_mark: list[int] | None = None  # k of every wheel step after mark(), repeats included
        super().__init__(name)

    def mark(self) -> None:
        """From now on keep the k of every wheel step that arrives (a restart's first ones)."""
        with self._lock:
            self.since_mark = []

    @property
    def data(self) -> dict[int, bytes]:
        return self.segments[-1]

    def new_segment(self) -> None:
        """Called when the twin is quiescent before a reset: every later wheel step is the next segment's."""
        with self._lock:
            self.segments.append({})

    def max_k_now(self) -> int:
        with self._lock:
            return max(self.segments[-1], default=-1)

    def _on_step(self, msg: Any) -> None:
        super()._on_step(msg)
        k = int(msg.data[0])
        with self._lock:
            if self.since_mark is not None:
                self.since_mark.append(k)
            if k not in self.segments[-1]:
                self.segments[-1][k] = bytes(msg.data)


@dataclass
class LateRestart:
    victim: str
    after: int  # the kill came once the observer had seen this wheel step
    run_s: float = 0.0  # wall s from unpausing to wheel step ``after``
    k_at_kill: int = -1
    k_after_stall: int = -1  # last wheel step 1 s after the kill
    k_after_restart: int = -1  # last wheel step once 500 more were seen after the restart (or 60 s)
    restored_from: int | None = None  # k in the restarted node's "restored from the snapshot of exchange k"
    restored_lines: int = 0  # how many such lines its log holds
    missing: list[int] = field(default_factory=list)  # wheel steps 0..k_after_restart the observer lacks
    unequal: list[int] = field(default_factory=list)  # wheel steps not bit-equal to the uninterrupted run
    rewinds: list[int] = field(default_factory=list)  # wheel steps after the restart from before its snapshot
    problems: list[str] = field(default_factory=list)


def _wait_segment_k(keeper: StepKeeper, k: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while keeper.max_k_now() < k:
        if time.monotonic() > deadline:
            raise AssertionError(f"wheel step {k} not seen within {timeout} s (last {keeper.max_k_now()})")
        time.sleep(0.02)


def _reset(twin: Any, timeout: float = 30.0) -> None:
    """ResetSimulation through /sim_control/reset_simulation (simulation_interfaces)."""
    from simulation_interfaces.msg import Result
    from simulation_interfaces.srv import ResetSimulation

    client = twin.observer.node.create_client(ResetSimulation, "/sim_control/reset_simulation")
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError("/sim_control/reset_simulation did not appear")
        future = client.call_async(ResetSimulation.Request())
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise AssertionError("no reply from /sim_control/reset_simulation")
            time.sleep(0.01)
        result = future.result().result
        if result.result != Result.RESULT_OK:
            raise AssertionError(f"reset refused: {result.error_message}")
    finally:
        twin.observer.node.destroy_client(client)


def restart_late(workdir: Path, victim_name: str, after: int, reset_at: int | tuple[int, ...] | None = None,
                 change: tuple[int, str, float] | None = None) -> LateRestart:
    """SIGKILL one node of a three-process twin (no recorder) once ``after`` wheel steps are out
    (far past the lockstep history, ``topics.DEPTH``), start it again, and compare every wheel
    step seen with the uninterrupted in-process run, bit for bit. ``reset_at`` (one k or several): first pause at
    that wheel step of the segment in progress, reset the twin (ResetSimulation) and play on, for
    each in turn: ``after`` and the comparison are then the last segment's (a fresh run from the
    start state). ``change`` (k, name, value): at wheel step
    k, set the victim's parameter ``name`` (the comparison run applies it where the victim's log
    says it applies)."""
    import re

    from lce_car_ros.core.schema import Node
    from lce_car_ros.nodes import topics
    from test.faults.twin_procs import ProcessTwin

    victim = Node(victim_name)
    out = LateRestart(victim_name, after)
    keeper = StepKeeper()
    twin = ProcessTwin(workdir, record=False, observer=keeper)
    try:
        twin.run()
        for at in (reset_at,) if isinstance(reset_at, int) else reset_at or ():
            _wait_segment_k(keeper, at, 300.0)
            assert twin.set_parameter(Node.VEHICLE_ODOMETRY, "paused", True).successful
            time.sleep(0.5)  # the exchanges in flight settle; every wheel step of the segment arrives
            keeper.new_segment()
            _reset(twin)
            assert twin.set_parameter(Node.VEHICLE_ODOMETRY, "paused", False).successful
        if change is not None:
            _wait_segment_k(keeper, change[0], 300.0)
            result = twin.set_parameter(victim, change[1], change[2])
            assert result.successful, result.reason
        started = time.monotonic()
        _wait_segment_k(keeper, after, 600.0)
        out.run_s = time.monotonic() - started
        twin.kill(victim)
        out.k_at_kill = keeper.max_k_now()
        time.sleep(1.0)
        out.k_after_stall = keeper.max_k_now()
        keeper.mark()
        twin.start(victim, paused=False)
        try:
            _wait_segment_k(keeper, out.k_after_stall + 500, 60.0)
        except AssertionError as exc:
            out.problems.append(f"no resume: {exc}")
        out.k_after_restart = keeper.max_k_now()
    finally:
        twin.close()
    hits = re.findall(r"restored from the snapshot of exchange (\d+)", twin.log(victim))
    out.restored_lines = len(hits)
    out.restored_from = int(hits[0]) if hits else None
    with keeper._lock:
        data = dict(keeper.data)
    out.missing = [k for k in range(out.k_after_restart + 1) if k not in data]
    # the restarted node redoes at most the exchanges since its snapshot: anything older it sent
    # (a wheel step 0 of its fresh life, say) went out before it had read its snapshot
    oldest = out.k_after_stall - topics.SNAPSHOT_EVERY - 2
    out.rewinds = sorted({k for k in keeper.since_mark or [] if k < oldest})
    changes = []
    if change is not None:
        applies = re.findall(r"accepted .*: applies from exchange (\d+)", twin.log(victim, 1))
        changes = [(int(applies[0]), {change[1]: change[2]})] if applies else []
        if not applies:
            out.problems.append("the victim did not log the change")
    out.unequal = segment_unequal(data, changes)
    return out


def segment_unequal(data: dict[int, bytes], changes: Any = ()) -> list[int]:
    """The k of the wheel steps in ``data`` (k -> the array's bytes, one segment) whose physical
    fields are not bit-equal to the uninterrupted in-process run from the start state (``CoupledRun``
    at Δ = 0.05 with ``changes``)."""
    import struct

    from lce_car_ros.core.coupling import CoupledRun, physical_fields
    from lce_car_ros.core.schema import Parameters

    run = CoupledRun(Parameters(), exchange_dt=0.05, changes=changes)
    run.run(max(data))

    def bits(values: tuple[float, ...]) -> bytes:
        f = physical_fields(values)
        return struct.pack(f"<{len(f)}d", *f)

    return [k for k, raw in sorted(data.items())
            if bits(struct.unpack(f"<{len(raw) // 8}d", raw)) != bits(run.wheel_steps[k].data)]


GONE_WITHIN_S = 15.0  # the package's lease is 3 s, Fast DDS's default 20 s (nodes/_dds.py)
STATUS_LINE = re.compile(r"t =\s+([0-9.]+) τ")


@dataclass
class ObserverKill:
    """A standalone recorder SIGKILLed beside a paced composed ``sim`` (``--rtf 5``)."""

    present_before: bool = False  # the recorder's node was in the DDS graph before the kill
    gone_after_s: float | None = None  # wall s from the kill until it left the graph (None: not in GONE_WITHIN_S)
    lines_before: int = 0  # status lines read before the kill
    lines_after: int = 0  # status lines read in the 9 s after it
    tau_at_kill: float = math.nan  # sim time of the last status line before the kill
    tau_after: float = math.nan  # sim time of the last status line in the 9 s after it
    rate_before: float = math.nan  # τ per wall s over the status lines before the kill
    rate_after: float = math.nan  # τ per wall s from the last line before the kill to the last after it
    exit_code: int | None = None
    stop_s: float = math.nan  # wall s from SIGINT to the sim's exit
    interrupted: bool = False  # the summary says the run was interrupted


def _status_times(proc: subprocess.Popen[str], until: float, lines: int = 1000) -> list[tuple[float, float]]:
    """(wall s, sim τ) of the status lines read until wall time ``until`` (at most ``lines``)."""
    assert proc.stderr is not None
    out: list[tuple[float, float]] = []
    while time.monotonic() < until and len(out) < lines:
        line = proc.stderr.readline()
        if not line:
            break
        m = STATUS_LINE.search(line)
        if m:
            out.append((time.monotonic(), float(m.group(1))))
    return out


def kill_observer(workdir: Path) -> ObserverKill:
    """SIGKILL a standalone recorder while a paced composed ``sim --rtf 5 --no-record`` runs; the
    status lines' sim time before and after, and when the recorder's node left the graph."""
    import rclpy
    from rclpy.node import Node

    from lce_car_ros.nodes.topics import RECORDER_NODE
    from test.faults.helpers import child_env

    def present(node: Node) -> bool:
        return any(name == RECORDER_NODE for name, _ns in node.get_node_names_and_namespaces())

    out = ObserverKill()
    context = rclpy.Context()
    rclpy.init(context=context)
    graph = Node("observer_kill_graph", context=context)
    recorder = subprocess.Popen([sys.executable, "-m", "lce_car_ros.nodes.recorder", "--ros-args", "-p",
                                 f"bag:={workdir / 'bag'}"], env=child_env(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    sim: subprocess.Popen[str] | None = None
    try:
        until = time.monotonic() + GONE_WITHIN_S
        while not present(graph) and time.monotonic() < until:
            time.sleep(0.1)
        out.present_before = present(graph)
        sim = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--rtf", "5",
                                "--no-record"], cwd=workdir, env=child_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        before = _status_times(sim, time.monotonic() + 60, lines=1)  # running
        before += _status_times(sim, time.monotonic() + 4.5)  # two more lines, the recorder matched
        recorder.kill()
        killed_at = time.monotonic()
        recorder.wait()
        watch_until = killed_at + GONE_WITHIN_S

        def watch() -> None:
            while time.monotonic() < watch_until:
                if not present(graph):
                    out.gone_after_s = time.monotonic() - killed_at
                    return
                time.sleep(0.1)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        after = _status_times(sim, time.monotonic() + 9.0)
        t0 = time.monotonic()
        sim.send_signal(signal.SIGINT)
        stdout, _err = sim.communicate(timeout=30)
        out.stop_s = time.monotonic() - t0
        out.exit_code = sim.returncode
        out.interrupted = "interrupted" in stdout
        watcher.join(timeout=max(0.0, watch_until - time.monotonic()) + 1.0)
    finally:
        for p in (recorder, sim):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        graph.destroy_node()
        rclpy.shutdown(context=context)
    out.lines_before, out.lines_after = len(before), len(after)
    if before:
        out.tau_at_kill = before[-1][1]
    if len(before) >= 2:
        out.rate_before = (before[-1][1] - before[0][1]) / (before[-1][0] - before[0][0])
    if before and after:
        out.tau_after = after[-1][1]
        out.rate_after = (after[-1][1] - before[-1][1]) / (after[-1][0] - before[-1][0])
    return out
