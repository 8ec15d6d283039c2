"""Failed starts and killed repairs leave nothing that blocks a retry (issue 20, item 8).

Before: ``sim --bag full/x`` on a full disk exited 2 ("No space left on device", no path) and
left ``full/x/x_0.mcap`` at 0 bytes, so the retry was refused as "already exists"; ``bag repair``
on a full disk did the same; a SIGKILL during ``bag repair --out X`` left a partial bag at X.
The full disk is simulated as in test_disk_full.py (the writer's file writes fail with ENOSPC)."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from lce_car_ros.bag import writer
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.bag.repair import repair
from lce_car_ros.cli.main import main
from lce_car_ros.core.errors import BagError
from test.bag.twin_bag import write_twin_bag
from test.faults.helpers import REPO, child_env


def _full(self: Any, data: bytes) -> None:
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_writer_that_cannot_start_removes_its_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    emit = writer.BagWriter._emit
    monkeypatch.setattr(writer.BagWriter, "_emit", _full)
    bag = tmp_path / "full" / "x"
    with pytest.raises(BagError) as err:
        writer.BagWriter(bag)
    assert str(bag / "x_0.mcap") in str(err.value) and "No space left on device" in str(err.value)
    assert not bag.exists()
    monkeypatch.setattr(writer.BagWriter, "_emit", emit)
    writer.BagWriter(bag).close()  # the retry
    assert read_bag(bag).scan.complete


@pytest.mark.ros
def test_sim_on_a_full_disk_names_the_path_and_the_retry_works(ros_domain: int, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch,
                                                                capfd: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("rclpy")
    emit = writer.BagWriter._emit
    monkeypatch.setattr(writer.BagWriter, "_emit", _full)
    bag = tmp_path / "full" / "x"
    capfd.readouterr()
    assert main(["sim", "--duration", "0.5", "--bag", str(bag), "--quiet"]) == 2
    lines = [ln for ln in capfd.readouterr().err.strip().splitlines() if not ln.startswith("[INFO]")]
    assert len(lines) == 1 and str(bag) in lines[0] and "No space left on device" in lines[0], lines
    assert not bag.exists()
    monkeypatch.setattr(writer.BagWriter, "_emit", emit)
    assert main(["sim", "--duration", "0.5", "--bag", str(bag), "--quiet"]) == 0
    assert read_bag(bag).scan.complete


def test_repair_on_a_full_disk_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    source = write_twin_bag(tmp_path / "run", exchanges=40)
    monkeypatch.setattr(writer.BagWriter, "_emit", _full)
    out = tmp_path / "out"
    with pytest.raises(BagError) as err:
        repair(source, out)
    assert "No space left on device" in str(err.value) and str(tmp_path) in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no out, no temporary


KILLED_REPAIR = """
import sys, time
from lce_car_ros.bag import writer
from lce_car_ros.bag.repair import repair
write = writer.BagWriter.write
count = [0]
def slow(self, *args, **kwargs):
    count[0] += 1
    if count[0] == 100:
        print("half-way", flush=True)
        time.sleep(600)
    write(self, *args, **kwargs)
writer.BagWriter.write = slow
repair(sys.argv[1], sys.argv[2])
"""


def test_a_killed_repair_leaves_no_partial_bag_under_its_name(tmp_path: Path) -> None:
    source = write_twin_bag(tmp_path / "run", exchanges=40)
    out = tmp_path / "out"
    child = subprocess.Popen([sys.executable, "-c", KILLED_REPAIR, str(source), str(out)], cwd=REPO,
                             env=child_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "half-way"
        partial = [p for p in tmp_path.iterdir() if p.name.startswith(".out.partial-")]
        assert len(partial) == 1 and (partial[0] / "out_0.mcap").stat().st_size > 0
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert not out.exists()  # nothing under the name asked for
    time.sleep(0.1)
    report = repair(source, out)  # the retry is not blocked
    assert read_bag(out).scan.complete and report.recovered_messages == len(read_bag(source).messages)
    assert (out / "out_0.mcap").is_file()
