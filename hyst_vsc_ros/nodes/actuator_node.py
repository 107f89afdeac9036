"""``actuator``: the TRUE extended-hysteresis actuator between controller and plant.

Subscribes ``v`` (std_msgs/Float64).  For every finite input the hysteresis is stepped
(exact map, eqs. 4-6) and ``u`` (std_msgs/Float64) and ``actuator/state``
(std_msgs/Float64MultiArray, fields ``topics.ACTUATOR_STATE_FIELDS`` = v, u, region,
rejected; ``layout.dim[0].label`` is the comma-joined field list) are published.

A non-finite v is not applied: the state is kept, no ``u`` is published, the count of
rejected inputs grows (published in ``actuator/state``, which is sent for the rejected
input too, with the unchanged v and u) and a throttled warning is logged.

The TRUE parameters are drawn at start-up (``experiment.make_actuator``: seed and the
``rho.*`` box) and logged once; the node's parameters are all fixed at start-up.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from .. import experiment, topics
from ..core.hysteresis import HysteresisError
from ..core.laws import SEGMENT_CODES
from .parameters import NodeParameters, log_values
from .qos import control_qos, diagnostics_qos
from .spin import run_node

__all__ = ["ActuatorNode", "main", "region_code"]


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
        self.actuator = experiment.make_actuator(p)
        self.rejected = 0
        self.u_publisher = self.create_publisher(Float64, topics.U, control_qos())
        self.state_publisher = self.create_publisher(Float64MultiArray, topics.ACTUATOR_STATE,
                                                     diagnostics_qos())
        self.subscription = self.create_subscription(Float64, topics.V, self._on_v,
                                                     control_qos())
        self._layout = [MultiArrayDimension(label=",".join(topics.ACTUATOR_STATE_FIELDS),
                                            size=len(topics.ACTUATOR_STATE_FIELDS),
                                            stride=len(topics.ACTUATOR_STATE_FIELDS))]
        log_values(self, "TRUE hysteresis", self.actuator.params.as_dict())
        v0, u0 = self.actuator.state
        log_values(self, "initial state", {"v": v0, "u": u0, "region": self.actuator.region(),
                                           "seed": p["seed"]})

    def _on_v(self, msg: Float64) -> None:
        try:
            u = self.actuator.step(msg.data)
        except HysteresisError as err:
            self.rejected += 1
            self.get_logger().warn(f"ignoring input: {err} ({self.rejected} rejected so far)",
                                   throttle_duration_sec=1.0)
        else:
            self.u_publisher.publish(Float64(data=u))
        v, u = self.actuator.state
        state = Float64MultiArray(data=[v, u, region_code(self.actuator.region()),
                                        float(self.rejected)])
        state.layout.dim = self._layout
        self.state_publisher.publish(state)


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros actuator [--ros-args ...]``."""
    return run_node(ActuatorNode, args, "actuator")


if __name__ == "__main__":
    raise SystemExit(main())
