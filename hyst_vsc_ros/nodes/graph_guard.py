"""One system per graph: a node notices a second system on the names it trusts.

Two runs on one ROS domain and namespace (one ``ROS_DOMAIN_ID`` exported for both, a
second ``controller`` started by accident) mix their messages without an error.  Each
node therefore looks at the ROS graph before it starts and then periodically
(docs/ros-guide.md, "Several systems side by side"):

* a second node with its own fully qualified name;
* a topic it trusts (``/clock``, ``joint_states``, ``v``, ``u``, ``actuator/state``) with
  publishers of two or more nodes: every one but the expected node is a stranger.  One
  publisher alone is taken as the source, whatever its name (a test probe, a driver);
  an endpoint the graph cannot name yet counts from the check that names it.

:func:`find_second_system` returns a one-line description of what it found ('' if
nothing); the node refuses to start (exit code 2) or, once running, stops or holds.
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node

__all__ = ["GUARD_PERIOD_S", "find_second_system", "second_node", "strangers"]

#: Seconds between the graph checks of a running node.
GUARD_PERIOD_S = 0.25


def _fqn(namespace: str, name: str) -> str:
    return namespace.rstrip("/") + "/" + name


def second_node(node: Node) -> str:
    """'a second node named /ns/x' if another node has this node's name, else ''."""
    me = (node.get_namespace(), node.get_name())
    try:
        names = node.get_node_names_and_namespaces()
    except Exception:  # the graph query failed (shutting down)
        return ""
    if sum(1 for n, ns in names if (ns, n) == me) > 1:
        return f"a second node named {_fqn(me[0], me[1])} is on this ROS domain"
    return ""


def strangers(node: Node, topic: str, owner: str) -> str:
    """Who else publishes ``topic`` when two or more nodes do ('' if nobody).

    ``owner`` is the node name (in ``node``'s namespace) expected to publish it.
    """
    try:
        full = node.resolve_topic_name(topic)
        # the usual case first: a count costs a fifth of the endpoints' records (about
        # 5 against 25 us), and a node runs this check for five topics four times a second
        if node.count_publishers(full) < 2:
            return ""
        infos = node.get_publishers_info_by_topic(full)
    except Exception:  # the graph query failed (shutting down)
        return ""
    # an endpoint whose participant is not fully discovered yet has no node name: it is
    # named at a later check
    pubs = sorted({_fqn(i.node_namespace, i.node_name) for i in infos
                   if not i.node_name.startswith("_NODE_NAME_UNKNOWN")})
    if len(pubs) < 2:
        return ""
    expected = _fqn(node.get_namespace(), owner)
    others = [p for p in pubs if p != expected] if expected in pubs else pubs
    return (f"{full} has {len(pubs)} publishers: {', '.join(others)} besides "
            f"{expected}" if expected in pubs else
            f"{full} has {len(pubs)} publishers ({', '.join(others)}), none of them "
            f"{expected}")


def find_second_system(node: Node, trusted: Iterable[tuple[str, str]]) -> str:
    """The first sign of a second system for ``node`` ('' if none).

    Parameters
    ----------
    node : rclpy.node.Node
    trusted : iterable of (topic, owner)
        The topics the node must not share, each with the node name expected to publish it.
    """
    found = second_node(node)
    if found:
        return found
    for topic, owner in trusted:
        found = strangers(node, topic, owner)
        if found:
            return "a second system: " + found
    return ""
