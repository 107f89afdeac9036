"""``plant``: simulates the TRUE plant in real time and publishes its state.

Subscribes ``u`` (std_msgs/Float64, the actuator output) and publishes ``joint_states``
(sensor_msgs/JointState: name ``[topics.JOINT_NAME]``, position ``[x1]``, velocity
``[x2]``, effort ``[u applied]``, stamp = node clock) at ``plant_rate_hz`` on a timer.

Start.  The simulation starts when the loop is closed: at the first (finite) u, once
``joint_states`` has a matched subscriber (``HYST_VSC_MIN_SUBSCRIBERS`` of them, default
1); the start instant is logged (``t0 = ... ns``, node clock, also the stamp of the
first sample x0).  Before
that the state stays at ``initial.x1``, ``initial.x2`` and nothing is published, so the
controller holds ``initial.v`` (no joint state: stale), the actuator answers that with
its initial output, and that first u starts the plant.  Every later command of the law
therefore reaches a running actuator, whatever order the nodes were started in, and a
run starts like the offline simulation (x0 at t = 0).  (By hand: publish one ``u``.)

Integration.  The state is advanced by fixed-step RK4 (``integration_step``, the last
sub-step shortened) over the node-clock time actually elapsed, with u held: up to the
arrival of a new u (which then applies from that instant) and up to each publication.
So the simulated plant follows the clock even when the timer is late or skips periods.
A non-finite u is ignored (the last good one is kept, a throttled warning says so).

The TRUE parameters are drawn at start-up (``experiment.true_plant``: seed and the
``rho.*`` boxes) and logged once; the node's parameters are all fixed at start-up.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from .. import experiment, topics
from ..core.plants import integrate_zoh, rk4_steps2, substeps
from ..experiment import ConfigError
from .parameters import NodeParameters, log_values
from .qos import control_qos
from .spin import run_node
from .timing import PeriodStats

__all__ = ["PlantNode", "main"]

#: Longest interval integrated in one go [s]; a longer gap (process stopped) is cut.
MAX_GAP = 1.0
#: Environment variable: matched ``joint_states`` subscribers to wait for before the
#: start (default 1, the controller).  ``hyst-vsc bringup`` sets it so that its watcher
#: and the recorder see the run from x0 on (a VOLATILE topic's first samples go only to
#: the readers matched when they are published).
MIN_SUBSCRIBERS_ENV = "HYST_VSC_MIN_SUBSCRIBERS"
#: Environment variable: if "1", also wait until the recorder reports on
#: ``recorder/status`` that it has matched a publisher on every run topic (so the log
#: holds the run from x0 on); after ``RECORDER_WAIT_S`` the plant starts anyway.
WAIT_RECORDER_ENV = "HYST_VSC_WAIT_FOR_RECORDER"
RECORDER_STATUS_TOPIC = "recorder/status"
RECORDER_WAIT_S = 20.0


def _min_subscribers() -> int:
    text = os.environ.get(MIN_SUBSCRIBERS_ENV, "1").strip() or "1"
    if not text.isdigit() or int(text) < 1:
        raise ConfigError(f"{MIN_SUBSCRIBERS_ENV} must be an integer >= 1, got {text!r}")
    return int(text)


class PlantNode(Node):
    """ROS plumbing around ``experiment.true_plant`` (see the module docstring)."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to :class:`rclpy.node.Node` (namespace, context, overrides)."""
        super().__init__("plant", **node_kwargs)
        self.params = NodeParameters(self, "plant")
        p = self.params.values
        self.plant = experiment.true_plant(p)
        x0 = experiment.initial_state(p)
        self.x: tuple[float, float] = (float(x0[0]), float(x0[1]))
        self.dt = float(p["integration_step"])
        self.period = 1.0 / float(p["plant_rate_hz"])
        self._rhs = self.plant.rhs2() if getattr(self.plant, "n", 2) == 2 else None
        self.min_subscribers = _min_subscribers()
        self.u = 0.0
        self._u_seen = False
        self.rejected_u = 0
        self.publisher = self.create_publisher(JointState, topics.JOINT_STATES, control_qos())
        self.subscription = self.create_subscription(Float64, topics.U, self._on_u,
                                                     control_qos())
        self._t_last: int | None = None  # node clock of the state; None: not started
        self._recorder_ready = os.environ.get(WAIT_RECORDER_ENV, "") != "1"
        self._first_u_ns: int | None = None
        if not self._recorder_ready:
            self.status_sub = self.create_subscription(
                String, RECORDER_STATUS_TOPIC, self._on_recorder_status,
                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.timing = PeriodStats(self.period)
        self.timer = self.create_timer(self.period, self._on_timer)
        log_values(self, f"TRUE plant {type(self.plant).__name__}", self.plant.params())
        log_values(self, "initial state and timing",
                   {"x1": self.x[0], "x2": self.x[1], "plant_rate_hz": p["plant_rate_hz"],
                    "integration_step": self.dt, "seed": p["seed"]})

    # -------------------------------------------------------------- callbacks
    def _on_u(self, msg: Float64) -> None:
        u = float(msg.data)
        if not math.isfinite(u):
            self.rejected_u += 1
            self.get_logger().warn(
                f"ignoring non-finite u={u} (keeping u={self.u:.6g}; {self.rejected_u} "
                f"rejected so far)", throttle_duration_sec=1.0)
            return
        if self._t_last is None:
            self.u, self._u_seen = u, True
            self._try_start()
            return
        self._advance_to(self.get_clock().now().nanoseconds)
        self.u = u

    def _on_recorder_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
            # "flowing": the recorder has received data from the actuator and controller,
            # so their publishers have matched its readers (a matched reader alone does not
            # prove that); joint_states is matched on this side (min_subscribers)
            ready = bool(status.get("ready")) and bool(status.get("flowing", True))
        except (ValueError, AttributeError):
            return
        if ready and not self._recorder_ready:
            self._recorder_ready = True
            self.get_logger().info("the recorder sees every run topic")

    def _try_start(self) -> None:
        """Start at the first u once ``joint_states`` has ``min_subscribers`` matched
        subscribers (the controller, ...) and, if asked, the recorder is ready: x0 and
        the first samples reach them."""
        now = self.get_clock().now().nanoseconds
        if self._first_u_ns is None:
            self._first_u_ns = now
        if not self._recorder_ready:
            if (now - self._first_u_ns) * 1e-9 < RECORDER_WAIT_S:
                self.get_logger().info("u received; waiting for the recorder to be ready",
                                       throttle_duration_sec=2.0)
                return
            self._recorder_ready = True
            self.get_logger().warn(f"the recorder is not ready after {RECORDER_WAIT_S:g} s; "
                                   f"starting anyway (the log may miss the start)")
        matched = self.publisher.get_subscription_count()
        if matched < self.min_subscribers:
            self.get_logger().info(f"u received; waiting for joint_states subscribers "
                                   f"({matched} of {self.min_subscribers})",
                                   throttle_duration_sec=2.0)
            return
        self._t_last = self.get_clock().now().nanoseconds
        self._publish()  # x0 at t = 0, without waiting a period
        self.get_logger().info(f"the loop is closed, simulation starts at t0 = "
                               f"{self._t_last} ns (node clock) with u = {self.u:.6g}")

    def _on_timer(self) -> None:
        if self._t_last is None:
            if self._u_seen:
                self._try_start()
            return  # not started: no u yet
        now = self.get_clock().now().nanoseconds
        self.timing.tick(now)
        self._advance_to(now)
        self._publish()

    def destroy_node(self) -> None:
        self.get_logger().info("timing: " + json.dumps(self.timing.summary()))
        super().destroy_node()

    def _publish(self) -> None:
        """The state, stamped with the node-clock time it is the state at."""
        assert self._t_last is not None
        msg = JointState()
        msg.header.stamp = Time(nanoseconds=self._t_last,
                                clock_type=self.get_clock().clock_type).to_msg()
        msg.name = [topics.JOINT_NAME]
        msg.position = [self.x[0]]
        msg.velocity = [self.x[1]]
        msg.effort = [self.u]
        self.publisher.publish(msg)

    # -------------------------------------------------------------- integration
    def _advance_to(self, t_ns: int) -> None:
        assert self._t_last is not None
        span = (t_ns - self._t_last) * 1e-9
        if span <= 0.0:
            return
        self._t_last = t_ns
        if span > MAX_GAP:
            self.get_logger().warn(f"{span:.3f} s since the last update; integrating only "
                                   f"{MAX_GAP} s", throttle_duration_sec=5.0)
            span = MAX_GAP
        x = self._integrate(self.x, self.u, span)
        if not all(math.isfinite(a) for a in x):
            self.get_logger().error(f"state became non-finite from x={self.x}, u={self.u}; "
                                    f"holding the last finite state", throttle_duration_sec=1.0)
            return
        self.x = x

    def _integrate(self, x: tuple[float, float], u: float, span: float
                   ) -> tuple[float, float]:
        rhs = self._rhs
        if rhs is None:
            y = integrate_zoh(self.plant, np.array(x), u, span, self.dt)
            return float(y[0]), float(y[1])
        return rk4_steps2(rhs, x[0], x[1], u, substeps(span, self.dt))


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros plant [--ros-args ...]``."""
    return run_node(PlantNode, args, "plant")


if __name__ == "__main__":
    raise SystemExit(main())
