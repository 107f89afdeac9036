"""Message types and header stamps of recorded topics (used by the recorder and the player).

:func:`header_stamp_ns` reads the ``header.stamp`` of a serialized (CDR) message without
deserializing it; :func:`message_class` imports the rclpy class of a ``pkg/msg/Type``.
"""

from __future__ import annotations

import importlib
import struct

__all__ = ["PARAMETER_EVENTS", "ROSOUT", "STAMP_TYPES", "header_stamp_ns", "message_class"]

PARAMETER_EVENTS = "/parameter_events"
ROSOUT = "/rosout"
#: A first field of one of these types puts the stamp at CDR offset 4.
STAMP_TYPES = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")
_STAMP_LE = struct.Struct("<iI").unpack_from
_STAMP_BE = struct.Struct(">iI").unpack_from


def header_stamp_ns(data: bytes, fallback: int) -> int:
    """The ``header.stamp`` of a CDR message whose first field is a ``std_msgs/Header``.

    Parameters
    ----------
    data : bytes
        The serialized message with its 4-byte encapsulation header; the stamp
        (``int32 sec``, ``uint32 nanosec``) follows at offset 4 (aligned, no padding).
    fallback : int
        Returned for a short buffer, a negative or out-of-range stamp, or a zero stamp
        (never set by the publisher).

    Returns
    -------
    int
        Nanoseconds since the epoch.
    """
    if len(data) < 12:
        return fallback
    sec, nsec = (_STAMP_LE if data[1] & 1 else _STAMP_BE)(data, 4)
    if sec < 0 or nsec >= 1_000_000_000 or (sec == 0 and nsec == 0):
        return fallback
    return sec * 1_000_000_000 + nsec


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (its Python package must be installed).

    Raises
    ------
    ImportError, AttributeError
        No such package or type.
    ValueError
        ``msgtype`` is not of the form ``pkg/msg/Type``.
    """
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type must look like 'pkg/msg/Type', got {msgtype!r}")
    pkg, kind, name = parts
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
