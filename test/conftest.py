"""Shared fixtures. Every DDS participant a test starts stays on loopback, in its own domain."""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import pytest
from hypothesis import settings

from lce_car_ros.nodes._dds import apply_defaults

REPO = Path(__file__).resolve().parent.parent

# Property tests draw the same examples on every run ("suite", the default), so that make test and
# CI pass or fail on the code and not on the draw; a case a random draw once found is pinned with
# @example (test_reference_events.py). LCE_HYPOTHESIS_PROFILE=explore draws new examples, and keeps
# the failures it finds in .hypothesis/ to replay them.
settings.register_profile("suite", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("LCE_HYPOTHESIS_PROFILE", "suite"))

# Loopback only, for this process and every child it starts.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
apply_defaults()  # the package's other DDS defaults, for this process's own participants
os.environ.pop("ROS_STATIC_PEERS", None)

# Domain ids 0..101 are safe on Linux; give each test its own, offset by the worker's pid, and
# hold an exclusive lock on it for the test, so that parallel runs on one machine (two CI runs,
# a developer's run beside CI) never share a domain: a twin refuses to start beside another one.
_BASE_DOMAIN = (os.getpid() * 7) % 60
_domains = itertools.count()
_LOCKS = Path(tempfile.gettempdir()) / "lce_car_ros-domains"


def _next_domain() -> int:
    return 10 + (_BASE_DOMAIN + next(_domains)) % 90


def _reserve_domain() -> tuple[int, IO[str]]:
    _LOCKS.mkdir(exist_ok=True)
    for _ in range(90):
        domain = _next_domain()
        handle = (_LOCKS / f"{domain}.lock").open("w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError("no free ROS_DOMAIN_ID in 10..99: 90 test runs at once on this machine?")


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A test-unique ROS_DOMAIN_ID, set in the environment for the test and its children."""
    domain, handle = _reserve_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        yield domain
    finally:
        handle.close()  # releases the lock


@pytest.fixture
def repo() -> Path:
    return REPO


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run the tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Tests marked ``slow`` are skipped unless ``--run-slow`` (or LCE_RUN_SLOW=1) asks for them."""
    if config.getoption("--run-slow") or os.environ.get("LCE_RUN_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
