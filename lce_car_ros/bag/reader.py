"""Reading a rosbag2 MCAP bag record by record, verifying CRCs, ROS-free.

:func:`scan` walks the MCAP file from the start: the magic, then one record at a time
(opcode, length, body), each chunk decompressed and checked against its CRC before any of
its messages is taken. It stops at the footer (a complete file) or at the first record that
is truncated or corrupt, and says which (:class:`ScanResult`). :func:`read_bag` is the strict
form for analysis: any damage, a missing path or a directory that is not a bag raises
:class:`~lce_car_ros.core.errors.BagError` with one line. Messages decode with
``mcap_ros2``'s CDR decoder from the ``ros2msg`` schema stored in the bag.

Nothing in the file is trusted before it is checked: a record's length against the bytes
left in the file, a chunk's uncompressed size against :data:`MAX_CHUNK_BYTES` (and the
decompressor is never let past it), and every CRC that MCAP defines when it is not 0 (0 means
"not computed" in MCAP): each chunk's, each attachment's, the DataEnd record's over the whole
data section (which covers the schemas, channels, metadata and message indexes outside the
chunks) and the footer's over the summary section (statistics, chunk and metadata indexes).
``metadata.yaml`` must be version 1 to 9, read without YAML aliases, and name one file
inside the bag directory.

Reading is bounded in total (:class:`ReadBudget`, issue 20): the decompressed bytes of all
chunks (each chunk's claimed size is counted before it is decompressed) and the number of
messages (counted before each is kept). A bag over either is refused with
:class:`ReadBudgetError`, one line naming the budget and the environment variable that raises
it (``LCE_CAR_BAG_MAX_BYTES``, ``LCE_CAR_BAG_MAX_MESSAGES``); :func:`scan` raises it rather
than report damage, so ``bag repair`` refuses such a bag too.
"""

from __future__ import annotations

import functools
import io
import os
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
)

from lce_car_ros.bag.qos import Qos, load_profiles
from lce_car_ros.bag.writer import MAGIC, METADATA_FILE, METADATA_VERSION, START_RECORD
from lce_car_ros.core.config import HostileYamlError, load_yaml
from lce_car_ros.core.errors import BagError, shown

REPAIR_HINT = "run `lce-car bag repair DIR --out NEWDIR` to recover what it holds"
MAX_CHUNK_BYTES = 256 << 20  # uncompressed; rosbag2's default chunk is 768 KiB, this writer's 256 KiB
MAX_METADATA_BYTES = 16 << 20
METADATA_VERSIONS = range(1, METADATA_VERSION + 1)
_FOOTER_FIELDS = 1 + 8 + 8 + 8  # opcode, length, summary_start, summary_offset_start: what its CRC covers
# A 200 τ twin bag holds ~4000 exchanges, ~15 messages and ~2.4 KB each; a 200,000-exchange soak
# ~460 MiB: both well inside these. The bombs: 8 chunks of 8 KB claiming 256 MiB each
# (2 GiB), one chunk of 8.6 M empty messages: both over.
DEFAULT_MAX_BYTES = 1 << 30
DEFAULT_MAX_MESSAGES = 4_000_000
BYTES_ENV = "LCE_CAR_BAG_MAX_BYTES"
MESSAGES_ENV = "LCE_CAR_BAG_MAX_MESSAGES"


class ReadBudgetError(BagError):
    """A bag larger than the reading budget: a refusal, not damage (repair refuses it too)."""


