"""The fuzz harness (issue 11): hostile CLI arguments, params files, bag bytes and bag payloads.

Every case is made from its own generator, ``random.Random(f"{seed}:{kind}:{index}")``, so one
failing case replays alone (``benchmarks/fuzz.py --seed S --replay KIND:INDEX``). A case
passes when the command ends with exit status 0, 1 or 2, prints no traceback, takes at most
:data:`TIME_LIMIT_S` and raises the process's resident memory by at most :data:`MEMORY_LIMIT_MB`.

CLI cases run in-process through :func:`lce_car_ros.cli.main.main` (stdout strict UTF-8 as on
a terminal, stderr with backslash escapes as Python's own); :func:`run_subprocess` runs the
same argv as a real ``lce-car`` process. In-process, memory is the peak of the RSS sampled
every 5 ms; in a subprocess, the child's own peak (:func:`run_subprocess`). In-process times are taken after one
warm-up run of ``simulate`` and ``validate`` (:func:`_warm_up`: numba's first compile).
Inputs that are valid but long by design (``critical``, ``sweep``, ``reproduce``, a
``simulate`` of more than a few τ, the DDS twin) are not generated: :data:`CLI_TEMPLATES`
lists what is.

Paths the cases write stay inside the work directory: generated text never starts with ``/``
or ``~`` and never holds ``..``, and the commands run with the work directory's innermost
folder as their current directory.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import random
import resource
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lce_car_ros.bag.cdr import float64_array
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.core.schema import SCHEMA
from test.bag.twin_bag import write_twin_bag
from test.fuzz.bags import array_cdr, rewrite

TIME_LIMIT_S = 10.0
# Params files go through the CLI's own --config/--set resolution and run_guarded, not a whole
# `simulate`: its attractor search takes up to ~25 s on some valid parameter sets
# (wheel_radius 64), which is a cost of valid input, not of the file.
PARAMS_CHECK = "@params"
_PARAMS_SCRIPT = (
    "import sys, argparse; from lce_car_ros.cli._common import add_parameter_options, parameters_from, run_guarded, "
    "OneLineParser; p = OneLineParser(prog='lce-car'); add_parameter_options(p); "
    "sys.exit(run_guarded(lambda: (parameters_from(p.parse_args(['--config', *sys.argv[1:]])), 0)[1]))"
)
MEMORY_LIMIT_MB = 500.0
KINDS = ("cli", "params", "bag_bytes", "payload")
REPO = Path(__file__).resolve().parents[2]

HOSTILE_NUMBERS = (
    "", " ", "-", "--", "+", ".", "e", "-inf", "inf", "+inf", "nan", "-nan", "NaN", "Infinity", "1e309", "-1e309",
    "1e-320", "4.9e-324", "1e-300", "1e300", "-0", "0", "-1", "1_0", "１０", "٣", "0x10", "0o7", "0b1", "1:30",
    " 10", "10 ", "1e", "1.5.2", "9" * 400, "1" + "0" * 5000, "-" + "9" * 70, "2**64", "1e1000000", "\udcff",
    "0.0", "1", "2", "64", "65", "100000", "3.0", "true", "null", "~", "[]", "{}", "!!int 1",
)
HOSTILE_TEXT = (
    "", " ", "x" * 5000, "bad node!", "é", "\udcff", "\u202e", "a\tb", "a\nb", "\\", "'", '"', "%s", "{}", "${HOME}",
    "-h", "--help", "--version", "-x", "--nosuch", "=", "a=b=c", "gravity=", "=1", "gravity==1",
)
CLI_TEMPLATES: tuple[tuple[str, ...], ...] = (
    ("simulate", "--t-end", "{small}", "--json"),
    ("simulate", "--t-end", "{small}", "--dt", "{step}", "--sample-dt", "{step}"),
    ("simulate", "--t-end", "{small}", "--set", "{assign}", "--json"),
    ("simulate", "--t-end", "{small}", "--method", "{text}", "--csv", "{out}"),
    ("simulate", "--t-end", "{tnum}"),
    ("simulate", "--dt", "{step}", "--t-end", "1"),
    ("simulate", "--config", "{file}", "--t-end", "{small}"),
    ("schema", "{schema_flag}"),
    ("bag", "info", "{bag}"),
    ("bag", "info", "{bag}", "--json"),
    ("bag", "repair", "{bag}", "--out", "{out}"),
    ("analyze", "{bag}", "--json"),
    ("analyze", "{bag}", "--csv", "{out}"),
    ("validate", "{bag}"),
    ("validate", "{bag}", "--json"),
    ("validate", "{bag}", "--reference", "{file}"),
    ("param", "{action}", "{text}"),
    ("param", "set", "{text}", "{text}", "{num}"),
    ("param", "list", "{text}", "--timeout", "{num}"),
    ("{text}",),
    ("{text}", "{text}"),
)


@dataclass(frozen=True)
class Outcome:
    """How one case ended."""

    kind: str
    index: int
    argv: tuple[str, ...]
    code: int | None  # None: raised out of main, or killed
    seconds: float
    peak_mb: float
    problem: str  # "" when the case passed

    @property
    def passed(self) -> bool:
        return not self.problem


@dataclass(frozen=True)
class Corpus:
    """The valid inputs that cases mutate, made once per work directory."""

    root: Path  # holds everything; cases write below root / "cwd"
    twin_bag: Path
    params_text: str
    wheel_arrays: tuple[tuple[float, ...], ...]
    law_arrays: tuple[tuple[float, ...], ...]

    @classmethod
    def make(cls, root: Path) -> Corpus:
        root.mkdir(parents=True, exist_ok=True)
        bag = root / "corpus" / "twin"
        if not bag.exists():
            write_twin_bag(bag, exchanges=40)
        _warm_up(bag)
        loaded = read_bag(bag)
        arrays = {t: tuple(tuple(float(v) for v in float64_array(m.data)) for m in loaded.by_topic(t))  # type: ignore[union-attr]
                  for t in ("/lce_car/wheel_step", "/lce_car/torque_law")}
        return cls(root, bag, (REPO / "config" / "default.yaml").read_text(),
                   arrays["/lce_car/wheel_step"], arrays["/lce_car/torque_law"])


def _warm_up(bag: Path) -> None:
    """Run the slow-to-start commands once, so that a case's time limit measures its input and
    not numba's first compile or load of the RK4 and reference kernels."""
    from lce_car_ros.cli.main import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        for argv in (["simulate", "--t-end", "0.01", "--json"], ["validate", str(bag), "--json"]):
            main(argv)


