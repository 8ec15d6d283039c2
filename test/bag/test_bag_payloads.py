"""Bags whose MCAP and CDR are valid but whose twin payloads are hostile (issue 11, item 5).

Each must end with one line and exit status 2 from `analyze` and `validate`, quickly, with
nothing allocated in proportion to a count the bag claims."""

from __future__ import annotations

import contextlib
import io
import json
import math
import time
from pathlib import Path

import pytest

from lce_car_ros.analysis.bag_series import load_run
from lce_car_ros.bag.cdr import float64_array
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.cli.main import main
from lce_car_ros.core.errors import BagError
from test.bag.twin_bag import write_twin_bag
from test.fuzz.bags import replace_array, rewrite

WHEEL = "/lce_car/wheel_step"
LAW = "/lce_car/torque_law"


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_twin_bag(tmp_path_factory.mktemp("payload") / "good", exchanges=40)


def _array(bag: Path, topic: str, index: int) -> list[float]:
    arr = float64_array(read_bag(bag).by_topic(topic)[index].data)
    assert arr is not None
    return [float(v) for v in arr]


CASES = {
    "empty wheel step": (WHEEL, 0, lambda _a: []),
    "short wheel step": (WHEEL, 3, lambda a: a[:5]),
    "NaN k": (WHEEL, 3, lambda a: [math.nan, *a[1:]]),
    "1e15 k": (WHEEL, 3, lambda a: [1e15, *a[1:]]),
    "negative k": (WHEEL, 3, lambda a: [-1.0, *a[1:]]),
    "marks count 1e9": (WHEEL, 3, lambda a: [*a[:15], 1e9, *a[16:]]),
    "marks count NaN": (WHEEL, 3, lambda a: [*a[:15], math.nan, *a[16:]]),
    "NaN theta": (WHEEL, 3, lambda a: [*a[:6], math.nan, *a[7:]]),
    "zero exchange step": (WHEEL, 0, lambda a: [*a[:5], 0.0, *a[6:]]),
    "empty torque law": (LAW, 2, lambda _a: []),
    "piece count 1e12": (LAW, 3, lambda a: [*a[:7], 1e12, *a[8:]]),
    "tube count 1e9": (LAW, 3, lambda a: [*a[:6], 1e9, *a[7:]]),
    "infinite torque": (LAW, 3, lambda a: [*a[:9], math.inf, *a[10:]]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_hostile_payload_is_one_line_exit_2(case: str, source: Path, tmp_path: Path) -> None:
    topic, index, change = CASES[case]
    bag = rewrite(source, tmp_path / "bad", replace_array(topic, index, change(_array(source, topic, index))))
    started = time.perf_counter()
    with pytest.raises(BagError) as err:
        load_run(bag)
    assert time.perf_counter() - started < 15.0  # a hang bound
    assert topic in str(err.value) or "exchange" in str(err.value)
    for command in ("analyze", "validate"):
        out, errs = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(errs):
            code = main([command, str(bag)])
        assert code == 2, (command, errs.getvalue())
        assert errs.getvalue().count("\n") == 1 and len(errs.getvalue()) < 400


@pytest.mark.parametrize("substep", ["abc", 1e-300, -1.0, None, True])
def test_hostile_run_info_is_refused(substep: object, source: Path, tmp_path: Path) -> None:
    info = {"duration": 2.0, "exchange_dt": 0.05, "substep": substep}
    bag = rewrite(source, tmp_path / "info", lambda _t, _i, d: d, {"lce_car_ros.run": json.dumps(info)})
    with pytest.raises(BagError, match="substep"):
        load_run(bag)


def test_first_gap_is_found_without_a_range_over_k(source: Path, tmp_path: Path) -> None:
    """A wheel step claiming k = 2^31 - 1 is a gap report, not a 2^31-element set."""
    far = [float(2**31 - 1), *_array(source, WHEEL, 30)[1:]]
    bag = rewrite(source, tmp_path / "far", replace_array(WHEEL, 30, far))
    started = time.perf_counter()
    run = load_run(bag)
    assert time.perf_counter() - started < 15.0  # a hang bound
    assert run.gaps == (f"{WHEEL} k = 30",)


def test_good_bag_still_loads(source: Path) -> None:
    run = load_run(source)
    assert run.coverage.exchanges == 41 and not run.gaps


def test_validate_of_a_bag_with_only_exchange_0_is_one_line(tmp_path: Path) -> None:
    bag = write_twin_bag(tmp_path / "one", exchanges=0)
    assert load_run(bag).coverage.exchanges == 1
    out, errs = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(errs):
        code = main(["validate", str(bag)])
    assert code == 2 and "at least two exchanges" in errs.getvalue() and errs.getvalue().count("\n") == 1
