"""``exciter``: publish the identification input on the actuator's command topic.

``ros2 run hyst_vsc_ros exciter --ros-args --params-file config/fig3.yaml -p
excitation.duration:=20.0`` publishes the sequence of
:func:`hyst_vsc_ros.core.excitation.excitation` as ``v`` (std_msgs/Float64, the topic
the actuator reads, QoS of :mod:`hyst_vsc_ros.topics`), one sample per period of
``control_rate_hz`` on the node clock (``use_sim_time`` makes it ``/clock``: a clock
that has not moved 5 s after the start is named in a warning), then exits 0.  By
default the levels come from the box of the ``hysteresis.*`` and ``rho.*`` parameters
(the same file the actuator reads): loops ``excitation.margin`` past its
worst corners, reversals inside the nominal [v4, v3]; ``excitation.range: given`` takes
``excitation.v_min`` ... instead.  It starts once ``v`` has matched the actuator (and
the recorder, with ``wait_for_recorder``; after 10 s any reader of ``v``), and
publishes the spec as JSON on ``exciter/excitation`` (std_msgs/String, TRANSIENT_LOCAL)
and in its log, so a recording says what input it holds.  Recorded with the actuator
(``hyst-vsc record``), the log is what ``hyst-vsc identify`` reads.  Invalid
parameters: an error naming the rule, exit 2.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, String

from .. import experiment, topics
from ..core.excitation import ExcitationError, ExcitationSpec, excitation
from ..core.hysteresis import PARAM_NAMES
from ..core.uncertainty import OFFSET_KEYS, SLOPE_KEYS
from .acks import AckWait
from .parameters import _coerce_overrides, _overrides, as_double, descriptor
from .qos import control_qos
from .spin import run_node
from .start_gate import outputs_ready, required_readers

__all__ = ["EXCITATION_TOPIC", "ExciterNode", "main"]

#: The spec of the sequence being published (JSON), node-relative, latched.
EXCITATION_TOPIC = "exciter/excitation"
_DEFAULT = ExcitationSpec()
_GATE_PERIOD_S = 0.02
#: Wall seconds after the start without a sample (on sim time) before the node says so.
_CLOCK_NOTE_S = 5.0
#: How long the node waits, once the sequence is out, for its readers to acknowledge
#: it before it leaves: a reliable writer destroyed earlier takes the samples still
#: on their way with it (the last ones, on a loaded machine).  The wait does not block
#: the executor (:class:`.acks.AckWait`): Ctrl-C ends it at once.
ACK_TIMEOUT_S = 10.0
#: name -> (default, description, lo, hi); doubles unless the default is an int or str
_OWN: dict[str, tuple[Any, str, float, float]] = {
    "excitation.duration": (_DEFAULT.duration, "length of the sequence [s]", 1e-3, 1e6),
    "excitation.seed": (0, "seed of the levels and speeds", 0, 2**31 - 1),
    "excitation.range": ("box", "box: levels from the hysteresis.* / rho.* box; given: "
                         "from excitation.v_min, v_max, inner_min, inner_max", 0, 0),
    "excitation.margin": (0.5, "range box: how far the loops pass the worst corners", 0.0,
                          1e3),
    "excitation.v_min": (_DEFAULT.v_min, "range given: lowest input", -1e6, 1e6),
    "excitation.v_max": (_DEFAULT.v_max, "range given: highest input", -1e6, 1e6),
    "excitation.inner_min": (_DEFAULT.inner_min, "range given: lowest reversal level",
                             -1e6, 1e6),
    "excitation.inner_max": (_DEFAULT.inner_max, "range given: highest reversal level",
                             -1e6, 1e6),
    "excitation.speed_min": (_DEFAULT.speed_min, "slowest ramp [v units / s]", 1e-6, 1e6),
    "excitation.speed_max": (_DEFAULT.speed_max, "fastest ramp [v units / s]", 1e-6, 1e6),
    "excitation.reversals": (_DEFAULT.reversals, "reversals per block", 1, 10000),
}
_SHARED = ([f"hysteresis.{n}" for n in PARAM_NAMES] + [f"rho.m_{j}" for j in SLOPE_KEYS]
           + [f"rho.c_{j}" for j in OFFSET_KEYS]
           + ["control_rate_hz", "initial.v", "wait_for_recorder"])


def _descriptor(name: str, default: Any, text: str, lo: float, hi: float
                ) -> ParameterDescriptor:
    desc = ParameterDescriptor(name=name, description=text + " [fixed at start-up]",
                               read_only=True)
    if isinstance(default, str):
        desc.type = ParameterType.PARAMETER_STRING
        desc.additional_constraints = "one of: box, given"
    elif isinstance(default, int):
        desc.type = ParameterType.PARAMETER_INTEGER
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    else:
        desc.type = ParameterType.PARAMETER_DOUBLE
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                        to_value=float(hi), step=0.0)]
    return desc


class ExciterNode(Node):
    """ROS plumbing around :func:`~hyst_vsc_ros.core.excitation.excitation` (module doc).

    Raises
    ------
    hyst_vsc_ros.experiment.ConfigError
        An invalid parameter or spec (the message names the rule).
    """

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("exciter", **node_kwargs)
        values: dict[str, Any] = {}
        overrides = _overrides(self)
        for name, (default, *_rest) in _OWN.items():  # 5 for 5.0, as every node accepts
            if isinstance(default, float) and name in overrides:
                overrides[name] = as_double(overrides[name])
        _coerce_overrides(self, _SHARED)
        try:
            for name, (default, text, lo, hi) in _OWN.items():
                self.declare_parameter(name, default, _descriptor(name, default, text, lo, hi))
                values[name] = self.get_parameter(name).value
            for name in _SHARED:
                spec = experiment.SPECS[name]
                self.declare_parameter(name, spec.default, descriptor(spec, read_only=True))
                values[name] = self.get_parameter(name).value
        except Exception as err:  # rclpy's type and range exceptions
            raise experiment.ConfigError(str(err)) from None
        self.spec = _spec(values)
        self.t, self.v = excitation(self.spec)
        self.k = 0
        self.exit_code = 0
        self.finished = False  # the sequence is out: the process ends
        self.publisher = self.create_publisher(Float64, topics.V, control_qos())
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.spec_publisher = self.create_publisher(String, EXCITATION_TOPIC, latched)
        text = json.dumps(self.spec.as_dict())
        self.spec_publisher.publish(String(data=text))
        self.get_logger().info(f"excitation {text}: {len(self.v)} samples")
        self._need = required_readers(["actuator"], bool(values["wait_for_recorder"]))
        self._gate_start = time.monotonic()
        # wall periods: with use_sim_time the node clock (the samples' clock) is /clock
        self._gate = self.create_timer(_GATE_PERIOD_S, self._on_gate,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._timer = None
        self._acks: AckWait | None = None

    def _on_gate(self) -> None:
        waited = time.monotonic() - self._gate_start
        # after the grace period any reader will do (a driver of another name), but one
        # there must be: a sequence nobody reads is lost
        if not (outputs_ready(self, self.publisher, self._need, waited)
                and self.publisher.get_subscription_count() > 0):
            return
        self._gate.cancel()
        self.destroy_timer(self._gate)
        self.get_logger().info(f"connected after {waited:.2f} s: publishing v at "
                               f"{self.spec.rate_hz:g} Hz for {self.spec.duration:g} s")
        self._timer = self.create_timer(1.0 / self.spec.rate_hz, self._on_tick)
        if self.get_parameter("use_sim_time").value:  # the samples go out on /clock
            self._clock_note = self.create_timer(
                _CLOCK_NOTE_S, self._on_clock_note, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_clock_note(self) -> None:
        """Once, if no sample went out within ``_CLOCK_NOTE_S`` wall s on sim time."""
        self._clock_note.cancel()
        self.destroy_timer(self._clock_note)
        if self.k == 0:
            self.get_logger().warn(
                f"no sample out after {_CLOCK_NOTE_S:g} s: with use_sim_time the node clock "
                f"is {self.resolve_topic_name('/clock')}, and it has not moved; the "
                "sequence goes out as it does")

    def _on_tick(self) -> None:
        if self.k >= len(self.v):
            return
        self.publisher.publish(Float64(data=float(self.v[self.k])))
        self.k += 1
        if self.k == len(self.v):
            self._timer.cancel()
            self.get_logger().info(f"done: {self.k} samples published")
            # the latched spec too: it lives only as long as this process does; the
            # executor serves services, parameters and Ctrl-C meanwhile
            self._acks = AckWait(self, ((self.publisher, "the sequence"),
                                        (self.spec_publisher, "the spec")),
                                 ACK_TIMEOUT_S, self._on_acked)

    def _on_acked(self, unacked: list[tuple[Any, str]]) -> None:
        for pub, what in unacked:
            self.get_logger().warn(
                f"not every reader of {pub.topic_name} acknowledged {what} within "
                f"{ACK_TIMEOUT_S:g} s: its last samples may not have reached them")
        self.finished = True

    def destroy_node(self) -> None:
        if not self.finished and self.k < len(self.v):
            self.get_logger().warn(f"stopped after {self.k} of {len(self.v)} samples")
        elif not self.finished:
            self.get_logger().warn("stopped before every reader acknowledged the sequence: "
                                   "its last samples may not have reached them")
        super().destroy_node()


def _spec(values: dict[str, Any]) -> ExcitationSpec:
    """The spec of the node's parameters; ConfigError naming the rule."""
    own = {k.split(".", 1)[1]: values[f"excitation.{k.split('.', 1)[1]}"] for k in _OWN}
    kwargs = {"duration": own["duration"], "seed": own["seed"],
              "speed_min": own["speed_min"], "speed_max": own["speed_max"],
              "reversals": own["reversals"], "rate_hz": values["control_rate_hz"],
              "v0": values["initial.v"]}
    try:
        if own["range"] == "box":
            box = experiment.uncertainty_box(values)
            return ExcitationSpec.for_box(box, margin=own["margin"], **kwargs)
        if own["range"] == "given":
            return ExcitationSpec(v_min=own["v_min"], v_max=own["v_max"],
                                  inner_min=own["inner_min"], inner_max=own["inner_max"],
                                  **kwargs)
    except ExcitationError as err:
        raise experiment.ConfigError(f"excitation: {err}") from None
    raise experiment.ConfigError(f"excitation.range must be box or given, got {own['range']!r}")


def main(args: list[str] | None = None) -> int:
    """``ros2 run hyst_vsc_ros exciter [--ros-args ...]``: 0 when the sequence is out,
    0 on SIGINT/SIGTERM (stopped early, said in the log), 2 for invalid parameters."""
    return run_node(ExciterNode, args, "exciter", __doc__, own_params=_OWN)


if __name__ == "__main__":
    sys.exit(main())
