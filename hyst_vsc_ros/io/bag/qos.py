"""QoS profiles and the YAML dialect rosbag2 uses to store them.

rosbag2 (Jazzy, bag metadata version 9) stores the QoS profiles offered by the publishers of a
topic twice: as a YAML *string* in the MCAP channel metadata key ``offered_qos_profiles``, and
as a nested YAML list under ``topic_metadata.offered_qos_profiles`` in ``metadata.yaml``.
Version 9 spells the policies as lower-case names (``reliable``, ``keep_last``...); versions
up to 8 used the integer values of the ``rmw_qos_*_policy_t`` enums, which
:meth:`QosProfile.from_dict` still accepts.

They are written with :func:`~.yaml_dump.dump_yaml`, which lays them out as
yaml-cpp does in rosbag2.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from .yaml_dump import dump_yaml

#: ``RMW_DURATION_INFINITE`` as ``(sec, nsec)``: what a Jazzy recording stores for the
#: deadline, lifespan and liveliness lease duration of a default publisher.
INFINITE: tuple[int, int] = (9223372036, 854775807)

HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = (
    "system_default",
    "automatic",
    "manual_by_node",
    "manual_by_topic",
    "unknown",
    "best_available",
)


@dataclass(frozen=True)
class QosProfile:
    """A ROS 2 QoS profile as rosbag2 records it.

    The index of each policy name in :data:`HISTORY`, :data:`RELIABILITY`,
    :data:`DURABILITY` and :data:`LIVELINESS` is the value of the corresponding
    ``rmw_qos_*_policy_t`` enum (the encoding of metadata version <= 8).

    Parameters
    ----------
    reliability, durability, history, liveliness : str
        Policy names, lower case, e.g. ``"reliable"``, ``"volatile"``, ``"keep_last"``.
    depth : int
        History depth (meaningful for ``keep_last``).
    deadline, lifespan, liveliness_lease_duration : tuple of int
        ``(sec, nsec)``; the default is :data:`INFINITE`.
    avoid_ros_namespace_conventions : bool
        As in ``rmw_qos_profile_t``.
    """

    reliability: str = "reliable"
    durability: str = "volatile"
    history: str = "keep_last"
    depth: int = 10
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (
            ("history", HISTORY),
            ("reliability", RELIABILITY),
            ("durability", DURABILITY),
            ("liveliness", LIVELINESS),
        ):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"QoS {name} {value!r} is not one of {', '.join(allowed)}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise ValueError(f"QoS depth must be a non-negative int, got {self.depth!r}")
        for name in ("deadline", "lifespan", "liveliness_lease_duration"):
            value = getattr(self, name)
            if (
                not isinstance(value, tuple)
                or len(value) != 2
                or not all(isinstance(v, int) and v >= 0 for v in value)
            ):
                raise ValueError(f"QoS {name} must be a (sec, nsec) pair of ints, got {value!r}")

    def to_dict(self) -> dict[str, Any]:
        """Return the profile as rosbag2 (metadata version 9) writes it, in its key order."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _time_dict(self.deadline),
            "lifespan": _time_dict(self.lifespan),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _time_dict(self.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> QosProfile:
        """Build a profile from a rosbag2 QoS mapping (version 9 names or version 8 ints).

        Missing keys take the defaults of this class; unknown keys are an error.
        """
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(
                f"unknown QoS keys {sorted(unknown)}; expected {sorted(cls.__dataclass_fields__)}"
            )
        kwargs: dict[str, Any] = {}
        for name, allowed in (
            ("history", HISTORY),
            ("reliability", RELIABILITY),
            ("durability", DURABILITY),
            ("liveliness", LIVELINESS),
        ):
            if name in data:
                kwargs[name] = _policy_name(name, data[name], allowed)
        if "depth" in data:
            kwargs["depth"] = int(data["depth"])
        for name in ("deadline", "lifespan", "liveliness_lease_duration"):
            if name in data:
                kwargs[name] = _time_pair(name, data[name])
        if "avoid_ros_namespace_conventions" in data:
            kwargs["avoid_ros_namespace_conventions"] = bool(
                data["avoid_ros_namespace_conventions"]
            )
        return cls(**kwargs)


def as_qos_profile(qos: Any) -> QosProfile:
    """Coerce ``qos`` to a :class:`QosProfile`.

    Parameters
    ----------
    qos : None, QosProfile, Mapping or QoS-like object
        ``None`` gives the default (reliable, volatile, keep_last 10).  A mapping is read with
        :meth:`QosProfile.from_dict`.  Any other object is read by attribute, duck-typing
        ``rclpy.qos.QoSProfile`` (enum policies with a ``name``, durations with
        ``nanoseconds``) without importing rclpy.

    Returns
    -------
    QosProfile
    """
    if qos is None:
        return QosProfile()
    if isinstance(qos, QosProfile):
        return qos
    if isinstance(qos, Mapping):
        return QosProfile.from_dict(qos)
    if not hasattr(qos, "reliability"):
        raise TypeError(f"cannot use {type(qos).__name__} as a QoS profile")
    data: dict[str, Any] = {}
    for name in ("history", "reliability", "durability", "liveliness"):
        if hasattr(qos, name):
            value = getattr(qos, name)
            data[name] = getattr(value, "name", value)
    if hasattr(qos, "depth"):
        data["depth"] = int(qos.depth)
    for name in ("deadline", "lifespan", "liveliness_lease_duration"):
        if hasattr(qos, name):
            value = getattr(qos, name)
            data[name] = getattr(value, "nanoseconds", value)
    if hasattr(qos, "avoid_ros_namespace_conventions"):
        data["avoid_ros_namespace_conventions"] = qos.avoid_ros_namespace_conventions
    return QosProfile.from_dict(data)


def qos_profiles_to_yaml(profiles: Sequence[QosProfile]) -> str:
    """Serialize profiles as the ``offered_qos_profiles`` string of an MCAP channel.

    The layout matches ``YAML::Dump`` in rosbag2 (block style, no trailing newline).
    """
    return dump_yaml([p.to_dict() for p in profiles]).rstrip("\n")


def qos_profiles_from_yaml(text: str) -> list[QosProfile]:
    """Parse an ``offered_qos_profiles`` string (any metadata version); ``""`` gives ``[]``."""
    if not text.strip():
        return []
    data = yaml.safe_load(text)
    if data is None:
        return []
    if not isinstance(data, list):
        raise ValueError(f"offered_qos_profiles must be a YAML list, got {type(data).__name__}")
    return [QosProfile.from_dict(item) for item in data]


def _time_dict(pair: tuple[int, int]) -> dict[str, int]:
    return {"sec": pair[0], "nsec": pair[1]}


def _time_pair(name: str, value: Any) -> tuple[int, int]:
    if isinstance(value, Mapping):
        return (int(value["sec"]), int(value["nsec"]))
    if isinstance(value, int) and not isinstance(value, bool):
        return divmod(value, 1_000_000_000)
    if isinstance(value, Sequence) and len(value) == 2:
        return (int(value[0]), int(value[1]))
    raise ValueError(f"QoS {name} must be {{sec, nsec}}, (sec, nsec) or nanoseconds: {value!r}")


def _policy_name(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        if 0 <= value < len(allowed):
            return allowed[value]
        raise ValueError(f"QoS {name} value {value} is out of range 0..{len(allowed) - 1}")
    if isinstance(value, str):
        lowered = value.lower()
        if lowered in allowed:
            return lowered
    raise ValueError(f"QoS {name} {value!r} is not one of {', '.join(allowed)}")
