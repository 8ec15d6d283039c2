"""The smaller silent acceptances of issue 20 (Found, item 10), each refused or named in one line:
``sim --bag ''`` (recorded to runs/<time>), a symlinked .mcap leading out of a bag directory
without metadata.yaml (followed by the reader and by repair), ``message_count: lots`` in
metadata.yaml (ignored), a malformed ``lce_car_ros.run`` custom_data (the planned duration
dropped silently), and ``validate --replay`` into a running twin (25 foreign messages for it)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lce_car_ros.analysis.bag_series import RUN_KEY, load_run
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.bag.repair import repair
from lce_car_ros.cli.main import main
from lce_car_ros.core.errors import BagError
from test.bag.test_bag_roundtrip import write_bag
from test.bag.twin_bag import write_twin_bag
from test.faults.helpers import child_env
from test.fuzz.bags import rewrite


def _one_line(capsys: pytest.CaptureFixture[str], *words: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err


def test_an_empty_bag_name_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    for empty in ("", " "):
        assert main(["sim", "--duration", "1", "--bag", empty]) == 2
        _one_line(capsys, "--bag: got", "allowed: a new directory path")
    assert list(tmp_path.iterdir()) == []  # no runs/<time>


def test_a_symlinked_mcap_out_of_the_directory_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    real = write_bag(tmp_path / "real")
    (real / "metadata.yaml").unlink()
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "x_0.mcap").symlink_to(next(real.glob("*.mcap")))
    with pytest.raises(BagError, match="symbolic link that leads outside the bag directory"):
        read_bag(bag)
    with pytest.raises(BagError, match="symbolic link that leads outside the bag directory"):
        repair(bag, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    for command in (["bag", "info", str(bag)], ["bag", "repair", str(bag), "--out", str(tmp_path / "o2")]):
        assert main(command) == 2
        _one_line(capsys, "x_0.mcap", "outside the bag directory")
    inside = tmp_path / "inside"  # a link within the directory is still fine
    inside.mkdir()
    (inside / "data.bin").write_bytes(next(real.glob("*.mcap")).read_bytes())
    (inside / "x_0.mcap").symlink_to(inside / "data.bin")
    assert read_bag(inside).scan.complete


@pytest.mark.parametrize("count", ["lots", "-1", "1.5", "true"])
def test_a_message_count_that_is_not_a_count_is_refused(count: str, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag")
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert "  message_count: " in text
    lines = [f"  message_count: {count}" if line.startswith("  message_count: ") else line
             for line in text.splitlines()]
    meta.write_text("\n".join(lines) + "\n")
    with pytest.raises(BagError, match=r"metadata\.yaml: message_count .*allowed: a whole number"):
        read_bag(bag)


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_twin_bag(tmp_path_factory.mktemp("src") / "run", exchanges=40)


@pytest.mark.parametrize("info", ["not json", "[1, 2]", '"200"', '{"duration": "lots"}', '{"duration": -5}',
                                  '{"duration": 1e999}', '{"exchange_dt": true}'])
def test_a_malformed_run_info_is_named(info: str, source: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    bag = rewrite(source, tmp_path / "bag", lambda _t, _i, d: d, {RUN_KEY: info})
    with pytest.raises(BagError, match=RUN_KEY):
        load_run(bag)
    assert main(["analyze", str(bag)]) == 2
    _one_line(capsys, RUN_KEY)


def test_a_well_formed_run_info_still_gives_the_planned_duration(source: Path) -> None:
    assert json.loads(read_bag(source).custom_data[RUN_KEY])["duration"] == pytest.approx(2.0)
    assert load_run(source).coverage.planned_t_end == pytest.approx(2.0)


@pytest.mark.ros
def test_validate_replay_into_a_running_twin_is_refused(ros_domain: int, source: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("rclpy")
    sim = subprocess.Popen([sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--duration", "0", "--rtf", "1",
                            "--no-record", "--json"], cwd=tmp_path, env=child_env(), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        assert sim.stderr is not None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "v̄ so far" not in (sim.stderr.readline() or "v̄ so far"):
            pass
        assert sim.poll() is None
        assert main(["validate", str(source), "--replay"]) == 2
        _one_line(capsys, "a twin is running", "nothing replayed", "/lce_engine")
    finally:
        sim.terminate()
        out, _ = sim.communicate(timeout=30)
    summary = json.loads(out)
    assert summary["foreign_messages"] == 0 and summary["interrupted"]  # the twin saw no replayed message
