"""The start gate's rule (hyst_vsc_ros.nodes.start_gate.outputs_ready) on a graph given
here: which readers a node waits for before and after its grace."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

pytest.importorskip("rclpy")

from hyst_vsc_ros.nodes.start_gate import (
    GRACE_S,
    gate_outputs,
    late_note,
    missing_readers,
    outputs_ready,
)

NS = "/run"


@dataclass
class _Graph:
    """A node's view of the graph: the readers of its topic and how many of them its
    writer has matched."""

    readers: list[tuple[str, str]] = field(default_factory=list)  # (node, namespace)
    matched: int = 0

    def get_namespace(self) -> str:
        return NS

    def get_subscriptions_info_by_topic(self, topic: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_name=n, node_namespace=ns) for n, ns in self.readers]

    def publisher(self) -> SimpleNamespace:
        return SimpleNamespace(topic_name=f"{NS}/joint_states",
                               get_subscription_count=lambda: self.matched)


def _ready(graph: _Graph, required: set[str], waited: float) -> bool:
    return outputs_ready(graph, graph.publisher(), frozenset(required), waited)


def test_before_the_grace_every_named_reader_and_every_match():
    g = _Graph(readers=[("controller", NS)], matched=0)
    assert not _ready(g, {"controller"}, 0.0)  # in the graph, not matched yet
    g.matched = 1
    assert _ready(g, {"controller"}, 0.0)
    assert not _ready(g, {"controller", "recorder"}, 0.0)  # the recorder is not there
    g.readers.append(("probe", NS))  # a reader the writer has not matched yet
    assert not _ready(g, {"controller"}, GRACE_S - 0.01)
    # a reader of that name in another namespace is another system's: not this one's
    assert not _ready(_Graph(readers=[("controller", "/b")], matched=1), {"controller"}, 0.0)


def test_after_the_grace_the_named_readers_that_are_there_suffice():
    """A named reader that never came -- or whose node is there but does not read the
    topic, e.g. remapped away (test_sim_container_wall) -- and a reader that never
    matches (incompatible QoS) no longer hold the start."""
    g = _Graph(readers=[("recorder", NS), ("stranger", NS)], matched=1)
    assert not _ready(g, {"controller", "recorder"}, GRACE_S - 0.01)
    assert _ready(g, {"controller", "recorder"}, GRACE_S)
    assert _ready(_Graph(), {"plant"}, GRACE_S)  # nobody reads it: nothing to wait for
    g.matched = 0  # but a named reader that is there must have matched
    assert not _ready(g, {"controller", "recorder"}, 100 * GRACE_S)


def _missing(graph: _Graph, required: set[str]) -> list[str]:
    return missing_readers(graph, graph.publisher(), frozenset(required))


def test_the_connected_line_names_what_a_node_started_without():
    """Past the grace a node says which named readers it started without and how many
    readers its writer had not matched; before it, or with nothing missing, nothing."""
    g = _Graph(readers=[("controller", NS), ("stranger", NS)], matched=1)
    topic = f"{NS}/joint_states"
    assert _missing(g, {"controller", "recorder"}) == [f"recorder reading {topic}",
                                                       f"1 unmatched reader of {topic}"]
    assert late_note(GRACE_S, _missing(g, {"controller", "recorder"})) == (
        f" (after {GRACE_S:g} s: starting without recorder reading {topic}, "
        f"1 unmatched reader of {topic})")
    assert late_note(GRACE_S - 0.01, ["anything"]) == ""  # before the grace: not late
    g.matched = 2
    assert _missing(g, {"controller"}) == []
    assert late_note(100 * GRACE_S, _missing(g, {"controller"})) == ""  # all there: no note
    assert _missing(_Graph(readers=[("a", NS), ("b", NS), ("c", NS)]), set()) == [
        f"3 unmatched readers of {topic}"]



class _Topics:
    """A node's view of the graph with a reader list per topic."""

    def __init__(self, readers: dict[str, list[str]]) -> None:
        self.readers = readers

    def get_namespace(self) -> str:
        return NS

    def get_subscriptions_info_by_topic(self, topic: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_name=n, node_namespace=NS) for n in self.readers[topic]]


def _writer(topic: str, matched: int) -> SimpleNamespace:
    return SimpleNamespace(topic_name=topic, get_subscription_count=lambda: matched)


def test_a_gate_reads_its_outputs_as_outputs_ready_and_missing_readers_do():
    """``gate_outputs``, what a node's gate calls each tick: every output ready, and what
    each lacks, in the order of the outputs, from the same reading of the graph."""
    v, diag = f"{NS}/v", f"{NS}/controller/diagnostics"
    graph = _Topics({v: ["actuator"], diag: ["probe"]})
    outputs = [(_writer(v, 1), frozenset({"actuator"})),
               (_writer(diag, 0), frozenset({"recorder"}))]
    for waited in (0.0, GRACE_S):
        ready, missing = gate_outputs(graph, outputs, waited)
        assert ready == all(outputs_ready(graph, pub, need, waited) for pub, need in outputs)
        assert missing == [w for pub, need in outputs
                           for w in missing_readers(graph, pub, need)]
    assert gate_outputs(graph, outputs, 0.0) == (False, [
        f"recorder reading {diag}", f"1 unmatched reader of {diag}"])
    # past the grace the readers there suffice, and the same ones are named as missing
    assert gate_outputs(graph, outputs, GRACE_S) == (True, [
        f"recorder reading {diag}", f"1 unmatched reader of {diag}"])
    assert gate_outputs(graph, outputs[:1], 0.0) == (True, [])
