"""Node parameters from :data:`experiment.SPECS`: descriptors and the live-change guards.

:class:`NodeParameters` declares a node's parameters (``experiment.NODE_PARAMS[kind]``)
with a :class:`~rcl_interfaces.msg.ParameterDescriptor` each (the spec's description,
a ``FloatingPointRange`` / ``IntegerRange`` from its bounds, the choices in
``additional_constraints``, ``read_only`` unless the parameter may change while the node
runs) and guards live changes with the three rclpy parameter callbacks:

* pre-set: for a DOUBLE parameter, an INTEGER value, or a STRING that parses as a number
  (YAML 1.1 reads ``1e-3`` and ``nan`` as strings), becomes a DOUBLE; rclpy's type,
  ``read_only`` and range checks follow (NaN is out of every range);
* on-set (no side effects on the node): values equal to the current ones are skipped;
  the candidate set (current values with the changes) is checked by ``experiment.check``,
  which builds the core objects; a :class:`~hyst_vsc_ros.experiment.ConfigError` rejects
  the whole request with its text as the reason;
* post-set: the accepted values are stored, and the object the on-set check built is
  kept in :attr:`NodeParameters.built` for the node's ``apply`` callback (built once).

At start-up an override whose name is no parameter of this package nor of rclpy, or a
``-p`` rule whose value does not fit its spec (:func:`check_param_rules`), is a
:class:`ConfigError`; the node exits 2 (:func:`~hyst_vsc_ros.nodes.spin.run_node`).  The
rules as a user sees them (rclpy's reasons, ``ros2 param set`` exiting 0 on a rejection):
docs/parameters.md#live-changes and the sections before it.

``python -m hyst_vsc_ros.nodes.parameters`` prints the parameter table of docs/ros-guide.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import Any

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from .. import experiment
from ..experiment import ConfigError, ParamSpec
from ..params_spec import format_bound, is_known, number_from_text, unknown_key_message

__all__ = [
    "LIVE",
    "NodeParameters",
    "as_double",
    "check_overrides",
    "check_param_rules",
    "descriptor",
    "log_values",
    "parameter_table",
]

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
        constraints.append(f"finite, {format_bound(spec.lo)} <= value <= "
                           f"{format_bound(spec.hi)}")
    elif spec.kind is int and spec.lo is not None and spec.hi is not None:
        desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                           step=1)]
        constraints.append(f"{int(spec.lo)} <= value <= {int(spec.hi)}")
    if spec.choices:
        constraints.append("one of: " + ", ".join(spec.choices))
    if spec.kind is float:
        constraints.append("an integer, or a string that parses as a number, is accepted "
                           "as a double")
    desc.additional_constraints = "; ".join(constraints)
    return desc


def as_double(prm: Parameter) -> Parameter:
    """``prm`` as a DOUBLE if it is an INTEGER or a STRING that parses as a number."""
    if prm.type_ == Parameter.Type.INTEGER:
        return Parameter(prm.name, Parameter.Type.DOUBLE, float(prm.value))
    if prm.type_ == Parameter.Type.STRING:
        value = number_from_text(prm.value)
        if value is not None:
            return Parameter(prm.name, Parameter.Type.DOUBLE, value)
    return prm


def _overrides(node: Node) -> dict[str, Parameter]:
    """rclpy's table of start-up values (``--params-file``, ``-p``; named so since Foxy)."""
    overrides = getattr(node, "_parameter_overrides", None)
    return overrides if isinstance(overrides, dict) else {}


def check_overrides(node: Node) -> None:
    """Every start-up override names a parameter of this package or of rclpy.

    Raises
    ------
    ConfigError
        ``unknown parameter 'lamda' for node /controller (--params-file or -p); did you
        mean 'lambda'?``
    """
    for name in _overrides(node):
        if not is_known(name, experiment.SPECS):
            where = f"for node {node.get_fully_qualified_name()} (--params-file or -p)"
            raise ConfigError(unknown_key_message(name, where, experiment.SPECS))


def check_param_rules(argv: Sequence[str], own: Collection[str] = ()) -> None:
    """Every ``-p name:=value`` rule after ``--ros-args`` names a parameter and fits its spec.

    Needed because rcl keeps the file's value when a later ``-p`` changes its type (after
    a file with ``lambda: 7.0``, ``-p lambda:=fast`` leaves 7.0, silently).  Values are read
    as YAML, as rcl reads them; a ``node:name:=value`` rule is checked by ``name``.
    ``own``: names of the node's parameters outside the specs (the exciter's), known here,
    their values checked by the node's own descriptors when it declares them.

    Raises
    ------
    ConfigError
        ``-p lambda:=fast: lambda must be a number, got 'fast'``, or an unknown name.
    """
    inside = False
    for i, arg in enumerate(argv):
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in ("-p", "--param") and i + 1 < len(argv):
            rule = argv[i + 1]
            name, sep, text = rule.partition(":=")
            if not sep:
                continue  # rcl rejects it itself
            name = name.rsplit(":", 1)[-1]
            if not is_known(name, [*experiment.SPECS, *own]):
                raise ConfigError(unknown_key_message(name, f"for {arg} {rule}",
                                                      [*experiment.SPECS, *own]))
            if name not in experiment.SPECS:
                continue  # rclpy's own (use_sim_time, ...)
            try:
                value = yaml.safe_load(text)
            except yaml.YAMLError:
                value = text
            try:
                experiment.checked_value({name: value}, name)
            except ConfigError as err:
                raise ConfigError(f"{arg} {rule}: {err}") from None


