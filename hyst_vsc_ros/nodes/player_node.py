"""``player``: republish a log with its recorded timing, like ``ros2 bag play``.

Usage::

    ros2 run hyst_vsc_ros player LOG [--rate R] [--start-offset S] [--topics T ...]
                                     [--loop] [--fast] [--ros-args ...]
    hyst-vsc play LOG [...]

LOG is a bag directory or ``.mcap`` file (a ROS run from the recorder, an offline run
from ``hyst-vsc simulate``, or any ROS 2 MCAP bag).  The node (name ``player``) creates
one publisher per topic, of the recorded type, and publishes the recorded CDR bytes as
they are (rclpy's ``Publisher.publish`` accepts ``bytes``; nothing is deserialized).

Timing.  Message k is published at ``wall_0 + (log_time_k - origin) / rate``, with
``origin`` = the log's first log time + ``--start-offset`` and ``wall_0`` the start of
the playback; messages before ``origin`` are skipped.  ``--fast`` ignores the timing
(as fast as possible); ``--loop`` starts again at the end.  Log time is the recorder's
receive time (ROS runs) or the simulated time (offline runs), so an offline log plays
in simulated real time.

Topics.  All of the log's topics except ``/rosout`` and ``/parameter_events``
(``--include-ros-topics`` adds them); ``--topics`` names exactly the ones to play.
Names are the recorded (absolute) ones; ``--ros-args -r /v:=/other`` remaps them.

QoS.  Reliability and durability as recorded (the channel's ``offered_qos_profiles``),
KEEP_LAST with depth max(recorded, :data:`PLAYER_DEPTH`), so ``--fast`` does not
overwrite messages a reliable subscriber has not acknowledged yet.  Before the first
message the player waits ``--delay`` seconds (discovery: messages published before a
subscriber has matched are lost for it), and with ``--wait-for-subscribers SEC`` until
every publisher has a subscriber (at most SEC seconds) and then ``--delay``.  With
``--start-paused`` it waits instead until its ``~/resume`` service
(``/player/resume``, std_srvs/srv/Trigger) is called, like ``ros2 bag play
--start-paused``: a subscriber that has seen the player's publishers on its own side
(``Subscription.get_publisher_count()``) can then start the playback knowing that no
message will be dropped for want of discovery.  At the end
it waits until every reliable message is acknowledged (at most ``--ack-timeout``, 5 s):
Fast DDS acknowledges, and resends what a reader lost (``--fast`` bursts overflow the
transport when the reader is busy), only on its heartbeat, every 3 s by default, so an
early exit would lose those messages.  Then it exits 0; Ctrl-C or SIGTERM also exit 0.
Exit code 2: bad options or an unreadable log.
"""

from __future__ import annotations

import argparse
import itertools
import math
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from mcap.reader import make_reader
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ..argtypes import CommandParser, non_negative_float, positive_float
from ..io.bag_reader import BagError, BagReader, open_bag
from ..io.qos import QosProfile, qos_profiles_from_yaml
from .recorder_node import PARAMETER_EVENTS, ROSOUT, message_class

__all__ = ["PLAYER_DEPTH", "Player", "PlayerOptions", "build_parser", "main", "recorded_qos"]

#: Minimum KEEP_LAST depth of the player's publishers.
PLAYER_DEPTH = 1000
#: Topics skipped unless asked for.
ROS_TOPICS: tuple[str, ...] = (ROSOUT, PARAMETER_EVENTS)


@dataclass
class PlayerOptions:
    """See :func:`build_parser`."""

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


def build_parser() -> argparse.ArgumentParser:
    """Options of ``player`` / ``hyst-vsc play`` (ROS arguments are removed first)."""
    ap = CommandParser(prog="hyst-vsc play", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", type=Path, help="bag directory or .mcap file")
    ap.add_argument("--rate", "-r", type=positive_float, default=1.0,
                    help="playback speed factor (2: twice as fast; default 1)")
    ap.add_argument("--start-offset", type=non_negative_float, default=0.0, metavar="S",
                    help="start S seconds into the log (default 0)")
    ap.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                    help="play only these topics (recorded names)")
    ap.add_argument("--loop", "-l", action="store_true", help="play again at the end")
    ap.add_argument("--fast", action="store_true",
                    help="ignore the recorded timing: publish as fast as possible")
    ap.add_argument("--include-ros-topics", action="store_true",
                    help=f"also play {' and '.join(ROS_TOPICS)} (skipped by default)")
    ap.add_argument("--delay", type=non_negative_float, default=0.5, metavar="S",
                    help="seconds to wait before the first message, for discovery "
                         "(default 0.5)")
    ap.add_argument("--wait-for-subscribers", type=non_negative_float, default=0.0,
                    metavar="S", help="first wait (at most S seconds) until every "
                                      "publisher has a subscriber (default 0: do not wait)")
    ap.add_argument("--start-paused", action="store_true",
                    help="wait for a call of the ~/resume service (std_srvs/srv/Trigger) "
                         "before playing, like ros2 bag play --start-paused")
    ap.add_argument("--ack-timeout", type=non_negative_float, default=5.0, metavar="S",
                    help="at the end, wait at most S seconds until reliable subscribers "
                         "acknowledged every message (default 5; Fast DDS acknowledges on "
                         "its 3 s heartbeat, and lost samples are resent only then)")
    return ap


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


