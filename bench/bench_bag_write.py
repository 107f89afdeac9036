"""Sustained write rate of :class:`BagWriter` against the raw ``mcap`` writer.

Usage::

    python bench/bench_bag_write.py [--messages N] [--chunk-size BYTES]
                                    [--compression {zstd,lz4,none}] [--repeat R]

Writes N messages on each of 4 topics (two ``std_msgs/msg/Float64``, two 6-joint
``sensor_msgs/msg/JointState``; the CDR payloads are prepared beforehand and all differ)
and prints messages per second for

* ``BagWriter.write`` (already-serialized bytes, what the recorder node does), including
  ``close()`` (summary and ``metadata.yaml``);
* the baseline measured in the same run: ``mcap.writer.Writer.add_message`` on a buffered
  file with the same chunk size and compression, including ``finish()``;
* ``BagWriter.write_msg`` (dict -> CDR with rosbags, then write), for information.

The ratio BagWriter / baseline shows the cost of the bag layer; the last column compares
the rate with the 4 topics x 1 kHz a simulation run needs.  Figures only: nothing is
asserted.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import mcap
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

try:
    from hyst_vsc_ros.io.bag.writer import LIBRARY, BagWriter, build_message
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from hyst_vsc_ros.io.bag.writer import LIBRARY, BagWriter, build_message

TOPICS = (
    ("/u", "std_msgs/msg/Float64"),
    ("/y", "std_msgs/msg/Float64"),
    ("/joint_states", "sensor_msgs/msg/JointState"),
    ("/actuator/state", "sensor_msgs/msg/JointState"),
)
REQUIRED_RATE = 4 * 1000.0  # 4 topics at 1 kHz
DISTINCT = 1000  # distinct payloads per topic, cycled
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


def _message(msgtype: str, i: int) -> dict:
    if msgtype == "std_msgs/msg/Float64":
        return {"data": 0.001 * i}
    return {
        "header": {"stamp": {"sec": i // 1000, "nanosec": (i % 1000) * 1_000_000}},
        "name": [f"joint_{k}" for k in range(6)],
        "position": [0.001 * i + k for k in range(6)],
        "velocity": [0.01 * k for k in range(6)],
        "effort": [0.1 * i for _ in range(6)],
    }


def _payloads() -> dict[str, list[bytes]]:
    store = get_typestore(Stores.ROS2_JAZZY)
    out = {}
    for topic, msgtype in TOPICS:
        out[topic] = [
            bytes(store.serialize_cdr(build_message(store, msgtype, _message(msgtype, i)), msgtype))
            for i in range(DISTINCT)
        ]
    return out


def _schedule(n: int) -> list[tuple[str, int, int]]:
    """(topic, payload index, log time) in time order: all 4 topics every millisecond."""
    return [(topic, i % DISTINCT, i * 1_000_000) for i in range(n) for topic, _ in TOPICS]


def _bag_write(path: Path, payloads, schedule, chunk_size: int, compression: str) -> None:
    with BagWriter(path, chunk_size=chunk_size, compression=compression) as bag:
        for topic, msgtype in TOPICS:
            bag.add_topic(topic, msgtype)
        write = bag.write
        for topic, k, t in schedule:
            write(topic, payloads[topic][k], t)


def _bag_write_msg(path: Path, schedule, chunk_size: int, compression: str) -> None:
    types = dict(TOPICS)
    with BagWriter(path, chunk_size=chunk_size, compression=compression) as bag:
        for topic, msgtype in TOPICS:
            bag.add_topic(topic, msgtype)
        for topic, k, t in schedule:
            bag.write_msg(topic, _message(types[topic], k), t)


def _raw_mcap(path: Path, payloads, schedule, chunk_size: int, compression: str) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    with path.open("wb") as f:
        writer = Writer(
            f,
            chunk_size=chunk_size,
            compression=_COMPRESSION.get(compression, CompressionType.NONE),
        )
        writer.start(profile="ros2", library=LIBRARY)
        schema_ids: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, msgtype in TOPICS:
            if msgtype not in schema_ids:
                text, _ = store.generate_msgdef(msgtype, ros_version=2)
                schema_ids[msgtype] = writer.register_schema(msgtype, "ros2msg", text.encode())
            channels[topic] = writer.register_channel(topic, "cdr", schema_ids[msgtype])
        add = writer.add_message
        for topic, k, t in schedule:
            add(channels[topic], t, payloads[topic][k], t)
        writer.finish()


def _best_of(fn: Callable[[Path], None], repeat: int) -> float:
    """Smallest wall time (s) of ``repeat`` runs, each into a fresh directory."""
    best = float("inf")
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            fn(Path(tmp) / "bench")
            best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=20_000, help="messages per topic")
    parser.add_argument("--chunk-size", type=int, default=768 * 1024)
    parser.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)

    payloads = _payloads()
    schedule = _schedule(args.messages)
    total = len(schedule)
    cs, comp = args.chunk_size, args.compression

    runs = {
        "mcap Writer.add_message (baseline)": _best_of(
            lambda p: _raw_mcap(p.with_suffix(".mcap"), payloads, schedule, cs, comp), args.repeat
        ),
        "BagWriter.write": _best_of(
            lambda p: _bag_write(p, payloads, schedule, cs, comp), args.repeat
        ),
        "BagWriter.write_msg (dict -> CDR)": _best_of(
            lambda p: _bag_write_msg(p, schedule, cs, comp), args.repeat
        ),
    }
    baseline = runs["mcap Writer.add_message (baseline)"]

    print(
        f"python {platform.python_version()}, mcap {mcap.__version__}, {platform.machine()}; "
        f"{total} messages ({args.messages} x {len(TOPICS)} topics), "
        f"chunk {cs} B, {comp}, best of {args.repeat}"
    )
    print(f"{'writer':38s} {'msgs/s':>12s} {'vs baseline':>12s} {'vs 4x1kHz':>10s}")
    for name, seconds in runs.items():
        rate = total / seconds
        print(f"{name:38s} {rate:12,.0f} {baseline / seconds:11.2f}x {rate / REQUIRED_RATE:9.0f}x")


if __name__ == "__main__":
    main()
