"""Shared pieces of the fault suite: exact message counts of a run, process memory and
sockets from /proc, a recording twin as a child process (``run_twin``, or ``lce-car sim
--processes`` with its node children), and bag checks (no ROS import)."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# Topics published once per exchange k = 0..N (docs/twin.md, "Topics").
PER_EXCHANGE = (
    "/clock", "/joint_states", "/odom", "/lce_car/wheel_step", "/lce_car/illumination_schedule",
    "/lce_car/illumination", "/lce_car/torque_law", "/lce_car/wrench", "/lce_car/torques",
    "/lce_car/ball_displacement", "/lce_car/rope_length", "/lce_car/rope_tension",
)
TEMPERATURE = "/lce_car/rope_temperature"
DIAGNOSTICS = "/diagnostics"
CHANGES = "/lce_car/parameter_changes"
WHEEL_STEP = "/lce_car/wheel_step"


def expected_counts(exchanges: int, tubes: int = 2, exchange_dt: float = 0.05, changes: int = 0) -> dict[str, int]:
    """Exact message count per topic of a complete run of ``exchanges`` exchanges (k = 0..N).

    /diagnostics: every k with k mod round(1/Δ) == 0, plus the final k if not already one;
    /lce_car/parameter_changes: the three start records plus ``changes`` accepted changes."""
    n = exchanges
    every = max(1, round(1.0 / exchange_dt))
    counts = dict.fromkeys(PER_EXCHANGE, n + 1)
    counts[TEMPERATURE] = tubes * (n + 1)
    counts[DIAGNOSTICS] = n // every + 1 + (1 if n % every else 0)
    counts[CHANGES] = 3 + changes
    return counts


def counts_for_steps(k_max: int, tubes: int = 2, exchange_dt: float = 0.05) -> dict[str, int]:
    """Counts of a run cut after exchange ``k_max`` (no final diagnostics), wheel steps 0..k_max."""
    every = max(1, round(1.0 / exchange_dt))
    counts = dict.fromkeys(PER_EXCHANGE, k_max + 1)
    counts[TEMPERATURE] = tubes * (k_max + 1)
    counts[DIAGNOSTICS] = k_max // every + 1
    counts[CHANGES] = 3
    return counts


# ----------------------------------------------------------------------------- /proc
def descendants(pid: int) -> list[int]:
    """``pid`` and every live descendant (from /proc/<pid>/task/*/children)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in Path(f"/proc/{p}/task").iterdir():
                text = (task / "children").read_text()
                todo += [int(c) for c in text.split()]
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return out


def rss_kib(pid: int) -> int | None:
    """VmRSS of ``pid`` in KiB from /proc/<pid>/status, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    m = re.search(r"^VmRSS:\s+(\d+) kB", text, re.MULTILINE)
    return int(m.group(1)) if m else None


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except (FileNotFoundError, ProcessLookupError):
        return ""


def tx_packets() -> dict[str, int]:
    """Transmitted packets per non-loopback interface (/proc/net/dev)."""
    counters = {}
    for line in Path("/proc/net/dev").read_text().splitlines()[2:]:
        name, _, rest = line.partition(":")
        if name.strip() != "lo":
            counters[name.strip()] = int(rest.split()[9])
    return counters


@dataclass(frozen=True)
class Socket:
    proto: str  # tcp, tcp6, udp, udp6
    local: str  # address as text
    port: int
    state: int  # TCP state code (0x0A = LISTEN); UDP 0x07 = unconnected
    inode: int


def _hex_address(text: str) -> tuple[str, int]:
    addr, port = text.split(":")
    raw = bytes.fromhex(addr)
    if len(raw) == 4:
        host = ".".join(str(b) for b in raw[::-1])
    else:  # IPv6: four little-endian 32-bit words
        words = [raw[i:i + 4][::-1] for i in range(0, 16, 4)]
        host = ":".join(b"".join(words)[i:i + 2].hex() for i in range(0, 16, 2))
    return host, int(port, 16)


def sockets_of(pids: Iterable[int]) -> list[Socket]:
    """Every TCP/UDP socket (IPv4 and IPv6) whose inode is held open by one of ``pids``."""
    inodes: set[int] = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith("socket:["):
                    inodes.add(int(target[8:-1]))
        except (FileNotFoundError, ProcessLookupError):
            continue
    found = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            lines = Path(f"/proc/net/{proto}").read_text().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            f = line.split()
            inode = int(f[9])
            if inode in inodes:
                host, port = _hex_address(f[1])
                found.append(Socket(proto, host, port, int(f[3], 16), inode))
    return found


# ----------------------------------------------------------------------------- the twin as a child
TWIN_CHILD = """
import sys
from pathlib import Path
from lce_car_ros.core.schema import Parameters
from lce_car_ros.nodes import sim
bag = Path(sys.argv[1]) if sys.argv[1] != '-' else None
result = sim.run_twin(sim.SimConfig(parameters=Parameters(), duration=float(sys.argv[2]), bag=bag, quiet=True,
                                   processes=sys.argv[3] == 'processes', rtf=float(sys.argv[4])))
print('exchanges', result.exchanges, 'interrupted', result.interrupted, flush=True)
"""


def child_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.update(extra or {})
    return env


def start_twin(bag: Path | None, duration: float, mode: str = "composed", rtf: float = 0.0,
               stdout: int | None = subprocess.PIPE) -> subprocess.Popen[bytes]:
    """``run_twin`` (recording into ``bag`` unless None) in a child process, in its own session."""
    return subprocess.Popen([sys.executable, "-c", TWIN_CHILD, str(bag) if bag else "-", str(duration), mode,
                             repr(rtf)],
                            cwd=REPO, env=child_env(), stdout=stdout, stderr=subprocess.PIPE,
                            start_new_session=True)


@contextlib.contextmanager
def processes_sim(workdir: Path, bag: Path, *args: str, first_line_s: float = 90.0
                  ) -> Iterator[tuple[subprocess.Popen[str], list[str]]]:
    """``lce-car sim --processes --bag BAG --json ARGS`` (text pipes) running in ``workdir``,
    yielded with the stderr lines read up to its first status line (it is then running: its node
    children are up and the lockstep has begun); killed on the way out if it still runs."""
    sim = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--processes", "--bag", str(bag),
                            "--json", *args], cwd=workdir, env=child_env(), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    try:
        assert sim.stderr is not None
        deadline = time.monotonic() + first_line_s
        while time.monotonic() < deadline:
            line = sim.stderr.readline()
            lines.append(line)
            if not line or "v̄ so far" in line:
                break
        assert sim.poll() is None, "".join(lines[-5:])
        yield sim, lines
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()


def node_child(parent: int, name: str) -> int:
    """The pid of the descendant of ``parent`` whose command line names ``name`` (a node module)."""
    for pid in descendants(parent):
        try:
            if name.encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                return pid
        except FileNotFoundError:
            continue
    raise AssertionError(f"no {name} child of {parent}")


def validate_cli(bag: Path, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """``lce-car validate BAG`` in a child process (stdout, stderr as text)."""
    return subprocess.run([sys.executable, "-m", "lce_car_ros.cli.main", "validate", str(bag)], env=child_env(),
                          capture_output=True, text=True, timeout=timeout, check=False)


def wait_for_steps(mcap: Path, at_least: int, child: subprocess.Popen[bytes] | None = None,
                   timeout: float = 90.0) -> int:
    """Wait until ``mcap`` holds ``at_least`` wheel steps in complete chunks; the count found."""
    from lce_car_ros.bag.reader import scan

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if child is not None and child.poll() is not None:
            raise AssertionError(f"the twin exited early (rc={child.returncode})")
        if mcap.exists():
            n = scan(mcap).topic_counts().get(WHEEL_STEP, 0)
            if n >= at_least:
                return n
        time.sleep(0.1)
    raise AssertionError(f"fewer than {at_least} wheel steps on disk after {timeout} s")


def kill(child: subprocess.Popen[bytes], sig: signal.Signals, timeout: float = 60.0) -> int:
    child.send_signal(sig)
    try:
        return child.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.wait()
        raise AssertionError(f"the twin did not exit within {timeout} s of {sig.name}") from None


# ----------------------------------------------------------------------------- bag checks
def exchanges_by_topic(bag_dir: Path, exchange_dt_s: float = 0.005) -> dict[str, list[int]]:
    """Exchange index k of every message per topic (from its log time = its sim time t_k)."""
    from lce_car_ros.bag.reader import read_bag

    out: dict[str, list[int]] = {}
    for m in read_bag(bag_dir).messages:
        out.setdefault(m.topic, []).append(round(m.log_time / (exchange_dt_s * 1e9)))
    return out


def gaps(ks_by_topic: Mapping[str, list[int]]) -> list[str]:
    """Per-exchange topics whose messages are not exactly k = 0..K, each once (twice per k for
    the two tubes' temperatures): a message lost in the middle, or a duplicate."""
    problems = []
    for topic in PER_EXCHANGE:
        ks = sorted(ks_by_topic.get(topic, []))
        if ks != list(range(len(ks))):
            problems.append(f"{topic}: {len(ks)} messages but not k = 0..{len(ks) - 1}")
    temps = sorted(ks_by_topic.get(TEMPERATURE, []))
    whole = sorted(list(range((len(temps) + 1) // 2)) * 2)
    # a cut (SIGKILL, then repair) may fall between the two tubes' messages of the last exchange
    if temps not in (whole, whole[:-1]):
        problems.append(f"{TEMPERATURE}: not two messages for each k = 0..K (the last k may have one)")
    return problems


def last_k(ks_by_topic: Mapping[str, list[int]], topic: str = WHEEL_STEP) -> int:
    return max(ks_by_topic.get(topic, [-1]))
