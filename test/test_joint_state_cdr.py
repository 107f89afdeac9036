"""``io.joint_state_cdr.read_joint`` against the serializers of rclpy and rosbags.

The bytes come from ``rclpy.serialization.serialize_message`` (what a publisher puts on
the wire, little endian) and from rosbags' ``serialize_cdr`` (big endian too); the
values read must be the ones serialized, bit for bit, for every length of frame_id and
name (every alignment), every position of the joint among the names, and empty
sequences.  Malformed bytes raise ``WireError`` and nothing else.
"""

import math
import re
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from hyst_vsc_ros.io.joint_state_cdr import JointSample, WireError, read_joint

STORE = get_typestore(Stores.ROS2_JAZZY)
JOINT = "joint"
_names = st.lists(st.text(alphabet="abcxyz_0é", min_size=0, max_size=9), max_size=4)
_floats = st.floats(allow_nan=False, width=64)


def rclpy_bytes(sec: int, nanosec: int, frame: str, names: list[str],
                position: list[float], velocity: list[float], effort: list[float]) -> bytes:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame
    msg.name, msg.position, msg.velocity, msg.effort = names, position, velocity, effort
    return bytes(serialize_message(msg))


def rosbags_bytes(sec: int, nanosec: int, frame: str, names: list[str],
                  position: list[float], velocity: list[float], effort: list[float],
                  little_endian: bool) -> bytes:
    t = STORE.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame),
        name=names, position=np.array(position, dtype=np.float64),
        velocity=np.array(velocity, dtype=np.float64),
        effort=np.array(effort, dtype=np.float64))
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState",
                                     little_endian=little_endian))


def _same(a: float, b: float) -> bool:
    return struct.pack("<d", a) == struct.pack("<d", b)


@settings(max_examples=300, deadline=None)
@given(sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1),
       frame=st.text(alphabet="ab/_", max_size=9), before=_names, after=_names,
       x=st.lists(_floats, min_size=12, max_size=12))
def test_reads_the_joint_rclpy_serialized_bit_for_bit(sec, nanosec, frame, before, after,
                                                      x):
    before = [n for n in before if n != JOINT]
    names = [*before, JOINT, *after]
    n = len(names)
    position, velocity = x[:n], x[6:6 + n]
    raw = rclpy_bytes(sec, nanosec, frame, names, position, velocity, x[:n // 2])
    got = read_joint(raw, JOINT)
    i = len(before)
    assert got.stamp_ns == sec * 1_000_000_000 + nanosec
    assert _same(got.position, position[i]) and _same(got.velocity, velocity[i])


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("frame", ["", "a", "ab", "abc", "abcd", "base_link"])
def test_reads_rosbags_cdr_in_both_byte_orders(little_endian, frame):
    raw = rosbags_bytes(7, 999_999_999, frame, ["a", JOINT], [1.5, -0.25], [2.0, 1e-300],
                        [], little_endian)
    assert read_joint(raw, JOINT) == JointSample(7_999_999_999, -0.25, 1e-300)


def test_without_names_a_single_entry_is_the_joint_and_several_are_refused():
    raw = rclpy_bytes(0, 5, "", [], [0.75], [-3.0], [])
    assert read_joint(raw, JOINT) == JointSample(5, 0.75, -3.0)
    with pytest.raises(WireError, match="without names"):  # unless nameless is allowed
        read_joint(raw, JOINT, nameless=False)
    raw = rclpy_bytes(0, 5, "", [], [0.75, 9.0, 1.0], [-3.0, 9.0, 1.0], [])
    with pytest.raises(WireError, match="has 3 positions"):  # which one is the joint?
        read_joint(raw, JOINT)


def test_non_finite_values_are_read_as_they_are():
    raw = rclpy_bytes(1, 0, "", [JOINT], [math.inf], [math.nan], [])
    got = read_joint(raw, JOINT)
    assert got.position == math.inf and math.isnan(got.velocity)


@pytest.mark.parametrize("names, position, velocity, why", [
    (["other"], [1.0], [1.0], "no joint named 'joint'"),
    ([JOINT], [], [1.0], "no position for the joint (0 given)"),
    (["a", JOINT], [1.0, 2.0], [1.0], "no velocity for the joint (1 given)"),
])
def test_a_missing_joint_or_value_is_named(names, position, velocity, why):
    with pytest.raises(WireError, match=f"^{re.escape(why)}$"):
        read_joint(rclpy_bytes(0, 0, "", names, position, velocity, []), JOINT)


def test_every_truncation_raises_wire_error():
    raw = rclpy_bytes(3, 4, "map", ["a", JOINT], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    # the last byte read is velocity[1]'s, 4 bytes (effort's count) before the end of
    # the message with an empty effort; anything shorter fails, and only with WireError
    end = len(rosbags_bytes(3, 4, "map", ["a", JOINT], [1.0, 2.0], [3.0, 4.0], [], True)) - 4
    for cut in range(end):
        with pytest.raises(WireError):
            read_joint(raw[:cut], JOINT)
    assert read_joint(raw[:end], JOINT) == JointSample(3_000_000_004, 2.0, 4.0)


def test_other_encapsulations_are_refused():
    raw = bytearray(rclpy_bytes(0, 0, "", [JOINT], [1.0], [1.0], []))
    raw[1] = 0x07  # e.g. XCDR2 (PL_CDR2_LE)
    with pytest.raises(WireError, match="not classic CDR"):
        read_joint(bytes(raw), JOINT)