@dataclass(frozen=True)
class ReadBudget:
    """The most a reading of one bag may hold: decompressed chunk bytes and messages."""

    max_bytes: int = DEFAULT_MAX_BYTES
    max_messages: int = DEFAULT_MAX_MESSAGES

    @classmethod
    def from_env(cls) -> ReadBudget:
        """The defaults, or ``LCE_CAR_BAG_MAX_BYTES`` / ``LCE_CAR_BAG_MAX_MESSAGES`` where set."""
        return cls(_env_int(BYTES_ENV, DEFAULT_MAX_BYTES), _env_int(MESSAGES_ENV, DEFAULT_MAX_MESSAGES))

    def over_bytes(self, path: Path, total: int, offset: int) -> ReadBudgetError:
        return ReadBudgetError(f"{path}: the chunk at byte {offset} would make {total} bytes decompressed, over the "
                               f"reading budget of {self.max_bytes} bytes; allowed: at most that (raise it with "
                               f"{BYTES_ENV}=N for a bag you trust)")

    def over_messages(self, path: Path, offset: int) -> ReadBudgetError:
        return ReadBudgetError(f"{path}: more than {self.max_messages} messages (at byte {offset}), over the reading "
                               f"budget; allowed: at most that (raise it with {MESSAGES_ENV}=N for a bag you trust)")


def _env_int(name: str, default: int) -> int:
    text = os.environ.get(name)
    if text is None or text == "":
        return default
    if not text.isascii() or not text.isdigit() or int(text) < 1:
        raise BagError(f"{name}: got {shown(text)}; allowed: a whole number >= 1 (unset: {default})")
    return int(text)


