"""Tests for the ROS-free MCAP bag writer/reader (hyst_vsc_ros.io.bag: writer, reader, qos).

The bags are checked three independent ways: with the ``mcap`` library directly (layout of
the file: profile, schemas, channels, metadata records, summary, chunks), with ``rosbags``
(which reads ``metadata.yaml`` like rosbag2 does and checks type hashes), and against
``rclpy``'s own CDR serialization.
"""

import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import mcap_records, ros2_schemas
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from ros_helpers import ProcessOutput

from hyst_vsc_ros.io.bag import BagError, BagWriter, open_bag
from hyst_vsc_ros.io.bag.qos import (
    INFINITE,
    QosProfile,
    as_qos_profile,
    qos_profiles_from_yaml,
    qos_profiles_to_yaml,
)
from hyst_vsc_ros.io.bag.yaml_dump import dump_yaml

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000  # a wall-clock-like epoch in ns


# ---------------------------------------------------------------------- sample data
def float64_msgs(n=200):
    return [({"data": i * 0.25}, T0 + i * 1_000_000) for i in range(n)]


def joint_state_msgs(n=200):
    out = []
    for i in range(n):
        msg = {
            "header": {"stamp": {"sec": 100 + i, "nanosec": 7 * i}, "frame_id": "base"},
            "name": ["j1", "j2"],
            "position": [float(i), -float(i)],
            "velocity": [0.5 * i, 0.0],
            "effort": [],
        }
        out.append((msg, T0 + i * 1_000_000 + 10))
    return out


def multiarray_msgs(n=50):
    out = []
    for i in range(n):
        msg = {
            "layout": {"dim": [{"label": "x", "size": 3, "stride": 3}], "data_offset": 0},
            "data": [float(i), i + 0.5, i + 1.0],
        }
        out.append((msg, T0 + i * 4_000_000 + 20))
    return out


def parameter_event_msgs():
    return [
        (
            {
                "stamp": {"sec": 1, "nanosec": 2},
                "node": "/controller",
                "new_parameters": [
                    {"name": "gain", "value": {"type": 3, "double_value": 2.5}},
                    {"name": "ids", "value": {"type": 7, "integer_array_value": [1, 2, 3]}},
                ],
                "changed_parameters": [{"name": "flag", "value": {"type": 1, "bool_value": True}}],
                "deleted_parameters": [],
            },
            T0 + 5,
        ),
        ({"stamp": {"sec": 3}, "node": "/plant"}, T0 + 500_000_000),
    ]


def log_msgs(n=5):
    return [
        (
            {
                "stamp": {"sec": 5 + i, "nanosec": 6},
                "level": 20,
                "name": "controller",
                "msg": f"step {i} \u2713",
                "file": "controller_node.py",
                "function": "on_timer",
                "line": 10 + i,
            },
            T0 + i * 100_000_000 + 30,
        )
        for i in range(n)
    ]


SAMPLE = {
    "/u": ("std_msgs/msg/Float64", float64_msgs()),
    "/joint_states": ("sensor_msgs/msg/JointState", joint_state_msgs()),
    "/arr": ("std_msgs/msg/Float64MultiArray", multiarray_msgs()),
    "/parameter_events": ("rcl_interfaces/msg/ParameterEvent", parameter_event_msgs()),
    "/rosout": ("rcl_interfaces/msg/Log", log_msgs()),
}
CONFIG = {"plant": json.dumps({"a": 1.5, "name": "pendulum"}), "seed": json.dumps(7)}
TOTAL = sum(len(msgs) for _, msgs in SAMPLE.values())


def write_sample(path, **kwargs):
    with BagWriter(path, **kwargs) as bag:
        for topic, (msgtype, _) in SAMPLE.items():
            qos = {"durability": "transient_local"} if topic == "/parameter_events" else None
            bag.add_topic(topic, msgtype, qos=qos)
        bag.add_metadata("hyst_vsc_ros.config", CONFIG)
        # interleave topics in time order, as a recorder would see them
        items = [(t, topic, m) for topic, (_, msgs) in SAMPLE.items() for m, t in msgs]
        for t, topic, msg in sorted(items, key=lambda x: x[0]):
            bag.write_msg(topic, msg, t, publish_time_ns=t - 1)
    return path


def assert_matches(actual, expected, where="msg"):
    """Every field in ``expected`` (a dict, possibly nested) equals the one in ``actual``."""
    if isinstance(expected, dict):
        for key, value in expected.items():
            assert_matches(getattr(actual, key), value, f"{where}.{key}")
    elif isinstance(expected, list) and expected and isinstance(expected[0], dict):
        assert len(actual) == len(expected), where
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            assert_matches(a, e, f"{where}[{i}]")
    elif isinstance(expected, list):
        if expected and isinstance(expected[0], str):
            assert list(actual) == expected, where
        else:
            np.testing.assert_array_equal(np.asarray(actual), np.asarray(expected), where)
    else:
        assert actual == expected, where


