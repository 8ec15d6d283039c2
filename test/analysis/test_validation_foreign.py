"""`analyze` and `validate` flag a bag with signs of another participant (issue 11, docs/faults.md,
"Hostile neighbours"): messages of another run that the recorder counted and did not write mark
the result NOT CLEAN, and so does another node publishing on a topic without a run id; a lockstep
message that contradicts the run's own fails validation; a clean bag is not flagged. ROS-free
(the live recorder: test/faults/test_foreign_bag.py)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from lce_car_ros.analysis.bag_series import load_run
from lce_car_ros.bag.repair import repair
from lce_car_ros.bag.writer import FOREIGN_KEY, BagWriter
from lce_car_ros.cli.main import main
from lce_car_ros.core.coupling import CoupledRun
from test.bag.twin_bag import _array, _ns, write_twin_bag

EXCHANGES = 400  # 20 τ: a cycle in the second half (a run with none is undetermined: no MATCH)
FOREIGN = {"ignored": 5, "by_topic": {"/lce_car/parameter_changes": 1, "/lce_car/wheel_step": 4}}


def _counted(w: BagWriter, _run: CoupledRun) -> None:
    """What the recorder writes when it ignored foreign messages."""
    text = json.dumps(FOREIGN, sort_keys=True)
    w.add_metadata(FOREIGN_KEY, {FOREIGN_KEY: text})
    w.custom_data[FOREIGN_KEY] = text


PUBLISHERS = {"ignored": 0, "by_topic": {}, "publishers": {"/odom": ["/intruder"]}}


def _publishers(w: BagWriter, _run: CoupledRun) -> None:
    """What the recorder writes when it saw another node publish on /odom (no run id there)."""
    w.custom_data[FOREIGN_KEY] = json.dumps(PUBLISHERS, sort_keys=True)


def _fake_step(w: BagWriter, run: CoupledRun) -> None:
    """A fake wheel step for k = 50 (wheel turned by 1 rad) carrying the run's id: recorded."""
    fake = list(run.wheel_steps[50].data)
    fake[6] += 1.0
    w.write("/lce_car/wheel_step", _array(fake), _ns(fake[1]))


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("foreign")
    return {"clean": write_twin_bag(root / "clean", exchanges=EXCHANGES),
            "counted": write_twin_bag(root / "counted", exchanges=EXCHANGES, edit=_counted),
            "fake": write_twin_bag(root / "fake", exchanges=EXCHANGES, edit=_fake_step),
            "publishers": write_twin_bag(root / "publishers", exchanges=EXCHANGES, edit=_publishers)}


def _cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


def test_a_clean_bag_is_not_flagged(bags: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(["analyze", str(bags["clean"]), "--json"], capsys)
    payload = json.loads(out)
    assert rc == 0 and err == "" and payload["foreign_messages"] == 0 and payload["foreign"]["clean"]
    rc, out, err = _cli(["validate", str(bags["clean"])], capsys)
    assert rc == 0 and err == "" and out.splitlines()[-1] == "result     MATCH"
    rc, out, _ = _cli(["validate", str(bags["clean"]), "--json"], capsys)
    report = json.loads(out)
    assert report["passed"] and report["clean"] and report["foreign_messages"] == 0


def test_foreign_messages_the_recorder_ignored_mark_the_result(bags: dict[str, Path],
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(["analyze", str(bags["counted"]), "--json"], capsys)
    payload = json.loads(out)
    assert rc == 0 and payload["foreign_messages"] == 5
    assert payload["foreign"]["by_topic"] == FOREIGN["by_topic"] and not payload["foreign"]["clean"]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lce-car analyze: warning: ") and "ignored 5 foreign" in lines[0]
    rc, out, err = _cli(["validate", str(bags["counted"])], capsys)
    assert rc == 0 and len(err.strip().splitlines()) == 1 and "ignored 5 foreign messages" in err
    assert out.splitlines()[-1] == "result     MATCH (NOT CLEAN: 5 foreign messages)"
    rc, out, _ = _cli(["validate", str(bags["counted"]), "--json"], capsys)
    report = json.loads(out)
    assert report["passed"] and not report["clean"] and report["foreign_messages"] == 5


def test_a_foreign_publisher_on_a_topic_without_run_id_marks_the_result(
        bags: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(["analyze", str(bags["publishers"]), "--json"], capsys)
    payload = json.loads(out)
    assert rc == 0 and payload["foreign_messages"] == 0 and not payload["foreign"]["clean"]
    assert payload["foreign"]["publishers"] == {"/odom": ["/intruder"]}
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "/odom by /intruder" in lines[0] and "ignored" not in lines[0]
    rc, out, err = _cli(["analyze", str(bags["publishers"])], capsys)
    assert rc == 0 and "FOREIGN      publishers on /odom" in out
    rc, out, err = _cli(["validate", str(bags["publishers"])], capsys)
    assert rc == 0 and len(err.strip().splitlines()) == 1 and "/odom by /intruder" in err
    assert out.splitlines()[-1] == "result     MATCH (NOT CLEAN: foreign publishers on /odom)"


def test_a_recorded_fake_message_fails_validation(bags: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(["validate", str(bags["fake"]), "--json"], capsys)
    report = json.loads(out)
    assert rc == 1 and not report["passed"] and not report["clean"]
    failed = [c for c in report["checks"] if not c["passed"]]
    assert failed[0]["name"] == "no conflicting messages" and failed[0]["value"] == 1.0
    assert "/lce_car/wheel_step k = 50" in failed[0]["detail"]
    assert len(err.strip().splitlines()) == 1 and "contradict" in err
    rc, out, err = _cli(["analyze", str(bags["fake"])], capsys)
    assert rc == 0 and "FOREIGN" in out and "/lce_car/wheel_step k = 50" in err


def test_a_repaired_bag_keeps_the_last_synced_count(bags: dict[str, Path], tmp_path: Path) -> None:
    cut = tmp_path / "cut"
    cut.mkdir()
    source = bags["counted"] / "counted_0.mcap"
    data = source.read_bytes()
    (cut / "cut_0.mcap").write_bytes(data[: len(data) - 2000])  # no summary, no footer: a killed recorder
    repair(cut, tmp_path / "repaired")
    assert load_run(tmp_path / "repaired").foreign.ignored == 5
    assert not os.path.exists(cut / "metadata.yaml")


def test_a_malformed_count_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def bad(w: BagWriter, _run: CoupledRun) -> None:
        w.custom_data[FOREIGN_KEY] = json.dumps({"ignored": 1, "by_topic": {"/x": -1}})

    path = write_twin_bag(tmp_path / "bad", exchanges=20, edit=bad)
    rc, _, err = _cli(["analyze", str(path)], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and FOREIGN_KEY in err


@pytest.mark.parametrize("publishers", [{"/odom": "/intruder"}, {"/odom": []}, {"/odom": [3]}, ["/odom"]])
def test_a_malformed_publisher_list_is_one_line(publishers: object, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    def bad(w: BagWriter, _run: CoupledRun) -> None:
        w.custom_data[FOREIGN_KEY] = json.dumps({"ignored": 0, "by_topic": {}, "publishers": publishers})

    path = write_twin_bag(tmp_path / "bad", exchanges=20, edit=bad)
    rc, _, err = _cli(["validate", str(path)], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and FOREIGN_KEY in err and "publishers" in err