@dataclass(frozen=True)
class RawMessage:
    """One recorded message: topic, type, log time [ns], CDR bytes."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int = 0


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    serialization_format: str
    offered_qos: tuple[Qos, ...]
    type_hash: str
    schema_text: str
    schema_encoding: str


@dataclass
class ScanResult:
    """What a walk over an MCAP file found."""

    path: Path
    file_size: int
    profile: str = ""
    topics: dict[int, TopicInfo] = field(default_factory=dict)  # by channel id
    messages: list[RawMessage] = field(default_factory=list)
    metadata_records: dict[str, dict[str, str]] = field(default_factory=dict)
    good_bytes: int = 0  # offset just past the last whole, valid record
    complete: bool = False  # reached the footer and closing magic
    problem: str | None = None  # why the walk stopped early (None if complete)

    def topic_counts(self) -> dict[str, int]:
        counts = {t.name: 0 for t in self.topics.values()}
        for m in self.messages:
            counts[m.topic] += 1
        return counts


def _parse_body(opcode: int, body: bytes) -> object:
    stream = ReadDataStream(io.BytesIO(body))
    readers: dict[int, Callable[[], object]] = {
        Opcode.HEADER: lambda: Header.read(stream),
        Opcode.SCHEMA: lambda: Schema.read(stream),
        Opcode.CHANNEL: lambda: Channel.read(stream),
        Opcode.MESSAGE: lambda: Message.read(stream, len(body)),
        Opcode.CHUNK: lambda: Chunk.read(stream),
        Opcode.METADATA: lambda: Metadata.read(stream),
        Opcode.DATA_END: lambda: DataEnd.read(stream),
        Opcode.FOOTER: lambda: Footer.read(stream),
    }
    reader = readers.get(opcode)
    return reader() if reader is not None else None  # indexes, statistics...: not needed to read


def scan(path: str | Path, budget: ReadBudget | None = None) -> ScanResult:  # noqa: PLR0911
    """Walk the MCAP file at ``path``; never raises for damage, reports it in ``problem``;
    :class:`ReadBudgetError` when it holds more than ``budget`` (default :meth:`ReadBudget.from_env`)."""
    mcap_path = Path(path)
    budget = budget if budget is not None else ReadBudget.from_env()
    decompressed = 0
    try:
        size = mcap_path.stat().st_size
        fh = open(mcap_path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise BagError(f"{mcap_path}: cannot read: {exc.strerror or exc}") from None
    result = ScanResult(path=mcap_path, file_size=size)
    schemas: dict[int, Schema] = {}
    with fh:
        magic = fh.read(len(MAGIC))
        if magic != MAGIC:
            truncated = len(magic) < len(MAGIC) and MAGIC.startswith(magic)
            result.problem = "truncated inside the MCAP magic" if truncated else "not an MCAP file (bad magic)"
            return result
        offset = len(MAGIC)
        result.good_bytes = offset
        data_crc = zlib.crc32(MAGIC)
        seen_header = False
        while True:
            head = fh.read(9)
            if len(head) < 9:
                result.problem = f"truncated at byte {offset} of {size} (no footer)"
                return result
            opcode, length = struct.unpack("<BQ", head)
            if length > size - offset - 9:
                result.problem = f"truncated record (opcode 0x{opcode:02x}) at byte {offset} of {size}"
                return result
            body = fh.read(length)
            try:
                record = _parse_body(opcode, body)
                problem = _crc_problem(opcode, record, body, data_crc)
                if isinstance(record, Chunk) and problem is None:
                    decompressed += record.uncompressed_size
                    if decompressed > budget.max_bytes:
                        raise budget.over_bytes(mcap_path, decompressed, offset)
                    left = budget.max_messages - len(result.messages)
                    inner = _chunk_records(record, left, functools.partial(budget.over_messages, mcap_path, offset))
                else:
                    inner = [record]
            except ReadBudgetError:
                raise
            except BagError as exc:
                problem = str(exc)
            except Exception as exc:  # any failure of mcap's record parsers is damage
                what = type(exc).__name__
                problem = f"corrupt record ({what}: {shown(' '.join(str(exc).split()), 80)})"
            if problem is not None:
                result.problem = f"{problem} at byte {offset} of {size}"
                return result
            data_crc = zlib.crc32(body, zlib.crc32(head, data_crc))
            if not seen_header:
                if not isinstance(record, Header):
                    result.problem = f"corrupt: first record at byte {offset} is not an MCAP header"
                    return result
                seen_header = True
                result.profile = record.profile
            for r in inner:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    schema = schemas.get(r.schema_id)
                    if schema is None:
                        result.problem = f"corrupt: channel {r.topic} at byte {offset} has no schema before it"
                        return result
                    result.topics[r.id] = _topic_info(r, schema)
                elif isinstance(r, Message):
                    if len(result.messages) >= budget.max_messages:
                        raise budget.over_messages(mcap_path, offset)
                    info = result.topics.get(r.channel_id)
                    if info is None:
                        result.problem = f"corrupt: message on unknown channel {r.channel_id} at byte {offset}"
                        return result
                    result.messages.append(
                        RawMessage(info.name, info.type, r.log_time, r.publish_time, r.data, r.sequence)
                    )
                elif isinstance(r, Metadata):
                    result.metadata_records[r.name] = dict(r.metadata)
            offset += 9 + length
            result.good_bytes = offset
            if isinstance(record, Footer):
                tail = fh.read(len(MAGIC))
                if tail != MAGIC:
                    result.problem = f"truncated after the footer at byte {offset} of {size}"
                    return result
                problem = _summary_problem(fh, record, offset - 9 - length)
                if problem is not None:
                    result.problem = f"{problem} (footer at byte {offset - 9 - length} of {size})"
                    return result
                result.complete = True
                result.good_bytes = offset + len(MAGIC)
                return result


def _crc_problem(opcode: int, record: object, body: bytes, data_crc: int) -> str | None:
    """Why ``record`` fails a CRC that MCAP defines for it (None: passes or has none)."""
    if isinstance(record, DataEnd) and record.data_section_crc not in (0, data_crc):
        return "data section CRC mismatch (DataEnd): a schema, channel, metadata or message index record is corrupt"
    if opcode == Opcode.ATTACHMENT and len(body) >= 4:
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc not in (0, zlib.crc32(body[:-4])):
            return "attachment CRC mismatch"
    if isinstance(record, Chunk):
        claimed = record.uncompressed_size
        if claimed > MAX_CHUNK_BYTES:
            return f"chunk claims {claimed} bytes uncompressed; allowed: at most {MAX_CHUNK_BYTES}"
        if record.compression == "" and claimed != len(record.data):
            return f"chunk claims {claimed} bytes and holds {len(record.data)}"
    return None


def _decompressed(chunk: Chunk) -> bytes:
    """A chunk's records, never decompressing more than the size it claims (checked first)."""
    limit = chunk.uncompressed_size
    if chunk.compression == "":
        return chunk.data
    if chunk.compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]  # noqa: PLC0415 - optional codec

        data: bytes = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=limit + 1)
    elif chunk.compression == "zstd":
        import zstandard  # noqa: PLC0415 - optional codec

        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as reader:
            data = reader.read(limit + 1)
    else:
        raise BagError(f"chunk compression {shown(chunk.compression)}; allowed: '', 'lz4' or 'zstd'")
    if len(data) != limit:
        raise BagError(f"chunk decompresses to {'more than ' if len(data) > limit else ''}{min(len(data), limit)} "
                       f"bytes, claims {limit}")
    return data


