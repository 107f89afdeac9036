"""Nodes, topic names, message types, QoS depths and row layouts (ROS-free constants).

All names are relative (except ``/clock``), so a namespace (``--ros-args -r
__ns:=/robot1``) moves them and each one is remappable (``--ros-args -r v:=/other/v``).
The table of topics (type, publisher, subscribers, content) and the reason for each QoS
choice: docs/ros-guide.md#topics-and-qos.  Clock modes, the start handshake and how a u
is matched to its state: docs/clock-modes.md.

One step in sim mode: the plant publishes ``/clock`` = t_k and joint state k; the
controller answers with one v and one diagnostics row; the actuator with one u and one
``actuator/state`` row stamped t_k, which is what the plant waits for before it
integrates to t_(k+1).
"""

from __future__ import annotations

from .core.control_step import DIAG_FIELDS

#: The nodes of a run, in start order (bring-up, launch file, recorder, offline runs).
NODES: tuple[str, ...] = ("plant", "actuator", "controller")

JOINT_STATES = "joint_states"
V = "v"
U = "u"
CONTROLLER_DIAGNOSTICS = "controller/diagnostics"
ACTUATOR_STATE = "actuator/state"
PLANT_DIAGNOSTICS = "plant/diagnostics"
#: The plant's progress (std_msgs/String, JSON: clock, steps, sim_s, wall_s,
#: real_time_factor, ticks, missed_periods, done; TRANSIENT_LOCAL depth 1, about once a
#: wall second and at the end): what ``hyst-vsc bringup`` and the recorder judge a
#: degraded run by (:func:`hyst_vsc_ros.nodes.timing.degraded`).  Not a recorded topic.
PLANT_STATUS = "plant/status"
#: Simulated time, published by the plant in sim mode (rosgraph_msgs/msg/Clock); absolute,
#: as ``use_sim_time`` reads it.
CLOCK = "/clock"

#: Topic → ROS type name, for everything a run publishes (besides /rosout etc.).
TYPES: dict[str, str] = {
    JOINT_STATES: "sensor_msgs/msg/JointState",
    V: "std_msgs/msg/Float64",
    U: "std_msgs/msg/Float64",
    CONTROLLER_DIAGNOSTICS: "std_msgs/msg/Float64MultiArray",
    ACTUATOR_STATE: "std_msgs/msg/Float64MultiArray",
    PLANT_DIAGNOSTICS: "std_msgs/msg/Float64MultiArray",
}

#: Name of the single joint in JointState messages.
JOINT_NAME = "link"

#: Depths of the QoS profiles (all RELIABLE, VOLATILE, KEEP_LAST): docs/ros-guide.md#topics-and-qos.
DEPTH_CONTROL = 1000
DEPTH_DIAGNOSTICS = 1000
DEPTH_RECORDER = 1000

#: Field order of ``controller/diagnostics`` (also its layout.dim[0].label, comma-joined):
#: defined once, with the status codes, in :mod:`hyst_vsc_ros.core.control_step`.
CONTROLLER_DIAG_FIELDS: tuple[str, ...] = DIAG_FIELDS

#: Field order of ``actuator/state``: input, output, region code (core.laws.SEGMENT_CODES,
#: interior = -1), the count of rejected (non-finite) inputs so far, and t_state: the
#: node clock when the input arrived [s] -- in sim mode the stamp t_k of the state the
#: input answers, which is how the plant matches the row to its step; NaN for the
#: initial state the actuator announces at start (docs/clock-modes.md).
ACTUATOR_STATE_FIELDS: tuple[str, ...] = ("v", "u", "region", "rejected", "t_state")

#: Field order of ``plant/diagnostics`` (one row per late step in sim mode): the time of
#: the state that got no answer [s], late steps so far, answers ignored so far (late or
#: duplicate rows of ``actuator/state``).
PLANT_DIAG_FIELDS: tuple[str, ...] = ("t_state", "late_steps", "ignored_answers")

#: Region code for a working point strictly inside the loop (Lambda).
INTERIOR_CODE = -1
