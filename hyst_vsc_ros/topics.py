"""Nodes, topic names, message types, QoS choices and row layouts (ROS-free constants).

All names are relative (except ``/clock``), so a namespace (``--ros-args -r
__ns:=/robot1``) moves them and each one is remappable (``--ros-args -r v:=/other/v``).
Clock modes, the start handshake and how a u is matched to its state:
docs/clock-modes.md.

=========================  =============================  =========  ======================
topic                      type                           publisher  subscribers
=========================  =============================  =========  ======================
``joint_states``           sensor_msgs/msg/JointState     plant      controller, recorder
``v``                      std_msgs/msg/Float64           controller actuator, recorder
``u``                      std_msgs/msg/Float64           actuator   plant (wall), recorder
``actuator/state``         std_msgs/msg/Float64MultiArray actuator   plant, recorder
``controller/diagnostics`` std_msgs/msg/Float64MultiArray controller recorder
``plant/diagnostics``      std_msgs/msg/Float64MultiArray plant      recorder (late steps)
``/clock``                 rosgraph_msgs/msg/Clock        plant      every node (sim mode)
``plant/status``           std_msgs/msg/String (JSON)     plant      bringup, recorder,
                                                                     nodes (run end)
=========================  =============================  =========  ======================

One step in sim mode: the plant publishes ``/clock`` = t_k and joint state k; the
controller answers with one v and one diagnostics row; the actuator with one u and one
``actuator/state`` row stamped t_k, which is what the plant waits for before it
integrates to t_(k+1).

QoS (chosen on purpose):

* every run topic: RELIABLE, VOLATILE, KEEP_LAST :data:`DEPTH_CONTROL` (1000) on both
  sides.  The hysteresis has memory (a lost v at a reversal changes every later u),
  the lockstep needs every answer, and the recorder must lose nothing at the lockstep
  rate: a writer keeps a second of samples for a reader that falls behind.  Volatile:
  a restarted node must not act on old states.
* the controller's ``joint_states`` reader in wall mode with the timer trigger: depth 1
  (only the newest state matters; a backlog would be stale).
* ``/clock``: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1, so a reader that matches late
  (``hyst-vsc bringup``'s watcher, ``ros2 topic echo``, after a fast run has ended) still
  gets the current time; rclpy's own time source reads it BEST_EFFORT, VOLATILE, which is
  compatible.  The actuator reads it RELIABLE because it stamps its rows with it.
* the recorder subscribes RELIABLE with depth :data:`DEPTH_RECORDER`.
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