def _chunk_records(chunk: Chunk, messages_left: int, over: Callable[[], ReadBudgetError]) -> list[object]:
    """The schemas, channels and messages of a chunk (mcap's ``breakup_chunk``), the message budget
    checked first from the record headers: ``over()`` is raised, before any message is made, when
    the chunk holds more than ``messages_left``."""
    raw = _decompressed(chunk)
    if chunk.uncompressed_crc not in (0, zlib.crc32(raw)):
        raise BagError("chunk CRC mismatch")
    position, end = 0, len(raw)
    while position < end:  # count the messages first, from the record headers alone: refuse before any is made
        if end - position < 9:
            raise BagError("chunk ends inside a record header")
        opcode, length = raw[position], int.from_bytes(raw[position + 1:position + 9], "little")
        if opcode == Opcode.MESSAGE:
            messages_left -= 1
            if messages_left < 0:
                raise over()
        position += 9 + length
    stream = ReadDataStream(io.BytesIO(raw))
    records: list[object] = []
    readers: dict[int, Callable[[int], object]] = {
        Opcode.CHANNEL: lambda _n: Channel.read(stream),
        Opcode.SCHEMA: lambda _n: Schema.read(stream),
        Opcode.MESSAGE: lambda n: Message.read(stream, n),
    }
    while stream.count < len(raw):
        opcode, length = stream.read1(), stream.read8()
        if length > len(raw) - stream.count:
            raise BagError(f"chunk record (opcode 0x{opcode:02x}) runs past the chunk's end")
        reader = readers.get(opcode)
        if reader is None:
            stream.read(length)
        else:
            records.append(reader(length))
    return records


def _summary_problem(fh: io.BufferedReader, footer: Footer, footer_offset: int) -> str | None:
    """Why the summary section fails the footer's CRC (None: passes, or the CRC is 0)."""
    if footer.summary_crc == 0:
        return None
    start = footer.summary_start or footer_offset
    if not len(MAGIC) <= start <= footer_offset:
        return f"footer summary_start {start} is outside the file's summary section"
    fh.seek(start)
    crc = 0
    left = footer_offset + _FOOTER_FIELDS - start
    while left > 0:
        block = fh.read(min(left, 1 << 20))
        if not block:
            return "truncated summary section"
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return None if crc == footer.summary_crc else "summary section CRC mismatch (footer): an index or statistics " \
        "record is corrupt"


def _topic_info(channel: Channel, schema: Schema) -> TopicInfo:
    try:
        qos = load_profiles(channel.metadata.get("offered_qos_profiles", ""))
    except BagError:
        qos = ()
    return TopicInfo(
        name=channel.topic,
        type=schema.name,
        serialization_format=channel.message_encoding,
        offered_qos=qos,
        type_hash=channel.metadata.get("topic_type_hash", ""),
        schema_text=schema.data.decode("utf-8", errors="replace"),
        schema_encoding=schema.encoding,
    )


