"""``player``: republish a log with its recorded timing, like ``ros2 bag play``.

Usage::

    ros2 run hyst_vsc_ros player LOG [--rate R] [--start-offset S] [--topics T ...]
                                     [--loop] [--fast] [--ros-args ...]
    hyst-vsc play LOG [...]

LOG is a bag directory or ``.mcap`` file (a ROS run from the recorder, an offline run
from ``hyst-vsc simulate``, or any ROS 2 MCAP bag).  The node
(:class:`hyst_vsc_ros.nodes.player_node.Player`, name ``player``) publishes the recorded
CDR bytes on one publisher per topic, with the recorded reliability and durability.
Message k goes out at ``wall_0 + (log_time_k - origin) / rate``, ``origin`` = the first
log time + ``--start-offset``; ``--fast`` ignores the timing, ``--loop`` starts again at
the end.  All topics but ``/rosout`` and ``/parameter_events`` (``--include-ros-topics``
adds them; ``--topics`` names exactly the ones to play; ``--ros-args -r`` remaps them).
Before the first message it waits ``--delay`` seconds (with ``--wait-for-subscribers``
first for a subscriber on every topic), or with ``--start-paused`` until ``~/resume``
(std_srvs/srv/Trigger) is called.  At the end it waits at most ``--ack-timeout`` seconds
until every reliable subscriber acknowledged every message.

Exit codes: 0 every message acknowledged (or Ctrl-C / SIGTERM); 2 bad options or an
unreadable log; 3 some topic not acknowledged within ``--ack-timeout`` (named on
stderr).  In full: docs/user-guide.md ("play").
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ..argtypes import CommandParser, non_negative_float, positive_float
from ..io.bag import BagError, open_bag
from ..nodes.player_node import ROS_TOPICS, Player, PlayerOptions

__all__ = ["EXIT_NOT_ACKNOWLEDGED", "build_parser", "main"]

#: Exit code when a topic's reliable subscribers did not acknowledge every message.
EXIT_NOT_ACKNOWLEDGED = 3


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
                         "its 3 s heartbeat, and lost samples are resent only then); exit "
                         "code 3 names the topics that were not acknowledged")
    return ap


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
    played = acked = math.nan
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
        late = player.wait_acked(options.ack_timeout)
        acked = time.monotonic() - started - played
        if late:
            print(f"player: error: not acknowledged within --ack-timeout "
                  f"{options.ack_timeout:g} s, so possibly not delivered: {'; '.join(late)}",
                  file=sys.stderr)
            code = EXIT_NOT_ACKNOWLEDGED
        for topic in player.unheard():
            print(f"player: warning: {topic} has no subscriber: its messages reached nobody",
                  file=sys.stderr)
    except BagError as err:
        print(f"player: error: {err}", file=sys.stderr)
        code = 2
    except KeyboardInterrupt:
        pass
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if player is not None:
            ack_note = ""
            if math.isnan(played):  # interrupted while playing
                played = time.monotonic() - started
            elif math.isnan(acked):  # interrupted while waiting for the acknowledgements
                ack_note = "; stopped while waiting for the acknowledgements"
            else:
                ack_note = f"; {'not all ' if code else ''}acknowledged after {acked:.3f} s"
            print(f"player: published {player.published} messages in {played:.3f} s "
                  f"({loops} complete pass{'es' if loops != 1 else ''}{ack_note})",
                  file=sys.stderr, flush=True)
            player.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