@pytest.fixture(scope="module")
def sample_bag(tmp_path_factory):
    return write_sample(tmp_path_factory.mktemp("bags") / "sample", chunk_size=4096,
                        library="a recorder 1.2")


def mcap_file(bag_dir):
    return bag_dir / f"{bag_dir.name}_0.mcap"


# ---------------------------------------------------------------------- (a) mcap layout
def test_mcap_layout_matches_rosbag2(sample_bag):
    header, summary, records = mcap_records(mcap_file(sample_bag))

    assert header.profile == "ros2"
    assert header.library == "a recorder 1.2"

    schemas = ros2_schemas(summary)
    assert set(schemas) == {msgtype for msgtype, _ in SAMPLE.values()}
    pe_text = schemas["rcl_interfaces/msg/ParameterEvent"].data.decode()
    assert "MSG: rcl_interfaces/ParameterValue" in pe_text

    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(SAMPLE)
    for topic, channel in channels.items():
        assert channel.message_encoding == "cdr"
        assert summary.schemas[channel.schema_id].name == SAMPLE[topic][0]
        profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert isinstance(profiles, list) and len(profiles) == 1
        assert profiles[0]["reliability"] == "reliable"
        assert profiles[0]["history"] == "keep_last"
        assert profiles[0]["depth"] == 10
        assert profiles[0]["deadline"] == {"sec": INFINITE[0], "nsec": INFINITE[1]}
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    pe_qos = yaml.safe_load(channels["/parameter_events"].metadata["offered_qos_profiles"])
    assert pe_qos[0]["durability"] == "transient_local"

    names = [r.name for r in records]
    assert names.count("rosbag2") == 2  # on open and on close, like rosbag2
    final = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    assert records[-1].name == "rosbag2"
    assert final["version"] == 9 and final["message_count"] == TOTAL
    assert final["ros_distro"] == "jazzy"
    config = next(r for r in records if r.name == "hyst_vsc_ros.config")
    assert config.metadata == CONFIG

    stats = summary.statistics
    assert stats.message_count == TOTAL
    assert stats.channel_count == len(SAMPLE)
    assert stats.schema_count == len(SAMPLE)
    for topic, channel in channels.items():
        assert stats.channel_message_counts[channel.id] == len(SAMPLE[topic][1])
    assert stats.message_start_time == T0 + 0  # first Float64
    assert len(summary.chunk_indexes) > 3
    assert stats.chunk_count == len(summary.chunk_indexes)
    for index in summary.chunk_indexes:
        assert index.compression == "zstd"
        assert index.message_index_offsets, "message indexes missing"
    assert sum(i.compressed_size for i in summary.chunk_indexes) < sum(
        i.uncompressed_size for i in summary.chunk_indexes
    )


def test_mcap_ros2_decoder_reads_schemas(sample_bag):
    """mcap's own ROS 2 decoder (the one Foxglove-style tools use) parses our schemas."""
    mcap_ros2 = pytest.importorskip("mcap_ros2.decoder")
    with mcap_file(sample_bag).open("rb") as f:
        reader = make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        decoded = {}
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    assert {t: len(v) for t, v in decoded.items()} == {t: len(m) for t, (_, m) in SAMPLE.items()}
    assert decoded["/joint_states"][3].header.frame_id == "base"
    assert list(decoded["/joint_states"][3].position) == [3.0, -3.0]
    assert decoded["/parameter_events"][0].new_parameters[0].value.double_value == 2.5


# ---------------------------------------------------------------------- (b) rosbags + metadata.yaml
def test_metadata_yaml_is_rosbag2_jazzy(sample_bag):
    doc = yaml.safe_load((sample_bag / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    name = f"{sample_bag.name}_0.mcap"
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["message_count"] == TOTAL
    assert info["relative_file_paths"] == [name]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] is None
    assert info["ros_distro"] == "jazzy"
    times = [t for _, msgs in SAMPLE.values() for _, t in msgs]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    assert info["files"] == [
        {
            "path": name,
            "starting_time": {"nanoseconds_since_epoch": min(times)},
            "duration": {"nanoseconds": max(times) - min(times)},
            "message_count": TOTAL,
        }
    ]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == set(SAMPLE)
    for topic, entry in topics.items():
        meta = entry["topic_metadata"]
        assert entry["message_count"] == len(SAMPLE[topic][1])
        assert meta["type"] == SAMPLE[topic][0]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        qos = meta["offered_qos_profiles"]
        assert isinstance(qos, list)  # Jazzy (v9) nests the list; <= v8 used a string
        assert set(qos[0]) == {
            "history",
            "depth",
            "reliability",
            "durability",
            "deadline",
            "lifespan",
            "liveliness",
            "liveliness_lease_duration",
            "avoid_ros_namespace_conventions",
        }


def test_known_type_hash_matches_ros(tmp_path):
    """RIHS01 of std_msgs/msg/String as a real Jazzy recording stores it."""
    with BagWriter(tmp_path / "h") as bag:
        bag.add_topic("/s", "std_msgs/msg/String")
    info = yaml.safe_load((tmp_path / "h" / "metadata.yaml").read_text())
    meta = info["rosbag2_bagfile_information"]["topics_with_message_count"][0]["topic_metadata"]
    assert meta["type_description_hash"] == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )


