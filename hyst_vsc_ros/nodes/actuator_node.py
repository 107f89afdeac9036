"""``actuator``: the TRUE extended-hysteresis actuator between controller and plant.

One u per v: each finite ``v`` (std_msgs/Float64) steps the exact map (eqs. 4-6) and
publishes ``u`` (std_msgs/Float64) and one ``actuator/state`` row (fields
``topics.ACTUATOR_STATE_FIELDS``; ``t_state`` is the node clock -- in sim mode the
last ``/clock``, the stamp of the state this input answers).  A non-finite v is not
applied (row sent, no u, ``rejected`` grows).  Start handshake and clock modes:
docs/clock-modes.md and :mod:`.start_gate`; the TRUE parameters are drawn once at
start-up.  A second system on its topics or name (:mod:`.graph_guard`) stops it (exit 2).
"""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from .. import experiment, topics
from ..core.hysteresis import HysteresisError
from ..core.laws import SEGMENT_CODES
from .graph_guard import GUARD_PERIOD_S, find_second_system
from .parameters import NodeParameters, log_values
from .qos import control_qos
from .spin import run_node
from .start_gate import follow_run_end, gate_outputs, note_waiting, required_readers, use_sim_time
from .start_gate import late_note as _late_note

__all__ = ["ActuatorNode", "main", "region_code"]

_GATE_PERIOD_S = 0.02


def region_code(region: str) -> float:
    """Numeric code of ``ExtendedHysteresis.region()`` (segments, interior = -1)."""
    if region == "interior":
        return float(topics.INTERIOR_CODE)
    return float(SEGMENT_CODES.get(region, topics.INTERIOR_CODE))


