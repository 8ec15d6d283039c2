"""The CI fuzz run (issue 11): a bounded number of hostile cases of each kind, on a fixed seed.

``LCE_FUZZ_SEED=S`` picks another seed; every failure names its seed and the line that
replays it alone. ``benchmarks/fuzz.py`` is the long run. Cases: test/fuzz/engine.py."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from test.fuzz.engine import REPO, Cases, Corpus, child_env, replay_line, run_cases, run_subprocess

SEED = int(os.environ.get("LCE_FUZZ_SEED", "20261215"))
BUDGET = {"cli": 300, "params": 200, "bag_bytes": 120, "payload": 60}  # about 25 s in all on the 2-core machine
SUBPROCESS_CASES = 2  # per kind, also as a real `lce-car` process


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Corpus:
    return Corpus.make(tmp_path_factory.mktemp("fuzz"))


@pytest.mark.parametrize("kind", sorted(BUDGET))
def test_fuzz_in_process(kind: str, corpus: Corpus, ros_domain: int) -> None:
    print(f"fuzz seed {SEED} (LCE_FUZZ_SEED), domain {ros_domain}")
    outcomes = run_cases(corpus, SEED, kind, range(BUDGET[kind]))
    failed = [o for o in outcomes if not o.passed]
    assert not failed, "\n".join(replay_line(SEED, o) for o in failed)
    codes = {o.code for o in outcomes}
    assert 2 in codes, "the generator made no bad input at all"
    if kind in ("cli", "bag_bytes", "payload"):
        assert 0 in codes, "the generator made no valid input at all"


@pytest.mark.parametrize("kind", sorted(BUDGET))
def test_fuzz_as_real_processes(kind: str, corpus: Corpus, ros_domain: int, tmp_path: Path) -> None:
    assert tmp_path.is_dir()
    env = child_env()
    env["ROS_DOMAIN_ID"] = str(ros_domain)
    cases = Cases(corpus, SEED)
    failed = []
    for i in range(SUBPROCESS_CASES):
        argv, work = cases.make(kind, i)
        outcome = run_subprocess(kind, i, argv, work, env)
        if not outcome.passed:
            failed.append(outcome)
    assert not failed, "\n".join(replay_line(SEED, o) for o in failed)


_BIG_PARENT = """
import sys
from pathlib import Path
from test.fuzz.engine import child_env, run_subprocess
ballast = bytearray(900 * 1024 * 1024)
ballast[::4096] = b"x" * len(ballast[::4096])  # resident, not just reserved
outcome = run_subprocess("cli", 0, ["-h"], Path(sys.argv[1]), child_env())
print(outcome.peak_mb, outcome.problem)
"""


def test_a_child_is_judged_by_its_own_peak_not_its_parents(tmp_path: Path) -> None:
    """Linux hands the spawning process's RSS high-water mark to the child's ru_maxrss: from a
    900 MB parent a ``lce-car -h`` child read ≥ 900 MB and failed the memory limit."""
    done = subprocess.run([sys.executable, "-c", _BIG_PARENT, str(tmp_path)], cwd=REPO, env=child_env(),
                          capture_output=True, text=True, timeout=120, check=True)
    peak_mb, problem = done.stdout.split(" ", 1)
    assert float(peak_mb) < 200.0, done.stdout
    assert problem.strip() == "", done.stdout