def case_rng(seed: int, kind: str, index: int) -> random.Random:
    return random.Random(f"{seed}:{kind}:{index}")


def _safe(text: str) -> str:
    """Generated text, made unable to name a path outside the work directory."""
    text = text.replace("..", "__").lstrip("/~")
    return text.replace("\x00", "")


def _random_text(rng: random.Random) -> str:
    alphabet = "abcxyz_019-=./ :,é\u00a0\udcff"
    return _safe("".join(rng.choice(alphabet) for _ in range(rng.randint(0, 12))))


def _number(rng: random.Random) -> str:
    roll = rng.random()
    if roll < 0.55:
        return rng.choice(HOSTILE_NUMBERS)
    if roll < 0.8:
        return repr(rng.choice((-1, 1)) * 10 ** rng.uniform(-12, 12))
    return str(rng.randint(-(2**70), 2**70))


def _bounded(text: str, high: float) -> bool:
    """False for a number in (``high``, 1e7]: valid as an end time, but long by design."""
    try:
        value = float(text)
    except ValueError:
        return True
    return not high < value <= 1e7


def _end_time(rng: random.Random) -> str:
    return rng.choice([n for n in HOSTILE_NUMBERS if _bounded(n, 2.0)])


def _step(rng: random.Random) -> str:
    """A dt for a 1 τ run: hostile, or at least 1e-7 (a valid 1e-12 would be 1e12 steps, long by design)."""
    while True:
        text = _number(rng)
        try:
            value = float(text)
        except ValueError:
            return text
        if not 1e-16 < value < 1e-7:
            return text


def _small(rng: random.Random) -> str:
    return rng.choice(("0.5", "1", "2", "1e-3", "0.01", _end_time(rng)))