def _coerce_overrides(node: Node, names: Iterable[str]) -> None:
    """Start-up values of double parameters given as integers or numeric strings.

    rclpy would refuse to declare them (wrong type); they are turned into doubles first.
    """
    overrides = _overrides(node)
    for name in names:
        prm = overrides.get(name)
        if experiment.SPECS[name].kind is float and prm is not None:
            overrides[name] = as_double(prm)


def _same(a: Any, b: Any) -> bool:
    """Equal values of one type (NaN never reaches here: it fails the range check)."""
    return type(a) is type(b) and a == b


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
        ``validate(candidate)`` raises :class:`ConfigError` for an invalid full set and
        returns what it built (kept in :attr:`built`); default
        ``experiment.check(candidate, kind)``.  Must have no side effects on the node.
    apply : callable, optional
        ``apply(values, changed)`` after a change was accepted (both are dicts);
        :attr:`built` then holds the object validation built from ``values``.
    build : bool
        Validate (build) the start-up values now (default); False: the node calls
        :meth:`build` itself, e.g. after creating its readers (the controller: building
        its law compiles numba kernels on a cold cache, seconds).

    Attributes
    ----------
    values : dict
        The current values of the node's parameters.
    built : object
        What ``validate`` returned for :attr:`values` (the controller's law).

    Raises
    ------
    ConfigError
        If the start-up values (defaults, ``-p``, ``--params-file``) are invalid (with
        ``build=False``: a wrong type or range here, the rest from :meth:`build`).
    """

    def __init__(self, node: Node, kind: str, *, dynamic: Iterable[str] | None = None,
                 validate: Callable[[dict[str, Any]], Any] | None = None,
                 apply: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
                 build: bool = True) -> None:
        self.node = node
        self.kind = kind
        self.names: tuple[str, ...] = tuple(experiment.NODE_PARAMS[kind])
        self.dynamic = frozenset(LIVE[kind] if dynamic is None else dynamic) & set(self.names)
        self._validate = validate or (lambda p: experiment.check(p, kind))
        self._apply = apply
        self._accepted: tuple[dict[str, Any], Any] | None = None
        self._clock_fixed = False
        check_overrides(node)
        _coerce_overrides(node, self.names)
        for name in self.names:
            spec = experiment.SPECS[name]
            try:
                node.declare_parameter(name, spec.default,
                                       descriptor(spec, read_only=name not in self.dynamic))
            except Exception as err:  # rclpy: InvalidParameterTypeException / ValueException
                raise ConfigError(f"{name}: {err}") from None
        self.values: dict[str, Any] = {n: node.get_parameter(n).value for n in self.names}
        self.built: Any = None
        if build:
            self.build()
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def build(self) -> Any:
        """Validate the current values and keep what that built (:attr:`built`); raises
        :class:`ConfigError` naming the rule."""
        self.built = self._validate(dict(self.values))
        return self.built

    # ---------------------------------------------------------------- callbacks
    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        out = []
        for prm in params:
            spec = experiment.SPECS.get(prm.name)
            if prm.name in self.names and spec is not None and spec.kind is float:
                prm = as_double(prm)
            out.append(prm)
        return out

    def changes(self, params: Iterable[Parameter]) -> list[Parameter]:
        """The parameters of ``params`` that are this node's and differ from their value."""
        return [p for p in params if p.name in self.values
                and not (p.type_ != Parameter.Type.NOT_SET
                         and _same(p.value, self.values[p.name]))]

    def candidate(self, params: Iterable[Parameter]) -> dict[str, Any]:
        """The full parameter set if ``params`` were accepted; raises :class:`ConfigError`."""
        cand = dict(self.values)
        for prm in self.changes(params):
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

    def freeze_clock_mode(self) -> None:
        """From now on a change of ``use_sim_time`` is refused: the clock mode (``clock``,
        which sets it) is fixed at start-up."""
        self._clock_fixed = True

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        self._accepted = None
        if self._clock_fixed:
            current = self.node.get_parameter("use_sim_time").value
            for prm in params:
                if prm.name == "use_sim_time" and prm.value != current:
                    return SetParametersResult(successful=False, reason=(
                        f"use_sim_time is fixed at start-up by clock: "
                        f"{self.values.get('clock', '?')} (use_sim_time {current}); restart "
                        "the node with another clock mode"))
        if not self.changes(params):
            return SetParametersResult(successful=True)  # a no-op (or rclpy's own)
        try:
            cand = self.candidate(params)
            self._accepted = (cand, self._validate(dict(cand)))
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        except Exception as err:  # a builder failed in an unforeseen way: still reject
            return SetParametersResult(successful=False,
                                       reason=f"{type(err).__name__}: {err}")
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        changed = {p.name: p.value for p in self.changes(params)}
        accepted, self._accepted = self._accepted, None
        if not changed:
            return
        self.values.update(changed)
        if accepted is not None and accepted[0] == self.values:
            self.built = accepted[1]
        else:  # not validated by this object's on-set (another callback's set): build now
            self.built = self._validate(dict(self.values))
        self.node.get_logger().info(
            "parameters changed: " + ", ".join(f"{k}={v!r}" for k, v in changed.items()))
        if self._apply is not None:
            self._apply(dict(self.values), changed)


def log_values(node: Node, title: str, values: Mapping[str, Any]) -> None:
    """One INFO line ``title: k=v, ...`` (the nodes log their effective parameters)."""
    node.get_logger().info(f"{title}: " + ", ".join(
        f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()))


def parameter_table(nodes: Iterable[str] = ("plant", "actuator", "controller")) -> str:
    """Markdown table of every node parameter from SPECS (``python -m ...nodes.parameters``)."""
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