def publisher_qos(recorded: QosProfile | None) -> QoSProfile:
    """The player's QoS for a topic recorded with ``recorded`` (module docstring)."""
    reliability = ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    depth = PLAYER_DEPTH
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
                cls, topic, publisher_qos(qos.get(topic)))
        self.published = 0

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

    def play_once(self) -> int:
        """Publish the selection once with the recorded timing; returns the count."""
        start = self.reader.start_ns
        if start is None or not self.publishers_by_topic:
            return 0
        origin = start + round(self.options.start_offset * 1e9)
        rate = self.options.rate
        fast = self.options.fast
        pubs = self.publishers_by_topic
        clock = time.perf_counter_ns
        sleep = time.sleep
        count = 0
        items = self.reader.messages(list(pubs), start_ns=origin, raw=True)
        first = next(items, None)  # opening the file and the first chunk takes a few ms
        if first is None:
            return 0
        wall0 = clock()
        for item in itertools.chain((first,), items):
            if not fast:
                delay_ns = wall0 + (item.log_time_ns - origin) / rate - clock()
                if delay_ns > 0:
                    sleep(delay_ns * 1e-9)
            pubs[item.topic].publish(bytes(item.message))
            count += 1
        self.published += count
        return count

    def wait_for_resume(self) -> None:
        """Serve ``~/resume`` (std_srvs/srv/Trigger) until it is called."""
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        resumed = False

        def on_resume(request: Any, response: Any) -> Any:
            nonlocal resumed
            resumed = True
            response.success = True
            response.message = f"playing {len(self.publishers_by_topic)} topics"
            return response

        service = self.create_service(Trigger, "~/resume", on_resume)
        print(f"player: paused; call {service.srv_name} (std_srvs/srv/Trigger) to play",
              file=sys.stderr, flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        try:
            while not resumed and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.remove_node(self)
            executor.shutdown()

    def wait_acked(self, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until reliable subscribers acknowledged everything."""
        deadline = time.monotonic() + timeout
        for pub in self.publishers_by_topic.values():
            left = max(0.0, deadline - time.monotonic())
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(args: Sequence[str] | None = None) -> int:
    """``player LOG [options] [--ros-args ...]``; exit code 0 at the end or on Ctrl-C."""
    argv = list(sys.argv[1:] if args is None else args)
    ns = build_parser().parse_args(remove_ros_args(argv))
    options = PlayerOptions(
        log=ns.log, rate=ns.rate, start_offset=ns.start_offset, topics=ns.topics,
        loop=ns.loop, fast=ns.fast, include_ros_topics=ns.include_ros_topics,
        delay=ns.delay, wait_for_subscribers=ns.wait_for_subscribers,
        ack_timeout=ns.ack_timeout, start_paused=ns.start_paused)
    try:
        reader = open_bag(options.log)
    except BagError as err:
        print(f"player: error: {err}", file=sys.stderr)
        return 2
    for note in reader.notes:
        print(f"player: warning: {note}", file=sys.stderr)
    duration = ((reader.end_ns or 0) - (reader.start_ns or 0)) * 1e-9
    if reader.start_ns is not None and options.start_offset > duration:
        print(f"player: error: --start-offset {options.start_offset:g} s is beyond the end "
              f"of {options.log} ({duration:.3f} s long)", file=sys.stderr)
        return 2
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, _raise_interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    player: Player | None = None
    code = 0
    started = time.monotonic()
    played = math.nan
    loops = 0
    try:
        player = Player(reader, options)
        print(f"player: playing {', '.join(player.topics) or 'nothing'} from {options.log} "
              f"({duration:.3f} s, rate {options.rate:g}{', fast' if options.fast else ''}"
              f"{', loop' if options.loop else ''})", file=sys.stderr, flush=True)
        if options.wait_for_subscribers > 0 and not player.wait_for_subscribers(
                options.wait_for_subscribers):
            print(f"player: warning: not every topic has a subscriber after "
                  f"{options.wait_for_subscribers:g} s; playing anyway", file=sys.stderr)
        if options.start_paused:
            player.wait_for_resume()
        else:
            time.sleep(options.delay)
        started = time.monotonic()
        while True:
            player.play_once()
            loops += 1
            if not options.loop:
                break
        played = time.monotonic() - started
        player.wait_acked(options.ack_timeout)
    except BagError as err:
        print(f"player: error: {err}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        pass
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if player is not None:
            acked = ""
            if math.isnan(played):  # interrupted while playing
                played = time.monotonic() - started
            else:
                acked = f"; acknowledged after {time.monotonic() - started - played:.3f} s"
            print(f"player: published {player.published} messages in {played:.3f} s "
                  f"({loops} complete pass{'es' if loops != 1 else ''}{acked})",
                  file=sys.stderr, flush=True)
            player.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
