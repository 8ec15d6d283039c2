"""Writer → reader round trip of every twin message type, through three independent readers."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from lce_car_ros.bag import schemas
from lce_car_ros.bag.qos import Qos, load_profiles
from lce_car_ros.bag.reader import read_bag
from lce_car_ros.bag.writer import BagWriter, TopicSpec
from lce_car_ros.core.errors import BagError
from test.bag.synthetic import STORE, TYPES, cdr, make, stamp_ns

COUNTS = {t: 20 + 3 * i for i, t in enumerate(TYPES)}  # a different count per topic


def _topic(type_name: str) -> str:
    return "/test/" + type_name.rsplit("/", maxsplit=1)[-1].lower()


def write_bag(path: Path, custom: dict[str, str] | None = None) -> Path:
    qos_latched = (Qos(depth=100, durability="transient_local"),)
    with BagWriter(path, custom_data=custom or {"lce_car_ros.parameters": "{}"}, chunk_bytes=2048) as w:
        for t in TYPES:
            w.add_topic(TopicSpec(_topic(t), t, qos_latched))
        for k in range(max(COUNTS.values())):
            for t in TYPES:
                if k < COUNTS[t]:
                    w.write(_topic(t), cdr(t, k), stamp_ns(k))
    return path


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    return write_bag(tmp_path / "bag")


def test_own_reader_gives_every_message_back_exactly(bag: Path):
    b = read_bag(bag)
    assert b.scan.complete and b.scan.profile == "ros2"
    assert b.scan.topic_counts() == {_topic(t): COUNTS[t] for t in TYPES}
    decode = b.decoder()
    for t in TYPES:
        msgs = b.by_topic(_topic(t))
        assert [m.data for m in msgs] == [cdr(t, k) for k in range(COUNTS[t])]
        assert [m.log_time for m in msgs] == [stamp_ns(k) for k in range(COUNTS[t])]
        decode(msgs[-1])  # every type decodes from the stored ros2msg schema
    wheel = decode(b.by_topic(_topic("sensor_msgs/msg/JointState"))[5])
    assert list(wheel.position) == [0.5] and list(wheel.velocity) == [6.0]


def test_rosbags_anyreader_reads_it_from_the_bag_alone(bag: Path):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:  # no default typestore: types come from the bag's schemas
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {_topic(t): COUNTS[t] for t in TYPES}
        seen = dict.fromkeys(counts, 0)
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            k = seen[connection.topic]
            assert timestamp == stamp_ns(k)
            if connection.msgtype == "sensor_msgs/msg/Temperature":
                assert msg.temperature == 20.0 + k
            seen[connection.topic] += 1
        assert seen == counts
        qos = reader.connections[0].ext.offered_qos_profiles[0]
        assert qos.depth == 100


def test_mcap_ros2_decoder_reads_it(bag: Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(COUNTS.values())
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert load_profiles(channel.metadata["offered_qos_profiles"])[0].durability == "transient_local"
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        n = 0
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            if channel.topic.endswith("odometry"):
                assert decoded.header.frame_id == "odom"
            n += 1
        assert n == sum(COUNTS.values())


def test_metadata_yaml_is_rosbag2_version_9(bag: Path):
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["message_count"] == sum(COUNTS.values())
    assert info["starting_time"] == {"nanoseconds_since_epoch": 0}
    assert info["duration"] == {"nanoseconds": stamp_ns(max(COUNTS.values()) - 1)}
    assert info["files"][0]["path"] == "bag_0.mcap" and info["files"][0]["message_count"] == info["message_count"]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] == {"lce_car_ros.parameters": "{}"}
    assert info["ros_distro"]
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert entry["message_count"] == COUNTS[meta["type"]]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == schemas.type_hash(meta["type"]).strip()
        assert meta["type_description_hash"].startswith("RIHS01_")
        (profile,) = meta["offered_qos_profiles"]  # version 9: a sequence with policy names
        assert profile["reliability"] == "reliable" and profile["history"] == "keep_last"
        assert profile["deadline"] == {"sec": 0, "nsec": 0}


def test_full_definition_is_rosbag2s_concatenation():
    text = schemas.full_definition("sensor_msgs/msg/Temperature")
    own, header, time_ = text.split("\n" + "=" * 80 + "\n")
    assert own == schemas._msg_text("sensor_msgs/msg/Temperature")
    assert header == "MSG: std_msgs/Header\n" + schemas._msg_text("std_msgs/msg/Header")
    assert time_ == "MSG: builtin_interfaces/Time\n" + schemas._msg_text("builtin_interfaces/msg/Time")
    # every dependency once, the deepest type included
    odom = schemas.full_definition("nav_msgs/msg/Odometry")
    assert odom.count("MSG: geometry_msgs/Vector3\n") == 1 and odom.count("MSG: std_msgs/Header\n") == 1
    # and a decoder built from the text alone works
    from rosbags.typesys import get_types_from_msg

    assert get_types_from_msg(odom, "nav_msgs/msg/Odometry")


def test_stamp_detection():
    assert schemas.first_field_is_stamp("rosgraph_msgs/msg/Clock")
    assert schemas.first_field_is_stamp("rcl_interfaces/msg/ParameterEvent")
    assert schemas.first_field_is_stamp("sensor_msgs/msg/Temperature")
    assert not schemas.first_field_is_stamp("std_msgs/msg/Float64MultiArray")


def test_never_overwrites_an_existing_bag(bag: Path):
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    with pytest.raises(BagError, match="already exists"):
        BagWriter(bag)
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_compressed_chunks_read_back(tmp_path: Path):
    for codec in ("lz4", "zstd"):
        with BagWriter(tmp_path / codec, compression=codec, chunk_bytes=1024) as w:
            w.add_topic(TopicSpec("/t", "sensor_msgs/msg/Temperature"))
            for k in range(50):
                w.write("/t", cdr("sensor_msgs/msg/Temperature", k), stamp_ns(k))
        assert [m.data for m in read_bag(tmp_path / codec).messages] == [
            cdr("sensor_msgs/msg/Temperature", k) for k in range(50)
        ]


def test_unknown_topic_and_bad_type_are_refused(tmp_path: Path):
    w = BagWriter(tmp_path / "b")
    with pytest.raises(BagError, match="not added"):
        w.write("/nope", b"", 0)
    with pytest.raises(BagError, match="package/msg/Type"):
        TopicSpec("/x", "not a type")
    with pytest.raises(BagError, match=r"no \.msg file"):
        w.add_topic(TopicSpec("/x", "no_such_pkg/msg/Nothing"))
    w.close()
    assert read_bag(tmp_path / "b").messages == []


def test_synthetic_messages_are_what_they_claim():
    assert make("sensor_msgs/msg/Temperature", 2).temperature == 22.0
    assert STORE.deserialize_cdr(cdr("rosgraph_msgs/msg/Clock", 25), "rosgraph_msgs/msg/Clock").clock.sec == 2


def test_crcs_are_what_the_mcap_spec_says(bag: Path):
    import struct
    import zlib

    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    (mcap_file,) = bag.glob("*.mcap")
    data = mcap_file.read_bytes()
    # the mcap library's own strict reader: chunk CRCs and the data-section CRC
    records = list(StreamReader(str(mcap_file), validate_crcs=True).records)
    data_end = next(r for r in records if isinstance(r, DataEnd))
    assert data_end.data_section_crc != 0
    # footer: summary CRC over the summary section and the footer up to its CRC field
    footer_start = len(data) - 8 - (1 + 8 + 8 + 8 + 4)
    opcode, length, summary_start, summary_offset_start, summary_crc = struct.unpack_from("<BQQQI", data, footer_start)
    assert opcode == 0x02 and length == 20 and summary_start > 0 and summary_offset_start > summary_start
    assert zlib.crc32(data[summary_start: footer_start + 1 + 8 + 8 + 8]) == summary_crc


def test_direct_cdr_reads_match_the_decoder():
    from lce_car_ros.bag.cdr import float64_array, leading_stamp_ns

    for t in ("sensor_msgs/msg/Temperature", "rosgraph_msgs/msg/Clock", "rcl_interfaces/msg/ParameterEvent",
              "nav_msgs/msg/Odometry"):
        assert leading_stamp_ns(cdr(t, 37)) == stamp_ns(37), t
    values = float64_array(cdr("std_msgs/msg/Float64MultiArray", 5))
    assert values is not None and list(values) == [5.0, 0.5, 15.0, -1.5]
    assert float64_array(b"\x00\x01\x00\x00") is None
