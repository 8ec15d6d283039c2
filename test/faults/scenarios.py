"""Fault scenarios shared by the tests (test/faults) and benchmarks/faults_report.py.

Each returns an :class:`Outcome`: what was published before the fault (an observer's view),
what the bag holds (after ``lce-car bag repair`` where it needed one), what was lost and
whether the recovered bag validates. Nothing here asserts; callers judge.
"""

from __future__ import annotations

import os
import random
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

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
        out.validated = validate(load_run(readable)).passed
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
        killed_at = time.monotonic()
        out.exit_code = kill(twin.recorder, sig)
        twin.observer.wait_for_k(twin.observer.max_k() + 5)  # the twin runs on without its recorder
    finally:
        twin.close()
    return _judge(out, twin.bag, workdir, twin.observer, killed_at)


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
        with twin.observer._lock:
            diags = list(twin.observer.diagnostics)
        for n in survivors:
            hits = [at - killed_at for at, s in diags if s.name == STATUS_NAME and s.hardware_id == n.value
                    and s.level == b"\x02" and victim.value in s.message and at >= killed_at]
            if hits:
                out.detected_s[n.value] = min(hits)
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
        out.validated = validate(load_run(twin.bag)).passed
    except Exception as exc:
        out.problems.append(f"{type(exc).__name__}: {exc}")
    return out
