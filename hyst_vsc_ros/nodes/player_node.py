"""The ``player`` node: publishers for a log's topics and the timed playback loop.

The command line (``ros2 run hyst_vsc_ros player LOG ...``, ``hyst-vsc play LOG ...``) is
:mod:`hyst_vsc_ros.commands.play`.  The node (name ``player``) creates one publisher per
topic, of the recorded type, and publishes the recorded CDR bytes as they are (rclpy's
``Publisher.publish`` accepts ``bytes``; nothing is deserialized).

Timing: message k is due at ``wall_0 + (log_time_k - origin) / rate``
(:func:`hyst_vsc_ros.io.playback.paced`, no ROS); ``fast`` sends batches of
:data:`FAST_BATCH` with a pause of :data:`FAST_PAUSE_S` between them, because an unpaced
burst overflows the receiving transport.  QoS: reliability and durability as recorded
(the channel's ``offered_qos_profiles``), KEEP_LAST at least as deep as the topic's
message count in the log (and the recorded depth, and :data:`PLAYER_DEPTH`), so the
writer never drops a message a reliable reader has not acknowledged;
:meth:`Player.wait_acked` names each topic not acknowledged in time.  ``~/resume``
(``--start-paused``) says on stderr that it resumed, and whether the middleware dropped
the reply.  Why each of these is needed, measured: docs/user-guide.md ("How the player
delivers every message").
"""

from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from mcap.reader import make_reader
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..io.bag import BagError, BagReader
from ..io.bag.qos import QosProfile, qos_profiles_from_yaml
from ..io.playback import paced
from .acks import AckWait
from .messages import PARAMETER_EVENTS, ROSOUT, message_class

__all__ = ["ACK_NOTE_S", "FAST_BATCH", "FAST_PAUSE_S", "PLAYER_DEPTH", "Player",
           "PlayerOptions", "publisher_qos", "recorded_qos"]

#: Minimum KEEP_LAST depth of the player's publishers.
PLAYER_DEPTH = 1000
#: ``fast``: messages published back to back before a pause of :data:`FAST_PAUSE_S`.
FAST_BATCH = 64
#: ``fast``: the pause after each batch, for the receiving transport to drain [s].
FAST_PAUSE_S = 0.001
#: The start of the warning rclpy gives when the middleware drops a service's reply.
LOST_REPLY = "failed to send response"
#: Seconds of waiting for acknowledgements after which the player says it waits.
ACK_NOTE_S = 1.0
#: Topics skipped unless asked for.
ROS_TOPICS: tuple[str, ...] = (ROSOUT, PARAMETER_EVENTS)


@dataclass
class PlayerOptions:
    """See :func:`hyst_vsc_ros.commands.play.build_parser`."""

    log: Path
    rate: float = 1.0
    start_offset: float = 0.0
    topics: list[str] | None = None
    loop: bool = False
    fast: bool = False
    include_ros_topics: bool = False
    delay: float = 0.5
    wait_for_subscribers: float = 0.0
    ack_timeout: float = 5.0
    start_paused: bool = False


def _log_time(item: Any) -> int:
    return item.log_time_ns


def recorded_qos(reader: BagReader) -> dict[str, QosProfile]:
    """The first offered QoS profile of each topic, from the MCAP summaries.

    A file without a usable summary (a recovered one) contributes nothing; its topics
    get the default profile of the player.
    """
    out: dict[str, QosProfile] = {}
    for path in reader.files:
        try:
            with path.open("rb") as f:
                summary = make_reader(f).get_summary()
            channels = summary.channels.values() if summary is not None else ()
            for channel in channels:
                profiles = qos_profiles_from_yaml(channel.metadata.get("offered_qos_profiles", ""))
                if profiles and channel.topic not in out:
                    out[channel.topic] = profiles[0]
        except Exception:  # no summary, damaged: the defaults apply (documented)
            continue
    return out


def publisher_qos(recorded: QosProfile | None, count: int = 0) -> QoSProfile:
    """The player's QoS for a topic recorded with ``recorded``, ``count`` messages (QoS)."""
    reliability = ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    depth = max(PLAYER_DEPTH, count)
    if recorded is not None:
        if recorded.reliability == "best_effort":
            reliability = ReliabilityPolicy.BEST_EFFORT
        if recorded.durability == "transient_local":
            durability = DurabilityPolicy.TRANSIENT_LOCAL
        if recorded.history == "keep_last":
            depth = max(depth, recorded.depth)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


