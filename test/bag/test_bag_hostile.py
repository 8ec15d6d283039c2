"""Bags that lie (issue 11, items 5 and 6): metadata.yaml that points outside the bag or has an
unknown version, flipped bytes outside the chunks, chunks that claim absurd sizes, and repairs
that fail. Each is refused in one line before anything is allocated or written."""

from __future__ import annotations

import contextlib
import io
import os
import struct
import time
import zlib
from pathlib import Path

import pytest
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Schema

from lce_car_ros.bag.reader import MAX_CHUNK_BYTES, read_bag, scan
from lce_car_ros.bag.repair import repair
from lce_car_ros.bag.writer import MAGIC, BagWriter
from lce_car_ros.cli.main import main
from lce_car_ros.core.errors import BagError
from test.bag.test_bag_roundtrip import write_bag


def _mcap(bag: Path) -> Path:
    (path,) = bag.glob("*.mcap")
    return path


def _records(path: Path) -> list[tuple[int, int, int]]:
    """(opcode, offset, length) of every top-level record."""
    data = path.read_bytes()
    out, offset = [], len(MAGIC)
    while offset + 9 <= len(data) - len(MAGIC):
        opcode, length = struct.unpack_from("<BQ", data, offset)
        out.append((opcode, offset, length))
        offset += 9 + length
    return out


def _flip(path: Path, at: int) -> None:
    data = bytearray(path.read_bytes())
    data[at] ^= 0x01
    path.write_bytes(bytes(data))


def _cli(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, err.getvalue()


def _set_metadata(bag: Path, old: str, new: str) -> None:
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert old in text
    meta.write_text(text.replace(old, new, 1))


# ---- metadata.yaml ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["../../other/b_0.mcap", "/etc/passwd", "../outside.mcap", "sub/../../x.mcap", ""])
def test_relative_file_paths_stay_inside_the_bag(name: str, tmp_path: Path) -> None:
    other = _mcap(write_bag(tmp_path / "other" / "b")).read_bytes()
    bag = write_bag(tmp_path / "bags" / "a" / "bag")
    for outside in ("bags/other/b_0.mcap", "bags/a/outside.mcap", "bags/a/x.mcap"):  # where each name leads
        (tmp_path / outside).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / outside).write_bytes(other)
    _set_metadata(bag, f"- {_mcap(bag).name}", f"- '{name}'")
    with pytest.raises(BagError, match=r"relative_file_paths|outside the bag"):
        read_bag(bag)
    code, err = _cli("validate", str(bag))
    assert code == 2 and err.count("\n") == 1


def test_a_symlink_out_of_the_bag_is_refused(tmp_path: Path) -> None:
    other = write_bag(tmp_path / "other")
    bag = write_bag(tmp_path / "bag")
    own = _mcap(bag).name
    os.symlink(_mcap(other), bag / "link.mcap")
    _set_metadata(bag, f"- {own}", "- link.mcap")
    with pytest.raises(BagError, match="outside the bag directory"):
        read_bag(bag)


