"""A total reading budget (issue 20, item 2): decompressed bytes and messages, checked before
allocating, in every reader (scan, read_bag, analyze, bag info) and in repair. The bombs are
those of the issue made small (:mod:`test.bag.bombs`), against a budget made small with the
environment variables that raise it."""

from __future__ import annotations

from pathlib import Path

import pytest

from lce_car_ros.bag import reader
from lce_car_ros.bag.reader import (
    BYTES_ENV,
    DEFAULT_MAX_BYTES,
    DEFAULT_MAX_MESSAGES,
    MESSAGES_ENV,
    ReadBudget,
    ReadBudgetError,
    read_bag,
    scan,
)
from lce_car_ros.bag.repair import repair
from lce_car_ros.cli.main import main
from lce_car_ros.core.errors import BagError
from test.bag.bombs import MIB, chunk_bomb, message_bomb
from test.bag.test_bag_roundtrip import write_bag


def test_the_default_budget_refuses_the_issues_bombs_and_holds_a_soak() -> None:
    assert 8 * 256 * MIB > DEFAULT_MAX_BYTES >= 2 * 460 * MIB  # 8 chunks of 256 MiB; a 200,000-exchange soak
    assert 8_600_000 > DEFAULT_MAX_MESSAGES >= 200_000 * 15


def test_chunks_over_the_byte_budget_are_refused_before_decompressing(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    bag = chunk_bomb(tmp_path / "bomb", chunks=8, chunk_bytes=256 << 10)  # 8 chunks of 256 KiB
    assert (bag / "x_0.mcap").stat().st_size < 8 * 4096
    assert scan(bag / "x_0.mcap").complete  # a valid bag under the default budget
    calls: list[int] = []
    real = reader._decompressed

    def counted(chunk: object) -> bytes:
        calls.append(1)
        return real(chunk)  # type: ignore[arg-type]

    monkeypatch.setattr(reader, "_decompressed", counted)
    monkeypatch.setenv(BYTES_ENV, str(1 << 20))  # 4 chunks fit
    with pytest.raises(ReadBudgetError) as err:
        scan(bag / "x_0.mcap")
    assert len(calls) == 4  # the fifth was refused on its claim, not decompressed
    message = str(err.value)
    assert "\n" not in message and f"reading budget of {1 << 20} bytes" in message and BYTES_ENV in message
    assert str(bag / "x_0.mcap") in message


def test_a_chunk_of_many_empty_messages_is_refused_at_the_message_budget(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    bag = message_bomb(tmp_path / "bomb", messages=50_000)
    assert len(scan(bag / "x_0.mcap").messages) == 50_000
    monkeypatch.setenv(MESSAGES_ENV, "1000")
    made: list[int] = []
    read = reader.Message.read

    def counted(*args: object) -> object:
        made.append(1)
        return read(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(reader.Message, "read", counted)
    with pytest.raises(ReadBudgetError) as err:
        scan(bag / "x_0.mcap")
    assert "more than 1000 messages" in str(err.value) and MESSAGES_ENV in str(err.value)
    assert made == []  # counted from the record headers: refused before any message was made


def test_messages_outside_chunks_count_too(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = write_bag(tmp_path / "bag")
    held = len(read_bag(bag).messages)
    monkeypatch.setenv(MESSAGES_ENV, str(held - 1))
    with pytest.raises(ReadBudgetError, match=f"more than {held - 1} messages"):
        read_bag(bag)
    monkeypatch.setenv(MESSAGES_ENV, str(held))
    assert len(read_bag(bag).messages) == held


@pytest.mark.parametrize("command", [["bag", "info"], ["analyze"], ["validate"], ["bag", "repair"]])
def test_every_command_refuses_it_in_one_line(command: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bag = chunk_bomb(tmp_path / "bomb", chunks=8, chunk_bytes=256 << 10)
    monkeypatch.setenv(BYTES_ENV, str(1 << 20))
    out = tmp_path / "out"
    extra = ["--out", str(out)] if command == ["bag", "repair"] else []
    assert main([*command, str(bag), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "reading budget" in err and BYTES_ENV in err, err
    assert not out.exists()


def test_repair_refuses_an_over_budget_bag_and_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = message_bomb(tmp_path / "bomb", messages=5000)
    monkeypatch.setenv(MESSAGES_ENV, "100")
    with pytest.raises(ReadBudgetError):
        repair(bag, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["0", "-5", "1e9", "lots", "１０"])
def test_a_bad_budget_is_named(value: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = write_bag(tmp_path / "bag")
    monkeypatch.setenv(BYTES_ENV, value)
    with pytest.raises(BagError, match=BYTES_ENV):
        read_bag(bag)
    assert ReadBudget() == ReadBudget(DEFAULT_MAX_BYTES, DEFAULT_MAX_MESSAGES)
