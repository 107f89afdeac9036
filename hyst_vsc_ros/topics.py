"""Topic names, message types, QoS choices and diagnostic layouts (ROS-free constants).

All names are relative, so a namespace (``--ros-args -r __ns:=/robot1``) moves them and
each one is remappable (``--ros-args -r v:=/other/v``).

=========================  =============================  =========  =======================
topic                      type                           publisher  subscribers
=========================  =============================  =========  =======================
``joint_states``           sensor_msgs/msg/JointState     plant      controller, recorder
``v``                      std_msgs/msg/Float64           controller actuator, recorder
``u``                      std_msgs/msg/Float64           actuator   plant, recorder
``controller/diagnostics`` std_msgs/msg/Float64MultiArray controller recorder
``actuator/state``         std_msgs/msg/Float64MultiArray actuator   recorder
=========================  =============================  =========  =======================

QoS (chosen on purpose):

* ``v`` and ``u``: RELIABLE, VOLATILE, KEEP_LAST 10.  The hysteresis has memory: a lost
  input sample at a reversal changes every later output, so the actuator must see
  every v; on loopback at 1 kHz reliability costs little.  Depth 10 absorbs jitter.
* ``joint_states``: RELIABLE, VOLATILE, KEEP_LAST 10 (publisher).  The controller
  subscribes with depth 1: it only uses the newest state and never works through a
  backlog (this cut the state → u latency from ~9 ms to 2-3 ms); stale detection covers
  gaps.  The recorder wants every sample.
* diagnostics: RELIABLE, VOLATILE, KEEP_LAST 100 (for the recorder).
* The recorder subscribes RELIABLE with depth 1000 so that bursts are not dropped.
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

#: Depths of the QoS profiles described above (all RELIABLE, VOLATILE, KEEP_LAST).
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
