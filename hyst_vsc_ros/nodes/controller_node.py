"""``controller``: the sliding-mode law (nominal models and bounds only).

Subscribes ``joint_states`` (sensor_msgs/JointState, RELIABLE, KEEP_LAST 1: only the
newest is kept, so a late step never works through a backlog of old states) and, on a
timer at ``control_rate_hz``, computes v = law.compute(x) and publishes ``v``
(std_msgs/Float64) and ``controller/diagnostics`` (std_msgs/Float64MultiArray, fields
``topics.CONTROLLER_DIAG_FIELDS``, the segment as its ``SEGMENT_CODES`` number,
``layout.dim[0].label`` the comma-joined field list; fields a step did not compute are
NaN, ``v`` never is).

Safety.  ``v`` is never NaN or inf: a non-finite result (or an exception) of the law is
replaced by the last safe command.  Before the first joint state arrives, and whenever
the newest one was received more than ``stale_periods`` control periods ago, the last
safe command is held (``initial.v`` at start), ``stale`` = 1 in the diagnostics and a
throttled warning is logged; the law runs again from the next fresh state.  So the
start order of the nodes does not matter.  Non-finite or malformed joint states are
dropped (they do not refresh the staleness clock).

Live parameters (rho.*, lambda, epsilon, x_ref, theta_*, law, working_point.margin,
baseline.*, stale_periods) are validated by building the law, then applied with
``experiment.update_law`` (the working-point history is kept); they take effect at the
next control step.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from .. import experiment, topics
from ..core.laws import SEGMENT_CODES, LawOutput
from .parameters import NodeParameters, log_values
from .qos import control_qos, diagnostics_qos
from .spin import run_node
from .timing import PeriodStats

__all__ = ["ControllerNode", "diagnostics_row", "main"]

_NAN = float("nan")
_LAW_INDEPENDENT = frozenset({"stale_periods"})


@dataclass
class _State:
    x1: float
    x2: float
    stamp: float  # header stamp [s]
    received_ns: int  # node clock at reception


def diagnostics_row(state: _State | None, out: LawOutput | None, v: float,
                    stale: bool) -> list[float]:
    """One ``controller/diagnostics`` message body in ``CONTROLLER_DIAG_FIELDS`` order."""
    t_state, x1, x2 = (_NAN, _NAN, _NAN) if state is None else (state.stamp, state.x1,
                                                                 state.x2)
    if out is None:
        return [t_state, x1, x2, _NAN, v, float(SEGMENT_CODES["hold"]), _NAN, 0.0, _NAN, _NAN,
                _NAN, float(stale)]
    return [t_state, x1, x2, float(out.s), v,
            float(SEGMENT_CODES.get(out.segment, SEGMENT_CODES["hold"])), float(out.theta),
            float(bool(out.feasible)), float(out.v_r_max), float(out.v_l_min),
            float(out.sigma), float(stale)]


class ControllerNode(Node):
    """ROS plumbing around ``experiment.make_law`` (see the module docstring)."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to :class:`rclpy.node.Node` (namespace, context, overrides)."""
        super().__init__("controller", **node_kwargs)
        self.params = NodeParameters(self, "controller", apply=self._apply)
        p = self.params.values
        self.law: Any = self.params.built  # built once, by the start-up check
        self.v_safe = float(p["initial.v"])
        self.period_ns = round(1e9 / float(p["control_rate_hz"]))
        self.stale_periods = int(p["stale_periods"])
        self.state: _State | None = None
        self.stale = True
        self.rejected_states = 0
        self.v_publisher = self.create_publisher(Float64, topics.V, control_qos())
        self.diag_publisher = self.create_publisher(
            Float64MultiArray, topics.CONTROLLER_DIAGNOSTICS, diagnostics_qos())
        # KEEP_LAST 1 on this side (compatible with the publisher's depth 10): when this
        # process falls behind, the waiting sample is the newest one, not a queue of old ones
        self.subscription = self.create_subscription(
            JointState, topics.JOINT_STATES, self._on_joint_state, control_qos(depth=1))
        self._layout = [MultiArrayDimension(label=",".join(topics.CONTROLLER_DIAG_FIELDS),
                                            size=len(topics.CONTROLLER_DIAG_FIELDS),
                                            stride=len(topics.CONTROLLER_DIAG_FIELDS))]
        self.timing = PeriodStats(self.period_ns * 1e-9)
        self.timer = self.create_timer(self.period_ns * 1e-9, self._on_timer)
        log_values(self, "controller (nominal models and bounds)", p)

    # -------------------------------------------------------------- callbacks
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            i = list(msg.name).index(topics.JOINT_NAME) if len(msg.name) else 0
            x1, x2 = float(msg.position[i]), float(msg.velocity[i])
        except (ValueError, IndexError):
            self._reject_state(f"no position/velocity for joint {topics.JOINT_NAME!r}")
            return
        if not (math.isfinite(x1) and math.isfinite(x2)):
            self._reject_state(f"non-finite state x=({x1}, {x2})")
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.state = _State(x1, x2, stamp, self.get_clock().now().nanoseconds)

    def _reject_state(self, why: str) -> None:
        self.rejected_states += 1
        self.get_logger().warn(f"dropping joint state: {why} ({self.rejected_states} so far)",
                               throttle_duration_sec=1.0)

    def _on_timer(self) -> None:
        now = self.get_clock().now().nanoseconds
        self.timing.tick(now)
        st = self.state
        out: LawOutput | None = None
        if st is None or now - st.received_ns > self.stale_periods * self.period_ns:
            self.stale = True
            why = ("no joint state yet" if st is None else
                   f"joint state is stale ({(now - st.received_ns) * 1e-6:.1f} ms old, limit "
                   f"{self.stale_periods} periods)")
            self.get_logger().warn(f"{why}; holding v={self.v_safe:.6g}",
                                   throttle_duration_sec=1.0)
            v = self.v_safe
        else:
            if self.stale:
                self.stale = False
                self.get_logger().info("joint states are fresh; control law running")
            try:
                out = self.law.compute(np.array([st.x1, st.x2]))
                v = float(out.v)
            except Exception as err:  # never let a law failure stop the loop
                self.get_logger().error(f"law failed: {type(err).__name__}: {err}",
                                        throttle_duration_sec=1.0)
                out, v = None, _NAN
            if not math.isfinite(v):
                self.get_logger().warn(f"law gave v={v}; holding v={self.v_safe:.6g}",
                                       throttle_duration_sec=1.0)
                v = self.v_safe
            self.v_safe = v
        self.v_publisher.publish(Float64(data=v))
        diag = Float64MultiArray(data=diagnostics_row(st, out, v, self.stale))
        diag.layout.dim = self._layout
        self.diag_publisher.publish(diag)

    def destroy_node(self) -> None:
        self.get_logger().info("timing: " + json.dumps(self.timing.summary()))
        super().destroy_node()

    def _apply(self, values: dict[str, Any], changed: dict[str, Any]) -> None:
        self.stale_periods = int(values["stale_periods"])
        if set(changed) <= _LAW_INDEPENDENT:
            return
        try:
            self.law = experiment.update_law(self.law, values, new=self.params.built)
        except Exception as err:  # validated in on-set; keep the old law if it still fails
            self.get_logger().error(f"could not apply {changed}: {err}; keeping the old law")


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros controller [--ros-args ...]``."""
    return run_node(ControllerNode, args, "controller")


if __name__ == "__main__":
    raise SystemExit(main())
