"""QoS profiles of the run topics (the reason for each choice: :mod:`hyst_vsc_ros.topics`)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import topics

__all__ = ["control_qos", "diagnostics_qos"]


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
