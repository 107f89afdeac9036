"""``controller``: the sliding-mode law (nominal models and bounds only) as a node.

Subscribes ``joint_states`` (taken raw and read by :mod:`hyst_vsc_ros.io.joint_state_cdr`:
only the stamp and the joint's position and velocity), publishes ``v`` (std_msgs/Float64)
and one ``controller/diagnostics`` row per step (std_msgs/Float64MultiArray, fields
``topics.CONTROLLER_DIAG_FIELDS``).  What a step does -- hold before the first state,
on a stale or implausible state, on a non-finite or failing law, v bounded by
``v_max``; live retune -- is :class:`hyst_vsc_ros.core.control_step.ControlStep`, shared
with the offline simulator.  A state that is not finite or beyond ``state_bound``
is held by the step (a row with status ``rejected``); a message that is malformed, names
no joint ``link`` (a nameless one only with ``accept_nameless_state``), or comes while
another node than the plant also publishes ``joint_states`` is dropped without a step;
both are counted in the rows' ``rejected``.  Before the start, a second publisher of
``joint_states`` or ``v`` or a second controller stops the node (exit 2; the last two
also later): :mod:`.graph_guard`.
Event-driven: exactly one v per joint state (sim mode always; wall mode with
``control_trigger: event``), or a timer at ``control_rate_hz`` (wall, ``timer``).
Clock modes, the start handshake and live changes: docs/clock-modes.md.
"""

from __future__ import annotations

import copy
import json
import time
from collections import deque
from collections.abc import Mapping
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from .. import topics
from ..core.control_step import ControlStep, StepOutput
from ..experiment import ConfigError
from ..io.joint_state_cdr import WireError, read_joint
from ..params_spec import step_limits
from .graph_guard import GUARD_PERIOD_S, find_second_system, second_node, strangers
from .parameters import NodeParameters, log_values
from .qos import control_qos, diagnostics_qos
from .spin import run_node
from .start_gate import follow_run_end, gate_outputs, note_waiting, required_readers, use_sim_time
from .start_gate import late_note as _late_note
from .timing import PeriodStats

__all__ = ["ControllerNode", "main", "sampling_warning"]

_LAW_INDEPENDENT = frozenset({"stale_periods"})
_GATE_PERIOD_S = 0.02


def sampling_warning(p: Mapping[str, Any]) -> str:
    """Why a wall-mode timer at ``control_rate_hz`` cannot act on fresh states from a
    plant at ``plant_rate_hz`` ('' if it can): a new joint state comes less often than
    the stale limit (``stale_periods`` periods), so the timer steps the law many times
    on one state and then holds v on it as stale (docs/clock-modes.md, "Wall mode")."""
    if p["clock"] != "wall" or p["control_trigger"] != "timer":
        return ""
    rate, plant_rate = float(p["control_rate_hz"]), float(p["plant_rate_hz"])
    stale = int(p["stale_periods"])
    if rate <= stale * plant_rate:
        return ""
    return (f"control_rate_hz = {rate:g} is {rate / plant_rate:.3g} times plant_rate_hz = "
            f"{plant_rate:g}: a joint state comes every {1e3 / plant_rate:.3g} ms; the timer "
            f"steps the law {stale} times on it (stale_periods) and then holds v on it as "
            f"stale for the rest of that time; such a loop can diverge (give the plant "
            "the controller's rate, or use control_trigger: event)")


