"""QoS profiles of the run topics (the reason for each choice: docs/ros-guide.md#topics-and-qos)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import topics

__all__ = ["clock_qos", "control_qos", "diagnostics_qos"]


def control_qos(depth: int = topics.DEPTH_CONTROL) -> QoSProfile:
    """``v``, ``u``, ``joint_states``: RELIABLE, VOLATILE, KEEP_LAST ``DEPTH_CONTROL``."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def diagnostics_qos() -> QoSProfile:
    """``controller/diagnostics``, ``actuator/state``: as above with ``DEPTH_DIAGNOSTICS``."""
    return QoSProfile(depth=topics.DEPTH_DIAGNOSTICS, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def clock_qos() -> QoSProfile:
    """``/clock`` as the plant writes it: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1.

    Transient local: a reader that matches late (a watcher, ``ros2 topic echo``, a run
    that already ended) still gets the current simulated time; VOLATILE readers, such
    as rclpy's own time source, are compatible and get only new ticks.
    """
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