# ---------------------------------------------------------------------------------- case makers
class Cases:
    """Make the argv of case ``index`` of each kind, writing any files it needs under ``work``."""

    def __init__(self, corpus: Corpus, seed: int) -> None:
        self.corpus = corpus
        self.seed = seed

    def workdir(self, kind: str, index: int) -> Path:
        """A fresh folder for one case; three levels deep, so that ``../..`` stays inside root."""
        path = self.corpus.root / "cwd" / f"{kind}{index}" / "a" / "b"
        if path.exists():
            shutil.rmtree(path.parent.parent)
        path.mkdir(parents=True)
        return path

    def make(self, kind: str, index: int) -> tuple[tuple[str, ...], Path]:
        rng = case_rng(self.seed, kind, index)
        work = self.workdir(kind, index)
        maker: dict[str, Callable[[random.Random, Path], tuple[str, ...]]] = {
            "cli": self._cli, "params": self._params, "bag_bytes": self._bag_bytes, "payload": self._payload,
        }
        return maker[kind](rng, work), work

    # ---- cli
    def _cli(self, rng: random.Random, work: Path) -> tuple[str, ...]:
        template = list(rng.choice(CLI_TEMPLATES))
        fill: dict[str, Callable[[], str]] = {
            "{small}": lambda: _small(rng),
            "{num}": lambda: _number(rng),
            "{tnum}": lambda: _end_time(rng),
            "{step}": lambda: _step(rng),
            "{text}": lambda: rng.choice((*HOSTILE_TEXT, _random_text(rng), rng.choice(HOSTILE_NUMBERS))),
            "{assign}": lambda: f"{rng.choice([s.name for s in SCHEMA] + list(HOSTILE_TEXT[:6]))}={_number(rng)}",
            "{out}": lambda: rng.choice(("out.csv", "plots", "sub/dir/x", "exists", "file/under", "x" * 300,
                                         "d/" * 2100 + "x", _random_text(rng) or "o")),
            "{file}": lambda: rng.choice(("nosuch.yaml", ".", "exists", "/dev/null", "params.yaml", "y" * 300,
                                          "deep.json", "big.json")),
            "{bag}": lambda: rng.choice((str(self.corpus.twin_bag), ".", "nosuch", "exists", "/dev/null", "b" * 300)),
            "{schema_flag}": lambda: rng.choice(("--yaml", "--json", "", "--nosuch")),
            "{action}": lambda: rng.choice(("list", "get", "set", "describe", "nosuch", "")),
        }
        (work / "exists").write_text("already here\n")
        (work / "file").write_text("a file, not a directory\n")
        (work / "params.yaml").write_text(self.corpus.params_text)
        (work / "deep.json").write_text("[" * 100_000)
        (work / "big.json").write_text('{"format": ' + "9" * 100_000 + "}")
        argv = [fill[t]() if t in fill else t for t in template]
        for _ in range(rng.choice((0, 0, 0, 1, 2))):  # a few structural mutations
            op = rng.randrange(4)
            if op == 0 and argv:
                del argv[rng.randrange(len(argv))]
            elif op == 1 and argv:
                argv.insert(rng.randrange(len(argv) + 1), argv[rng.randrange(len(argv))])
            elif op == 2:
                argv.insert(rng.randrange(len(argv) + 1), rng.choice(HOSTILE_TEXT))
            else:
                argv.append(rng.choice(("--json", "--set", "--ros-args", "--", "-p", "x:=1")))
        return tuple(argv)

    # ---- params files
    def _params(self, rng: random.Random, work: Path) -> tuple[str, ...]:
        text = self.corpus.params_text
        lines = text.splitlines()
        value_lines = [i for i, line in enumerate(lines) if ":" in line and not line.lstrip().startswith("#")][2:]
        for _ in range(rng.randint(1, 3)):
            op = rng.randrange(9)
            i = rng.choice(value_lines)
            key = lines[i].split(":")[0]
            if op <= 2:
                lines[i] = f"{key}: {rng.choice(HOSTILE_NUMBERS)}"
            elif op == 3:
                lines[i] = f"{key}: " + "[" * rng.randint(10, 5000) + "1" + "]" * rng.randint(0, 5000)
            elif op == 4:
                n = rng.randint(2, 9)
                bomb = [f"    a0: &a0 [{', '.join(['x'] * n)}]"]
                bomb += [f"    a{j}: &a{j} [{', '.join([f'*a{j - 1}'] * n)}]" for j in range(1, rng.randint(2, 9))]
                lines[i:i] = bomb
                lines.insert(i + len(bomb), f"{key}: *a0")
            elif op == 5:
                lines.insert(i, lines[i])  # a duplicate key
            elif op == 6:
                lines[i] = f"{key}: {rng.choice(('!!python/object/apply:os.system [id]', '!!binary AAAA', '!!set {a}', '!!timestamp 2001-12-14', '!!float x', '!!int ' + '9' * 5000, '&x 1', '*x', '|', '>'))}"  # noqa: E501
            elif op == 7:
                lines[i] = lines[i][: rng.randint(0, len(lines[i]))]
            else:
                lines.insert(i, rng.choice(("    unknown_name: 1", "  other: 1", "weird", "\t", "- 1", "---", "...")))
        raw = ("\n".join(lines) + "\n").encode("utf-8", "surrogateescape")
        if rng.random() < 0.1:
            raw = bytearray(raw)
            for _ in range(rng.randint(1, 5)):
                raw[rng.randrange(len(raw))] = rng.randrange(256)
            raw = bytes(raw)
        (work / "p.yaml").write_bytes(raw)
        return (PARAMS_CHECK, "p.yaml", *(("--set", f"gravity={_number(rng)}") if rng.random() < 0.2 else ()))

    # ---- bag bytes
    def _bag_bytes(self, rng: random.Random, work: Path) -> tuple[str, ...]:
        bag = work / "bag"
        shutil.copytree(self.corpus.twin_bag, bag)
        (mcap,) = bag.glob("*.mcap")
        if rng.random() < 0.7:
            data = bytearray(mcap.read_bytes())
            for _ in range(rng.randint(1, 4)):
                op = rng.randrange(5)
                at = rng.randrange(len(data))
                if op == 0:
                    data[at] ^= 1 << rng.randrange(8)
                elif op == 1:
                    del data[at:]
                    if not data:
                        break
                elif op == 2:  # a length or count field made huge
                    data[at:at + 8] = struct.pack("<Q", rng.choice((2**63, 2**40, 2**32 - 1, 0, len(data) * 2)))
                elif op == 3:
                    data[at:at] = data[rng.randrange(len(data)):][: rng.randint(1, 64)]
                else:
                    data[at:at + 16] = bytes(16)
            mcap.write_bytes(bytes(data))
        else:
            meta = bag / "metadata.yaml"
            text = meta.read_text()
            choice = rng.randrange(6)
            if choice == 0:
                text = text.replace("version: 9", f"version: {rng.choice(HOSTILE_NUMBERS)}")
            elif choice == 1:
                text = text.replace(f"- {mcap.name}", f"- '{rng.choice(('../../twin/x.mcap', 'nosuch.mcap', '', mcap.name + '/'))}'")  # noqa: E501
            elif choice == 2:
                text = text.replace("storage_identifier: mcap", f"storage_identifier: {rng.choice(HOSTILE_TEXT[:5])}")
            elif choice == 3:
                text = "a: &a [x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n" + text
            elif choice == 4:
                text = text[: rng.randrange(len(text))]
            else:
                text = text.replace("message_count:", f"message_count: {rng.choice(HOSTILE_NUMBERS)} #", 1)
            meta.write_text(text, errors="surrogateescape")
        return rng.choice((("bag", "info", "bag"), ("analyze", "bag", "--json"), ("validate", "bag", "--json"),
                              ("bag", "repair", "bag", "--out", "rep")))

    # ---- payloads
    def _payload(self, rng: random.Random, work: Path) -> tuple[str, ...]:
        topic = rng.choice(("/lce_car/wheel_step", "/lce_car/torque_law", "/lce_car/torques",
                            "/lce_car/parameter_changes", "/lce_car/rope_length"))
        arrays = self.corpus.wheel_arrays if topic == "/lce_car/wheel_step" else self.corpus.law_arrays
        index = rng.randrange(len(arrays))
        values = list(arrays[index])
        for _ in range(rng.randint(1, 3)):
            op = rng.randrange(4)
            if op == 0 and values:
                values[rng.randrange(len(values))] = rng.choice(
                    (math.nan, math.inf, -math.inf, -1.0, 0.0, 1e15, 1e9, 1e12, 2.0**53, 1e308, 5e-324, 0.5, 64.0))
            elif op == 1:
                values = values[: rng.randrange(len(values) + 1)]
            elif op == 2:
                values += [rng.uniform(-10, 10) for _ in range(rng.randint(1, 40))]
            elif values:
                values[rng.choice((0, 5, 6, 7, 15) if len(values) > 15 else (0,))] = rng.choice((1e9, 1e12, -3.0, 0.0))

        def transform(t: str, i: int, data: bytes) -> bytes | None:
            if (t, i) != (topic, index):
                return data
            if t == "/lce_car/parameter_changes":  # flip bytes of a valid CDR record: any decode outcome
                flipped = bytearray(data)
                for _ in range(rng.randint(1, 4)):
                    flipped[rng.randrange(4, len(flipped))] = rng.randrange(256)
                return bytes(flipped)
            return array_cdr(values) if rng.random() < 0.95 else None

        rewrite(self.corpus.twin_bag, work / "bag", transform)
        return rng.choice((("analyze", "bag", "--json"), ("validate", "bag", "--json"), ("analyze", "bag")))