def test_rosbags_rosbag2_reader_and_anyreader(sample_bag):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader

    with Reader(sample_bag) as reader:
        assert reader.message_count == TOTAL
        assert reader.ros_distro == "jazzy"
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(SAMPLE)
        for topic, conn in conns.items():
            assert conn.msgtype == SAMPLE[topic][0]
            assert conn.msgcount == len(SAMPLE[topic][1])
            assert conn.ext.serialization_format == "cdr"
            assert conn.ext.offered_qos_profiles[0].depth == 10

    seen = {topic: [] for topic in SAMPLE}
    with AnyReader([sample_bag]) as reader:  # also checks the RIHS01 hashes
        for conn, timestamp, rawdata in reader.messages():
            seen[conn.topic].append((timestamp, reader.deserialize(rawdata, conn.msgtype)))
    for topic, (_, written) in SAMPLE.items():
        got = sorted(seen[topic], key=lambda x: x[0])
        assert [t for t, _ in got] == [t for _, t in written]
        for (_, msg), (expected, _) in zip(got, written, strict=True):
            assert_matches(msg, expected, topic)


# ---------------------------------------------------------------------- own reader
def test_open_bag_roundtrip(sample_bag):
    bag = open_bag(sample_bag)
    assert not bag.recovered and bag.notes == []
    assert bag.message_count == TOTAL
    assert {t: tuple(i) for t, i in bag.topics().items()} == {
        t: (msgtype, len(msgs)) for t, (msgtype, msgs) in SAMPLE.items()
    }
    assert bag.metadata()["hyst_vsc_ros.config"] == CONFIG
    assert json.loads(bag.metadata()["hyst_vsc_ros.config"]["plant"])["a"] == 1.5

    items = list(bag.messages())
    assert len(items) == TOTAL
    assert [m.log_time_ns for m in items] == sorted(m.log_time_ns for m in items)
    by_topic = {}
    for item in items:
        assert item.publish_time_ns == item.log_time_ns - 1
        assert item.msgtype == SAMPLE[item.topic][0]
        by_topic.setdefault(item.topic, []).append(item)
    for topic, (_, written) in SAMPLE.items():
        for item, (expected, t) in zip(by_topic[topic], written, strict=True):
            assert item.log_time_ns == t
            assert_matches(item.message, expected, topic)

    qos = bag.offered_qos()
    assert set(qos) == set(SAMPLE)
    assert qos["/u"] == [QosProfile()]
    assert qos["/parameter_events"] == [QosProfile(durability="transient_local")]

    # the same bag through the .mcap file directly
    assert open_bag(mcap_file(sample_bag)).message_count == TOTAL


def test_messages_filters_and_series(sample_bag):
    bag = open_bag(sample_bag)
    only = list(bag.messages(topics=["/u", "/rosout"]))
    assert {m.topic for m in only} == {"/u", "/rosout"}
    assert len(only) == len(SAMPLE["/u"][1]) + len(SAMPLE["/rosout"][1])
    assert len(list(bag.messages("/u"))) == len(SAMPLE["/u"][1])

    window = list(bag.messages("/u", start_ns=T0 + 10_000_000, end_ns=T0 + 20_000_000))
    assert [m.message.data for m in window] == [i * 0.25 for i in range(10, 20)]

    t, v = bag.series("/u", "data")
    assert t.dtype == np.float64 and v.shape == (200,)
    np.testing.assert_allclose(v, np.arange(200) * 0.25)
    np.testing.assert_allclose(t - t[0], np.arange(200) * 1e-3, atol=1e-6)
    t, pos = bag.series("/joint_states", lambda m: m.position, relative=True)
    assert pos.shape == (200, 2)
    assert t[0] == pytest.approx(10e-9)
    _, stamps = bag.series("/joint_states", "header.stamp.sec")
    assert list(stamps[:3]) == [100, 101, 102]

    raw = list(bag.messages("/u", raw=True))
    assert bytes(raw[1].message)[:4] == b"\x00\x01\x00\x00"


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_other_compressions(tmp_path, compression):
    path = write_sample(tmp_path / "c", compression=compression, chunk_size=2048)
    with mcap_file(path).open("rb") as f:
        summary = make_reader(f).get_summary()
    expected = "" if compression == "none" else compression
    assert {i.compression for i in summary.chunk_indexes} == {expected}
    bag = open_bag(path)
    assert bag.message_count == TOTAL
    assert_matches(list(bag.messages("/arr"))[7].message, SAMPLE["/arr"][1][7][0])


