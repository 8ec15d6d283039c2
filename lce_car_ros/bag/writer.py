"""Writing a rosbag2 bag (``metadata.yaml`` version 9 + one MCAP file), crash-safe, ROS-free.

Layout, as rosbag2's MCAP storage plugin writes it (rosbag2_storage_mcap ``mcap_storage.cpp``)::

    DIR/
      metadata.yaml            written at close (atomically: temporary file + rename)
      DIR_0.mcap               profile "ros2"; schemas "ros2msg" with the full definitions;
                               channels "cdr" with metadata offered_qos_profiles (YAML string)
                               and topic_type_hash (RIHS01)

Crash safety: Schema and Channel records go to the data section as soon as a topic is added,
before any message of theirs. Messages are collected in a chunk that is closed, written,
flushed and ``fsync``-ed when it reaches ``chunk_bytes`` or when ``flush_interval_s`` of wall
time has passed since the last flush (checked on every write and by :meth:`flush_if_due`,
which a recorder calls from a timer). So after SIGKILL, every message written more than
``flush_interval_s`` (default 0.25 s) plus one write before the kill is in a complete chunk
with its CRC, and :mod:`lce_car_ros.bag.repair` recovers it. A metadata record
``lce_car_ros`` with ``custom_data`` is written and synced at open, so the parameter snapshot
survives a kill too.

:meth:`close` writes the summary (schemas, channels, statistics, chunk indexes, metadata
indexes, summary offsets, footer with CRC), a ``rosbag2`` metadata record holding the
serialized metadata (as rosbag2 does) and ``metadata.yaml``.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import time
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding

from lce_car_ros.bag import schemas
from lce_car_ros.bag.qos import Qos, dump_profiles
from lce_car_ros.core.errors import BagError

MAGIC = b"\x89MCAP0\r\n"
METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
LIBRARY = "lce_car_ros bag writer (mcap records)"
START_RECORD = "lce_car_ros"  # MCAP metadata record written at open: the custom_data snapshot
# Messages a recorder saw but did not write because they belong to another run (docs/faults.md,
# "Hostile neighbours"), and the other nodes it saw publishing on topics that carry no run id: a
# JSON object ``{"ignored": N, "by_topic": {topic: n}}``, with ``"publishers": {topic: [node, ...]}``
# when there were any, as a metadata record of this name (written again whenever it grew, so a
# repaired bag keeps the last one synced) and as this key of ``custom_data``. Absent when there
# were neither.
FOREIGN_KEY = "lce_car_ros.foreign"
DEFAULT_FLUSH_INTERVAL_S = 0.25
DEFAULT_CHUNK_BYTES = 256 * 1024
COMPRESSIONS = ("none", "lz4", "zstd")


def foreign_publishers_line(publishers: Mapping[str, Iterable[str]]) -> str:
    """One clause naming the ``publishers`` of a :data:`FOREIGN_KEY` record, per topic (the
    recorder's exit warning, ``lce-car sim``'s, ``analyze``'s and ``validate``'s)."""
    named = "; ".join(f"{t} by {', '.join(sorted(nodes))}" for t, nodes in sorted(publishers.items()))
    return f"topics without a run id had publishers other than the twin's, whose messages may be in the bag: {named}"


@dataclass(frozen=True)
class TopicSpec:
    """A topic to record: name, type (``pkg/msg/Type``), the QoS its publishers offered."""

    name: str
    type: str
    offered_qos: tuple[Qos, ...] = (Qos(),)
    serialization_format: str = MessageEncoding.CDR

    def __post_init__(self) -> None:
        if not self.name.startswith("/"):
            raise BagError(f"topic name {self.name!r}: allowed: an absolute name starting with '/'")
        object.__setattr__(self, "type", schemas.canonical_type(self.type))


@dataclass
class _TopicState:
    spec: TopicSpec
    channel_id: int
    count: int = 0


@dataclass
class _OpenChunk:
    builder: RecordBuilder = field(default_factory=RecordBuilder)
    indexes: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    start: int = 0
    end: int = 0
    messages: int = 0


def _end(builder: RecordBuilder) -> bytes:
    """The bytes a RecordBuilder collected (and reset it)."""
    data: bytes = builder.end()  # type: ignore[no-untyped-call]
    return data


def ros_distro() -> str:
    return os.environ.get("ROS_DISTRO", "jazzy")


def create_bag_directory(directory: str | Path) -> Path:
    """Create ``directory`` (parents too); :class:`BagError` if it exists already."""
    path = Path(directory)
    if path.exists():
        raise BagError(f"{path}: already exists; refusing to overwrite a bag (choose a new directory)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file where a parent directory should be, no permission, read-only
        raise BagError(f"{path}: cannot create its parent directory: {exc.strerror or exc}") from None
    try:
        path.mkdir()
    except FileExistsError:
        raise BagError(f"{path}: already exists; refusing to overwrite a bag (choose a new directory)") from None
    except OSError as exc:
        raise BagError(f"{path}: cannot create the bag directory: {exc.strerror or exc}") from None
    return path


class BagWriter:
    """Write one rosbag2 MCAP bag into a new directory. Not thread-safe: call from one thread."""

    def __init__(
        self,
        directory: str | Path,
        *,
        custom_data: Mapping[str, str] | None = None,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        compression: str = "none",
        file_stem: str | None = None,
    ) -> None:
        """``file_stem``: the MCAP file's name before ``_0.mcap`` (default: the directory's name; a
        bag written under a temporary directory name and renamed at the end gives its final one).
        A start that fails (a full disk, no permission) removes the directory it made, so a retry
        is not refused as "already exists" (issue 20 item 8)."""
        if compression not in COMPRESSIONS:
            raise BagError(f"compression: got {compression!r}; allowed: one of {', '.join(COMPRESSIONS)}")
        self.directory = create_bag_directory(directory)
        self.file_name = f"{file_stem or self.directory.name}_0.mcap"
        self.path = self.directory / self.file_name
        self._fh: io.BufferedWriter | None = None
        try:
            self._start(custom_data, flush_interval_s, chunk_bytes, compression)
        except BaseException as exc:
            self.discard()
            if isinstance(exc, OSError):
                raise BagError(f"{self.path}: cannot start the bag: {exc.strerror or exc}; nothing kept (its "
                               "directory is removed)") from None
            raise

    def _start(self, custom_data: Mapping[str, str] | None, flush_interval_s: float, chunk_bytes: int,
               compression: str) -> None:
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self._flush_interval = float(flush_interval_s)
        self._chunk_bytes = int(chunk_bytes)
        self._compression = compression
        self._fh = open(self.path, "xb")  # noqa: SIM115 - kept open until close()
        self._offset = 0
        self._data_crc = 0
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topics: dict[str, _TopicState] = {}
        self._chunk = _OpenChunk()
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._message_count = 0
        self._start_time: int | None = None
        self._end_time = 0
        self._last_flush = time.monotonic()
        self.closed = False
        self._emit(MAGIC)
        b = RecordBuilder()
        Header(profile=Profile.ROS2, library=LIBRARY).write(b)
        self._emit(_end(b))
        self._write_metadata_record(START_RECORD, self.custom_data)
        self.flush()

    # ---- topics and messages -------------------------------------------------------------
    def add_topic(self, spec: TopicSpec) -> None:
        """Declare a topic (idempotent for the same spec); writes its Schema and Channel now."""
        if self.closed:
            raise BagError(f"{self.directory}: bag already closed")
        existing = self._topics.get(spec.name)
        if existing is not None:
            if existing.spec.type != spec.type:
                raise BagError(f"topic {spec.name}: already recorded as {existing.spec.type}, got {spec.type}")
            return
        schema = self._schemas.get(spec.type)
        b = RecordBuilder()
        if schema is None:
            text = schemas.full_definition(spec.type)
            schema = Schema(
                id=len(self._schemas) + 1, name=spec.type, encoding=SchemaEncoding.ROS2, data=text.encode("utf-8")
            )
            self._schemas[spec.type] = schema
            schema.write(b)
        channel = Channel(
            id=len(self._channels) + 1,
            topic=spec.name,
            message_encoding=spec.serialization_format,
            schema_id=schema.id,
            metadata={
                "offered_qos_profiles": dump_profiles(spec.offered_qos),
                "topic_type_hash": schemas.type_hash(spec.type),
            },
        )
        channel.write(b)
        self._channels[channel.id] = channel
        self._topics[spec.name] = _TopicState(spec, channel.id)
        self._emit(_end(b))

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of ``topic`` received at ``log_time_ns``."""
        if self.closed:
            raise BagError(f"{self.directory}: bag already closed")
        state = self._topics.get(topic)
        if state is None:
            raise BagError(f"topic {topic}: not added to the bag (add_topic first)")
        log_time = int(log_time_ns)
        if log_time < 0:
            raise BagError(f"topic {topic}: log time {log_time} ns; allowed: >= 0")
        chunk = self._chunk
        offset = chunk.builder.count
        Message(
            channel_id=state.channel_id,
            sequence=state.count,
            log_time=log_time,
            publish_time=log_time if publish_time_ns is None else int(publish_time_ns),
            data=bytes(data),
        ).write(chunk.builder)
        chunk.indexes.setdefault(state.channel_id, []).append((log_time, offset))
        chunk.start = log_time if chunk.messages == 0 else min(chunk.start, log_time)
        chunk.end = max(chunk.end, log_time) if chunk.messages else log_time
        chunk.messages += 1
        state.count += 1
        self._message_count += 1
        self._start_time = log_time if self._start_time is None else min(self._start_time, log_time)
        self._end_time = max(self._end_time, log_time)
        if chunk.builder.count >= self._chunk_bytes:
            self.flush()
        else:
            self.flush_if_due()

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write an MCAP metadata record now (between chunks; synced with the next flush). A
        reader keeps the last record of each name."""
        if self.closed:
            raise BagError(f"{self.directory}: bag already closed")
        self._write_metadata_record(name, values)

    def flush_if_due(self) -> None:
        """Flush when ``flush_interval_s`` of wall time has passed since the last flush."""
        if not self.closed and time.monotonic() - self._last_flush >= self._flush_interval:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk (if any), write it with its message indexes, flush and fsync."""
        if self._fh is None:
            return
        self._finish_chunk()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._last_flush = time.monotonic()

    @property
    def message_counts(self) -> dict[str, int]:
        return {name: s.count for name, s in self._topics.items()}

    @property
    def topics(self) -> tuple[TopicSpec, ...]:
        return tuple(s.spec for s in self._topics.values())

    # ---- closing ---------------------------------------------------------------------------
    def close(self) -> Path:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``; returns the directory."""
        if self.closed:
            return self.directory
        self._finish_chunk()
        metadata = self.metadata()
        self._write_metadata_record("rosbag2", {"serialized_metadata": dump_yaml(metadata)})
        b = RecordBuilder()
        DataEnd(data_section_crc=self._data_crc).write(b)
        self._emit(_end(b))
        self._write_summary()
        assert self._fh is not None
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self._fh = None
        self.closed = True
        write_metadata_yaml(self.directory, metadata)
        return self.directory

    def discard(self) -> None:
        """Give up this bag: close the file unfinished and remove the directory this writer made."""
        if self._fh is not None:
            with contextlib.suppress(OSError):
                self._fh.close()
            self._fh = None
        self.closed = True
        shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping (version 9) of what was written so far."""
        start = self._start_time or 0
        duration = self._end_time - start if self._message_count else 0
        topics = [
            {
                "topic_metadata": {
                    "name": s.spec.name,
                    "type": s.spec.type,
                    "serialization_format": s.spec.serialization_format,
                    "offered_qos_profiles": [q.as_yaml_node() for q in s.spec.offered_qos],
                    "type_description_hash": schemas.type_hash(s.spec.type),
                },
                "message_count": s.count,
            }
            for s in self._topics.values()
        ]
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [
                {
                    "path": self.file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self._message_count,
                }
            ],
            "custom_data": dict(self.custom_data),
            "ros_distro": ros_distro(),
        }

    # ---- internals ---------------------------------------------------------------------------
    def _emit(self, data: bytes) -> None:
        assert self._fh is not None
        self._fh.write(data)
        self._offset += len(data)
        self._data_crc = zlib.crc32(data, self._data_crc)

    def _write_metadata_record(self, name: str, values: Mapping[str, str]) -> None:
        b = RecordBuilder()
        Metadata(name=name, metadata=dict(values)).write(b)
        data = _end(b)
        self._metadata_indexes.append(MetadataIndex(offset=self._offset, length=len(data), name=name))
        self._emit(data)

    def _finish_chunk(self) -> None:
        chunk = self._chunk
        if chunk.messages == 0:
            return
        raw = _end(chunk.builder)
        if self._compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]  # noqa: PLC0415 - optional codec

            compression, payload = "lz4", lz4.frame.compress(raw)
        elif self._compression == "zstd":
            import zstandard  # noqa: PLC0415 - optional codec

            compression, payload = "zstd", zstandard.ZstdCompressor().compress(raw)
        else:
            compression, payload = "", raw
        b = RecordBuilder()
        Chunk(
            compression=compression,
            data=payload,
            message_start_time=chunk.start,
            message_end_time=chunk.end,
            uncompressed_crc=zlib.crc32(raw),
            uncompressed_size=len(raw),
        ).write(b)
        chunk_start = self._offset
        chunk_length = b.count
        offsets: dict[int, int] = {}
        for channel_id, entries in chunk.indexes.items():
            offsets[channel_id] = chunk_start + b.count
            MessageIndex(channel_id=channel_id, records=sorted(entries)).write(b)
        data = _end(b)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.start,
                message_end_time=chunk.end,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=len(data) - chunk_length,
                compression=compression,
                compressed_size=len(payload),
                uncompressed_size=len(raw),
            )
        )
        self._emit(data)
        self._chunk = _OpenChunk()

    def _write_summary(self) -> None:
        summary_start = self._offset
        b = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[Any]) -> None:
            if not records:
                return
            start = b.count
            for r in records:
                r.write(b)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                        group_length=b.count - start))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        stats = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts={s.channel_id: s.count for s in self._topics.values()},
            chunk_count=len(self._chunk_indexes),
            message_count=self._message_count,
            message_end_time=self._end_time,
            message_start_time=self._start_time or 0,
            metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas),
        )
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + b.count
        for g in groups:
            g.write(b)
        summary = _end(b)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(bytes([Opcode.FOOTER]) + (20).to_bytes(8, "little") + summary_start.to_bytes(8, "little")
                         + offset_start.to_bytes(8, "little"), crc)
        fb = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc).write(fb)
        assert self._fh is not None
        self._fh.write(summary + _end(fb) + MAGIC)


def dump_yaml(document: object) -> str:
    """Block-style YAML, keys in order, no line folding (long custom_data strings stay on one line)."""
    return yaml.safe_dump(document, sort_keys=False, default_flow_style=False, width=1 << 30, allow_unicode=True)


def write_metadata_yaml(directory: Path, metadata: Mapping[str, Any]) -> Path:
    """Write ``DIR/metadata.yaml`` atomically; refuse if one exists."""
    target = directory / METADATA_FILE
    if target.exists():
        raise BagError(f"{target}: already exists; refusing to overwrite it")
    tmp = directory / f".{METADATA_FILE}.tmp"
    text = dump_yaml({"rosbag2_bagfile_information": dict(metadata)})
    with open(tmp, "x", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.rename(tmp, target)
    return target