class Player(Node):
    """Publishers for a log's topics and the timed playback loop.

    Parameters
    ----------
    reader : BagReader
        The opened log.
    options : PlayerOptions
        What to play and how.

    Raises
    ------
    BagError
        A requested topic is not in the log, or a type has no Python message class.
    """

    def __init__(self, reader: BagReader, options: PlayerOptions) -> None:
        super().__init__("player")
        self.reader = reader
        self.options = options
        present = reader.topics()
        if options.topics is not None:
            missing = [t for t in options.topics if t not in present]
            if missing:
                raise BagError(f"topic(s) {', '.join(missing)} not in {reader.path}; topics "
                               f"present: {', '.join(sorted(present)) or 'none'}")
            selected = list(dict.fromkeys(options.topics))
        else:
            selected = [t for t in present
                        if options.include_ros_topics or t not in ROS_TOPICS]
        qos = recorded_qos(reader)
        self.publishers_by_topic: dict[str, Any] = {}
        for topic in selected:
            msgtype = present[topic].msgtype
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as err:
                raise BagError(f"{reader.path}: cannot publish {topic}: no Python message "
                               f"class for {msgtype} ({err})") from None
            self.publishers_by_topic[topic] = self.create_publisher(
                cls, topic, publisher_qos(qos.get(topic), present[topic].count))
        self.published = 0
        self.published_by_topic: dict[str, int] = dict.fromkeys(self.publishers_by_topic, 0)

    @property
    def topics(self) -> list[str]:
        return list(self.publishers_by_topic)

    def wait_for_subscribers(self, timeout: float) -> bool:
        """Wait until every publisher has a subscriber; False after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while any(p.get_subscription_count() == 0 for p in self.publishers_by_topic.values()):
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.02)
        return True

    def play_once(self, clock: Callable[[], int] = time.perf_counter_ns,
                  sleep: Callable[[float], object] = time.sleep) -> int:
        """Publish the selection once with the recorded timing; returns the count.

        ``clock`` [ns] and ``sleep`` [s] are the schedule's (:func:`..io.playback.paced`).
        """
        start = self.reader.start_ns
        if start is None or not self.publishers_by_topic:
            return 0
        origin = start + round(self.options.start_offset * 1e9)
        pubs = self.publishers_by_topic
        per_topic = self.published_by_topic
        count = 0
        items = self.reader.messages(list(pubs), start_ns=origin, raw=True)
        for item in paced(items, _log_time, origin, self.options.rate,
                          fast=self.options.fast, batch=FAST_BATCH, pause_s=FAST_PAUSE_S,
                          clock=clock, sleep=sleep):
            pubs[item.topic].publish(bytes(item.message))
            per_topic[item.topic] += 1
            count += 1
        self.published += count
        return count

    def wait_for_resume(self) -> bool:
        """Serve ``~/resume`` (std_srvs/srv/Trigger) until it is called (docs/user-guide.md).

        Returns
        -------
        bool
            True if the reply reached the middleware, False if it was dropped (the
            middleware's "failed to send response" warning): the playback goes on, and
            both cases are said on stderr, so the resume never depends on the reply.
        """
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        resumed = False

        def on_resume(request: Any, response: Any) -> Any:
            nonlocal resumed
            resumed = True
            response.success = True
            response.message = f"playing {len(self.publishers_by_topic)} topics"
            return response

        self.create_service(Trigger, "~/resume", on_resume)
        name = self.resolve_service_name("~/resume")  # the name a caller uses
        print(f"player: paused; call {name} (std_srvs/srv/Trigger) to play",
              file=sys.stderr, flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.filterwarnings("always", message=LOST_REPLY, category=RuntimeWarning)
                while not resumed and rclpy.ok():
                    executor.spin_once(timeout_sec=0.1)
        finally:
            executor.remove_node(self)
            executor.shutdown()
        lost = False
        for w in caught:
            if issubclass(w.category, RuntimeWarning) and LOST_REPLY in str(w.message):
                lost = True
            else:  # not ours: shown as it would have been
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        if resumed:
            print(f"player: resumed by a call of {name}", file=sys.stderr,
                  flush=True)
        if lost:
            print(f"player: warning: the reply to the call of {name} could not "
                  f"be sent (the middleware had not matched the caller's reply reader yet); "
                  f"playing anyway, the caller gets no answer", file=sys.stderr, flush=True)
        return not lost

    def wait_acked(self, timeout: float) -> list[str]:
        """Wait (at most ``timeout`` s in all) until reliable subscribers acknowledged all.

        The writers are asked on a timer of this node's executor (:class:`.acks.AckWait`),
        never in one blocking call, so a Ctrl-C ends the wait at once; past
        :data:`ACK_NOTE_S` the wait is said on stderr.

        Returns
        -------
        list of str
            One line per topic that was not acknowledged in time: its resolved name, the
            messages published on it and its subscriber count.  Empty: every reliable
            subscriber has every message.
        """
        from rclpy.executors import SingleThreadedExecutor

        unacked: list[tuple[Any, str]] | None = None

        def done(pending: list[tuple[Any, str]]) -> None:
            nonlocal unacked
            unacked = pending

        start = time.monotonic()
        noted = False
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        acks = None
        try:
            acks = AckWait(self, ((pub, topic) for topic, pub in
                                  self.publishers_by_topic.items()), timeout, done)
            while unacked is None:
                executor.spin_once(timeout_sec=0.05)
                if not noted and unacked is None and time.monotonic() - start > ACK_NOTE_S:
                    noted = True
                    print(f"player: waiting up to {timeout:g} s (--ack-timeout) for the "
                          f"subscribers to acknowledge every message", file=sys.stderr,
                          flush=True)
        except KeyboardInterrupt:  # Ctrl-C: what may not have been delivered, then out
            if acks is not None and acks.pending:
                print("player: stopped before every subscriber acknowledged "
                      + ", ".join(pub.topic_name for pub, _ in acks.pending),
                      file=sys.stderr, flush=True)
            raise
        finally:
            executor.remove_node(self)
            executor.shutdown()
        return [f"{pub.topic_name} ({self.published_by_topic[topic]} published, "
                f"{pub.get_subscription_count()} subscriber(s))" for pub, topic in unacked]

    def unheard(self) -> list[str]:
        """Resolved names of the topics that had messages but no subscriber now."""
        return [pub.topic_name for topic, pub in self.publishers_by_topic.items()
                if self.published_by_topic[topic] and pub.get_subscription_count() == 0]
