"""ROS plumbing shared by the nodes: parameters from :data:`experiment.SPECS`, QoS, spinning.

Parameters
----------
:class:`NodeParameters` declares a node's parameters (``experiment.NODE_PARAMS[kind]``)
with a :class:`~rcl_interfaces.msg.ParameterDescriptor` each (the spec's description,
a ``FloatingPointRange`` / ``IntegerRange`` from its bounds, the choices in
``additional_constraints``, ``read_only`` unless the parameter may change while the node
runs) and guards live changes with the three rclpy parameter callbacks:

* pre-set: an INTEGER value for a DOUBLE parameter becomes a DOUBLE
  (``ros2 param set /controller lambda 7`` sets 7.0);
* on-set (validation only, no side effects): the candidate parameter set (current values
  with the changes) is checked by ``experiment.check`` (which builds the core objects);
  a :class:`~hyst_vsc_ros.experiment.ConfigError` rejects the whole request with its text
  as the reason, so the service answers *why* (e.g. ``m̂ - rho <= 0`` for a slope bound);
* post-set: the accepted values are stored and the node's ``apply`` callback rebuilds
  what depends on them (the controller's law via ``experiment.update_law``).

rclpy runs type, ``read_only`` and range checks before the on-set callback: their
reasons are rclpy's (``Wrong parameter type, expected 'Type.DOUBLE' got 'Type.STRING'``,
``Trying to set a read-only parameter: hysteresis.m_r.``, ``Parameter lambda out of
range ...`` -- NaN is out of every range).  ``set_parameters_atomically`` is all or
nothing; ``set_parameters`` (what ``ros2 param set`` and ``ros2 param load`` call) sets
each parameter on its own, in order, as in every ROS 2 node.

Spinning
--------
:func:`run_node` is the body of every node's ``main``: ``rclpy.init(args=args)`` (so
``--ros-args`` remapping, ``-p`` and ``--params-file`` work), SIGINT and SIGTERM end the
spin loop (exit code 0, no traceback), a :class:`ConfigError` at start-up is logged and
gives exit code 2.  The executor is chosen with the environment variable
``HYST_VSC_EXECUTOR``: ``events`` (default; ``rclpy.experimental.EventsExecutor``, falls
back to ``single`` where rclpy has none) or ``single`` (``SingleThreadedExecutor``).
See the README ("Timing (measured)") for the measurements behind the default.
"""

from __future__ import annotations

import math
import os
import signal
import threading
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import experiment, topics
from ..experiment import ConfigError, ParamSpec

__all__ = [
    "EXECUTOR_ENV",
    "EXECUTORS",
    "LIVE",
    "NodeParameters",
    "PeriodStats",
    "control_qos",
    "descriptor",
    "diagnostics_qos",
    "log_values",
    "make_executor",
    "parameter_table",
    "run_node",
]

#: Environment variable selecting the executor of every node process.
EXECUTOR_ENV = "HYST_VSC_EXECUTOR"
#: Accepted values of :data:`EXECUTOR_ENV`; the first is the default.
EXECUTORS: tuple[str, ...] = ("events", "single")

#: Parameters each node lets change while it runs.  The plant and the actuator draw their
#: TRUE parameters once, at start-up, from the boxes: changing ``rho.*`` there afterwards
#: would change nothing, so all their parameters are read-only.
LIVE: dict[str, frozenset[str]] = {
    "plant": frozenset(),
    "actuator": frozenset(),
    "controller": experiment.DYNAMIC & frozenset(experiment.NODE_PARAMS["controller"]),
}

_PARAM_TYPE = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
               str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL}


