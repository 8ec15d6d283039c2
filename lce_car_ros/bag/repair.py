"""Recovering a damaged bag (a recorder killed by SIGKILL, a truncated copy, a bad chunk).

:func:`repair` walks the MCAP file with :func:`lce_car_ros.bag.reader.scan`, which keeps every
record up to the first truncated or corrupt one (chunks only when their CRC matches), and
writes what it kept as a NEW complete bag (indexed MCAP + metadata.yaml). The source is only
read, never written. The new bag is written under a hidden temporary name beside the output
(``.NAME.partial-PID``) and renamed to it at the end, so a repair killed half-way leaves no partial
bag under the name asked for. A repair that fails (not a ROS 2 MCAP, a topic the writer cannot
hold, a full disk) removes what it had begun to write, so nothing blocks a retry. The new bag's
``custom_data`` carries the source's own ``custom_data`` (from its start record) and
``lce_car_ros.repair``: a JSON object saying what was recovered, and the last
``lce_car_ros.foreign`` record the source synced (messages of another run its recorder ignored).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from lce_car_ros.bag.reader import BagLocation, locate, mcap_files, scan
from lce_car_ros.bag.writer import FOREIGN_KEY, MAGIC, START_RECORD, BagWriter, TopicSpec
from lce_car_ros.core.errors import BagError, shown

REPAIR_KEY = "lce_car_ros.repair"


@dataclass(frozen=True)
class RepairReport:
    source: Path
    output: Path
    complete_source: bool
    problem: str | None
    recovered_messages: int
    recovered_bytes: int
    file_bytes: int
    topic_counts: dict[str, int]
    last_log_time: int | None  # ns

    def as_dict(self) -> dict[str, object]:
        return {
            "source": str(self.source),
            "output": str(self.output),
            "complete_source": self.complete_source,
            "problem": self.problem,
            "recovered_messages": self.recovered_messages,
            "recovered_bytes": self.recovered_bytes,
            "file_bytes": self.file_bytes,
            "topic_counts": self.topic_counts,
            "last_log_time_ns": self.last_log_time,
        }


def default_output(source: Path) -> Path:
    return source.parent / f"{source.name}.repaired"


def _locate_lenient(path: Path) -> BagLocation:
    try:
        return locate(path)
    except BagError:
        if path.is_dir():  # metadata.yaml unreadable or inconsistent: fall back to the .mcap alone
            mcaps = mcap_files(path)  # a symbolic link out of the directory is refused
            if len(mcaps) == 1:
                return BagLocation(path, mcaps[0], None)
        raise


def repair(source: str | Path, output: str | Path | None = None) -> RepairReport:
    """Write the recoverable part of the bag at ``source`` as a new bag at ``output``."""
    location = _locate_lenient(Path(source))
    out = Path(output) if output is not None else default_output(location.directory)
    if out.exists():
        raise BagError(f"{out}: already exists; refusing to overwrite it (choose a new --out)")
    if out.resolve() == location.directory.resolve():
        raise BagError(f"{out}: is the source bag; allowed: a new directory")
    result = scan(location.mcap)
    if result.good_bytes <= len(MAGIC):
        raise BagError(f"{location.mcap}: {result.problem}; nothing recoverable (allowed: an MCAP bag)")
    if result.profile != "ros2":
        raise BagError(f"{location.mcap}: MCAP profile {shown(result.profile)}; allowed: 'ros2' (a rosbag2 bag); "
                       "nothing written")
    specs = [TopicSpec(info.name, info.type, info.offered_qos or (), info.serialization_format)
             for info in result.topics.values()]  # refuses a topic the writer cannot hold, before any write
    custom = dict(result.metadata_records.get(START_RECORD, {}))
    foreign = result.metadata_records.get(FOREIGN_KEY, {}).get(FOREIGN_KEY)
    if foreign is not None:
        custom[FOREIGN_KEY] = foreign
    counts = result.topic_counts()
    report = RepairReport(
        source=location.directory,
        output=out,
        complete_source=result.complete,
        problem=result.problem,
        recovered_messages=len(result.messages),
        recovered_bytes=result.good_bytes,
        file_bytes=result.file_size,
        topic_counts=counts,
        last_log_time=max((m.log_time for m in result.messages), default=None),
    )
    custom[REPAIR_KEY] = json.dumps({k: v for k, v in report.as_dict().items() if k != "output"}, sort_keys=True)
    # written under a hidden temporary name beside ``out`` and renamed at the end: a repair killed
    # (SIGKILL) or failed half-way never leaves a partial bag under the name asked for
    partial = out.parent / f".{out.name}.partial-{os.getpid()}"
    writer = BagWriter(partial, custom_data=custom, flush_interval_s=1e9, chunk_bytes=1 << 20, file_stem=out.name)
    try:
        for spec in specs:
            writer.add_topic(spec)
        for m in result.messages:
            writer.write(m.topic, m.data, m.log_time, m.publish_time)
        writer.close()
        if out.exists():
            raise BagError(f"{out}: appeared while the repair ran; refusing to overwrite it (choose a new --out)")
        partial.rename(out)
    except BaseException as exc:
        writer.discard()  # a failed repair leaves nothing behind, so a retry is not blocked
        if isinstance(exc, OSError):
            raise BagError(f"{out}: cannot write the repaired bag: {exc.strerror or exc}; nothing written") from None
        raise
    return report
