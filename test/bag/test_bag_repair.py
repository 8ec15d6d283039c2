"""Damaged bags: strict reading refuses them in one line; repair recovers whole chunks only."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lce_car_ros.bag.reader import read_bag, scan
from lce_car_ros.bag.repair import REPAIR_KEY, repair
from lce_car_ros.bag.writer import BagWriter, TopicSpec
from lce_car_ros.core.errors import BagError
from test.bag.synthetic import cdr
from test.bag.test_bag_roundtrip import COUNTS, write_bag

REPO = Path(__file__).resolve().parents[2]
TEMPERATURE = "sensor_msgs/msg/Temperature"


def _snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _truncated_copy(src: Path, dst: Path, keep: int) -> Path:
    dst.mkdir()
    (mcap,) = src.glob("*.mcap")
    (dst / mcap.name).write_bytes(mcap.read_bytes()[:keep])
    return dst


def test_truncated_bag_is_refused_then_repaired_to_a_prefix(tmp_path: Path):
    full = write_bag(tmp_path / "full")
    total = sum(COUNTS.values())
    size = next(full.glob("*.mcap")).stat().st_size
    for fraction in (0.3, 0.5):
        src = _truncated_copy(full, tmp_path / f"cut{fraction}", int(size * fraction))
        before = _snapshot(src)
        with pytest.raises(BagError, match=r"damaged: truncated.*lce-car bag repair"):
            read_bag(src)
        report = repair(src, tmp_path / f"fixed{fraction}")
        assert _snapshot(src) == before  # the source is untouched
        assert not report.complete_source and "truncated" in (report.problem or "")
        fixed = read_bag(tmp_path / f"fixed{fraction}")
        assert 0 < len(fixed.messages) < total
        assert len(fixed.messages) == report.recovered_messages
        original = read_bag(full).messages
        assert [m.data for m in fixed.messages] == [m.data for m in original[: len(fixed.messages)]]
        info = json.loads(fixed.custom_data[REPAIR_KEY])
        assert info["recovered_messages"] == len(fixed.messages) and info["file_bytes"] == int(size * fraction)
        assert fixed.custom_data["lce_car_ros.parameters"] == "{}"  # the start record survived


def test_bad_chunk_crc_stops_the_walk_at_that_chunk(tmp_path: Path):
    full = write_bag(tmp_path / "full")
    mcap = next(full.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    # flip one byte in the middle of the file: inside some chunk's payload
    middle = len(data) // 2
    data[middle] ^= 0xFF
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / mcap.name).write_bytes(bytes(data))
    result = scan(bad / mcap.name)
    assert not result.complete
    assert "CRC" in (result.problem or "") or "corrupt" in (result.problem or "")
    with pytest.raises(BagError, match="damaged"):
        read_bag(bad)
    report = repair(bad, tmp_path / "fixed")
    recovered = read_bag(tmp_path / "fixed").messages
    assert 0 < report.recovered_messages == len(recovered) < sum(COUNTS.values())


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (os.urandom(4096), "not an MCAP file"),
        (b"\x89MCA", "truncated inside the MCAP magic"),
        (b"", "truncated inside the MCAP magic"),
    ],
)
def test_garbage_is_refused_by_reader_and_repair(tmp_path: Path, content: bytes, message: str):
    d = tmp_path / "junk"
    d.mkdir()
    (d / "junk_0.mcap").write_bytes(content)
    with pytest.raises(BagError, match=message):
        read_bag(d)
    with pytest.raises(BagError, match="nothing recoverable"):
        repair(d, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_paths_that_are_not_bags(tmp_path: Path):
    with pytest.raises(BagError, match="no such file"):
        read_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        read_bag(tmp_path / "empty")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match="not a bag"):
        read_bag(tmp_path / "notes.txt")
    (tmp_path / "yaml").mkdir()
    (tmp_path / "yaml" / "metadata.yaml").write_text("just: [a, list")
    with pytest.raises(BagError, match="metadata"):
        read_bag(tmp_path / "yaml")


def test_repair_refuses_an_existing_output(tmp_path: Path):
    full = write_bag(tmp_path / "full")
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagError, match="already exists"):
        repair(full, tmp_path / "taken")
    with pytest.raises(BagError, match="already exists"):
        repair(full, full)


WRITER_CHILD = """
import sys, time
from lce_car_ros.bag.writer import BagWriter, TopicSpec
from test.bag.synthetic import cdr, stamp_ns
w = BagWriter(sys.argv[1], custom_data={"run": "kill-test"})
w.add_topic(TopicSpec("/t", "sensor_msgs/msg/Temperature"))
k = 0
while True:
    w.write("/t", cdr("sensor_msgs/msg/Temperature", k), stamp_ns(k))
    print(k, time.time(), flush=True)
    k += 1
    time.sleep(0.002)
"""


def test_sigkill_loses_nothing_older_than_one_second(tmp_path: Path):
    bag = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-c", WRITER_CHILD, str(bag)], stdout=subprocess.PIPE, text=True,
                             env=env, cwd=REPO)
    assert child.stdout is not None
    written: list[tuple[int, float]] = []
    deadline = time.time() + 30
    while time.time() < deadline:
        line = child.stdout.readline()
        k, wall = line.split()
        written.append((int(k), float(wall)))
        if written[-1][1] - written[0][1] > 2.5:
            break
    killed_at = time.time()
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    written += [(int(k), float(w)) for k, w in (ln.split() for ln in child.stdout.read().splitlines())]
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match="repair"):
        read_bag(bag)
    report = repair(bag, tmp_path / "recovered")
    recovered = {int(m.log_time // 100_000_000) for m in read_bag(tmp_path / "recovered").messages}
    must_have = {k for k, wall in written if wall < killed_at - 1.0}
    assert len(must_have) > 100
    assert must_have <= recovered, f"lost {sorted(must_have - recovered)[:5]}..."
    assert report.recovered_messages == len(recovered)
    assert read_bag(tmp_path / "recovered").custom_data["run"] == "kill-test"


def test_sync_interval_bounds_what_is_on_disk(tmp_path: Path):
    w = BagWriter(tmp_path / "b", flush_interval_s=0.05)
    w.add_topic(TopicSpec("/t", TEMPERATURE))
    w.write("/t", cdr(TEMPERATURE, 0), 0)
    assert len(scan(w.path).messages) == 0  # still in the open chunk
    time.sleep(0.06)
    w.flush_if_due()
    assert len(scan(w.path).messages) == 1  # flushed by the timer path, before close
    w.close()
    assert scan(w.path).complete
