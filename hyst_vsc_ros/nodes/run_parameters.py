"""The run's configuration as the recorder captures it: the parameters of the three nodes.

:class:`RunParameters` follows ``plant``, ``actuator`` and ``controller`` (in the
recorder's namespace) in the ROS graph and fetches the full parameter set of each one
that appears, or re-appears, with rclpy's :class:`~rclpy.parameter_client.
AsyncParameterClient` (the standard ``list_parameters`` / ``get_parameters`` services
``ros2 param`` uses).  :func:`run_config` turns them into the ``hyst_vsc_ros.config``
record of the log, with the TRUE actuator and plant parameters derived from them
(deterministic from ``seed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from .. import experiment
from ..io import runlog
from ..topics import NODES

__all__ = ["RUN_NODES", "RunParameters", "run_config"]

#: The nodes whose parameters make the run's configuration record.
RUN_NODES: tuple[str, ...] = NODES
_SERVICE_TIMEOUT_S = 5.0


@dataclass
class _Remote:
    """Fetching state of one of the run's nodes."""

    name: str
    fqn: str
    client: AsyncParameterClient
    present: bool = False
    appeared: float | None = None  # monotonic time it (re)appeared in the graph
    state: str = "absent"  # absent | waiting | listing | getting | done
    future: Any = None
    since: float = 0.0
    names: list[str] = field(default_factory=list)
    values: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    noted: bool = False  # said once that it does not answer yet (since it appeared)


