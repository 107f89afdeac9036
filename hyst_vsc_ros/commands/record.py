"""``hyst-vsc record OUT_DIR`` / ``ros2 run hyst_vsc_ros recorder OUT_DIR``: the recorder.

Usage::

    ros2 run hyst_vsc_ros recorder OUT_DIR [--topics T ...] [--overwrite] [--ros-args ...]
    hyst-vsc record OUT_DIR [...]

Runs :class:`hyst_vsc_ros.nodes.recorder_node.RecorderNode` (what it records, the bag
layout, readiness) until SIGINT or SIGTERM, which finish the file.  Exit code 0, 2 on
bad options (a ``--topics`` name or ROS argument that is not valid: one line, nothing
written), an output that cannot be created, or a second system on the run topics before
the recording is ready (the bag it had begun is removed).
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ..argtypes import CommandParser, non_negative_float, positive_float, positive_int
from ..experiment import ConfigError
from ..io.bag import BagError
from ..io.bag_directory import check_replaceable
from ..nodes.recorder_node import DEFAULT_CHUNK_SIZE, RecorderNode, RecorderOptions
from ..nodes.ros_args import check_ros_args
from ..nodes.spin import make_executor

__all__ = ["build_parser", "main"]

_DRAIN_S = 5.0


def build_parser() -> argparse.ArgumentParser:
    """Options of ``recorder`` / ``hyst-vsc record`` (ROS arguments are removed first)."""
    ap = CommandParser(
        prog="hyst-vsc record", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path, help="bag directory to create (rosbag2 layout)")
    ap.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                    help="record only these topics (relative names are resolved in the "
                         "node's namespace); default: the run topics, /parameter_events, "
                         "/rosout")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace an existing bag directory at OUT")
    ap.add_argument("--chunk-size", type=positive_int, default=DEFAULT_CHUNK_SIZE,
                    help=f"uncompressed bytes per MCAP chunk (default {DEFAULT_CHUNK_SIZE})")
    ap.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd",
                    help="chunk compression (default zstd)")
    ap.add_argument("--flush-period", type=positive_float, default=0.5,
                    help="close the open chunk after this many seconds (bounds the loss on "
                         "SIGKILL at low rates; default 0.5)")
    ap.add_argument("--config-timeout", type=non_negative_float, default=10.0,
                    help="seconds to wait for plant, actuator and controller to answer "
                         "before the configuration record is written without them "
                         "(default 10)")
    ap.add_argument("--progress-period", type=non_negative_float, default=5.0,
                    help="seconds between progress lines on stderr (0: none; default 5)")
    return ap



def _check_topics(names: list[str] | None) -> None:
    """Every ``--topics`` name is a valid ROS topic name (BagError otherwise)."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    for name in names or []:
        try:
            validate_topic_name(name)
        except InvalidTopicNameException as err:
            first = str(err).strip().splitlines()[0]
            raise BagError(f"--topics {name!r}: not a valid ROS topic name ({first})") from None


def _spin(node: RecorderNode, executor: Executor, stop: threading.Event) -> None:
    while not stop.is_set() and rclpy.ok() and not node.exit_code and not node.finished:
        executor.spin_once(timeout_sec=0.1)
    # drain what is already queued (the run's nodes stopped before the recorder)
    deadline = time.monotonic() + _DRAIN_S
    while rclpy.ok() and time.monotonic() < deadline:
        before = node.bag.message_count
        executor.spin_once(timeout_sec=0.02)
        if node.bag.message_count == before:
            break


def main(args: list[str] | None = None) -> int:
    """``recorder OUT_DIR [options] [--ros-args ...]``; exit code 0, 2 on bad options."""
    argv = list(sys.argv[1:] if args is None else args)
    parser = build_parser()
    try:
        check_ros_args(argv)
        ns = parser.parse_args(remove_ros_args(argv))
        _check_topics(ns.topics)
        check_replaceable(ns.out.resolve(), overwrite=ns.overwrite)
    except (ConfigError, BagError, RCLError) as err:
        print(f"recorder: error: {err}", file=sys.stderr)
        return 2
    except FileExistsError as err:
        print(f"recorder: error: {err} (--overwrite replaces a bag directory)",
              file=sys.stderr)
        return 2
    options = RecorderOptions(
        out=ns.out, topics=ns.topics, overwrite=ns.overwrite, chunk_size=ns.chunk_size,
        compression=ns.compression, flush_period=ns.flush_period,
        config_timeout=ns.config_timeout, progress_period=ns.progress_period)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: RecorderNode | None = None
    executor = make_executor()
    code = 0
    try:
        try:
            node = RecorderNode(options)
        except FileExistsError as err:
            print(f"recorder: error: {err} (--overwrite replaces a bag directory)",
                  file=sys.stderr)
            return 2
        except (BagError, OSError) as err:
            print(f"recorder: error: {err}", file=sys.stderr)
            return 2
        executor.add_node(node)
        print(f"recorder: recording {', '.join(node._channels) or 'nothing yet'}"
              f"{' (+ ' + ', '.join(node._pending) + ' when they appear)' if node._pending else ''}"
              f" to {node.bag.path}", file=sys.stderr, flush=True)
        _spin(node, executor, stop)
        code = node.exit_code
    except KeyboardInterrupt:
        pass
    finally:
        if node is not None and node.exit_code:  # refused: nothing of it is kept
            node.bag.close()
            shutil.rmtree(node.bag.path, ignore_errors=True)
            executor.shutdown()
            node.destroy_node()
        elif node is not None:
            try:
                node.finish()
            finally:
                print(node.progress_line().replace("recorder:", "recorder: wrote", 1)
                      + f" to {node.bag.path}", file=sys.stderr, flush=True)
                executor.shutdown()
                node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
