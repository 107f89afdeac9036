"""``plant``: simulates the TRUE plant and publishes its state (and, in sim mode, the time).

Publishes ``joint_states`` (sensor_msgs/JointState: name ``[topics.JOINT_NAME]``,
position ``[x1]``, velocity ``[x2]``, effort ``[u applied before this state]``) and, on
each late step, ``plant/diagnostics``.  ``clock: sim`` (lockstep, default): the plant
owns ``/clock``; state k is stamped t_k = k T, and the plant integrates t_k -> t_(k+1)
(the offline simulator's ZOH RK4) with the u of the ``actuator/state`` row whose
``t_state`` is t_k, or the held u after ``step_timeout`` wall seconds (a late step,
counted and logged); ``real_time_factor`` paces it.  ``clock: wall``: the state
follows the wall clock, u from ``u`` applies from its arrival.  Start handshake, modes
and matching: docs/clock-modes.md.  A non-finite or diverging state stops the node
(one error line naming the u that drove it and where it came from, nothing published,
exit code 2); so does a second system on its topics or name (:mod:`.graph_guard`).
Progress on ``plant/status``; with ``exit_when_done`` the node exits (code 0) once a run of
``experiment.duration`` > 0 is over (0: open-ended).
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String

from .. import experiment, topics
from ..core.plants import integrate_zoh, make_zoh, rk4_two_state, substeps
from .acks import AckWait
from .graph_guard import GUARD_PERIOD_S, find_second_system
from .parameters import NodeParameters, log_values
from .qos import clock_qos, control_qos
from .spin import run_node
from .start_gate import (
    RECORDER_NODE,
    gate_outputs,
    note_waiting,
    required_readers,
    use_sim_time,
)
from .start_gate import late_note as _late_note
from .timing import PeriodStats

__all__ = ["MAX_STATE", "PlantNode", "main"]

#: Longest interval integrated in one go in wall mode [s]; a longer gap is cut.
MAX_GAP = 1.0
#: |x_i| above this (or non-finite) stops the plant: the run diverged.
MAX_STATE = 1e6
_GATE_PERIOD_S = 0.02
_STATUS_PERIOD_S = 1.0
#: Wall mode: the node clock's time [ns].  The node clock is ROS time without
#: ``use_sim_time`` (frozen at start-up), which rcl reads from the system clock, as this
#: does without building an rclpy ``Time`` on the way to each state (a few µs a tick).
_wall_ns = time.time_ns
_U = topics.ACTUATOR_STATE_FIELDS.index("u")
_T_STATE = topics.ACTUATOR_STATE_FIELDS.index("t_state")


class DivergenceError(RuntimeError):
    """The state left the finite range: the plant stops (exit code 2)."""


class PlantNode(Node):
    """ROS plumbing around ``experiment.true_plant`` (see the module docstring)."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to :class:`rclpy.node.Node` (namespace, context, overrides)."""
        super().__init__("plant", **node_kwargs)
        self.params = NodeParameters(self, "plant")
        p = self.params.values
        self.sim = p["clock"] == "sim"
        if self.sim:
            use_sim_time(self)
        self.params.freeze_clock_mode()
        self.plant = experiment.true_plant(p)
        x0 = experiment.initial_state(p)
        self.x: tuple[float, ...] = tuple(float(a) for a in x0)
        self.dt = float(p["integration_step"])
        self.period = 1.0 / float(p["plant_rate_hz"])
        self.period_ns = round(1e9 * self.period)
        self.rtf = float(p["real_time_factor"])
        self.step_timeout = float(p["step_timeout"])
        self._advance = make_zoh(self.plant, self.period, self.dt)
        #: sim: the index of the last state, at t = experiment.duration (as offline);
        #: duration 0: open-ended (until the node is stopped)
        duration = float(p["experiment.duration"])
        self.last_k = round(duration / self.period) if duration > 0 else None
        self.done = False
        self.finished = False  # the run is over and the node exits (exit_when_done)
        self._acks: AckWait | None = None  # the wait for the last acknowledgements
        self.exit_when_done = bool(p["exit_when_done"])
        self.duration = duration
        self._t_done: float | None = None
        self.u = math.nan  # the actuator's output; known from its initial state on
        self.u_source = "the actuator's initial state"  # where self.u came from
        self.k = -1  # index of the last published state; -1: not started
        self.late_steps = 0
        self.ignored_answers = 0
        self.rejected_u = 0
        self.exit_code = 0
        self.stop_reason = ""
        self._waiting = False
        self._pending = False
        self._sent = 0.0
        self._t0_wall = 0.0
        self._t_last: int | None = None  # wall mode: node clock of the state
        self.publisher = self.create_publisher(JointState, topics.JOINT_STATES, control_qos())
        self._state_msg = JointState(name=[topics.JOINT_NAME], position=[0.0],
                                     velocity=[0.0], effort=[0.0])
        self._clock_msg = ClockMsg()
        self.diag_publisher = self.create_publisher(
            Float64MultiArray, topics.PLANT_DIAGNOSTICS, control_qos())
        self._diag_layout = [MultiArrayDimension(
            label=",".join(topics.PLANT_DIAG_FIELDS), size=len(topics.PLANT_DIAG_FIELDS),
            stride=len(topics.PLANT_DIAG_FIELDS))]
        self.clock_publisher = (self.create_publisher(ClockMsg, topics.CLOCK, clock_qos())
                                if self.sim else None)
        self.state_sub = self.create_subscription(
            Float64MultiArray, topics.ACTUATOR_STATE, self._on_actuator_state, control_qos())
        self.u_sub = (None if self.sim else
                      self.create_subscription(Float64, topics.U, self._on_u, control_qos()))
        recorder = bool(p["wait_for_recorder"])
        self._need_states = required_readers(["controller"], recorder)
        self._recorder_ready = not recorder
        self.status_sub = None
        if recorder:
            self.status_sub = self.create_subscription(
                String, f"{RECORDER_NODE}/status", self._on_recorder_status,
                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_clock_pub = 0.0
        self.timing = PeriodStats(self.period)
        self._rhs = self.plant.two_state_rhs() if self.plant.n == 2 else None
        self.timer = self.create_timer(_GATE_PERIOD_S, self._on_timer, clock=self._steady)
        self._trusted = [(topics.JOINT_STATES, "plant"), (topics.ACTUATOR_STATE, "actuator")]
        self._trusted += ([(topics.CLOCK, "plant")] if self.sim else [(topics.U, "actuator")])
        self._guard = self.create_timer(GUARD_PERIOD_S, self._on_guard, clock=self._steady)
        self.status_publisher = self.create_publisher(
            String, topics.PLANT_STATUS, QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._status_timer = self.create_timer(_STATUS_PERIOD_S, self._publish_status,
                                               clock=self._steady)
        log_values(self, f"TRUE plant {type(self.plant).__name__}", self.plant.params())
        log_values(self, "initial state and timing",
                   {"x1": self.x[0], "x2": self.x[1], "plant_rate_hz": p["plant_rate_hz"],
                    "integration_step": self.dt, "seed": p["seed"], "clock": p["clock"],
                    "real_time_factor": self.rtf, "step_timeout": self.step_timeout})
        # last, once its readers exist (start_gate): numba loads (or, on a cold cache,
        # compiles) the kernel now, not in step 1
        self._advance(self.x, 0.0)
        self._gate_start = time.monotonic()

    # -------------------------------------------------------------- start
    def _on_recorder_status(self, msg: String) -> None:
        try:
            ready = bool(json.loads(msg.data).get("ready"))
        except (ValueError, AttributeError):
            return
        if ready and not self._recorder_ready:
            self._recorder_ready = True
            self.get_logger().info("the recorder reads every run topic")

    def status(self) -> dict[str, Any]:
        """The plant's progress (``topics.PLANT_STATUS``; :func:`.timing.degraded`)."""
        started = self.k >= 0
        return {"clock": "sim" if self.sim else "wall", "steps": self.k + 1,
                "sim_s": max(self.k, 0) * self.period if self.sim else 0.0,
                "wall_s": ((self._t_done or time.monotonic()) - self._t0_wall) if started
                else 0.0,
                "real_time_factor": self.rtf, "ticks": self.timing.n,
                "missed_periods": self.timing.missed, "done": self.done,
                "exit_when_done": self.exit_when_done, "duration": self.duration,
                "stop_reason": self.stop_reason}

    def _publish_status(self) -> None:
        if self.k >= 0:
            self.status_publisher.publish(String(data=json.dumps(self.status())))

    def _on_guard(self) -> None:
        """A second system on the plant's topics or name stops it (before or after the
        start: a mixed lockstep is not the run)."""
        if self.exit_code or self.done:
            return
        found = find_second_system(self, self._trusted)
        if found:
            self._stop(found + ("; refusing to start" if self.k < 0 else "")
                       + " (run each system in a namespace or a ROS_DOMAIN_ID of its own: "
                       "docs/ros-guide.md)")

    def _try_start(self) -> None:
        """Start once the actuator announced u0, the controller (and recorder) read
        ``joint_states`` and, if asked, the recorder is ready (docs/clock-modes.md)."""
        waited = time.monotonic() - self._gate_start
        if self.exit_code:
            return
        if self.sim and waited - self._last_clock_pub >= _GATE_PERIOD_S:
            self._last_clock_pub = waited  # t = 0 until the start, so nodes see the clock
            self.clock_publisher.publish(ClockMsg())
        readers_ok, missing = gate_outputs(self, ((self.publisher, self._need_states),),
                                           waited)
        if not (math.isfinite(self.u) and self._recorder_ready and readers_ok):
            note_waiting(self, waited, [
                "" if math.isfinite(self.u) else "the actuator's initial state",
                "" if self._recorder_ready else "the recorder to be ready",
                *([] if readers_ok else missing)])
            return
        self.k = 0
        self._t0_wall = time.monotonic()
        if self.sim:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            tick = self.period / self.rtf if self.rtf > 0 else min(self.step_timeout / 10,
                                                                     0.01)
            self.timer = self.create_timer(tick, self._on_timer, clock=self._steady)
            self._publish_step()
        else:  # wall: u comes on ``u``; the rows were only needed for u0
            self.destroy_subscription(self.state_sub)
            self._t_last = _wall_ns()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(self.period, self._on_timer)
            self._publish(self._t_last)
        self.get_logger().info(f"connected after {waited:.2f} s{_late_note(waited, missing)}: the "
                               f"loop starts at x0 with u = {self.u:.6g} "
                               f"({'sim' if self.sim else 'wall'} clock)")

    # -------------------------------------------------------------- inputs
    def _on_actuator_state(self, msg: Float64MultiArray) -> None:
        row = msg.data
        if len(row) <= _T_STATE:
            return
        t_state, u = float(row[_T_STATE]), float(row[_U])
        if math.isnan(t_state):  # the actuator's announcement of its (initial) state
            if self.k < 0 and math.isfinite(u):
                self.u = u
            elif self.k >= 0:
                self.get_logger().info("the actuator (re)joined")
            return
        if not self.sim or self.k < 0 or self.done:
            return
        if self._waiting and round(t_state * 1e9) == self.k * self.period_ns:
            if math.isfinite(u):
                self.u = u
                self.u_source = (f"the {topics.ACTUATOR_STATE} row answering t = "
                                 f"{t_state:.6f} s")
            try:
                self._step()
            except DivergenceError as err:
                self._stop(str(err))
        else:
            self.ignored_answers += 1
            self.get_logger().warn(f"ignoring an answer to t = {t_state:.6f} s while at "
                                   f"t = {self.k * self.period:.6f} s (late or duplicate; "
                                   f"{self.ignored_answers} so far)", throttle_duration_sec=1.0)

    def _on_u(self, msg: Float64) -> None:  # wall mode
        u = float(msg.data)
        if not math.isfinite(u):
            self.rejected_u += 1
            self.get_logger().warn(f"ignoring non-finite u={u} (keeping u={self.u:.6g}; "
                                   f"{self.rejected_u} rejected so far)",
                                   throttle_duration_sec=1.0)
            return
        if self._t_last is not None and self.exit_code == 0:
            try:
                self._advance_wall(_wall_ns())
            except DivergenceError as err:
                self._stop(str(err))
                return
        self.u = u
        self.u_source = f"the last message on {self.u_sub.topic_name}"

    # -------------------------------------------------------------- sim: lockstep
    def _step(self) -> None:
        """x_(k+1) from x_k with the u answering state k; publish it (paced)."""
        self._waiting = False
        if self.last_k is not None and self.k >= self.last_k:  # the run is complete
            self.done = True
            self._t_done = time.monotonic()
            t_ns = (self.k + 1) * self.period_ns
            self.clock_publisher.publish(ClockMsg(clock=Time(
                nanoseconds=t_ns, clock_type=ClockType.ROS_TIME).to_msg()))
            self._publish_status()
            self.get_logger().info(f"run complete: {self.k + 1} states, t = 0 .. "
                                   f"{self.k * self.period:.6f} s (experiment.duration); "
                                   f"/clock at {t_ns * 1e-9:.6f} s, no further state")
            self._finish()
            return
        try:
            x = self._advance(self.x, self.u)
        except (ValueError, OverflowError) as err:  # e.g. cos(inf)
            raise DivergenceError(self._diverged(self.k * self.period, str(err))) from None
        self.x = self._checked(x, (self.k + 1) * self.period)
        self.k += 1
        if self.rtf > 0 and time.monotonic() < self._t0_wall + self.k * self.period / self.rtf:
            self._pending = True  # the timer publishes it when it is due
            return
        self._publish_step()

    def _publish_step(self) -> None:
        self._pending = False
        t_ns = self.k * self.period_ns
        tick = self._clock_msg.clock
        tick.sec, tick.nanosec = divmod(t_ns, 1_000_000_000)
        self.clock_publisher.publish(self._clock_msg)
        self._publish(t_ns)
        self._waiting = True
        self._sent = time.monotonic()

    def _late_step(self) -> None:
        self.late_steps += 1
        self.get_logger().warn(
            f"late step at t = {self.k * self.period:.6f} s: no u answered within "
            f"{self.step_timeout:g} s; going on with the held u = {self.u:.6g} "
            f"({self.late_steps} late so far)", throttle_duration_sec=1.0)
        diag = Float64MultiArray(data=[self.k * self.period, float(self.late_steps),
                                       float(self.ignored_answers)])
        diag.layout.dim = self._diag_layout
        self.diag_publisher.publish(diag)
        self._step()

    def _on_timer(self) -> None:
        try:
            if self.k < 0:
                self._try_start()
            elif not self.sim:
                now = _wall_ns()
                self.timing.tick(now)
                self._advance_wall(now)
                self._publish(self._t_last)
                if (self.exit_when_done and self.duration > 0 and not self.done
                        and time.monotonic() - self._t0_wall >= self.duration):
                    self.done = True
                    self._t_done = time.monotonic()
                    self._publish_status()
                    self.get_logger().info(f"run complete: {self.duration:g} s of wall time "
                                           "(experiment.duration), no further state")
                    self._finish()
            elif self._pending:
                if time.monotonic() >= self._t0_wall + self.k * self.period / self.rtf:
                    self._publish_step()
            elif self._waiting and time.monotonic() - self._sent > self.step_timeout:
                self._late_step()
        except DivergenceError as err:
            self._stop(str(err))

    # -------------------------------------------------------------- integration
    def _diverged(self, t: float, what: str) -> str:
        """The divergence message: the input that caused it first, then the states."""
        return (f"the state diverged at t = {t:.6f} s: {what}; driven by the input "
                f"u = {self.u:.6g} ({self.u_source}) from x = "
                + "(" + ", ".join(f"{a:.6g}" for a in self.x) + ")")

    def _checked(self, x: tuple[float, ...], t: float) -> tuple[float, ...]:
        if not all(abs(a) <= MAX_STATE for a in x):  # nan compares False
            raise DivergenceError(self._diverged(t, f"x = {x} (limit |x| <= {MAX_STATE:g})"))
        return x

    def _advance_wall(self, t_ns: int) -> None:
        assert self._t_last is not None
        span = (t_ns - self._t_last) * 1e-9
        if span <= 0.0:
            return
        self._t_last = t_ns
        if span > MAX_GAP:
            self.get_logger().warn(f"{span:.3f} s since the last update; integrating only "
                                   f"{MAX_GAP} s", throttle_duration_sec=5.0)
            span = MAX_GAP
        try:
            if self._rhs is None:
                y = tuple(float(a) for a in integrate_zoh(self.plant, np.array(self.x),
                                                           self.u, span, self.dt))
            else:
                y = rk4_two_state(self._rhs, self.x[0], self.x[1], self.u,
                               substeps(span, self.dt))
        except (ValueError, OverflowError) as err:  # e.g. cos(inf)
            raise DivergenceError(self._diverged(time.monotonic() - self._t0_wall,
                                                 str(err))) from None
        self.x = self._checked(y, time.monotonic() - self._t0_wall)

    def _finish(self) -> None:
        """With ``exit_when_done``: say the run is over and exit (code 0) once the last
        status and clock have reached their readers (at most 2 s)."""
        if not self.exit_when_done:
            return
        self.timer.cancel()
        # without blocking the executor (Ctrl-C, services meanwhile)
        self._acks = AckWait(self, ((self.status_publisher, "the status"),
                                    (self.clock_publisher, "the clock"),
                                    (self.publisher, "the last state")), 2.0, self._exit)

    def _exit(self, unacked: list[tuple[Any, str]]) -> None:
        self.get_logger().info("the run is over; exiting (exit_when_done)")
        self.finished = True

    def _stop(self, reason: str) -> None:
        """Stop for good: one error line, nothing more published, exit code 2."""
        self.stop_reason = reason
        self.exit_code = 2
        self._publish_status()
        self.get_logger().error(f"stopping: {reason}")
        self.timer.cancel()
        self._waiting = self._pending = False  # run_node ends the spin on exit_code

    def _publish(self, t_ns: int) -> None:
        # one message, refilled: a publish serializes it before it returns, and building
        # a JointState (header, name list, three arrays) is on the path to the next u
        msg = self._state_msg
        stamp = msg.header.stamp
        stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)
        msg.position[0] = self.x[0]
        msg.velocity[0] = self.x[1]
        msg.effort[0] = self.u
        self.publisher.publish(msg)

    def destroy_node(self) -> None:
        summary = {"steps": self.k + 1, "late_steps": self.late_steps,
                   "ignored_answers": self.ignored_answers}
        if not self.sim:
            summary.update(self.timing.summary())
        self.get_logger().info("timing: " + json.dumps(summary))
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros plant [--ros-args ...]``."""
    return run_node(PlantNode, args, "plant", __doc__ or "")


if __name__ == "__main__":
    raise SystemExit(main())
