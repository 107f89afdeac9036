"""The start handshake of the nodes: a node takes part only once its outputs reach their readers.

A DDS sample published before the writer has matched a reader is lost for that reader
(VOLATILE).  So that the first state x0, its v and its u all reach their consumers and
the recorder, each node opens its input only when its outputs are connected
(docs/clock-modes.md, "Start"):

* controller: answers ``joint_states`` once ``v`` has matched the actuator (and
  ``v``, ``controller/diagnostics`` the recorder, with ``wait_for_recorder``); a state
  that comes before is held until then;
* actuator: publishes its initial state on ``actuator/state`` (``t_state`` NaN) once
  that topic has matched the plant (and the recorder), its ``v`` subscription has
  matched a publisher and, in sim mode, it has seen the plant's ``/clock``;
* plant: publishes x0 once ``joint_states`` has matched the controller (and the
  recorder), and it has received the actuator's initial state (which gives u0).

Every node creates its readers before its slow start-up work (a cold numba cache), so
a node in the graph reads what it will read and is waited for while it starts.

:func:`outputs_ready` is the test for one publisher: the named nodes read the topic
(ROS graph) and every reader the graph knows has matched the writer.  A reader that
never matches (incompatible QoS), a named node that never comes or reads another topic
(remapped) would block the start: after ``grace`` seconds the named readers that are
there suffice, and the "connected" line names what is missing (:func:`late_note`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = ["GRACE_S", "RECORDER_NODE", "WAIT_NOTE_S", "follow_run_end", "gate_outputs", "late_note",
           "missing_readers", "not_published_by", "not_the_plant", "note_waiting",
           "outputs_ready", "required_readers", "use_sim_time"]

#: Name of the recorder node (in the run's namespace).
RECORDER_NODE = "recorder"
#: Wall seconds after which a node starts with the readers that are there.
GRACE_S = 10.0
#: Wall seconds of waiting after which a node says what it waits for (every 5 s).
WAIT_NOTE_S = 5.0


def late_note(waited: float, missing: Iterable[str]) -> str:
    """What a node adds to its "connected" line when it stopped waiting for readers:
    ``missing`` (:func:`missing_readers` of its outputs), '' before the grace or if
    nothing is missing."""
    missing = list(missing)
    if waited < GRACE_S or not missing:
        return ""
    return f" (after {GRACE_S:g} s: starting without {', '.join(missing)})"


def _readers(node: Node, publisher: Any) -> tuple[set[str], int, int] | None:
    """The node names (in ``node``'s namespace) that read ``publisher``'s topic, how many
    readers the graph knows and how many the writer has matched (None: the graph query
    failed, shutting down)."""
    try:
        infos = node.get_subscriptions_info_by_topic(publisher.topic_name)
    except Exception:
        return None
    ns = node.get_namespace()
    names = {i.node_name for i in infos if i.node_namespace == ns}
    return names, len(infos), publisher.get_subscription_count()


def _missing(topic: str, required: frozenset[str],
             readers: tuple[set[str], int, int]) -> list[str]:
    names, known, matched = readers
    out = [f"{name} reading {topic}" for name in sorted(required - names)]
    unmatched = known - matched
    if unmatched > 0:
        out.append(f"{unmatched} unmatched reader{'s' if unmatched > 1 else ''} of {topic}")
    return out


def _ready(required: frozenset[str], readers: tuple[set[str], int, int], waited: float,
           grace: float) -> bool:
    names, known, matched = readers
    if waited < grace:
        return required <= names and matched >= known
    return matched >= len(required & names)  # go on with the readers there are


def missing_readers(node: Node, publisher: Any, required: frozenset[str]) -> list[str]:
    """What ``publisher`` lacks for :func:`outputs_ready` before its grace, in words:
    each named node that reads no such topic (``controller reading /joint_states``) and
    the readers the writer has not matched (``1 unmatched reader of /v``)."""
    readers = _readers(node, publisher)
    return [] if readers is None else _missing(publisher.topic_name, required, readers)


def gate_outputs(node: Node, outputs: Iterable[tuple[Any, frozenset[str]]],
                 waited: float) -> tuple[bool, list[str]]:
    """For a node's gate: whether every (publisher, required readers) of ``outputs`` is
    :func:`outputs_ready`, and what they lack (:func:`missing_readers`), from one graph
    query a publisher."""
    ready, missing = True, []
    for publisher, required in outputs:
        readers = _readers(node, publisher)
        if readers is None:
            ready = False
            continue
        ready = _ready(required, readers, waited, GRACE_S) and ready
        missing += _missing(publisher.topic_name, required, readers)
    return ready, missing


def note_waiting(node: Node, waited: float, waiting_for: Iterable[str]) -> None:
    """After :data:`WAIT_NOTE_S`, one INFO line every 5 s naming what the node's start
    still waits for (nothing if ``waiting_for`` is empty)."""
    items = [w for w in waiting_for if w]
    if waited > WAIT_NOTE_S and items:
        node.get_logger().info(f"waiting {waited:.1f} s for " + ", ".join(items),
                               throttle_duration_sec=5.0)


def required_readers(nodes: Iterable[str], wait_for_recorder: bool) -> frozenset[str]:
    """The node names that must read a topic: ``nodes`` plus the recorder if asked."""
    return frozenset(nodes) | ({RECORDER_NODE} if wait_for_recorder else frozenset())


def outputs_ready(node: Node, publisher: Any, required: frozenset[str],
                  waited: float = 0.0, grace: float | None = None) -> bool:
    """True when ``publisher`` has matched its readers (module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The publishing node (graph queries).
    publisher : rclpy.publisher.Publisher
    required : frozenset of str
        Node names (in ``node``'s namespace) that must read the topic.
    waited : float
        Wall seconds this node has waited so far; past ``grace`` (default
        :data:`GRACE_S`) only the required readers that are there must have matched.
    """
    grace = GRACE_S if grace is None else grace
    readers = _readers(node, publisher)
    return readers is not None and _ready(required, readers, waited, grace)


def not_published_by(node: Node, topic: str, owner: str) -> str:
    """Why a message on ``topic`` may not be ``owner``'s ('' if only the node ``owner``
    of ``node``'s namespace publishes that topic).  (rclpy's EventsExecutor gives a
    callback no publisher id, so the graph decides.)"""
    try:
        full = node.resolve_topic_name(topic)
        infos = node.get_publishers_info_by_topic(full)
    except Exception:  # the graph query failed (shutting down)
        return "the ROS graph cannot be read"
    expected = node.get_namespace().rstrip("/") + "/" + owner
    names = sorted({i.node_namespace.rstrip("/") + "/" + i.node_name for i in infos})
    if names == [expected]:
        return ""
    return (f"{full} is published by {', '.join(names) or 'no node the graph knows'}, not "
            f"by {expected} alone")


def not_the_plant(node: Node) -> str:
    """Why a message on ``plant/status`` may not be the plant's ('' if only the plant of
    ``node``'s namespace publishes that topic): the run's end is believed only from it."""
    from .. import topics

    return not_published_by(node, topics.PLANT_STATUS, "plant")


def use_sim_time(node: Node) -> None:
    """Switch the node clock to ``/clock`` (``use_sim_time: true``), as every node of a
    sim-mode run does whatever the parameter file says."""
    if not node.get_parameter("use_sim_time").value:
        node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])


def follow_run_end(node: Node) -> None:
    """With ``exit_when_done``: the node exits (``node.finished``) once the plant's status
    (``plant/status``) says the run is over, and says so."""
    import json

    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from .. import topics

    node.finished = False
    if not node.get_parameter("exit_when_done").value:
        return

    def on_status(msg: String) -> None:
        try:
            done = bool(json.loads(msg.data).get("done"))
        except (ValueError, AttributeError):
            return
        if not done or node.finished:
            return
        why = not_the_plant(node)
        if why:  # a stranger's "done" does not end this run
            node.get_logger().warn(f"ignoring a status that says the run is over: {why}",
                                   throttle_duration_sec=5.0)
            return
        node.get_logger().info("the run is over (the plant says so); exiting "
                               "(exit_when_done)")
        node.finished = True

    node.create_subscription(String, topics.PLANT_STATUS, on_status, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
