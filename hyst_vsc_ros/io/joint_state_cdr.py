"""One joint's sample from a ``sensor_msgs/msg/JointState`` in CDR bytes, without ROS.

The controller takes its joint states raw (``raw=True``) and reads them here: in
wall mode the deserialisation into a Python message is on the path from a state to its
u, and this reads the three numbers a step needs (stamp, position, velocity) in a few
µs where rclpy builds the whole message (a header, a list of names and three
``array.array``).  The floats are the bytes on the wire, so a state reads the same as
through rclpy, bit for bit.

Layout (XCDR1 / classic CDR, as rmw_fastrtps and rmw_cyclonedds write it): a 4-byte
encapsulation header (``00 01``: little endian, ``00 00``: big endian; options), then,
with offsets counted from the end of that header and each primitive aligned to its own
size: ``header.stamp.sec`` int32, ``header.stamp.nanosec`` uint32,
``header.frame_id`` (uint32 length including the NUL, bytes), ``name``
(uint32 count, then count strings as frame_id), ``position``, ``velocity``, ``effort``
(each uint32 count, then count float64; the padding to 8 only when count > 0).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

__all__ = ["JointSample", "WireError", "read_joint"]

_LE = (struct.Struct("<iI"), struct.Struct("<I"), struct.Struct("<d"))
_BE = (struct.Struct(">iI"), struct.Struct(">I"), struct.Struct(">d"))
_HEADER = 4  # encapsulation header; CDR alignment counts from its end


class WireError(ValueError):
    """The bytes are not a JointState with a position and a velocity for the joint."""


class JointSample(NamedTuple):
    """What one control step reads of a joint state: its stamp and one joint's state."""

    stamp_ns: int
    position: float
    velocity: float


def read_joint(raw: bytes, joint: str, nameless: bool = True) -> JointSample:
    """The stamp and the position and velocity of ``joint`` in one JointState.

    With an empty ``name`` list and ``nameless`` the only entry is the joint (the
    convention of a one-joint publisher that leaves names out; a nameless message with
    more than one position is refused), else the entry named ``joint``.

    Raises
    ------
    WireError
        The bytes end early, the encapsulation is not classic CDR, the joint is not
        named, or its position or velocity is missing.
    """
    try:
        kind = raw[1]
        if raw[0] != 0 or kind not in (0, 1):
            raise WireError(f"not classic CDR (encapsulation {bytes(raw[:2]).hex()})")
        pair, u32, f64 = _LE if kind == 1 else _BE
        sec, nanosec = pair.unpack_from(raw, _HEADER)
        off = _skip_string(raw, _HEADER + 8, u32)  # frame_id
        (count,) = u32.unpack_from(raw, _align(off, 4))
        off = _align(off, 4) + 4
        if count == 0 and not nameless:
            raise WireError("a joint state without names (accept_nameless_state is false)")
        index = 0 if count == 0 else -1
        wanted = joint.encode()
        for i in range(count):
            off = _align(off, 4)
            (size,) = u32.unpack_from(raw, off)
            end = off + 4 + size
            if end > len(raw):
                raise WireError("a name runs past the end of the message")
            if index < 0 and raw[off + 4:end - 1] == wanted:
                index = i
            off = end
        if index < 0:
            raise WireError(f"no joint named {joint!r}")
        if count == 0:  # nameless: one joint, or it cannot be told which one it is
            (n_pos,) = u32.unpack_from(raw, _align(off, 4))
            if n_pos != 1:
                raise WireError(f"a joint state without names has {n_pos} positions: "
                                "which one is the joint cannot be told")
        position, off = _element(raw, off, index, u32, f64, "position")
        velocity, _ = _element(raw, off, index, u32, f64, "velocity")
    except (struct.error, IndexError):
        raise WireError("the message ends early") from None
    return JointSample(sec * 1_000_000_000 + nanosec, position, velocity)


def _align(off: int, size: int) -> int:
    return off + (-(off - _HEADER) % size)


def _skip_string(raw: bytes, off: int, u32: struct.Struct) -> int:
    off = _align(off, 4)
    (size,) = u32.unpack_from(raw, off)
    end = off + 4 + size
    if end > len(raw):
        raise WireError("a string runs past the end of the message")
    return end


def _element(raw: bytes, off: int, index: int, u32: struct.Struct, f64: struct.Struct,
             what: str) -> tuple[float, int]:
    """Element ``index`` of the float64 sequence at ``off``, and the offset after it."""
    off = _align(off, 4)
    (count,) = u32.unpack_from(raw, off)
    off += 4
    if index >= count:
        raise WireError(f"no {what} for the joint ({count} given)")
    if count:
        off = _align(off, 8)
    (value,) = f64.unpack_from(raw, off + 8 * index)
    return value, off + 8 * count
