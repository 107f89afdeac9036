"""``recorder``: record a run's topics into a ROS 2 bag (MCAP), like ``ros2 bag record``.

Usage::

    ros2 run hyst_vsc_ros recorder OUT_DIR [--topics T ...] [--overwrite] [--ros-args ...]
    hyst-vsc record OUT_DIR [...]

It subscribes raw (CDR bytes written as they arrive) to the run topics of
:data:`hyst_vsc_ros.topics.TYPES` in its namespace, ``/parameter_events`` and ``/rosout``
(``--topics`` replaces the list), and writes the run-log layout of
:mod:`hyst_vsc_ros.io.runlog`: the ``hyst_vsc_ros.config`` record from the nodes'
parameters (:mod:`.run_parameters`), and at the end the ``hyst_vsc_ros.run_end`` record
(:data:`RUN_END_RECORD`) from what ``hyst-vsc bringup`` publishes on ``~/run_end``.  It
says when it is ready on ``~/status`` (a plant with ``wait_for_recorder: true`` waits for
it).  SIGINT / SIGTERM finish the file; chunks are also closed every ``--flush-period``
seconds, so a SIGKILL loses little and :func:`hyst_vsc_ros.io.bag.open_bag` recovers the
rest.  Exit code 0; 2 on bad options (one line, nothing written), an output that cannot be
created, or a second system on the run topics before it is ready (:mod:`.graph_guard`;
the bag it had begun is removed).  Time stamps, QoS, readiness and the run-end record:
docs/log-format.md ("The recorder").
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype
from std_msgs.msg import String

from .. import topics
from ..argtypes import CommandParser, non_negative_float, positive_float, positive_int
from ..experiment import ConfigError
from ..io.bag import BagError, BagWriter
from ..io.bag.directory import check_replaceable
from ..io.bag.qos import QosProfile, as_qos_profile
from ..io.runlog import CONFIG_RECORD, LIBRARY, RUN_END_RECORD
from .exciter_node import EXCITATION_TOPIC
from .graph_guard import strangers
from .messages import PARAMETER_EVENTS, ROSOUT, STAMP_TYPES, header_stamp_ns, message_class
from .ros_args import check_ros_args
from .run_parameters import RUN_NODES, RunParameters, run_config
from .spin import ignore_late_signals, make_executor, stop_on_signals
from .start_gate import not_published_by, not_the_plant
from .timing import degraded

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "RUN_END_SENDER",
    "RUN_END_TOPIC",
    "STATUS_TOPIC",
    "RecorderNode",
    "RecorderOptions",
    "build_parser",
    "main",
]

#: Uncompressed bytes per MCAP chunk: ~0.12 s of a run at its default rates.
DEFAULT_CHUNK_SIZE = 64 * 1024
#: The recorder's status (std_msgs/String, JSON, TRANSIENT_LOCAL depth 1), node-private.
STATUS_TOPIC = "~/status"
#: How the run ended, published by ``hyst-vsc bringup`` (std_msgs/String, JSON).
RUN_END_TOPIC = "~/run_end"
#: The node of ``hyst-vsc bringup`` that sends it (in the recorder's namespace): a report
#: is believed only while that node alone publishes :data:`RUN_END_TOPIC`.
RUN_END_SENDER = "bringup_watcher"
#: Run topic -> the node expected to publish it (a second publisher is refused).
_OWNERS = {topics.JOINT_STATES: "plant", topics.V: "controller", topics.U: "actuator",
           topics.ACTUATOR_STATE: "actuator", topics.CONTROLLER_DIAGNOSTICS: "controller",
           topics.PLANT_DIAGNOSTICS: "plant", topics.CLOCK: "plant"}
_ROS_TYPES = {
    PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
    ROSOUT: "rcl_interfaces/msg/Log",
}
_GRAPH_PERIOD_S = 0.25
_DRAIN_S = 5.0  # seconds the process drains what is queued after the spin


# ---------------------------------------------------------------------- options
@dataclass
class RecorderOptions:
    """What to record and how (the command-line options, see :func:`build_parser`)."""

    out: Path
    topics: list[str] | None = None
    overwrite: bool = False
    chunk_size: int = DEFAULT_CHUNK_SIZE
    compression: str = "zstd"
    flush_period: float = 0.5
    config_timeout: float = 10.0
    progress_period: float = 5.0


# ---------------------------------------------------------------------- the node
@dataclass
class _Channel:
    """One recorded topic."""

    name: str
    msgtype: str | None
    qos: QoSProfile
    has_header: bool = False
    subscription: Any = None
    added: bool = False
    last_ns: int = -1
    matched: bool = False


def _reliable(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE
              ) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


class RecorderNode(Node):
    """Subscribe raw to the run's topics and write them to a bag (module docstring).

    Parameters
    ----------
    options : RecorderOptions
        Output and behaviour.

    Raises
    ------
    FileExistsError, BagError
        The bag cannot be created.
    """

    def __init__(self, options: RecorderOptions, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to :class:`rclpy.node.Node` (namespace, context)."""
        super().__init__("recorder", **node_kwargs)
        self.options = options
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._start_ns = time.time_ns()
        self._started = time.monotonic()
        self._clock = self.get_clock()
        self._use_sim_time = bool(self.get_parameter("use_sim_time").value)
        self.bag = BagWriter(options.out, overwrite=options.overwrite, library=LIBRARY,
                             chunk_size=options.chunk_size, compression=options.compression)
        self._closing = False
        self._channels: dict[str, _Channel] = {}
        self._pending: dict[str, _Channel] = {}  # type unknown until a publisher appears
        self._flushed_count = 0
        self._last_flush = time.monotonic()
        self._last_progress = time.monotonic()
        self._config_written: dict[str, dict[str, Any]] | None = None
        self._noted_starting: set[str] = set()  # nodes waited for past config_timeout
        self._revision = 0
        self._all_matched = False
        self._all_flowing = False
        self._status_dirty = True
        self._status_pub = self.create_publisher(
            String, STATUS_TOPIC, _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL))
        self.errors: list[str] = []
        self.exit_code = 0
        self.finished = False  # the run is over: finish the bag and exit
        self.run_end: dict[str, Any] | None = None
        self.plant_status: dict[str, Any] = {}
        self.excitation: dict[str, Any] | None = None
        latched = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, RUN_END_TOPIC, self._on_run_end, latched)
        self.create_subscription(String, topics.PLANT_STATUS, self._on_plant_status, latched)
        self.create_subscription(String, EXCITATION_TOPIC, self._on_excitation, latched)
        for name in self._topic_list(options.topics):
            self._subscribe_or_defer(name)
        self._remote = RunParameters(self, RUN_NODES)
        # wall periods (steady clock): with use_sim_time the node clock is /clock, which
        # stands at 0 until the loop starts -- and the loop waits for this node's "ready"
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._graph_timer = self.create_timer(_GRAPH_PERIOD_S, self._on_graph_timer,
                                              clock=steady)
        self._flush_timer = self.create_timer(min(options.flush_period, 1.0),
                                              self._on_flush_timer, clock=steady)
        self._graph_poll()

    # ---------------------------------------------------------------- topics
    def _topic_list(self, requested: Sequence[str] | None) -> list[str]:
        if requested is None:
            names = [self.resolve_topic_name(t) for t in topics.TYPES]
            return [*names, PARAMETER_EVENTS, ROSOUT]
        out: list[str] = []
        for name in requested:
            full = self.resolve_topic_name(name)
            if full not in out:
                out.append(full)
        return out

    def _known_type(self, full: str) -> str | None:
        if full in _ROS_TYPES:
            return _ROS_TYPES[full]
        for rel, msgtype in topics.TYPES.items():
            if self.resolve_topic_name(rel) == full:
                return msgtype
        return None

    def _subscribe_or_defer(self, full: str) -> None:
        msgtype = self._known_type(full)
        if full == ROSOUT:
            qos = _reliable(1000, DurabilityPolicy.TRANSIENT_LOCAL)
        elif full == PARAMETER_EVENTS:
            qos = _reliable(1000)
        else:
            qos = _reliable(topics.DEPTH_RECORDER)
        channel = _Channel(full, msgtype, qos)
        if msgtype is None:
            self._pending[full] = channel
            return
        self._subscribe(channel)

    def _subscribe(self, channel: _Channel) -> None:
        msgtype = channel.msgtype
        assert msgtype is not None
        if msgtype not in self._typestore.fielddefs:
            self._error(f"cannot record {channel.name}: type {msgtype} is not known to the "
                        "ROS 2 Jazzy type store")
            return
        fields = self._typestore.fielddefs[msgtype][1]
        channel.has_header = bool(fields) and fields[0][1][0] == Nodetype.NAME and (
            fields[0][1][1] in STAMP_TYPES)
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError) as err:
            self._error(f"cannot record {channel.name}: no Python message class for "
                        f"{msgtype} ({err})")
            return
        channel.subscription = self.create_subscription(
            cls, channel.name, self._make_callback(channel), channel.qos, raw=True)
        self._channels[channel.name] = channel

    def _make_callback(self, channel: _Channel) -> Callable[[bytes], None]:
        write = self.bag.write
        now = self._now_ns
        name = channel.name
        header = channel.has_header

        def on_message(data: bytes) -> None:
            t = now()
            if t <= channel.last_ns:
                t = channel.last_ns + 1
            channel.last_ns = t
            if not channel.added:
                self._add_topic(channel)
            try:
                write(name, data, t, header_stamp_ns(data, t) if header else t)
            except BagError:
                if not self._closing:
                    raise

        return on_message

    def _now_ns(self) -> int:
        if self._use_sim_time:
            return self._clock.now().nanoseconds
        return time.time_ns()  # the node clock is the system clock without sim time

    def _add_topic(self, channel: _Channel) -> None:
        """Declare the topic in the bag with the QoS its publishers offer."""
        qos: Any = QosProfile(reliability="reliable", durability="volatile",
                              history="keep_last", depth=topics.DEPTH_CONTROL)
        try:
            infos = self.get_publishers_info_by_topic(channel.name)
        except Exception as err:  # graph query failed (shutting down): keep the default
            self.get_logger().debug(f"publishers of {channel.name}: {err}")
            infos = []
        if infos:
            qos = infos[0].qos_profile
        self.bag.add_topic(channel.name, channel.msgtype, as_qos_profile(qos))
        channel.added = True

    def _resolve_pending(self) -> None:
        if not self._pending:
            return
        found = dict(self.get_topic_names_and_types())
        for name in list(self._pending):
            types = found.get(name)
            if not types:
                continue
            channel = self._pending.pop(name)
            channel.msgtype = types[0]
            infos = self.get_publishers_info_by_topic(name)
            if infos:
                offered = infos[0].qos_profile
                channel.qos = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                                         depth=topics.DEPTH_RECORDER,
                                         reliability=offered.reliability,
                                         durability=offered.durability)
            self.get_logger().info(f"recording {name} ({channel.msgtype})")
            self._subscribe(channel)

    # ---------------------------------------------------------------- timers
    def _json_object(self, msg: String, what: str) -> dict[str, Any] | None:
        """The JSON object ``msg`` holds, or None (with a warning naming ``what``, if any)."""
        try:
            info = json.loads(msg.data)
        except ValueError:
            info = None
        if not isinstance(info, dict):
            if what:
                self.get_logger().warn(f"ignoring {what} that is not a JSON object: "
                                       f"{msg.data!r}")
            return None
        return info

    def _on_run_end(self, msg: String) -> None:
        info = self._json_object(msg, "a run-end report")
        why = not_published_by(self, RUN_END_TOPIC, RUN_END_SENDER) if info is not None else ""
        if why:  # a stranger's report does not go into the log's run-end record
            self.get_logger().warn(f"ignoring a run-end report: {why}",
                                   throttle_duration_sec=5.0)
        elif info is not None:
            self.run_end = info
            self._status_dirty = True
            self._publish_status()

    def _on_plant_status(self, msg: String) -> None:
        info = self._json_object(msg, "")
        why = not_the_plant(self) if info is not None else ""
        if why:  # a stranger's status neither ends the bag nor goes into its run-end record
            self.get_logger().warn(f"ignoring a plant status: {why}", throttle_duration_sec=5.0)
        elif info is not None:
            self.plant_status = info
            if info.get("done") and info.get("exit_when_done") and not self.finished:
                self.get_logger().info("the run is over (the plant says so); finishing the "
                                       "bag (the plant's exit_when_done)")
                self.finished = True

    def _on_excitation(self, msg: String) -> None:
        """The exciter's spec: the configuration's ``excitation`` (rewritten if written)."""
        spec = self._json_object(msg, "an excitation spec")
        if spec is not None and spec != self.excitation:
            self.excitation = spec
            if self._config_written is not None:
                self._write_config(self._remote.values())

    def _second_system(self) -> str:
        """Two publishers of one run topic it records ('' if none)."""
        for rel, owner in _OWNERS.items():
            found = strangers(self, rel, owner)
            if found:
                return found
        return ""

    def _on_graph_timer(self) -> None:
        if not self._all_matched and not self.exit_code:
            found = self._second_system()
            if found:
                self.get_logger().error(f"refusing to record: a second system: {found} "
                                        "(run each system in a namespace or a ROS_DOMAIN_ID "
                                        "of its own: docs/ros-guide.md)")
                self.exit_code = 2
                return
        self._graph_poll()
        self._resolve_pending()
        self._check_matched()
        now = time.monotonic()
        period = self.options.progress_period
        if period > 0 and now - self._last_progress >= period:
            self._last_progress = now
            print(self.progress_line(), file=sys.stderr, flush=True)

    def _check_matched(self) -> None:
        """Log when each subscription has first matched a publisher (reader side), and
        publish the status on ``~/status`` when it changes.

        A publisher's data reach the bag only from then on (VOLATILE), so these lines
        tell how much of the start of a run a late discovery cost.
        """
        changed = False
        for channel in self._channels.values():
            if channel.matched or channel.subscription is None:
                continue
            if channel.subscription.get_publisher_count() > 0:
                channel.matched = changed = True
                self.get_logger().info(f"{channel.name}: publisher matched after "
                                       f"{time.monotonic() - self._started:.2f} s")
        run = [c for c in self._channels.values() if c.name not in _ROS_TYPES]
        if run and not self._all_matched and all(c.matched for c in run):
            self._all_matched = True
            self.get_logger().info(f"ready: every run topic has a matched publisher "
                                   f"({time.monotonic() - self._started:.2f} s)")
        if not self._all_flowing and self._flowing(run):
            self._all_flowing = changed = True
            self.get_logger().info(f"flowing: every run topic delivers data "
                                   f"({time.monotonic() - self._started:.2f} s)")
        if changed or self._status_dirty:
            self._publish_status()

    def status(self) -> dict[str, Any]:
        """What ``~/status`` says: readiness, matched topics, configuration revision."""
        run = [c for c in self._channels.values() if c.name not in _ROS_TYPES]
        return {
            "ready": bool(run) and all(c.matched for c in run),
            "flowing": self._flowing(run),
            "matched": [c.name for c in self._channels.values() if c.matched],
            "unmatched": [c.name for c in self._channels.values() if not c.matched],
            "pending": list(self._pending),
            "config_revision": self._revision,
            "messages": self.bag.message_count,
            "bag": str(self.bag.path),
            "run_end": self.run_end is not None,
            "refused": bool(self.exit_code),
        }

    def _flowing(self, run: list[_Channel]) -> bool:
        """Every run topic has delivered a message, except ``joint_states`` (the plant
        publishes only once the loop starts) which needs a matched publisher.  A reader
        that matched a publisher does not mean the publisher has matched the reader yet
        (that can take another ~0.1 s); a received message does."""
        counts = self.bag.topic_counts()
        return bool(run) and all(
            c.matched and (c.name.endswith("/" + topics.JOINT_STATES)
                           or counts.get(c.name, 0) > 0) for c in run)

    def _publish_status(self) -> None:
        self._status_dirty = False
        self._status_pub.publish(String(data=json.dumps(self.status())))

    def _on_flush_timer(self) -> None:
        count = self.bag.message_count
        now = time.monotonic()
        if count != self._flushed_count and now - self._last_flush >= self.options.flush_period:
            self.bag.flush()
            self._flushed_count = self.bag.message_count
            self._last_flush = now

    def progress_line(self) -> str:
        """``recorder: N messages in T s (/topic n, ...)``."""
        counts = self.bag.topic_counts()
        per = ", ".join(f"{name} {counts.get(name, 0)}" for name in self._channels)
        elapsed = time.monotonic() - self._started
        return f"recorder: {self.bag.message_count} messages in {elapsed:.1f} s ({per})"

    # ---------------------------------------------------------------- parameters
    def _graph_poll(self) -> None:
        """Fetch the parameters of the run's nodes that (re)appeared; write the record."""
        self._remote.poll(time.monotonic())
        self._maybe_write_config(time.monotonic())

    def _maybe_write_config(self, now: float, final: bool = False) -> None:
        params = self._remote.values()
        complete = len(params) == len(RUN_NODES)
        if self._config_written is None:
            if not (complete or final):
                if now - self._started < self.options.config_timeout:
                    return
                # the timeout is for nodes that never came; one that is there and has
                # not answered yet is starting, and its parameters are waited for
                starting = self._remote.starting()
                if starting:
                    self._note_starting(starting, now)
                    return
            if not complete:
                missing = self._remote.missing()
                self.get_logger().warn(
                    f"no parameters from {', '.join(missing)} after "
                    f"{now - self._started:.1f} s; writing {CONFIG_RECORD} without them "
                    "(TRUE parameters of missing nodes unknown)")
        elif params == self._config_written:
            return
        self._write_config(params)

    def _note_starting(self, starting: dict[str, float], now: float) -> None:
        """One line for each node whose parameters the record waits for past the timeout
        (none for one already named when its services did not answer in time)."""
        noted = self._remote.noted()  # said so already when its services were slow
        for fqn, appeared in starting.items():
            if fqn not in self._noted_starting:
                self._noted_starting.add(fqn)
                if fqn in noted:
                    continue
                self.get_logger().info(
                    f"waiting for the parameters of {fqn}: in the graph for "
                    f"{now - appeared:.1f} s and not answering yet (starting: a first run "
                    f"compiles the numerical kernels); {CONFIG_RECORD} is written once "
                    "it answers")

    def _write_config(self, params: dict[str, dict[str, Any]]) -> None:
        self._revision += 1
        config = run_config(
            params, start_ns=self._start_ns, namespace=self.get_namespace(),
            nodes=self._remote.fqns(), extra=self._remote.extras(),
            revision=self._revision)
        if self.excitation is not None:
            config["excitation"] = self.excitation
        for what, why in config["errors"].items():
            self.get_logger().warn(f"cannot derive {what} from the fetched parameters: {why}")
        self.bag.add_metadata(CONFIG_RECORD, {"kind": "ros", "config": json.dumps(config)})
        self._status_dirty = True
        self._config_written = {n: dict(p) for n, p in params.items()}
        self.get_logger().info(
            f"wrote {CONFIG_RECORD} (revision {self._revision}, nodes: "
            f"{', '.join(sorted(params)) or 'none'})")

    # ---------------------------------------------------------------- shutdown
    def finish(self) -> None:
        """Write the configuration (if not yet), declare silent topics, close the bag."""
        if self.bag.closed:
            return
        try:
            self._maybe_write_config(time.monotonic(), final=True)
            for channel in self._channels.values():
                if not channel.added:
                    self._add_topic(channel)
            self.bag.add_metadata(RUN_END_RECORD, self.run_end_record())
        finally:
            self._closing = True
            self.bag.close()

    def run_end_record(self) -> dict[str, str]:
        """The :data:`RUN_END_RECORD` values (strings) from what bringup reported."""
        info = dict(self.run_end or {})
        status = self.plant_status
        if not self.run_end and status.get("done"):  # no bring-up: the plant said so
            info = {"reason": "completed", "detail": "the plant reported the end of its "
                    f"run of {status.get('duration', 0.0):g} s"}
        elif not self.run_end and status.get("stop_reason"):
            info = {"reason": "node_failed",
                    "detail": f"the plant stopped: {status['stop_reason']}"}
        if "degraded" not in info:
            info["degraded"] = degraded(status) if info.get("reason") == "completed" else []
        planned = info.get("planned_duration_s")
        if planned is None:  # the plant's parameter, else its status (a short run may
            # end before the recorder fetched the parameters), else open-ended
            plant = self._remote.values().get("plant", {})
            planned = plant.get("experiment.duration", status.get("duration", 0.0))
        return {
            "reason": str(info.get("reason", "unknown")),
            "detail": str(info.get("detail", "no bring-up reported how the run ended (the "
                                                "recorder was stopped on its own)")),
            "planned_duration_s": repr(float(planned)),
            "degraded": json.dumps([str(d) for d in info["degraded"]]),
        }

    def _error(self, text: str) -> None:
        self.errors.append(text)
        self.get_logger().error(text)


# ---------------------------------------------------------------------- the process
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
                    help="seconds to wait for plant, actuator and controller to appear "
                         "before the configuration record is written without those that "
                         "did not (one that is there is waited for until it answers; "
                         "default 10)")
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
    options = RecorderOptions(**vars(ns))  # one field per option, named alike
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    with stop_on_signals() as stop:
        code = _record(options, stop)
    if args is None:  # this process's own command line: a late signal is ignored
        ignore_late_signals()
    return code


def _record(options: RecorderOptions, stop: threading.Event) -> int:
    """Build the node, record until ``stop``, the run's end or a refusal; the exit code."""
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
        if node is not None:
            try:
                if node.exit_code:  # refused: nothing of it is kept
                    node.bag.close()
                    shutil.rmtree(node.bag.path, ignore_errors=True)
                else:
                    try:
                        node.finish()
                    finally:
                        print(node.progress_line().replace("recorder:", "recorder: wrote", 1)
                              + f" to {node.bag.path}", file=sys.stderr, flush=True)
            finally:
                executor.shutdown()
                node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