# ------------------------------------------------------------------------------------- runners
def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


class _Sampler:
    """Peak RSS of this process while a case runs, sampled every 5 ms."""

    def __init__(self) -> None:
        self.base = _rss_mb()
        self.peak = self.base
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, _rss_mb())

    def __enter__(self) -> _Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_mb())


class _CaseTimeout(BaseException):
    pass


@contextlib.contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    def expire(_signum: int, _frame: Any) -> None:
        raise _CaseTimeout

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _problem(code: int | None, seconds: float, peak: float, stderr: str) -> str:
    if code not in (0, 1, 2):
        return f"exit status {code}"
    if "Traceback (most recent call last)" in stderr:
        return "traceback on stderr"
    if seconds > TIME_LIMIT_S:
        return f"took {seconds:.1f} s"
    if peak > MEMORY_LIMIT_MB:
        return f"memory grew by {peak:.0f} MB"
    return ""


def run_in_process(kind: str, index: int, argv: Sequence[str], cwd: Path) -> Outcome:
    """Run ``lce-car ARGV`` through ``main`` in this process (main thread: the limit uses SIGALRM)."""
    from lce_car_ros.cli._common import OneLineParser, add_parameter_options, parameters_from, run_guarded
    from lce_car_ros.cli.main import main

    def params_check(rest: list[str]) -> int:
        parser = OneLineParser(prog="lce-car")
        add_parameter_options(parser)
        return run_guarded(lambda: (parameters_from(parser.parse_args(["--config", *rest])), 0)[1])

    out = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", errors="strict")
    err = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", errors="backslashreplace")
    code: int | None
    raised = ""
    old_cwd = Path.cwd()
    started = time.perf_counter()
    with _Sampler() as sampler:
        try:
            os.chdir(cwd)
            with _alarm(TIME_LIMIT_S + 5.0), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = params_check(list(argv[1:])) if tuple(argv[:1]) == (PARAMS_CHECK,) else main(list(argv))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        except _CaseTimeout:
            code, raised = None, f"still running after {TIME_LIMIT_S + 5.0:g} s"
        except BaseException:
            code, raised = None, traceback.format_exc(limit=-3).strip().splitlines()[-1]
        finally:
            os.chdir(old_cwd)
    seconds = time.perf_counter() - started
    err.flush()
    stderr = err.buffer.getvalue().decode("utf-8", "replace")  # type: ignore[attr-defined]
    problem = raised or _problem(code, seconds, sampler.peak - sampler.base, stderr)
    if problem and stderr.strip():
        problem += f"; stderr: {stderr.strip().splitlines()[-1][:200]}"
    return Outcome(kind, index, tuple(argv), code, seconds, sampler.peak - sampler.base, problem)