class RunParameters:
    """The parameters of the run's nodes, fetched when they appear (module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The recorder (clients and graph queries).
    names : tuple of str
        Node names, looked up in ``node``'s namespace.
    """

    def __init__(self, node: Node, names: tuple[str, ...] = RUN_NODES) -> None:
        self.node = node
        ns = node.get_namespace().rstrip("/")
        self._remote = {n: _Remote(n, f"{ns}/{n}", AsyncParameterClient(node, f"{ns}/{n}"))
                        for n in names}

    def values(self) -> dict[str, dict[str, Any]]:
        """Node → its run parameters (``experiment.NODE_PARAMS``), for those that answered."""
        return {n: r.values for n, r in self._remote.items() if r.values is not None}

    def extras(self) -> dict[str, dict[str, Any]]:
        """Node → its other parameters (rclpy's own), for those that answered."""
        return {n: r.extra for n, r in self._remote.items() if r.values is not None}

    def fqns(self) -> dict[str, str]:
        return {n: r.fqn for n, r in self._remote.items()}

    def missing(self) -> list[str]:
        return [r.fqn for r in self._remote.values() if r.values is None]

    def noted(self) -> set[str]:
        """Fully qualified names of the nodes already said to be starting (one line each)."""
        return {r.fqn for r in self._remote.values() if r.noted}

    def starting(self) -> dict[str, float]:
        """Fully qualified name → the time it appeared, of the nodes that are in the graph
        with their parameter services but have not answered yet: they are starting (on a
        cold numba cache a node compiles its kernels for seconds before it spins)."""
        return {r.fqn: r.appeared for r in self._remote.values()
                if r.values is None and r.present and r.appeared is not None
                and r.client.services_are_ready()}

    def poll(self, now: float) -> None:
        """Track presence in the graph and advance each node's fetch (call periodically)."""
        try:
            present = {(ns.rstrip("/") + "/" + n) for n, ns in
                       self.node.get_node_names_and_namespaces()}
        except Exception as err:  # context shutting down
            self.node.get_logger().debug(f"graph query failed: {err}")
            return
        for remote in self._remote.values():
            is_present = remote.fqn in present
            if is_present and not remote.present:
                remote.state, remote.appeared, remote.noted = "waiting", now, False
            elif not is_present and remote.present and remote.state != "done":
                remote.state = "absent"
            remote.present = is_present
            self._advance(remote, now)

    def _advance(self, remote: _Remote, now: float) -> None:
        if remote.state in ("listing", "getting"):
            if remote.future.done():
                self._on_response(remote, now)
            elif now - remote.since > _SERVICE_TIMEOUT_S:
                # a node in the graph whose services do not answer is starting (it builds
                # its objects before it spins: seconds, on a cold numba cache) -- or its
                # reply was lost (a reply writer not matched yet drops it): ask again
                if not remote.noted:
                    remote.noted = True
                    self.node.get_logger().info(
                        f"waiting for the parameters of {remote.fqn}: in the graph for "
                        f"{now - (remote.appeared or now):.1f} s, not answering yet "
                        "(starting: a first run compiles the numerical kernels); asked "
                        f"again every {_SERVICE_TIMEOUT_S:g} s until it answers")
                else:
                    self.node.get_logger().debug(f"no answer from {remote.fqn}; asking again")
                remote.state = "waiting" if remote.present else "absent"
        if remote.state == "waiting" and remote.client.services_are_ready():
            remote.future = remote.client.list_parameters()  # all names, recursively
            remote.state, remote.since = "listing", now

    def _on_response(self, remote: _Remote, now: float) -> None:
        try:
            response = remote.future.result()
        except Exception as err:  # service call failed
            self.node.get_logger().warn(f"parameter service of {remote.fqn} failed: {err}")
            remote.state = "waiting"
            return
        if remote.state == "listing":
            remote.names = list(response.result.names)
            remote.future = remote.client.get_parameters(remote.names)
            remote.state, remote.since = "getting", now
            return
        values = [parameter_value_to_python(v) for v in response.values]
        if len(values) != len(remote.names):
            self.node.get_logger().warn(f"{remote.fqn} returned {len(values)} values for "
                                        f"{len(remote.names)} parameters; asking again")
            remote.state = "waiting"
            return
        own = set(experiment.NODE_PARAMS[remote.name])
        fetched = dict(zip(remote.names, values, strict=True))
        remote.values = {k: _jsonable(v) for k, v in sorted(fetched.items()) if k in own}
        remote.extra = {k: _jsonable(v) for k, v in sorted(fetched.items()) if k not in own}
        remote.state = "done"
        self.node.get_logger().info(f"got {len(fetched)} parameters of {remote.fqn}")


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def run_config(params: dict[str, dict[str, Any]], *, start_ns: int, namespace: str,
               nodes: dict[str, str], extra: dict[str, dict[str, Any]] | None = None,
               revision: int = 1) -> dict[str, Any]:
    """The ``config`` JSON of a ROS run: same keys as ``offline.Run.effective_config()``.

    Parameters
    ----------
    params : dict
        Node (``plant``, ``actuator``, ``controller``) → its run parameters (the names of
        ``experiment.NODE_PARAMS``) as fetched; missing nodes are simply absent.
    start_ns : int
        Recorder start, ns since the epoch.
    namespace : str
        The recorder's namespace (where the nodes were looked up).
    nodes : dict
        Node → fully qualified name.
    extra : dict, optional
        Node → its other parameters (rclpy's own, e.g. ``use_sim_time``).
    revision : int
        1 for the first record; higher when a node re-appeared with other values.

    Returns
    -------
    dict
        ``package_version``, ``source``, ``overrides``, ``params``, ``true_hysteresis``,
        ``true_plant``, ``x0`` (the last three only if derivable), plus
        ``recorder_start_time`` (ISO 8601, UTC), ``recorder_start_time_ns``,
        ``namespace``, ``nodes``, ``missing_nodes``, ``ros_params_extra``, ``revision``
        and ``errors`` (what could not be derived, and why).
    """
    config = runlog.run_config(params, source=f"ros:{namespace}")
    start = datetime.fromtimestamp(start_ns / 1e9, tz=UTC)
    config.update({
        "recorder_start_time": start.isoformat(),
        "recorder_start_time_ns": int(start_ns),
        "namespace": namespace,
        "nodes": dict(nodes),
        "missing_nodes": [n for n in RUN_NODES if n not in params],
        "ros_params_extra": {n: dict(p) for n, p in (extra or {}).items()},
        "revision": int(revision),
    })
    return config