def test_unordered_writes_come_back_sorted(tmp_path):
    """Out-of-order log times (overlapping chunks) are merged into log-time order."""
    rng = random.Random(3)
    times = list(range(0, 3_000_000, 1000))
    rng.shuffle(times)
    with BagWriter(tmp_path / "o", chunk_size=1024) as bag:
        bag.add_topic("/a", "std_msgs/msg/Float64")
        bag.add_topic("/b", "std_msgs/msg/Float64")
        for k, t in enumerate(times):
            bag.write_msg("/a" if k % 2 else "/b", {"data": float(t)}, t)
    reader = open_bag(tmp_path / "o")
    got = [(m.log_time_ns, m.message.data) for m in reader.messages()]
    assert got == [(t, float(t)) for t in sorted(times)]
    window = [m.log_time_ns for m in reader.messages("/a", 1_000_000, 2_000_000)]
    assert window == sorted(t for k, t in enumerate(times) if k % 2 and 1e6 <= t < 2e6)


def ros2_mcap_by_hand(path, **writer_options):
    """A ros2-profile MCAP written with mcap's own Writer (other writers' options)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    text, _ = store.generate_msgdef("std_msgs/msg/Float64", ros_version=2)
    float64 = store.types["std_msgs/msg/Float64"]
    with path.open("wb") as f:
        writer = McapWriter(f, **writer_options)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Float64", "ros2msg", text.encode())
        channel = writer.register_channel("/u", "cdr", schema, {"offered_qos_profiles": ""})
        for i in (3, 1, 2, 0, 4):
            data = store.serialize_cdr(float64(data=float(i)), "std_msgs/msg/Float64")
            writer.add_message(channel, 100 + i, bytes(data), 100 + i)
        writer.finish()
    return path


@pytest.mark.parametrize(
    "options",
    [
        {"index_types": IndexType.ALL & ~IndexType.MESSAGE},  # chunk index, no message index
        {"use_chunking": False},  # messages outside chunks
        {"compression": CompressionType.NONE, "enable_crcs": False},  # rosbag2's defaults
    ],
    ids=["no-message-index", "unchunked", "uncompressed-no-crc"],
)
def test_other_writers_layouts(tmp_path, options):
    bag = open_bag(ros2_mcap_by_hand(tmp_path / "h.mcap", **options))
    assert not bag.recovered
    assert bag.topics() == {"/u": ("std_msgs/msg/Float64", 5)}
    values = [m.message.data for m in bag.messages()]
    if options.get("use_chunking", True):
        assert values == [0.0, 1.0, 2.0, 3.0, 4.0]
    else:  # no chunk index to order by: file order (documented)
        assert values == [3.0, 1.0, 2.0, 0.0, 4.0]
    assert bag.offered_qos() == {"/u": []}


def test_empty_bag(tmp_path):
    with BagWriter(tmp_path / "e") as bag:
        bag.add_topic("/u", "std_msgs/msg/Float64")
    reader = open_bag(tmp_path / "e")
    assert reader.topics() == {"/u": ("std_msgs/msg/Float64", 0)}
    assert list(reader.messages()) == []
    assert reader.start_ns is None
    t, v = reader.series("/u", "data")
    assert t.shape == (0,) and v.shape == (0,)


# ---------------------------------------------------------------------- (c) real ROS CDR
def rclpy_cases():
    from rcl_interfaces.msg import Log, Parameter, ParameterEvent, ParameterValue
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    js = JointState(name=["j1", "j2"], position=[1.0, 2.0], velocity=[3.0, 4.0])
    js.header.stamp.sec, js.header.stamp.nanosec, js.header.frame_id = 3, 4, "base"
    arr = Float64MultiArray(data=[1.0, 2.5])
    arr.layout.dim = [MultiArrayDimension(label="x", size=2, stride=2)]
    log = Log(level=30, name="n", msg="warn", file="f.py", function="g", line=12)
    log.stamp.sec = 9
    event = ParameterEvent(
        node="/c",
        new_parameters=[
            Parameter(name="k", value=ParameterValue(type=3, double_value=0.5)),
            Parameter(name="v", value=ParameterValue(type=8, double_array_value=[1.0, 2.0])),
        ],
    )
    return [
        ("/u", "std_msgs/msg/Float64", Float64(data=-1.25), {"data": -1.25}),
        (
            "/joint_states",
            "sensor_msgs/msg/JointState",
            js,
            {
                "header": {"stamp": {"sec": 3, "nanosec": 4}, "frame_id": "base"},
                "name": ["j1", "j2"],
                "position": [1.0, 2.0],
                "velocity": [3.0, 4.0],
                "effort": [],
            },
        ),
        # default JointState: rmw_fastrtps pads this buffer with trailing bytes
        ("/js_empty", "sensor_msgs/msg/JointState", JointState(), {"name": [], "position": []}),
        (
            "/arr",
            "std_msgs/msg/Float64MultiArray",
            arr,
            {"layout": {"dim": [{"label": "x", "size": 2, "stride": 2}]}, "data": [1.0, 2.5]},
        ),
        (
            "/rosout",
            "rcl_interfaces/msg/Log",
            log,
            {"stamp": {"sec": 9}, "level": 30, "msg": "warn", "line": 12},
        ),
        (
            "/parameter_events",
            "rcl_interfaces/msg/ParameterEvent",
            event,
            {
                "node": "/c",
                "new_parameters": [
                    {"name": "k", "value": {"type": 3, "double_value": 0.5}},
                    {"name": "v", "value": {"type": 8, "double_array_value": [1.0, 2.0]}},
                ],
            },
        ),
    ]


def test_rclpy_serialized_bytes_roundtrip(tmp_path):
    serialization = pytest.importorskip("rclpy.serialization")
    cases = rclpy_cases()
    written = {}
    with BagWriter(tmp_path / "ros") as bag:
        for i, (topic, msgtype, msg, _) in enumerate(cases):
            bag.add_topic(topic, msgtype)
            written[topic] = serialization.serialize_message(msg)
            bag.write(topic, written[topic], T0 + i)
    reader = open_bag(tmp_path / "ros")
    raw = {m.topic: m.message for m in reader.messages(raw=True)}
    decoded = {m.topic: m.message for m in reader.messages()}
    for topic, _msgtype, msg, expected in cases:
        assert bytes(raw[topic]) == written[topic]
        assert_matches(decoded[topic], expected, topic)
        # and rclpy reads back what it wrote, from the bag
        assert serialization.deserialize_message(bytes(raw[topic]), type(msg)) == msg


def test_rosbags_serialized_bytes_read_by_rclpy(tmp_path):
    """write_msg produces CDR that real ROS deserializes to the same message."""
    serialization = pytest.importorskip("rclpy.serialization")
    cases = rclpy_cases()
    with BagWriter(tmp_path / "rb") as bag:
        for i, (topic, msgtype, _msg, expected) in enumerate(cases):
            bag.add_topic(topic, msgtype)
            bag.write_msg(topic, expected, T0 + i)
    raw = {m.topic: bytes(m.message) for m in open_bag(tmp_path / "rb").messages(raw=True)}
    for topic, _msgtype, msg, expected in cases:
        got = serialization.deserialize_message(raw[topic], type(msg))
        assert_matches(got, expected, topic)
        if topic == "/u":  # no alignment padding, so the bytes are identical to ROS's
            assert raw[topic] == serialization.serialize_message(got)


# ---------------------------------------------------------------------- (d) crash recovery
CRASH_WRITER = textwrap.dedent(
    """
    import sys
    from hyst_vsc_ros.io.bag import BagWriter

    bag = BagWriter(sys.argv[1], chunk_size=2048)
    bag.add_topic("/counter", "std_msgs/msg/Float64")
    bag.add_metadata("hyst_vsc_ros.config", {"run": '"crash"'})
    print("ready", flush=True)
    i = 0
    while True:
        bag.write_msg("/counter", {"data": float(i)}, 1_000_000_000 + 1000 * i)
        i += 1
        if i % 64 == 0:
            print(i, flush=True)  # progress: the test looks at the file's size then
    """
)


def test_sigkill_leaves_recoverable_bag(tmp_path):
    path = tmp_path / "crash"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-c", CRASH_WRITER, str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        text=True,
    )
    out = ProcessOutput(proc, proc.stdout)
    try:
        ready = out.wait_for(lambda: out.text().startswith("ready\n"), 60)
        assert ready, proc.stderr.read() if proc.poll() is not None else "writer not ready"
        target = mcap_file(path)

        def big() -> bool:
            return target.stat().st_size >= 64 * 1024  # a few dozen chunks

        assert out.wait_for(big, 60), (  # else the writer died first, or is too slow
            proc.stderr.read() if proc.poll() is not None else "writer too slow")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (path / "metadata.yaml").exists()

    bag = open_bag(path)
    assert bag.recovered
    assert bag.notes and "recovered" in bag.notes[0] and str(target) in bag.notes[0]
    n = bag.message_count
    assert n > 100
    assert bag.topics() == {"/counter": ("std_msgs/msg/Float64", n)}
    items = list(bag.messages())
    assert [m.message.data for m in items] == [float(i) for i in range(n)]
    assert [m.log_time_ns for m in items] == [1_000_000_000 + 1000 * i for i in range(n)]
    assert bag.metadata()["hyst_vsc_ros.config"] == {"run": '"crash"'}
    assert "rosbag2" in bag.metadata()
    assert bag.offered_qos() == {"/counter": [QosProfile()]}
    # the file itself opens too
    assert open_bag(target).message_count == n


def test_truncated_after_some_chunks_is_recovered(tmp_path, sample_bag):
    data = mcap_file(sample_bag).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    bag = open_bag(cut)
    assert bag.recovered and str(cut) in bag.notes[0]
    assert 0 < bag.message_count < TOTAL
    full = [(m.topic, m.log_time_ns) for m in open_bag(sample_bag).messages()]
    got = [(m.topic, m.log_time_ns) for m in bag.messages()]
    assert got == full[: len(got)]
    assert sum(i.count for i in bag.topics().values()) == len(got)
    assert list(bag.messages("/u", start_ns=T0, end_ns=T0 + 3_000_000))[-1].message.data == 0.5


# ---------------------------------------------------------------------- (e) bad input
def foreign_mcap(path, profile, encoding):
    with path.open("wb") as f:
        writer = McapWriter(f)
        writer.start(profile=profile, library="test")
        schema = writer.register_schema("Point", "jsonschema", b'{"type": "object"}')
        channel = writer.register_channel("/p", encoding, schema)
        writer.add_message(channel, 1, b'{"x": 1}', 1)
        writer.finish()
    return path


def bad_files(tmp_path, sample_bag):
    data = mcap_file(sample_bag).read_bytes()
    files = {}
    files["truncated_header"] = tmp_path / "trunc_header.mcap"
    files["truncated_header"].write_bytes(data[:20])
    files["truncated_magic"] = tmp_path / "trunc_magic.mcap"
    files["truncated_magic"].write_bytes(data[:5])
    with BagWriter(tmp_path / "one_chunk") as bag:  # a single big chunk
        bag.add_topic("/u", "std_msgs/msg/Float64")
        for msg, t in float64_msgs(500):
            bag.write_msg("/u", msg, t)
    one = mcap_file(tmp_path / "one_chunk").read_bytes()
    with mcap_file(tmp_path / "one_chunk").open("rb") as f:
        (chunk,) = make_reader(f).get_summary().chunk_indexes
    files["truncated_first_chunk"] = tmp_path / "trunc_chunk.mcap"
    files["truncated_first_chunk"].write_bytes(
        one[: chunk.chunk_start_offset + chunk.chunk_length // 2]
    )
    files["random"] = tmp_path / "random.mcap"
    files["random"].write_bytes(random.Random(1).randbytes(4096))
    files["text"] = tmp_path / "notes.txt"
    files["text"].write_text("this is not a bag\n" * 20)
    files["empty"] = tmp_path / "empty.mcap"
    files["empty"].write_bytes(b"")
    files["foreign_profile"] = foreign_mcap(tmp_path / "foreign.mcap", "", "json")
    files["json_encoding"] = foreign_mcap(tmp_path / "json.mcap", "ros2", "json")
    files["missing"] = tmp_path / "does_not_exist"
    (tmp_path / "emptydir").mkdir()
    files["dir_without_bag"] = tmp_path / "emptydir"
    return files


EXPECTED_REASON = {
    "truncated_header": "truncated",
    "truncated_magic": "truncated",
    "truncated_first_chunk": "no messages to recover",
    "random": "not an MCAP file",
    "text": "not an MCAP file",
    "empty": "empty",
    "foreign_profile": "profile",
    "json_encoding": "'json'",
    "missing": "no such",
    "dir_without_bag": "not a bag directory",
}


@pytest.mark.parametrize("kind", sorted(EXPECTED_REASON))
def test_bad_input_raises_bag_error(tmp_path, sample_bag, kind):
    path = bad_files(tmp_path, sample_bag)[kind]
    with pytest.raises(BagError) as info:
        open_bag(path)
    assert str(path) in str(info.value)
    assert EXPECTED_REASON[kind] in str(info.value)
    assert isinstance(info.value, ValueError)


def test_corrupt_chunk_raises_bag_error_when_read(tmp_path, sample_bag):
    data = bytearray(mcap_file(sample_bag).read_bytes())
    with mcap_file(sample_bag).open("rb") as f:
        index = make_reader(f).get_summary().chunk_indexes[2]
    middle = index.chunk_start_offset + index.chunk_length // 2
    data[middle : middle + 16] = bytes(16)
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(data))
    bag = open_bag(path)  # the summary is intact
    with pytest.raises(BagError) as info:
        list(bag.messages())
    assert str(path) in str(info.value)


def test_metadata_yaml_with_missing_file(tmp_path, sample_bag):
    bag_dir = tmp_path / "partial"
    bag_dir.mkdir()
    (bag_dir / "metadata.yaml").write_text((sample_bag / "metadata.yaml").read_text())
    with pytest.raises(BagError, match="missing"):
        open_bag(bag_dir)


# ---------------------------------------------------------------------- (f) overwrite
def test_overwrite_refused_then_allowed(tmp_path):
    path = tmp_path / "run"
    with BagWriter(path) as bag:
        bag.add_topic("/u", "std_msgs/msg/Float64")
        bag.write_msg("/u", {"data": 1.0}, 1)
    with pytest.raises(FileExistsError) as info:
        BagWriter(path)
    assert str(path) in str(info.value)
    assert "overwrite=True" in str(info.value)
    assert open_bag(path).message_count == 1  # untouched

    with BagWriter(path, overwrite=True) as bag:
        bag.add_topic("/v", "std_msgs/msg/Float64")
        for i in range(3):
            bag.write_msg("/v", {"data": float(i)}, 10 + i)
    assert open_bag(path).topics() == {"/v": ("std_msgs/msg/Float64", 3)}


def test_overwrite_refuses_non_bag_paths(tmp_path):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("do not delete")
    with pytest.raises(FileExistsError, match="refusing"):
        BagWriter(precious, overwrite=True)
    assert (precious / "thesis.tex").exists()
    configs = tmp_path / "configs"
    configs.mkdir()
    (configs / "plant.yaml").write_text("a: 1\n")
    with pytest.raises(FileExistsError, match=r"plant\.yaml"):
        BagWriter(configs, overwrite=True)
    plain = tmp_path / "plain"
    plain.write_text("x")
    with pytest.raises(FileExistsError, match="not a bag directory"):
        BagWriter(plain, overwrite=True)
    with pytest.raises(BagError, match="directory"):
        BagWriter(tmp_path / "run.mcap")


# ---------------------------------------------------------------------- (g) missing topic
def test_missing_topic_lists_present_topics(sample_bag):
    bag = open_bag(sample_bag)
    for call in (lambda: list(bag.messages(["/u", "/nope"])), lambda: bag.series("/nope", "data")):
        with pytest.raises(BagError) as info:
            call()
        message = str(info.value)
        assert "/nope" in message
        for topic in SAMPLE:
            assert topic in message


def test_writer_errors(tmp_path):
    bag = BagWriter(tmp_path / "w")
    bag.add_topic("/u", "std_msgs/msg/Float64")
    bag.add_topic("/u", "std_msgs/msg/Float64")  # same again is fine
    with pytest.raises(BagError, match="/u"):
        bag.write("/x", b"\x00\x01\x00\x00", 1)
    with pytest.raises(BagError, match="CDR bytes"):
        bag.write("/u", "text", 1)
    with pytest.raises(BagError, match=">= 0"):
        bag.write("/u", b"\x00\x01\x00\x00", -1)
    with pytest.raises(BagError, match="was added as"):
        bag.add_topic("/u", "std_msgs/msg/String")
    with pytest.raises(BagError, match="unknown message type"):
        bag.add_topic("/z", "nope_msgs/msg/Nope")
    with pytest.raises(BagError, match="absolute"):
        bag.add_topic("u", "std_msgs/msg/Float64")
    with pytest.raises(BagError, match="no field"):
        bag.write_msg("/u", {"value": 1.0}, 1)
    with pytest.raises(BagError, match="reserved"):
        bag.add_metadata("rosbag2", {})
    with pytest.raises(BagError, match="str"):
        bag.add_metadata("cfg", {"a": 1})
    bag.add_topic("/js", "sensor_msgs/msg/JointState")
    with pytest.raises(BagError, match="one-dimensional"):
        bag.write_msg("/js", {"position": [[1.0]]}, 1)
    bag.close()
    bag.close()  # twice is fine
    assert bag.closed
    with pytest.raises(BagError, match="closed"):
        bag.write_msg("/u", {"data": 1.0}, 2)
    assert open_bag(tmp_path / "w").message_count == 0


def test_context_manager_closes_on_exception(tmp_path):
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "x") as bag:
        bag.add_topic("/u", "std_msgs/msg/Float64")
        bag.write_msg("/u", {"data": 2.0}, 5)
        raise RuntimeError("boom")
    assert bag.closed
    reader = open_bag(tmp_path / "x")
    assert not reader.recovered and reader.message_count == 1


def test_write_msg_normalizes_dtypes(tmp_path):
    """An int array for a float64[] field must not be written as raw int64 bytes."""
    with BagWriter(tmp_path / "d") as bag:
        bag.add_topic("/js", "sensor_msgs/msg/JointState")
        bag.write_msg("/js", {"position": np.array([1, 2, 3])}, 1)
    msg = next(open_bag(tmp_path / "d").messages()).message
    assert msg.position.dtype == np.float64
    np.testing.assert_array_equal(msg.position, [1.0, 2.0, 3.0])


# ---------------------------------------------------------------------- QoS and YAML
def test_qos_yaml_roundtrip_and_v8_ints():
    profile = QosProfile(reliability="best_effort", durability="transient_local", depth=1)
    text = qos_profiles_to_yaml([profile])
    assert text.startswith("- history: keep_last\n  depth: 1\n  reliability: best_effort\n")
    assert not text.endswith("\n")
    assert qos_profiles_from_yaml(text) == [profile]
    # metadata version 8 (Humble) wrote the rmw enum values
    v8 = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  liveliness: 1"
    assert qos_profiles_from_yaml(v8) == [
        QosProfile(history="unknown", depth=0, reliability="reliable", durability="volatile")
    ]
    assert qos_profiles_from_yaml("") == []
    with pytest.raises(ValueError, match="reliability"):
        QosProfile(reliability="sometimes")


def test_qos_from_rclpy_profile():
    qos = pytest.importorskip("rclpy.qos")
    profile = as_qos_profile(
        qos.QoSProfile(
            depth=5,
            reliability=qos.ReliabilityPolicy.BEST_EFFORT,
            durability=qos.DurabilityPolicy.TRANSIENT_LOCAL,
        )
    )
    assert (profile.reliability, profile.durability, profile.history, profile.depth) == (
        "best_effort",
        "transient_local",
        "keep_last",
        5,
    )
    assert as_qos_profile(None) == QosProfile()


scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.text(max_size=20),
)
documents = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(
            st.one_of(scalars, st.dictionaries(st.text(max_size=8), children, max_size=3)),
            max_size=4,
        ),
        st.dictionaries(st.text(max_size=8), children, max_size=4),
    ),
    max_leaves=20,
).filter(lambda d: isinstance(d, dict))


@settings(max_examples=300, deadline=None)
@given(documents)
def test_dump_yaml_roundtrips_through_a_yaml_parser(doc):
    assert yaml.safe_load(dump_yaml(doc)) == doc


# ---------------------------------------------------------------------- damage, property-based
class _Sample(tuple):
    def __repr__(self):  # keep hypothesis' failure reports readable
        return "<sample bag bytes and message list>"


@pytest.fixture(scope="module")
def sample_bytes(sample_bag):
    full = [(m.topic, m.log_time_ns) for m in open_bag(sample_bag).messages()]
    return _Sample((mcap_file(sample_bag).read_bytes(), full))


@pytest.mark.slow
@settings(max_examples=80, deadline=None)
@given(fraction=st.floats(min_value=0.0, max_value=1.0))
def test_any_truncation_gives_a_prefix_or_bag_error(sample_bytes, fraction):
    data, full = sample_bytes
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cut.mcap"
        path.write_bytes(data[: int(len(data) * fraction)])
        try:
            bag = open_bag(path)
        except BagError as err:
            assert str(path) in str(err)
            return
        got = [(m.topic, m.log_time_ns) for m in bag.messages()]
        assert got == full[: len(got)]
        assert bag.message_count == len(got)
        assert bag.recovered == (fraction < 1.0)
        assert not bag.recovered or str(path) in bag.notes[0]


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(position=st.floats(min_value=0.0, max_value=1.0), value=st.integers(0, 255))
def test_any_corrupt_byte_gives_data_or_bag_error(sample_bytes, position, value):
    data, _full = sample_bytes
    damaged = bytearray(data)
    damaged[min(int(len(data) * position), len(data) - 1)] = value
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "damaged.mcap"
        path.write_bytes(bytes(damaged))
        try:
            bag = open_bag(path)
            for _ in bag.messages():
                pass
            bag.metadata()
        except BagError as err:
            assert str(path) in str(err)


def test_the_header_names_the_library_that_wrote_the_file(tmp_path):
    """The format knows no package: by default mcap-python; a caller names itself."""
    import mcap

    with BagWriter(tmp_path / "lib") as bag:
        bag.add_topic("/u", "std_msgs/msg/Float64")
    with mcap_file(tmp_path / "lib").open("rb") as f:
        assert make_reader(f).get_header().library == f"mcap-python {mcap.__version__}"