def run_subprocess(kind: str, index: int, argv: Sequence[str], cwd: Path, env: dict[str, str]) -> Outcome:
    """Run ``lce-car ARGV`` as a child process; kill it after :data:`TIME_LIMIT_S`."""
    started = time.perf_counter()
    parent_peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    command = ["-c", _PARAMS_SCRIPT, *argv[1:]] if tuple(argv[:1]) == (PARAMS_CHECK,) else \
        ["-m", "lce_car_ros.cli.main", *argv]
    child = subprocess.Popen(
        [sys.executable, *command], cwd=cwd, env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
    )
    chunks: list[bytes] = []
    reader = threading.Thread(target=lambda: chunks.append(child.stderr.read()), daemon=True)  # type: ignore[union-attr]
    reader.start()
    timer = threading.Timer(TIME_LIMIT_S, child.kill)
    timer.start()
    sampled_mb = 0.0
    try:
        while True:
            pid, status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            sampled_mb = max(sampled_mb, _high_water_mb(child.pid))
            time.sleep(0.005)
    finally:
        timer.cancel()
    child.returncode = os.waitstatus_to_exitcode(status)
    reader.join(5.0)
    seconds = time.perf_counter() - started
    stderr = b"".join(chunks).decode("utf-8", "replace")
    peak_mb = usage.ru_maxrss / 1e3  # kB on Linux
    if peak_mb <= parent_peak_mb:
        # Linux carries the spawning process's high-water mark into the child's ru_maxrss (exec
        # records the old address space's, which vfork shares with this process): a pytest process
        # grown to 751 MB by earlier tests made every child read 751 MB. Then ru_maxrss says only that
        # the child stayed below this process's peak, and its own VmHWM, sampled, is the figure.
        peak_mb = sampled_mb
    code = child.returncode if child.returncode >= 0 else None
    problem = _problem(code, seconds, 0.0, stderr)
    if not problem and peak_mb > MEMORY_LIMIT_MB + 250:  # the child's whole RSS: interpreter and imports included
        problem = f"peak RSS {peak_mb:.0f} MB"
    if problem and stderr.strip():
        problem += f"; stderr: {stderr.strip().splitlines()[-1][:200]}"
    return Outcome(kind, index, tuple(argv), code, seconds, peak_mb, problem)


