"""The exact repros of issue 11, items 5 and 9, through the CLI: one line, exit 2, no traceback."""

from __future__ import annotations

import contextlib
import io
import os
import re
import time
from pathlib import Path

import pytest

from lce_car_ros.core.errors import SolverError
from lce_car_ros.core.solvers.base import MAX_SAMPLES, MAX_STEPS, RunSettings
from test.bag.twin_bag import write_twin_bag
from test.fuzz.bags import rewrite


def _cli(*argv: str) -> tuple[int, str, str]:
    from lce_car_ros.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_twin_bag(tmp_path_factory.mktemp("hostile") / "twin", exchanges=20)


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["simulate", "--t-end", "1e300"], "t_end"),
        (["simulate", "--dt", "1e-300"], "at least 1e-15"),
        (["simulate", "--t-end", "1e9"], "at most 1e+07"),
        (["simulate", "--t-end", "1e3", "--dt", "1e-7"], "steps"),
        (["simulate", "--t-end", "1e5", "--sample-dt", "1e-3"], "samples"),
        (["simulate", "--set", "gravity=１０"], "ASCII decimal"),
        (["simulate", "--set", "gravity=1_0"], "ASCII decimal"),
        (["simulate", "--set", "gravity= 10"], "ASCII decimal"),
        (["simulate", "--set", "gravity=" + "1" * 200_000], "gravity"),
        (["param", "list", "bad node!"], "NODE"),
        (["param", "list", ""], "NODE"),
    ],
)
def test_issue_repros_are_one_line_exit_2(argv: list[str], fragment: str) -> None:
    started = time.perf_counter()
    code, out, err = _cli(*argv)
    assert time.perf_counter() - started < 15.0  # a hang bound
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and fragment in err and len(err) < 400


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--t-end", "1", "--csv", "{file}/x.csv"],
        ["analyze", "{bag}", "--csv", "{file}/x.csv"],
        ["analyze", "{bag}", "--plots", "{file}/p"],
        ["sweep", "damping", "0.01", "0.2", "2", "--plots", "{file}/p"],
        ["reproduce", "--out", "{file}/r"],
        ["bag", "repair", "{bag}", "--out", "{file}/r"],
        ["analyze", "/dev/null"],
        ["validate", "/dev/null"],
        ["simulate", "--t-end", "1", "--csv", "{tmp}/" + "x" * 300],
        ["analyze", "{tmp}/" + "x" * 300],
        ["analyze", "{bag}", "--plots", "{tmp}/" + "x" * 300],
        ["analyze", "{bag}", "--csv", "{tmp}/" + "x" * 300],
        ["bag", "repair", "{bag}", "--out", "{tmp}/" + "x" * 300],
        ["simulate", "--config", "{tmp}/" + "x" * 300],
        ["validate", "{bag}", "--reference", "{deep}"],
        ["bag", "info", "{deepbag}", "--json"],
        ["analyze", "{deepbag}"],
    ],
)
def test_unwritable_or_odd_paths_are_one_line(argv: list[str], bag: Path, tmp_path: Path) -> None:
    in_the_way = tmp_path / "file"
    in_the_way.write_text("a file where a directory should be\n")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    deep_bag = tmp_path / "deepbag"
    if "{deepbag}" in argv:  # custom_data whose JSON is nested too deep for json.loads
        rewrite(bag, deep_bag, lambda _t, _i, d: d, {"lce_car_ros.run": "[" * 100_000, "x": "[" * 100_000})
    filled = [a.replace("{file}", str(in_the_way)).replace("{bag}", str(bag)).replace("{tmp}", str(tmp_path))
              .replace("{deep}", str(deep)).replace("{deepbag}", str(deep_bag)) for a in argv]
    before = sorted(os.listdir(tmp_path))
    code, _, err = _cli(*filled)
    # {deepbag}: once a RecursionError out of json.loads. `bag info` shows such a bag; what needs the run's
    # plan (analyze) refuses a malformed lce_car_ros.run in one line, its text cut (issue 20 item 10)
    if argv[:2] == ["bag", "info"]:
        assert code == 0, err
        return
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err and "x" * 100 not in err and "[" * 100 not in err
    assert in_the_way.read_text() == "a file where a directory should be\n"
    assert sorted(os.listdir(tmp_path)) == before


def test_run_settings_bounds_name_themselves() -> None:
    assert RunSettings(t_end=1e5, dt=1e-3, sample_dt=0.05).t_end == 1e5
    for kwargs, fragment in (({"t_end": 1e8}, "t_end"), ({"dt": 5e-324}, "dt"), ({"sample_dt": 1e-16}, "sample_dt"),
                             ({"t_end": 10**400}, "t_end"), ({"t_end": 2e6, "dt": 1e-3}, f"{MAX_STEPS:.0e}"),
                             ({"t_end": 1e5, "sample_dt": 1e-2}, f"{MAX_SAMPLES:.0e}")):
        with pytest.raises(SolverError, match=re.escape(fragment)) as err:
            RunSettings(**kwargs)  # type: ignore[arg-type]
        assert len(str(err.value)) < 200


def test_one_line_cuts_long_tokens_only() -> None:
    from lce_car_ros.cli._common import one_line

    assert one_line("a  b\nc") == "a b c"
    cut = one_line("/tmp/" + "p" * 500 + ": cannot read; allowed: one of a, b, c")
    assert cut.endswith(" cannot read; allowed: one of a, b, c") and len(cut) < 160
    ordinary = "/tmp/pytest-of-root/pytest-1/test_some_long_test_name0/sub/dir/out.csv: already exists"
    assert one_line(ordinary) == ordinary