@dataclass(frozen=True)
class BagLocation:
    directory: Path
    mcap: Path
    metadata: dict[str, Any] | None  # rosbag2_bagfile_information, None if metadata.yaml is missing


def locate(path: str | Path) -> BagLocation:
    """Find the MCAP file and metadata of the bag at ``path`` (a bag directory or an .mcap file)."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such file or directory; allowed: a rosbag2 bag directory")
    if p.is_file():
        if p.suffix != ".mcap":
            raise BagError(f"{p}: not a bag; allowed: a rosbag2 bag directory (metadata.yaml + .mcap) or an .mcap file")
        return BagLocation(p.parent, p, None)
    if not p.is_dir():  # a device, a FIFO, a socket
        raise BagError(f"{p}: not a bag (not a file or directory); allowed: a rosbag2 bag directory")
    metadata = _read_metadata(p)
    if metadata is not None:
        storage = metadata.get("storage_identifier")
        if storage != "mcap":
            raise BagError(f"{p}: storage {storage!r}; allowed: 'mcap' bags")
        files = metadata.get("relative_file_paths") or []
        if not isinstance(files, list) or len(files) != 1 or not isinstance(files[0], str):
            raise BagError(f"{p}: relative_file_paths {shown(files)}; allowed: exactly one .mcap file")
        mcap = _inside(p, files[0])
        if not mcap.is_file():
            raise BagError(f"{p}: {shown(files[0])} named in metadata.yaml is missing")
        return BagLocation(p, mcap, metadata)
    candidates = mcap_files(p)
    if not candidates:
        raise BagError(f"{p}: not a bag (no metadata.yaml and no .mcap file); allowed: a rosbag2 bag directory")
    if len(candidates) > 1:
        raise BagError(f"{p}: {len(candidates)} .mcap files and no metadata.yaml; allowed: one")
    return BagLocation(p, candidates[0], None)


def mcap_files(directory: Path) -> list[Path]:
    """The .mcap files of a bag directory without metadata.yaml; :class:`BagError` for one that is
    a symbolic link leading outside the directory (it was followed: issue 20)."""
    found = sorted(q for q in directory.iterdir() if q.suffix == ".mcap" and q.is_file())
    for q in found:
        if q.is_symlink():
            _inside(directory, q.name, what=f"{q.name}: a symbolic link that")
    return found


def _inside(directory: Path, name: str, what: str | None = None) -> Path:
    """``directory / name`` if ``name`` is a plain relative path that stays inside ``directory``
    (symbolic links resolved); else :class:`BagError`."""
    relative = Path(name)
    if not name or "\x00" in name or relative.is_absolute() or ".." in relative.parts:
        raise BagError(f"{directory}: relative_file_paths entry {shown(name)}; allowed: a file name inside the "
                       "bag directory (no '..', not absolute)")
    target = directory / relative
    try:
        inside = target.resolve().is_relative_to(directory.resolve())
    except (OSError, RuntimeError):  # a symlink loop
        inside = False
    if not inside:
        subject = what or f"{shown(name)} named in metadata.yaml"
        raise BagError(f"{directory}: {subject} leads outside the bag directory; allowed: a file inside it")
    return target


def _read_metadata(directory: Path) -> dict[str, Any] | None:
    path = directory / METADATA_FILE
    if not path.is_file():
        return None
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_METADATA_BYTES + 1)
        if len(raw) > MAX_METADATA_BYTES:
            raise BagError(f"{path}: larger than {MAX_METADATA_BYTES} bytes; not rosbag2 metadata")
        document = load_yaml(raw.decode("utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        detail = str(exc) if isinstance(exc, HostileYamlError) else type(exc).__name__
        raise BagError(f"{path}: not readable rosbag2 metadata ({detail})") from None
    info = document.get("rosbag2_bagfile_information") if isinstance(document, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path}: no 'rosbag2_bagfile_information' mapping; not a rosbag2 metadata file")
    version = info.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version not in METADATA_VERSIONS:
        raise BagError(f"{path}: version {shown(version)}; allowed: an integer from {METADATA_VERSIONS.start} to "
                       f"{METADATA_VERSIONS.stop - 1} (rosbag2 up to Jazzy)")
    return info


@dataclass(frozen=True)
class Bag:
    """A fully readable bag: its location, topics and every message in file order."""

    location: BagLocation
    scan: ScanResult

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return {t.name: t for t in self.scan.topics.values()}

    @property
    def messages(self) -> list[RawMessage]:
        return self.scan.messages

    @property
    def custom_data(self) -> dict[str, str]:
        """``custom_data`` of metadata.yaml, else of the start record the writer synced at open."""
        if self.location.metadata is not None and isinstance(self.location.metadata.get("custom_data"), dict):
            return {str(k): str(v) for k, v in self.location.metadata["custom_data"].items()}
        return dict(self.scan.metadata_records.get(START_RECORD, {}))

    def by_topic(self, topic: str) -> list[RawMessage]:
        return [m for m in self.messages if m.topic == topic]

    def decoder(self) -> Callable[[RawMessage], Any]:
        """A function decoding a :class:`RawMessage` into an object with the message's fields."""
        return make_decoder(self.topics)