# ------------------------------------------------------------------------ QoS
def control_qos(depth: int = topics.DEPTH_CONTROL) -> QoSProfile:
    """``v``, ``u``, ``joint_states``: RELIABLE, VOLATILE, KEEP_LAST ``DEPTH_CONTROL``."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def diagnostics_qos() -> QoSProfile:
    """``controller/diagnostics``, ``actuator/state``: as above with ``DEPTH_DIAGNOSTICS``."""
    return QoSProfile(depth=topics.DEPTH_DIAGNOSTICS, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


# ------------------------------------------------------------------ parameters
def descriptor(spec: ParamSpec, read_only: bool) -> ParameterDescriptor:
    """The ROS descriptor of one parameter spec (type from its default)."""
    desc = ParameterDescriptor(
        name=spec.name, type=_PARAM_TYPE[spec.kind], read_only=read_only,
        description=spec.description + (" [fixed at start-up]" if read_only else
                                         " [may change while running]"))
    constraints = []
    if spec.kind is float and spec.lo is not None and spec.hi is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
        constraints.append(f"finite, {spec.lo:g} <= value <= {spec.hi:g}")
    elif spec.kind is int and spec.lo is not None and spec.hi is not None:
        desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                           step=1)]
        constraints.append(f"{int(spec.lo)} <= value <= {int(spec.hi)}")
    if spec.choices:
        constraints.append("one of: " + ", ".join(spec.choices))
    if spec.kind is float:
        constraints.append("an integer value is accepted as a double")
    desc.additional_constraints = "; ".join(constraints)
    return desc


def _coerce_overrides(node: Node, names: Iterable[str]) -> None:
    """Integer overrides (``-p lambda:=7``, ``lambda: 7`` in a file) of double parameters.

    rclpy would refuse to declare them (wrong type); they are turned into doubles first.
    Uses rclpy's override table, which has had this name since Foxy.
    """
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        return
    for name in names:
        prm = overrides.get(name)
        if (experiment.SPECS[name].kind is float and prm is not None
                and prm.type_ == Parameter.Type.INTEGER):
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(prm.value))


class NodeParameters:
    """A node's parameters, declared from SPECS and guarded as the module docstring says.

    Parameters
    ----------
    node : rclpy.node.Node
    kind : str
        ``"plant"``, ``"actuator"`` or ``"controller"`` (a key of ``NODE_PARAMS``).
    dynamic : iterable of str, optional
        Parameters that may change while running (default: ``LIVE[kind]``); every other
        one is declared ``read_only``.
    validate : callable, optional
        ``validate(candidate)`` raises :class:`ConfigError` for an invalid full set;
        default ``experiment.check(candidate, kind)``.  Must have no side effects.
    apply : callable, optional
        ``apply(values, changed)`` after a change was accepted (both are dicts).

    Raises
    ------
    ConfigError
        If the start-up values (defaults, ``-p``, ``--params-file``) are invalid.
    """

    def __init__(self, node: Node, kind: str, *, dynamic: Iterable[str] | None = None,
                 validate: Callable[[dict[str, Any]], None] | None = None,
                 apply: Callable[[dict[str, Any], dict[str, Any]], None] | None = None
                 ) -> None:
        self.node = node
        self.kind = kind
        self.names: tuple[str, ...] = tuple(experiment.NODE_PARAMS[kind])
        self.dynamic = frozenset(LIVE[kind] if dynamic is None else dynamic) & set(self.names)
        self._validate = validate or (lambda p: experiment.check(p, kind))
        self._apply = apply
        _coerce_overrides(node, self.names)
        for name in self.names:
            spec = experiment.SPECS[name]
            try:
                node.declare_parameter(name, spec.default,
                                       descriptor(spec, read_only=name not in self.dynamic))
            except Exception as err:  # rclpy: InvalidParameterTypeException / ValueException
                raise ConfigError(f"{name}: {err}") from None
        self.values: dict[str, Any] = {n: node.get_parameter(n).value for n in self.names}
        self._validate(dict(self.values))
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    # ---------------------------------------------------------------- callbacks
    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        out = []
        for prm in params:
            spec = experiment.SPECS.get(prm.name)
            if (prm.name in self.names and spec is not None and spec.kind is float
                    and prm.type_ == Parameter.Type.INTEGER):
                prm = Parameter(prm.name, Parameter.Type.DOUBLE, float(prm.value))
            out.append(prm)
        return out

    def candidate(self, params: Iterable[Parameter]) -> dict[str, Any]:
        """The full parameter set if ``params`` were accepted; raises :class:`ConfigError`."""
        cand = dict(self.values)
        for prm in params:
            if prm.name not in self.values:
                continue  # rclpy's own (use_sim_time, ...)
            if prm.type_ == Parameter.Type.NOT_SET:
                raise ConfigError(f"{prm.name} cannot be undeclared")
            if prm.name not in self.dynamic:
                raise ConfigError(f"{prm.name} is fixed at start-up; restart the node with a "
                                  f"new value (--ros-args -p / --params-file)")
            value = prm.value
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"{prm.name} must be finite, got {value}")
            cand[prm.name] = value
        return cand

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._validate(self.candidate(params))
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as err:  # a builder failed in an unforeseen way: still reject
            return SetParametersResult(successful=False,
                                       reason=f"{type(err).__name__}: {err}")
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        changed = {p.name: p.value for p in params if p.name in self.values}
        if not changed:
            return
        self.values.update(changed)
        self.node.get_logger().info(
            "parameters changed: " + ", ".join(f"{k}={v!r}" for k, v in changed.items()))
        if self._apply is not None:
            self._apply(dict(self.values), changed)


# ---------------------------------------------------------------- spinning
def make_executor(name: str | None = None) -> Executor:
    """``events`` (EventsExecutor, or SingleThreaded where rclpy has none) or ``single``."""
    name = (name or os.environ.get(EXECUTOR_ENV) or EXECUTORS[0]).strip().lower()
    if name not in EXECUTORS:
        raise ConfigError(f"{EXECUTOR_ENV} must be one of {', '.join(EXECUTORS)}; got {name!r}")
    if name == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             name: str = "hyst_vsc") -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM; the exit code of ``main``.

    rclpy's own signal handlers are not installed: SIGINT and SIGTERM set a flag that
    ends the loop of ``spin_once`` calls (the EventsExecutor's ``spin`` neither returns
    on a context shutdown nor lets Python signal handlers run in this rclpy version).
    """
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: Node | None = None
    executor: Executor | None = None
    code = 0
    try:
        executor = make_executor()
        node = make_node()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok() and not getattr(node, "exit_code", 0):
            executor.spin_once(timeout_sec=0.1)
        code = int(getattr(node, "exit_code", 0))  # a node that stopped itself says why
    except ConfigError as err:
        get_logger(name).error(f"invalid parameters: {err}")
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


