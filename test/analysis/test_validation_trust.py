"""No MATCH without a check (issue 20, item 3): a reference file cut short, edited, pointing
outside its directory or with absurd times is refused (exit 2, one line naming it); a run whose
invariants are undetermined or not finite is not a MATCH.

The references of the issue, made here from a copy of the shipped fig2c case (``_copy``):
``coarse`` cut to 2 rows, ``stretch`` cut to 3 rows, ``arrays`` an absolute path / ``..`` / a
symbolic link out of the directory, ``t_end`` 1e300 / NaN / a string; and a consistent reference
of 10 τ (``references.compute``) against a 20 τ run."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from lce_car_ros.analysis import references
from lce_car_ros.analysis.validation import Tolerances, invariant_checks
from lce_car_ros.cli.main import main
from lce_car_ros.core.metrics import Pattern, Summary
from test.analysis.test_analyze_cli import EXCHANGES
from test.bag.twin_bag import write_twin_bag

CASE = "fig2c_self_propulsion"


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_twin_bag(tmp_path_factory.mktemp("good") / "run", exchanges=EXCHANGES)


def _copy(directory: Path, edit_json: Callable[[dict[str, object]], None] | None = None,
          edit_arrays: Callable[[dict[str, np.ndarray]], None] | None = None) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    shipped = references.shipped_directory()
    document = json.loads((shipped / f"{CASE}.json").read_text())
    with np.load(shipped / f"{CASE}.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    if edit_json is not None:
        edit_json(document)
    if edit_arrays is not None:
        edit_arrays(arrays)
    np.savez_compressed(directory / f"{CASE}.npz", **arrays)  # type: ignore[arg-type]
    path = directory / f"{CASE}.json"
    path.write_text(json.dumps(document))
    return path


def _validate(bag: Path, reference: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(["validate", str(bag), "--reference", str(reference)])
    got = capsys.readouterr()
    return rc, got.out, got.err


def _refused(bag: Path, reference: Path, capsys: pytest.CaptureFixture[str], *words: str) -> None:
    rc, out, err = _validate(bag, reference, capsys)
    assert rc == 2 and "MATCH" not in out, (rc, out)
    assert err.count("\n") == 1 and err.startswith("lce-car: error:") and str(reference) in err, err
    for word in words:
        assert word in err, err


def test_the_shipped_copy_still_matches(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _validate(good, _copy(tmp_path / "same"), capsys)
    assert rc == 0 and out.splitlines()[-1] == "result     MATCH", out


def test_a_coarse_array_cut_to_2_rows_is_refused(good: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    def cut(a: dict[str, np.ndarray]) -> None:
        a["coarse"] = a["coarse"][:2]

    _refused(good, _copy(tmp_path / "c", edit_arrays=cut), capsys, "coarse", "t_end")


def test_a_stretch_cut_to_3_rows_is_refused(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def cut(a: dict[str, np.ndarray]) -> None:
        a["stretch"] = a["stretch"][:3]

    _refused(good, _copy(tmp_path / "s", edit_arrays=cut), capsys, "stretch", "3 rows")

    def short(d: dict[str, object]) -> None:  # the stretch and its declared end cut together
        d["stretch_t_end"] = 0.1

    _refused(good, _copy(tmp_path / "s2", short, cut), capsys, "stretch ends at 0.1")


def test_a_reference_shorter_than_the_run_is_refused(good: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "short").mkdir()
    json_path, _ = references.save(references.compute(references.case(CASE), t_end=10.0), tmp_path / "short")
    assert references.load(json_path).t_end == 10.0  # a whole, consistent reference of 10 τ
    _refused(good, json_path, capsys, "ends at 10 τ", "t = 20 τ")


@pytest.mark.parametrize("name", ["ABSOLUTE", "../outside.npz", "sub/x.npz", "", "LINK"])
def test_arrays_outside_the_reference_directory_are_refused(name: str, good: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    outside = _copy(tmp_path / "elsewhere").with_suffix(".npz")
    (tmp_path / "outside.npz").write_bytes(outside.read_bytes())
    (tmp_path / "ref" / "sub").mkdir(parents=True)
    (tmp_path / "ref" / "sub" / "x.npz").write_bytes(outside.read_bytes())
    (tmp_path / "ref" / "link.npz").symlink_to(outside)
    value = {"ABSOLUTE": str(outside), "LINK": "link.npz"}.get(name, name)

    def point(d: dict[str, object]) -> None:
        d["arrays"] = value

    _refused(good, _copy(tmp_path / "ref", point), capsys, "arrays")


@pytest.mark.parametrize(("key", "value"), [("t_end", 1e300), ("t_end", math.nan), ("t_end", math.inf),
                                        ("t_end", -200.0), ("t_end", "200"), ("sample_dt", 0.0),
                                        ("coarse_dt", math.nan), ("stretch_t_end", 1e300)])
def test_absurd_times_are_refused(key: str, value: object, good: Path, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    def edit(d: dict[str, object]) -> None:
        d[key] = value

    _refused(good, _copy(tmp_path / "t", edit), capsys, key)


def test_non_finite_arrays_are_refused(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def poison(a: dict[str, np.ndarray]) -> None:
        a["coarse"] = a["coarse"].copy()
        a["coarse"][50, 1] = np.nan

    _refused(good, _copy(tmp_path / "n", edit_arrays=poison), capsys, "coarse", "finite")


def _summary(pattern: Pattern, value: float) -> Summary:
    return Summary(pattern=pattern, mean_speed=value, amplitude=value, period=value, cycles=0, drive_work=value,
                   damping_work=value, net_work=value, energy_residual=0.0)


def test_undetermined_and_non_finite_invariants_fail_their_checks() -> None:
    nan = math.nan
    both_undetermined = invariant_checks(_summary(Pattern.UNDETERMINED, nan), _summary(Pattern.UNDETERMINED, nan),
                                         Tolerances())
    assert [c.name for c in both_undetermined if c.passed] == []
    assert len(both_undetermined) == 5
    nan_against_nan = invariant_checks(_summary(Pattern.SELF_PROPULSION, nan),
                                       _summary(Pattern.SELF_PROPULSION, nan), Tolerances())
    assert [c.name for c in nan_against_nan if not c.passed] == [
        "mean_speed (relative)", "amplitude (relative)", "period (relative)", "net_work (relative)"]
    static = invariant_checks(_summary(Pattern.STATIC, 0.0), _summary(Pattern.STATIC, 0.0), Tolerances())
    assert [c.name for c in static] == ["pattern", "mean_speed (relative)", "amplitude (relative)"]
    assert all(c.passed for c in static)  # a static run has no period or work per cycle to compare


def test_a_run_too_short_for_a_cycle_is_no_match(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    short = write_twin_bag(tmp_path / "short", exchanges=20)  # 1 τ: no whole cycle
    rc = main(["validate", str(short)])
    out = capsys.readouterr().out
    assert rc == 1 and out.splitlines()[-1] == "result     MISMATCH", out
    assert "FAIL  invariants pattern" in out and "undetermined" in out