class ActuatorNode(Node):
    """ROS plumbing around ``experiment.make_actuator`` (see the module docstring)."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to :class:`rclpy.node.Node` (namespace, context, overrides)."""
        super().__init__("actuator", **node_kwargs)
        self.params = NodeParameters(self, "actuator")
        p = self.params.values
        self.sim = p["clock"] == "sim"
        if self.sim:
            use_sim_time(self)
        self.params.freeze_clock_mode()
        self.actuator = experiment.make_actuator(p)
        self.rejected = 0
        self.exit_code = 0
        self._trusted = [(topics.V, "controller"), (topics.U, "actuator"),
                         (topics.ACTUATOR_STATE, "actuator")]
        self._trusted += [(topics.CLOCK, "plant")] if self.sim else []
        self.u_publisher = self.create_publisher(Float64, topics.U, control_qos())
        # every reader ever matched (not the count now: one reader may leave as another
        # comes between two looks, as a refused second system's plant and this run's do),
        # and the readers matched now, both as the matched events have told them so far
        self._state_matches = 0
        self._state_current = 0
        self.state_publisher = self.create_publisher(
            Float64MultiArray, topics.ACTUATOR_STATE, control_qos(),
            event_callbacks=PublisherEventCallbacks(matched=self._on_state_matched))
        # one row message, refilled (a publish serializes it before it returns)
        self._row = Float64MultiArray(data=[math.nan] * len(topics.ACTUATOR_STATE_FIELDS))
        self._row.layout.dim = [MultiArrayDimension(
            label=",".join(topics.ACTUATOR_STATE_FIELDS), size=len(topics.ACTUATOR_STATE_FIELDS),
            stride=len(topics.ACTUATOR_STATE_FIELDS))]
        recorder = bool(p["wait_for_recorder"])
        self._need_state = required_readers(["plant"], recorder)
        self._need_u = required_readers(["plant"] if not self.sim else [], recorder)
        self._clock_seen = not self.sim
        self._sim_ns = 0
        self._clock_sub = (self.create_subscription(ClockMsg, topics.CLOCK, self._on_clock,
                                                    control_qos(depth=1))
                           if self.sim else None)
        # after the /clock reader: an executor that serves ready entities in creation
        # order (SingleThreadedExecutor) then takes the tick before the v that answers it
        self.subscription = self.create_subscription(Float64, topics.V, self._on_v,
                                                     control_qos())
        self._gate_start = time.monotonic()
        self._announced_to: int | None = None  # readers matched so far, until the first v
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._gate = self.create_timer(_GATE_PERIOD_S, self._on_gate, clock=steady)
        self._guard = self.create_timer(GUARD_PERIOD_S, self._on_guard, clock=steady)
        follow_run_end(self)
        log_values(self, "TRUE hysteresis", self.actuator.params.as_dict())
        v0, u0 = self.actuator.state
        log_values(self, "initial state", {"v": v0, "u": u0, "region": self.actuator.region(),
                                           "seed": p["seed"], "clock": p["clock"]})

    def _on_clock(self, msg: ClockMsg) -> None:
        # RELIABLE (rclpy's own /clock reader is BEST_EFFORT): a lost tick would stamp
        # the next answer with the previous step
        self._clock_seen = True
        self._sim_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec

    def _on_state_matched(self, status: object) -> None:
        self._state_matches = max(self._state_matches, int(getattr(status, "total_count", 0)))
        self._state_current = int(getattr(status, "current_count", 0))

    def _on_guard(self) -> None:
        """A second system on the actuator's topics or name stops it (exit code 2)."""
        found = "" if self.exit_code else find_second_system(self, self._trusted)
        if found:
            self.get_logger().error(f"stopping: {found} (run each system in a namespace or "
                                    "a ROS_DOMAIN_ID of its own: docs/ros-guide.md)")
            self.exit_code = 2
        if self._announced_to is not None:  # announced, no v yet: a new reader gets it too
            readers = self._state_matches
            if readers > self._announced_to:
                # e.g. the plant this announcement matched was another system's, refused
                # and gone, and this run's plant came after it (VOLATILE: it missed it)
                self._publish_state(math.nan)
                self.get_logger().info("a new reader of the actuator's state before the "
                                       "first v: initial state published again")
                self._announced_to = readers

    def _on_gate(self) -> None:
        """Announce the initial state once the outputs reach their readers."""
        waited = time.monotonic() - self._gate_start
        outputs = ((self.state_publisher, self._need_state), (self.u_publisher, self._need_u))
        has_v = self.subscription.get_publisher_count() > 0
        ready, missing = gate_outputs(self, outputs, waited)
        if not (self._clock_seen and has_v and ready):
            note_waiting(self, waited, [
                "" if self._clock_seen else f"the plant's {topics.CLOCK}",
                "" if has_v else f"a publisher of {self.subscription.topic_name} (the "
                "controller)", *missing])
            return
        if self._state_current != self.state_publisher.get_subscription_count():
            return  # a matched event still queued: the count below would miss its reader
        self._gate.cancel()
        self.destroy_timer(self._gate)
        # the readers announced to, counted as the guard counts new ones (the matched
        # events, which this callback cannot take meanwhile): a reader that matches after
        # this has an event to come, and gets the announcement again
        self._announced_to = self._state_matches
        self._publish_state(math.nan)
        self.get_logger().info(f"connected after {waited:.2f} s{_late_note(waited, missing)}: "
                               f"initial state published")

    def _on_v(self, msg: Float64) -> None:
        self._announced_to = None
        u: float | None = None
        try:
            u = self.actuator.step(msg.data)
        except HysteresisError as err:
            self.rejected += 1
            self.get_logger().warn(f"ignoring input: {err} ({self.rejected} rejected so far)",
                                   throttle_duration_sec=1.0)
        # what the plant waits for goes first: the row in sim mode, u in wall mode
        if self.sim:
            self._publish_state(self._sim_ns * 1e-9)
        if u is not None:
            self.u_publisher.publish(Float64(data=u))
        if not self.sim:  # the node clock without use_sim_time: the system clock (as rcl)
            self._publish_state(time.time_ns() * 1e-9)

    def _publish_state(self, t_state: float) -> None:
        v, u = self.actuator.state
        self._row.data = [v, u, region_code(self.actuator.region()), float(self.rejected),
                          t_state]
        self.state_publisher.publish(self._row)


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros actuator [--ros-args ...]``."""
    return run_node(ActuatorNode, args, "actuator", __doc__ or "")


if __name__ == "__main__":
    raise SystemExit(main())