def make_decoder(topics: dict[str, TopicInfo]) -> Callable[[RawMessage], Any]:
    from mcap.records import Schema as McapSchema  # noqa: PLC0415
    from mcap_ros2.decoder import DecoderFactory  # noqa: PLC0415

    factory = DecoderFactory()
    cache: dict[str, Callable[[bytes], Any]] = {}

    def decode(message: RawMessage) -> Any:
        fn = cache.get(message.topic)
        if fn is None:
            info = topics[message.topic]
            # the factory caches decoders by schema id: give each topic its own
            schema = McapSchema(id=len(cache) + 1, name=info.type, encoding=info.schema_encoding,
                                data=info.schema_text.encode("utf-8"))
            made = factory.decoder_for(info.serialization_format, schema)
            if made is None:
                raise BagError(f"topic {message.topic}: cannot decode {info.serialization_format!r} messages")
            fn = cache[message.topic] = made
        try:
            return fn(message.data)
        except Exception as exc:
            raise BagError(f"topic {message.topic}: message at {message.log_time} ns does not decode ({exc})") from None

    return decode


def read_bag(path: str | Path) -> Bag:
    """Read a whole, undamaged bag; :class:`BagError` (one line) for anything else."""
    location = locate(path)
    result = scan(location.mcap)
    if not result.complete:
        if result.good_bytes <= len(MAGIC) and not result.topics:
            raise BagError(f"{location.mcap}: {result.problem}; allowed: an MCAP file written by rosbag2 or lce-car")
        raise BagError(f"{location.mcap}: damaged: {result.problem}; {REPAIR_HINT}")
    if result.profile != "ros2":
        raise BagError(f"{location.mcap}: MCAP profile {result.profile!r}; allowed: 'ros2' (a rosbag2 bag)")
    if location.metadata is not None:
        _check_counts(location, result)
    return Bag(location, result)


def _check_counts(location: BagLocation, result: ScanResult) -> None:
    assert location.metadata is not None
    expected = location.metadata.get("message_count")
    if expected is not None and (isinstance(expected, bool) or not isinstance(expected, int) or expected < 0):
        raise BagError(f"{location.directory / METADATA_FILE}: message_count {shown(expected)}; allowed: a whole "
                       "number >= 0 (the messages the MCAP file holds)")
    if isinstance(expected, int) and expected != len(result.messages):
        raise BagError(
            f"{location.directory}: metadata.yaml says {expected} messages, the MCAP file holds "
            f"{len(result.messages)}; {REPAIR_HINT}"
        )

