"""The start gate's rule (hyst_vsc_ros.nodes.start_gate.outputs_ready) on a graph given
here: which readers a node waits for before and after its grace."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

pytest.importorskip("rclpy")

from hyst_vsc_ros.nodes.start_gate import GRACE_S, outputs_ready

NS = "/run"


@dataclass
class _Graph:
    """A node's view of the graph: the readers of its topic, the nodes there are, and
    how many readers its writer has matched."""

    readers: list[tuple[str, str]] = field(default_factory=list)  # (node, namespace)
    nodes: list[tuple[str, str]] = field(default_factory=list)
    matched: int = 0

    def get_namespace(self) -> str:
        return NS

    def get_subscriptions_info_by_topic(self, topic: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_name=n, node_namespace=ns) for n, ns in self.readers]

    def get_node_names_and_namespaces(self) -> list[tuple[str, str]]:
        return list(self.nodes)

    def publisher(self) -> SimpleNamespace:
        return SimpleNamespace(topic_name=f"{NS}/joint_states",
                               get_subscription_count=lambda: self.matched)


def _ready(graph: _Graph, required: set[str], waited: float) -> bool:
    return outputs_ready(graph, graph.publisher(), frozenset(required), waited)


def test_before_the_grace_every_named_reader_and_every_match():
    g = _Graph(readers=[("controller", NS)], nodes=[("controller", NS)], matched=0)
    assert not _ready(g, {"controller"}, 0.0)  # in the graph, not matched yet
    g.matched = 1
    assert _ready(g, {"controller"}, 0.0)
    assert not _ready(g, {"controller", "recorder"}, 0.0)  # the recorder is not there
    g.readers.append(("probe", NS))  # a reader the writer has not matched yet
    assert not _ready(g, {"controller"}, 0.0)


def test_after_the_grace_a_named_node_that_never_came_is_not_waited_for():
    g = _Graph(readers=[("recorder", NS), ("stranger", NS)],
               nodes=[("recorder", NS), ("stranger", NS)], matched=1)
    assert not _ready(g, {"controller", "recorder"}, GRACE_S - 0.01)
    # the controller is not in the graph; the stranger never matches (incompatible QoS)
    assert _ready(g, {"controller", "recorder"}, GRACE_S)


def test_after_the_grace_a_named_node_that_is_there_but_not_reading_yet_is_waited_for():
    """On a cold numba cache the controller compiles its kernels for ~15 s after it
    appeared and only then reads joint_states: the plant does not start without it."""
    g = _Graph(readers=[("recorder", NS)], nodes=[("recorder", NS), ("controller", NS)],
               matched=1)
    assert not _ready(g, {"controller", "recorder"}, GRACE_S)
    assert not _ready(g, {"controller", "recorder"}, 100 * GRACE_S)
    g.readers.append(("controller", NS))  # it subscribed
    assert not _ready(g, {"controller", "recorder"}, 100 * GRACE_S)  # not matched yet
    g.matched = 2
    assert _ready(g, {"controller", "recorder"}, 100 * GRACE_S)
    # a node of that name in another namespace is another system's: not waited for
    other = _Graph(readers=[("recorder", NS)], nodes=[("recorder", NS), ("controller", "/b")],
                   matched=1)
    assert _ready(other, {"controller", "recorder"}, GRACE_S)