def _high_water_mb(pid: int) -> float:
    """The peak resident memory of process ``pid``'s own address space (VmHWM), MB; 0 once it is gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1e3
    except (OSError, ValueError):
        pass
    return 0.0


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH", "")]))
    return env


def run_cases(corpus: Corpus, seed: int, kind: str, indices: Sequence[int]) -> list[Outcome]:
    cases = Cases(corpus, seed)
    outcomes = []
    for i in indices:
        argv, work = cases.make(kind, i)
        outcomes.append(run_in_process(kind, i, argv, work))
    return outcomes


def replay_line(seed: int, outcome: Outcome) -> str:
    argv = " ".join(repr(a) if (not a or " " in a or not a.isprintable()) else a for a in outcome.argv)
    return (f"{outcome.kind}:{outcome.index} seed {seed}: {outcome.problem}\n    lce-car {argv[:300]}\n"
            f"    replay: PYTHONPATH=. .venv/bin/python benchmarks/fuzz.py --seed {seed} "
            f"--replay {outcome.kind}:{outcome.index}")


def peak_rss_children_mb() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e3


REQUEST_NAMES = ("", "damping", "gravity", "tube_count", "observer_topics", "use_sim_time", "no_such", " damping",
                 "1abc", ".x", "/x", "a" * 300, "é", "\u202e", "qos_overrides./clock.publisher.depth")


def random_parameter_msgs(rng: random.Random) -> list[Any]:
    """0 to 5 ``rcl_interfaces/msg/Parameter`` with any type byte, name and value (seeded)."""
    from rcl_interfaces.msg import Parameter, ParameterValue

    out = []
    for _ in range(rng.randint(0, 5)):
        value = ParameterValue(
            type=rng.choice((rng.randint(0, 9), rng.randint(0, 255))),
            bool_value=rng.random() < 0.5,
            integer_value=rng.choice((0, 1, -1, 3, 64, 65, 2**63 - 1, -(2**63))),
            double_value=rng.choice((0.0, 0.02, -1.0, math.nan, math.inf, -math.inf, 1e308, 5e-324, 9.0)),
            string_value=rng.choice(("", "on_demand", "always", "x" * 200, "\udcff".encode("utf-8", "surrogatepass")
                                     .decode("utf-8", "replace"))),
            double_array_value=[rng.uniform(-1, 1) for _ in range(rng.randint(0, 3))],
        )
        name = rng.choice(REQUEST_NAMES) if rng.random() < 0.7 else "".join(
            rng.choice("abz_.9/ é") for _ in range(rng.randint(0, 10)))
        out.append(Parameter(name=name, value=value))
    return out