class ControllerNode(Node):
    """ROS plumbing around :class:`ControlStep` (see the module docstring)."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to :class:`rclpy.node.Node` (namespace, context, overrides)."""
        super().__init__("controller", **node_kwargs)
        self.params = NodeParameters(self, "controller", apply=self._apply, build=False)
        p = self.params.values
        self.sim = p["clock"] == "sim"
        if self.sim and float(p["control_rate_hz"]) != float(p["plant_rate_hz"]):
            raise ConfigError(f"clock sim steps at plant_rate_hz = {p['plant_rate_hz']:g}; "
                              f"control_rate_hz = {p['control_rate_hz']:g} must be the same "
                              "(or use clock: wall)")
        if self.sim:
            use_sim_time(self)
        self.event_driven = self.sim or p["control_trigger"] == "event"
        self.period_ns = round(1e9 / float(p["control_rate_hz"]))
        # the reader first, before the law is built (seconds on a cold numba cache): a
        # controller in the graph reads joint_states (start_gate).  What comes before
        # the gate opens is held and taken then, as if it came then (at most the
        # reader's depth).  sim: every state is answered (the plant waits for each);
        # wall: only the newest matters -- answering a backlog of old ones would add
        # their delay
        self._open = False
        self._early: deque[tuple[bytes, int]] = deque(
            maxlen=topics.DEPTH_CONTROL if self.sim else 1)
        self.subscription = self.create_subscription(
            JointState, topics.JOINT_STATES, self._on_joint_state,
            control_qos(depth=topics.DEPTH_CONTROL if self.sim else 1), raw=True)
        self.params.build()  # the start-up check builds the law (ConfigError: exit 2)
        try:
            self.step = ControlStep(self.params.built, float(p["initial.v"]),
                                    stale_limit=self._stale_limit(p), **step_limits(p))
        except ValueError as err:  # initial.v beyond v_max
            raise ConfigError(str(err)) from None
        # numba loads (or, on a cold cache, compiles) the law's kernels now, on a copy,
        # so that the first period is not late by that time
        copy.deepcopy(self.step).update((0.0, 0.0))
        self.params.freeze_clock_mode()
        self.nameless = bool(p["accept_nameless_state"])
        self.state: tuple[tuple[float, float], float, int] | None = None  # x, stamp, rx ns
        self.exit_code = 0
        self.untrusted = ""  # why joint_states cannot be trusted now ('' if it can)
        self._clock_owner = ((topics.CLOCK, "plant"),) if self.sim else ()
        self._was_stale = True
        self.v_publisher = self.create_publisher(Float64, topics.V, control_qos())
        self.diag_publisher = self.create_publisher(
            Float64MultiArray, topics.CONTROLLER_DIAGNOSTICS, diagnostics_qos())
        # one row message, refilled (a publish serializes it before it returns)
        self._diag = Float64MultiArray()
        self._diag.layout.dim = [MultiArrayDimension(
            label=",".join(topics.CONTROLLER_DIAG_FIELDS),
            size=len(topics.CONTROLLER_DIAG_FIELDS), stride=len(topics.CONTROLLER_DIAG_FIELDS))]
        self._rows: deque[StepOutput] = deque()  # steps whose row is not out yet
        recorder = bool(p["wait_for_recorder"])
        self._need_v = required_readers(["actuator"], recorder)
        self._need_diag = required_readers([], recorder)
        self.timer = None
        self.timing = PeriodStats(self.period_ns * 1e-9)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._gate_start = time.monotonic()
        self._gate = self.create_timer(_GATE_PERIOD_S, self._on_gate, clock=self._steady)
        self._guard = self.create_timer(GUARD_PERIOD_S, self._on_guard, clock=self._steady)
        follow_run_end(self)
        log_values(self, "controller (nominal models and bounds)", p)
        self._sampling = sampling_warning(p)
        if self._sampling:
            self.get_logger().warn(self._sampling)

    @property
    def law(self) -> Any:
        """The control law the step uses now."""
        return self.step.law

    @staticmethod
    def _stale_limit(p: dict[str, Any]) -> float:
        return int(p["stale_periods"]) / float(p["control_rate_hz"])

    # -------------------------------------------------------------- start
    def _on_gate(self) -> None:
        """Answer ``joint_states`` once ``v`` and the diagnostics reach their readers."""
        waited = time.monotonic() - self._gate_start
        found = find_second_system(self, ((topics.JOINT_STATES, "plant"),
                                          (topics.V, "controller"), *self._clock_owner))
        if found:
            self._stop(f"{found}; refusing to start (run each system in a namespace or "
                       "a ROS_DOMAIN_ID of its own: docs/ros-guide.md)")
            return
        outputs = ((self.v_publisher, self._need_v), (self.diag_publisher, self._need_diag))
        ready, missing = gate_outputs(self, outputs, waited)
        if not ready:
            note_waiting(self, waited, missing)
            return
        self._gate.cancel()
        self.destroy_timer(self._gate)
        self._open = True
        if not self.event_driven:
            self.timer = self.create_timer(self.period_ns * 1e-9, self._on_timer)
        self.get_logger().info(f"connected after {waited:.2f} s{_late_note(waited, missing)}; "
                               + ("one v per joint state" if self.event_driven else
                                  f"timer at {1e9 / self.period_ns:g} Hz")
                               + (f"; taking the {len(self._early)} joint state message(s) "
                                  "that came before" if self._early else ""))
        while self._early and not self.exit_code:
            self._take_state(*self._early.popleft())

    def _on_guard(self) -> None:
        """Running: a second controller or v publisher stops the node; a second publisher
        of ``joint_states`` makes every state untrusted (held, counted) while it is there."""
        if not self._open:
            return
        found = (second_node(self) or strangers(self, topics.V, "controller")
                 or (self.sim and strangers(self, topics.CLOCK, "plant")))
        if found:
            self._stop(f"a second system: {found}")
            return
        untrusted = strangers(self, topics.JOINT_STATES, "plant")
        if untrusted and not self.untrusted:
            self.get_logger().error(f"{untrusted}: their states cannot be told apart; "
                                    "holding v and rejecting every state until only the "
                                    "plant publishes")
        elif self.untrusted and not untrusted:
            self.get_logger().info("only the plant publishes joint_states again")
        self.untrusted = untrusted

    def _stop(self, reason: str) -> None:
        """Stop for good: one error line, exit code 2 (run_node ends the spin)."""
        self.get_logger().error(f"stopping: {reason}")
        self.exit_code = 2

    @property
    def rejected_states(self) -> int:
        """Joint states rejected so far (the diagnostics' ``rejected``)."""
        return self.step.rejected

    # -------------------------------------------------------------- callbacks
    def _on_joint_state(self, raw: bytes) -> None:
        if not self._open:  # answered once the gate opens (its outputs reach the readers)
            self._early.append((raw, self._steady.now().nanoseconds))
            return
        self._take_state(raw)

    def _take_state(self, raw: bytes, rx_ns: int | None = None) -> None:
        """One joint state (raw CDR), received at ``rx_ns`` (steady clock; None: now)."""
        # raw CDR: the three numbers a step needs, without building the whole message
        try:
            stamp_ns, x1, x2 = read_joint(raw, topics.JOINT_NAME, nameless=self.nameless)
        except WireError as err:
            self._reject_state(str(err))
            return
        if self.untrusted:
            self._reject_state(f"untrusted ({self.untrusted})")
            return
        # integer ns, then seconds: the same float as the offline log's stamp
        stamp = stamp_ns * 1e-9
        if self.event_driven:  # an implausible state is held and counted by the step
            self._publish(self.step.update((x1, x2), stamp, send=self._send_v))
            return
        why = self.step.implausible((x1, x2))
        if why:
            self._reject_state(why)
            return
        self.state = ((x1, x2), stamp, self._steady.now().nanoseconds if rx_ns is None
                      else rx_ns)

    def _reject_state(self, why: str) -> None:
        """A message not taken as a state: no step (in sim mode an answer to it would
        be taken for the answer to the plant's state), counted: the next row shows it.
        A readable but implausible state is the step's to hold (one v, one row)."""
        count = self.step.count_rejected()
        self.get_logger().warn(f"dropping joint state: {why} ({count} rejected so far)",
                               throttle_duration_sec=1.0)

    def _on_timer(self) -> None:
        now = self._steady.now().nanoseconds
        self.timing.tick(now)
        st = self.state
        if st is None:
            self._publish(self.step.update(None, send=self._send_v))
        else:
            self._publish(self.step.update(st[0], st[1], (now - st[2]) * 1e-9,
                                           send=self._send_v))

    def _send_v(self, v: float) -> None:
        """v goes out as soon as the step decided it (``ControlStep.update``'s ``send``)."""
        self.v_publisher.publish(Float64(data=v))

    def _publish(self, out: StepOutput) -> None:
        """After v is out: the step's row and log lines go out from a task of the
        executor, queued after the v: an executor that runs its events in order (the
        EventsExecutor; one process: ``sim_container``) runs the actuator's step on v
        first.  With a process per node v is out either way."""
        self._rows.append(out)
        executor = self.executor
        if executor is None:
            self.publish_rows()
        else:
            executor.create_task(self.publish_rows)

    def publish_rows(self) -> None:
        """The rows (and log lines) of the steps not published yet, in step order."""
        while self._rows:
            self._publish_row(self._rows.popleft())

    def _publish_row(self, out: StepOutput) -> None:
        self._diag.data = out.row()
        self.diag_publisher.publish(self._diag)
        if out.message:  # one call site per status: rclpy throttles per call site
            log = self.get_logger()
            if out.status == "no_state":
                log.warn(out.message, throttle_duration_sec=1.0)
            elif out.status == "stale":
                log.warn(out.message, throttle_duration_sec=1.0)
            elif out.status == "nonfinite":
                log.warn(out.message, throttle_duration_sec=1.0)
            elif out.status == "rejected":
                log.warn(out.message, throttle_duration_sec=1.0)
            elif out.status == "clipped":
                log.warn(out.message, throttle_duration_sec=1.0)
            else:
                log.error(out.message, throttle_duration_sec=1.0)
        stale = out.stale
        if self._was_stale and not stale:
            self.get_logger().info("joint states are fresh; control law running")
        self._was_stale = stale

    def destroy_node(self) -> None:
        self.publish_rows()  # a row whose task the executor did not run any more
        if self.timer is not None:
            self.get_logger().info("timing: " + json.dumps(self.timing.summary()))
        super().destroy_node()

    def _apply(self, values: dict[str, Any], changed: dict[str, Any]) -> None:
        self.step.stale_limit = self._stale_limit(values)
        sampling = sampling_warning(values)
        if sampling and sampling != self._sampling:
            self.get_logger().warn(sampling)
        self._sampling = sampling
        if set(changed) <= _LAW_INDEPENDENT:
            return
        try:
            # built once, by the on-set check of these values
            event = self.step.retune(self.params.built, changed)
        except Exception as err:  # validated in on-set; keep the old law if it still fails
            self.get_logger().error(f"could not apply {changed}: {err}; keeping the old law")
            return
        self.get_logger().info(f"retuned at step {event.step} (the next control step): "
                               + ", ".join(f"{k}={v!r}" for k, v in changed.items()))


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros controller [--ros-args ...]``."""
    return run_node(ControllerNode, args, "controller", __doc__ or "")


if __name__ == "__main__":
    raise SystemExit(main())
