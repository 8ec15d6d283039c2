"""Hostile but valid ros2 MCAP bags (issue 20, item 2), small in the tests, full-size by hand:

    .venv/bin/python -m test.bag.bombs chunks OUT_DIR      # 8 zstd chunks of ~8 KB, each 256 MiB decompressed
    .venv/bin/python -m test.bag.bombs messages OUT_DIR    # one zstd chunk of 8.6 M empty messages

Each is a complete MCAP file (header, chunks, DataEnd, footer) in ``OUT_DIR/x_0.mcap`` with no
metadata.yaml. ``lce-car bag info OUT_DIR`` refuses both in one line naming the reading budget."""

from __future__ import annotations

import sys
import zlib
from pathlib import Path

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema

from lce_car_ros.bag.writer import MAGIC

MIB = 1 << 20
PAD_OPCODE = 0x80  # MCAP's user range: a reader skips it


def _write(path: Path, chunks: list[Chunk]) -> Path:
    b = RecordBuilder()
    Header(profile="ros2", library="bomb").write(b)
    for chunk in chunks:
        chunk.write(b)
    DataEnd(data_section_crc=0).write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    path.mkdir(parents=True)
    (path / "x_0.mcap").write_bytes(MAGIC + b.end() + MAGIC)
    return path


def _zstd_chunk(prefix: bytes, zeros: int) -> Chunk:
    """A chunk of ``prefix`` then one padding record of ``zeros`` zero bytes, zstd-compressed."""
    head = prefix + bytes([PAD_OPCODE]) + zeros.to_bytes(8, "little")
    compressor = zstandard.ZstdCompressor().compressobj()
    block = bytes(MIB)
    parts = [compressor.compress(head)]
    crc = zlib.crc32(head)
    left = zeros
    while left:
        piece = block[: min(left, MIB)]
        parts.append(compressor.compress(piece))
        crc = zlib.crc32(piece, crc)
        left -= len(piece)
    parts.append(compressor.flush())
    return Chunk(compression="zstd", data=b"".join(parts), message_start_time=0, message_end_time=0,
                 uncompressed_crc=crc, uncompressed_size=len(head) + zeros)


def chunk_bomb(path: Path, chunks: int = 8, chunk_bytes: int = 256 * MIB) -> Path:
    """``chunks`` zstd chunks, each decompressing to ``chunk_bytes`` (a valid padding record)."""
    return _write(path, [_zstd_chunk(b"", chunk_bytes - 9) for _ in range(chunks)])


def message_bomb(path: Path, messages: int = 8_600_000) -> Path:
    """One zstd chunk: a schema, a channel and ``messages`` empty messages on it."""
    b = RecordBuilder()
    Schema(id=1, name="std_msgs/msg/Empty", encoding="ros2msg", data=b"").write(b)
    Channel(id=1, schema_id=1, topic="/e", message_encoding="cdr", metadata={}).write(b)
    head = b.end()
    one = RecordBuilder()
    Message(channel_id=1, sequence=0, log_time=0, publish_time=0, data=b"").write(one)
    record = one.end()
    compressor = zstandard.ZstdCompressor().compressobj()
    parts = [compressor.compress(head)]
    crc = zlib.crc32(head)
    batch = record * 100_000
    left = messages
    while left:
        piece = batch[: min(left, 100_000) * len(record)]
        parts.append(compressor.compress(piece))
        crc = zlib.crc32(piece, crc)
        left -= len(piece) // len(record)
    parts.append(compressor.flush())
    size = len(head) + messages * len(record)
    return _write(path, [Chunk(compression="zstd", data=b"".join(parts), message_start_time=0,
                               message_end_time=0, uncompressed_crc=crc, uncompressed_size=size)])


if __name__ == "__main__":
    kind, out = sys.argv[1], Path(sys.argv[2])
    made = chunk_bomb(out) if kind == "chunks" else message_bomb(out)
    print(made, (made / "x_0.mcap").stat().st_size, "bytes")