@pytest.mark.parametrize("version", ["99", "0", "'9'", "true", "9.0", "-1", "1" * 5000])
def test_unknown_metadata_versions_are_refused(version: str, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag")
    _set_metadata(bag, "version: 9", f"version: {version}")
    with pytest.raises(BagError) as err:
        read_bag(bag)
    assert "version" in str(err.value) or "integer of" in str(err.value)
    assert len(str(err.value)) < 300


def test_metadata_alias_bomb_is_refused_before_expansion(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag")
    meta = bag / "metadata.yaml"
    bomb = "".join(f"x{i}: &x{i} [" + ", ".join([f"*x{i - 1}"] * 9 if i else ["a"] * 9) + "]\n" for i in range(9))
    meta.write_text(bomb + meta.read_text())
    started = time.perf_counter()
    with pytest.raises(BagError, match="aliases"):
        read_bag(bag)
    assert time.perf_counter() - started < 15.0  # a hang bound: the expansion would take minutes


# ---- CRCs outside the chunks ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("opcode", "fragment"),
    [(Opcode.MESSAGE_INDEX, "data section CRC"), (Opcode.SCHEMA, "data section CRC"),
     (Opcode.METADATA, "data section CRC"), (Opcode.STATISTICS, "summary section CRC"),
     (Opcode.CHUNK_INDEX, "summary section CRC"), (Opcode.SUMMARY_OFFSET, "summary section CRC")],
)
def test_a_flipped_byte_outside_the_chunks_is_caught(opcode: int, fragment: str, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "bag")
    path = _mcap(bag)
    _, offset, length = next(r for r in _records(path) if r[0] == opcode)
    _flip(path, offset + 9 + length - 1)  # the record's last byte: a count, offset or text
    result = scan(path)
    assert not result.complete and fragment in (result.problem or "")
    with pytest.raises(BagError, match=fragment):
        read_bag(bag)
    if opcode in (Opcode.MESSAGE_INDEX, Opcode.STATISTICS, Opcode.CHUNK_INDEX, Opcode.SUMMARY_OFFSET):
        total = len(read_bag(write_bag(tmp_path / "same")).messages)
        assert repair(bag, tmp_path / "fixed").recovered_messages == total  # every chunk was intact
        assert len(read_bag(tmp_path / "fixed").messages) == total


def test_the_writers_crcs_are_all_set_and_verified(tmp_path: Path) -> None:
    """The checks above are not vacuous: the writer fills every CRC (none is 0)."""
    path = _mcap(write_bag(tmp_path / "bag"))
    data = path.read_bytes()
    ends = [r for r in _records(path) if r[0] == Opcode.DATA_END]
    assert len(ends) == 1 and struct.unpack_from("<I", data, ends[0][1] + 9)[0] != 0
    footer = next(r for r in _records(path) if r[0] == Opcode.FOOTER)
    assert struct.unpack_from("<I", data, footer[1] + 9 + 16)[0] != 0
    assert scan(path).complete


# ---- chunks that claim too much --------------------------------------------------------------------
def _hand_made(path: Path, chunk: Chunk) -> Path:
    b = RecordBuilder()
    Header(profile="ros2", library="hostile").write(b)
    chunk.write(b)
    DataEnd(data_section_crc=0).write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    path.mkdir()
    (path / "x_0.mcap").write_bytes(MAGIC + b.end() + MAGIC)
    return path


def test_a_chunk_claiming_a_terabyte_is_refused_without_allocating(tmp_path: Path) -> None:
    for compression in ("", "zstd", "lz4"):
        chunk = Chunk(compression=compression, data=b"\x00" * 64, message_start_time=0, message_end_time=0,
                      uncompressed_crc=0, uncompressed_size=1 << 40)
        bag = _hand_made(tmp_path / f"tb{compression}", chunk)
        result = scan(_mcap(bag))
        assert f"at most {MAX_CHUNK_BYTES}" in (result.problem or ""), compression


def test_a_zstd_bomb_is_never_decompressed_past_its_claimed_size(tmp_path: Path) -> None:
    compressor = zstandard.ZstdCompressor().compressobj()
    zeros = bytes(1 << 20)
    payload = b"".join(compressor.compress(zeros) for _ in range(200)) + compressor.flush()  # 200 MiB of zeros
    chunk = Chunk(compression="zstd", data=payload, message_start_time=0, message_end_time=0,
                  uncompressed_crc=zlib.crc32(b""), uncompressed_size=1000)
    bag = _hand_made(tmp_path / "bomb", chunk)
    started = time.perf_counter()
    result = scan(_mcap(bag))
    assert time.perf_counter() - started < 15.0  # a hang bound
    assert "decompresses to more than 1000 bytes" in (result.problem or "")


# ---- repair writes nothing when it fails -------------------------------------------------------------
def test_repair_of_a_non_ros_mcap_writes_nothing_and_a_retry_says_the_same(tmp_path: Path) -> None:
    b = RecordBuilder()
    Header(profile="", library="someone else").write(b)
    DataEnd(data_section_crc=0).write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    src = tmp_path / "foreign"
    src.mkdir()
    (src / "foreign_0.mcap").write_bytes(MAGIC + b.end() + MAGIC)
    for _ in range(2):
        code, err = _cli("bag", "repair", str(src), "--out", str(tmp_path / "x.rep"))
        assert code == 2 and "profile" in err and err.count("\n") == 1
        assert not (tmp_path / "x.rep").exists()


def test_repair_out_under_a_file_is_one_line(tmp_path: Path) -> None:
    src = write_bag(tmp_path / "bag")
    (tmp_path / "file").write_text("x")
    code, err = _cli("bag", "repair", str(src), "--out", str(tmp_path / "file" / "rep"))
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert (tmp_path / "file").read_text() == "x"


def test_repair_that_fails_midway_removes_its_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = write_bag(tmp_path / "bag")
    calls = {"n": 0}
    real = BagWriter.write

    def full_disk(self: BagWriter, *args: object, **kwargs: object) -> None:
        calls["n"] += 1
        if calls["n"] > 20:
            raise OSError(28, "No space left on device")
        real(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(BagWriter, "write", full_disk)
    with pytest.raises(BagError, match="No space left on device; nothing written"):
        repair(src, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_repair_of_a_topic_the_writer_cannot_hold_writes_nothing(tmp_path: Path) -> None:
    b = RecordBuilder()
    Header(profile="ros2", library="hostile").write(b)
    Schema(id=1, name="std_msgs/msg/String", encoding="ros2msg", data=b"string data").write(b)
    Channel(id=1, topic="relative_name", message_encoding="cdr", schema_id=1, metadata={}).write(b)
    src = tmp_path / "relative"
    src.mkdir()
    (src / "relative_0.mcap").write_bytes(MAGIC + b.end())  # cut after the channel: damaged
    with pytest.raises(BagError, match="topic name"):
        repair(src, tmp_path / "out")
    assert not (tmp_path / "out").exists()