def log_values(node: Node, title: str, values: Mapping[str, Any]) -> None:
    """One INFO line ``title: k=v, ...`` (the nodes log their effective parameters)."""
    node.get_logger().info(f"{title}: " + ", ".join(
        f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()))


class PeriodStats:
    """Periods of a timer callback: a histogram (``bin_s`` bins up to ``max_s``), no lists.

    ``tick(t_ns)`` at every call; :meth:`summary` gives the rate, p50 / p99 / max period
    and the missed periods (a gap of more than 1.5 nominal periods counts
    round(gap / period) - 1).  The nodes log it as JSON when they are destroyed.
    """

    def __init__(self, period_s: float, bin_s: float = 2e-5, max_s: float = 0.1) -> None:
        self.period = float(period_s)
        self.bin = float(bin_s)
        self.counts = [0] * (int(max_s / bin_s) + 1)
        self.n = 0
        self.missed = 0
        self.max = 0.0
        self._first: int | None = None
        self._last: int | None = None

    def tick(self, t_ns: int) -> None:
        if self._last is None:
            self._first = self._last = t_ns
            return
        gap = (t_ns - self._last) * 1e-9
        self._last = t_ns
        self.n += 1
        self.counts[min(int(gap / self.bin), len(self.counts) - 1)] += 1
        if gap > self.max:
            self.max = gap
        if gap > 1.5 * self.period:
            self.missed += round(gap / self.period) - 1

    def _quantile(self, q: float) -> float:
        target, acc = q * self.n, 0
        for i, c in enumerate(self.counts):
            acc += c
            if acc >= target:
                return (i + 0.5) * self.bin
        return self.max

    def summary(self) -> dict[str, float]:
        span = ((self._last or 0) - (self._first or 0)) * 1e-9
        return {"steps": self.n, "seconds": round(span, 3),
                "rate_hz": round(self.n / span, 1) if span > 0 else 0.0,
                "period_ms_p50": round(1e3 * self._quantile(0.5), 3) if self.n else 0.0,
                "period_ms_p99": round(1e3 * self._quantile(0.99), 3) if self.n else 0.0,
                "period_ms_max": round(1e3 * self.max, 3), "missed_periods": self.missed}


def parameter_table(nodes: Iterable[str] = ("plant", "actuator", "controller")) -> str:
    """Markdown table of every node parameter from SPECS (``python -m ...nodes.params``)."""
    nodes = tuple(nodes)
    live = LIVE
    lines = ["| parameter | type | default | range / choices | live | nodes | meaning |",
             "|---|---|---|---|---|---|---|"]
    names = [n for n in experiment.SPECS if any(n in experiment.NODE_PARAMS[k] for k in nodes)]
    for name in names:
        spec = experiment.SPECS[name]
        where = [k for k in nodes if name in experiment.NODE_PARAMS[k]]
        if spec.choices:
            rng = ", ".join(spec.choices)
        elif spec.lo is not None or spec.hi is not None:
            rng = f"[{spec.lo:g}, {spec.hi:g}]"
        else:
            rng = ""
        is_live = [k for k in where if name in live.get(k, frozenset())]
        lines.append(f"| `{name}` | {spec.kind.__name__} | `{spec.default!r}` | {rng} | "
                     f"{', '.join(is_live) or 'no'} | {', '.join(where)} | "
                     f"{spec.description.replace('|', '/')} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(parameter_table())
