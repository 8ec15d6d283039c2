"""`lce-car validate`: a good run matches, a wrong reference or a damaged record does not,
an incomplete (repaired) bag is validated over what it holds, bad input exits 2."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest

from lce_car_ros.analysis.bag_series import load_run
from lce_car_ros.analysis.references import shipped_directory
from lce_car_ros.analysis.validation import Tolerances, validate
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.bag.repair import repair
from lce_car_ros.bag.writer import BagWriter, TopicSpec
from lce_car_ros.cli.main import main
from lce_car_ros.core.coupling import CoupledRun
from lce_car_ros.core.metrics import summarize
from lce_car_ros.core.schema import Parameters
from test.analysis.test_analyze_cli import EXCHANGES, bad_inputs
from test.bag.twin_bag import write_twin_bag

REFS = shipped_directory()


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_twin_bag(tmp_path_factory.mktemp("good") / "run", exchanges=EXCHANGES)


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict[str, object]]:
    rc = main(["validate", *args, "--json"])
    out = capsys.readouterr().out
    return rc, (json.loads(out) if out.strip() else {})


def test_good_run_matches_the_core_and_its_reference_file(good: Path, capsys: pytest.CaptureFixture[str]):
    rc, report = _run([str(good)], capsys)
    assert rc == 0 and report["passed"]
    groups = {c["group"] for c in report["checks"]}
    assert groups == {"replica", "pointwise", "invariants"}
    replica = next(c for c in report["checks"] if c["name"] == "max |Δsample|")
    assert replica["value"] == 0.0  # the bag rebuilds the coupling bit for bit
    rc, report = _run([str(good), "--reference", str(REFS / "fig2c_self_propulsion.json")], capsys)
    assert rc == 0 and report["passed"], report
    assert "parameters" in {c["group"] for c in report["checks"]}


def test_wrong_reference_fails(good: Path, capsys: pytest.CaptureFixture[str]):
    rc, report = _run([str(good), "--reference", str(REFS / "fig2a_static.json")], capsys)
    assert rc == 1 and not report["passed"]
    failed = {c["name"] for c in report["checks"] if not c["passed"]}
    assert {"model parameters", "max |Δθ| [rad]", "mean_speed (relative)", "amplitude (relative)"} <= failed
    rc, _ = _run([str(good), "--reference", str(REFS / "fig6_gravity_5.json")], capsys)
    assert rc == 1


def test_a_run_that_is_not_the_model_fails(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    """The recorded parameters say base case, but the recorded motion is of g = 9 (a twin bug)."""
    bag = write_twin_bag(tmp_path / "lying", parameters=Parameters().replace(gravity=9.0), exchanges=EXCHANGES)
    run = load_run(bag)
    object.__setattr__(run, "parameters", Parameters())
    report = validate(run)
    assert not report.passed
    assert not next(c for c in report.checks if c.name == "max |Δsample|").passed
    del capsys


def test_one_changed_number_in_the_bag_fails_the_replica(good: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]):
    bag = read_bag(good)
    tampered = tmp_path / "tampered"
    with BagWriter(tampered, custom_data=bag.custom_data) as w:
        for info in bag.topics.values():
            w.add_topic(TopicSpec(info.name, info.type, info.offered_qos))
        for m in bag.messages:
            data = m.data
            if m.topic == "/lce_car/wheel_step" and m.log_time == round(10.0 * 0.1 * 1e9):  # k = 200, θ entry
                values = list(struct.unpack_from(f"<{(len(data) - 20) // 8}d", data, 20))
                values[6] += 1e-9
                data = data[:20] + struct.pack(f"<{len(values)}d", *values)
            w.write(m.topic, data, m.log_time, m.publish_time)
    rc, report = _run([str(tampered)], capsys)
    assert rc == 1
    assert [c["name"] for c in report["checks"] if not c["passed"]] == ["max |Δsample|"]


def test_a_lost_message_is_reported(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    bag = read_bag(good)
    lossy = tmp_path / "lossy"
    with BagWriter(lossy, custom_data=bag.custom_data) as w:
        for info in bag.topics.values():
            w.add_topic(TopicSpec(info.name, info.type, info.offered_qos))
        for m in bag.messages:
            if not (m.topic == "/lce_car/torque_law" and m.log_time == round(150 * 0.005 * 1e9)):
                w.write(m.topic, m.data, m.log_time, m.publish_time)
    rc, report = _run([str(lossy)], capsys)
    assert rc == 1
    lost = next(c for c in report["checks"] if c["name"] == "no lost exchanges")
    assert not lost["passed"] and "k = 150" in lost["value"]


def test_parameter_changes_are_rebuilt(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    changes = [(120, {"damping": 0.05}), (250, {"gravity": 8.0, "limit_temperature": 1.2})]
    bag = write_twin_bag(tmp_path / "changed", exchanges=EXCHANGES, changes=changes)
    run = load_run(bag)
    assert run.changes == ((120, {"damping": 0.05}), (250, {"gravity": 8.0, "limit_temperature": 1.2}))
    expected = summarize(CoupledRun(Parameters(), changes=changes).run(EXCHANGES))
    assert run.summary() == expected
    rc, report = _run([str(bag)], capsys)
    assert rc == 0, report
    assert "parameter changes" in str(report["reference"])


def test_incomplete_bag_is_validated_over_what_was_recovered(good: Path, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]):
    (mcap,) = good.glob("*.mcap")
    cut = tmp_path / "cut"
    cut.mkdir()
    cut_at = int(mcap.stat().st_size * 0.6)
    (cut / mcap.name).write_bytes(mcap.read_bytes()[:cut_at])
    rc, _ = _run([str(cut)], capsys)
    assert rc == 2  # a damaged file is unreadable input: repair it first
    repair(cut, tmp_path / "recovered")
    rc, report = _run([str(tmp_path / "recovered")], capsys)
    assert rc == 0, report
    cov = report["coverage"]
    assert not cov["complete"] and cov["repaired"]["file_bytes"] == cut_at
    assert 0.1 < cov["fraction"] < 0.95 and cov["planned_t_end"] == pytest.approx(20.0)
    assert any("incomplete" in n for n in report["notes"])
    assert main(["validate", str(tmp_path / "recovered")]) == 0
    assert "INCOMPLETE" in capsys.readouterr().out


def test_bad_inputs_exit_2_with_one_line(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    for kind, path in bad_inputs(tmp_path / "in", good).items():
        assert main(["validate", str(path)]) == 2, kind
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("lce-car: error:"), (kind, err)
    bogus = tmp_path / "ref.json"
    bogus.write_text("{\"format\": \"something else\"}")
    for ref in (bogus, tmp_path / "nope.json"):
        assert main(["validate", str(good), "--reference", str(ref)]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_tolerances_are_the_documented_ones():
    t = Tolerances()
    assert (t.mean_speed_rel, t.amplitude_rel, t.period_rel, t.net_work_rel) == (0.005, 0.01, 0.005, 0.01)
    assert (t.theta_abs, t.omega_abs, t.temperature_abs, t.stretch, t.replica_abs) == (1e-4, 1e-4, 1e-4, 20.0, 1e-12)
