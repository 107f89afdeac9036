"""``recorder``: record a run's topics into a ROS 2 bag (MCAP), like ``ros2 bag record``.

Usage::

    ros2 run hyst_vsc_ros recorder OUT_DIR [--topics T ...] [--overwrite] [--ros-args ...]
    hyst-vsc record OUT_DIR [...]
    python -m hyst_vsc_ros.nodes.recorder_node OUT_DIR [...]

The node (name ``recorder``) subscribes with ``raw=True`` (the CDR bytes are written as
they arrive, nothing is deserialized) to

* the run topics of :data:`hyst_vsc_ros.topics.TYPES`, resolved in the node's namespace
  (``--ros-args -r __ns:=/robot1`` records ``/robot1/v`` ...), RELIABLE, VOLATILE,
  KEEP_LAST :data:`~hyst_vsc_ros.topics.DEPTH_RECORDER`;
* ``/parameter_events`` (RELIABLE, VOLATILE, KEEP_LAST 1000, as rclpy publishes it);
* ``/rosout`` (RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1000: rcl's rosout publishers are
  transient local with a 10 s lifespan, so log lines of nodes started before the
  recorder are caught too).

``--topics`` replaces this list; a name that is not one of those gets its type from the
ROS graph when a publisher appears (and the publisher's reliability and durability).

The bag is written with :class:`~hyst_vsc_ros.io.bag.BagWriter` in the run-log layout of
:mod:`hyst_vsc_ros.io.runlog`:

* log time = receive time on the node clock (strictly increasing per topic: a tie is
  moved 1 ns later so that log-time order is arrival order); publish time = the header
  stamp for types whose first field is a ``std_msgs/Header`` (JointState) or a
  ``builtin_interfaces/Time`` (``rcl_interfaces/Log.stamp``), read from the CDR bytes at
  offset 4 (``int32 sec, uint32 nanosec``); the receive time for the other types and for
  an unset (zero) stamp;
* a topic is declared in the bag at its first message, with the QoS its publisher
  actually offers (``get_publishers_info_by_topic``) as ``offered_qos_profiles``;
  subscribed topics that never got a message are declared at the end;
* the ``hyst_vsc_ros.config`` metadata record (``kind = "ros"``): the recorder fetches
  the full parameter set of ``plant``, ``actuator`` and ``controller`` (in its namespace)
  through their standard parameter services (``ListParameters`` + ``GetParameters``) at
  start and whenever one of them appears, derives the TRUE actuator and plant parameters
  from them (:func:`~hyst_vsc_ros.experiment.true_hysteresis`, ``true_plant``, both
  deterministic from ``seed``) and writes the record as soon as all three answered, or
  after ``--config-timeout`` seconds with what it has (and a warning).  A node that
  re-appears with other parameters gives a new record (``revision`` + 1; readers use the
  last one).  Later parameter changes are in ``/parameter_events``.

Readiness.  A subscription receives data only once its reader has matched the
publisher, which discovery may delay by seconds on a loaded machine; until then a run's
messages are not recorded.  The recorder logs ``<topic>: publisher matched after T s``
for each topic, ``ready: every run topic has a matched publisher`` once all run topics
have one, and publishes the same on ``~/status`` (``/recorder/status``,
std_msgs/String holding JSON ``{"ready", "flowing", "matched", "unmatched", "pending",
"config_revision", "messages", "bag"}``, TRANSIENT_LOCAL depth 1, on every change), so
that a launcher can hold the run until the recorder is ready.

SIGINT and SIGTERM finish the file (summary, footer, ``metadata.yaml``).  Chunks are
:data:`DEFAULT_CHUNK_SIZE` bytes and the open chunk is also closed every
``--flush-period`` seconds, so a SIGKILL loses at most the last ~0.12 s of data at the
default rates of a run (about 550 kB/s) and at most ``--flush-period`` at any rate;
:func:`hyst_vsc_ros.io.bag_reader.open_bag` recovers the rest.  A progress line goes to
stderr every ``--progress-period`` seconds.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype
from std_msgs.msg import String

from .. import __version__, experiment, topics
from ..argtypes import CommandParser, non_negative_float, positive_float, positive_int
from ..experiment import ConfigError
from ..io.bag import BagError, BagWriter
from ..io.qos import QosProfile, as_qos_profile
from ..io.runlog import CONFIG_RECORD
from .spin import make_executor

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "PARAMETER_EVENTS",
    "ROSOUT",
    "RUN_NODES",
    "STATUS_TOPIC",
    "RecorderNode",
    "RecorderOptions",
    "build_parser",
    "header_stamp_ns",
    "main",
    "message_class",
    "run_config",
]

#: Uncompressed bytes per MCAP chunk: ~0.12 s of a run at its default rates.
DEFAULT_CHUNK_SIZE = 64 * 1024
PARAMETER_EVENTS = "/parameter_events"
#: The recorder's status (std_msgs/String, JSON, TRANSIENT_LOCAL depth 1), node-private.
STATUS_TOPIC = "~/status"
ROSOUT = "/rosout"
#: The nodes whose parameters make the run's configuration record.
RUN_NODES: tuple[str, ...] = ("plant", "actuator", "controller")
_ROS_TYPES = {
    PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
    ROSOUT: "rcl_interfaces/msg/Log",
}
#: A first field of one of these types puts the stamp at CDR offset 4.
_STAMP_TYPES = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")
_STAMP_LE = struct.Struct("<iI").unpack_from
_STAMP_BE = struct.Struct(">iI").unpack_from
_SERVICE_TIMEOUT_S = 5.0
_GRAPH_PERIOD_S = 0.25
_DRAIN_S = 0.5


def header_stamp_ns(data: bytes, fallback: int) -> int:
    """The ``header.stamp`` of a CDR message whose first field is a ``std_msgs/Header``.

    Parameters
    ----------
    data : bytes
        The serialized message with its 4-byte encapsulation header; the stamp
        (``int32 sec``, ``uint32 nanosec``) follows at offset 4 (aligned, no padding).
    fallback : int
        Returned for a short buffer, a negative or out-of-range stamp, or a zero stamp
        (never set by the publisher).

    Returns
    -------
    int
        Nanoseconds since the epoch.
    """
    if len(data) < 12:
        return fallback
    sec, nsec = (_STAMP_LE if data[1] & 1 else _STAMP_BE)(data, 4)
    if sec < 0 or nsec >= 1_000_000_000 or (sec == 0 and nsec == 0):
        return fallback
    return sec * 1_000_000_000 + nsec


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
    errors: dict[str, str] = {}
    config: dict[str, Any] = {
        "package_version": __version__,
        "source": f"ros:{namespace}",
        "overrides": {},
        "params": {n: dict(p) for n, p in params.items()},
    }
    if "actuator" in params:
        try:
            config["true_hysteresis"] = experiment.true_hysteresis(params["actuator"]).as_dict()
        except (ConfigError, ValueError) as err:
            errors["true_hysteresis"] = str(err)
    if "plant" in params:
        try:
            config["true_plant"] = {k: float(v) for k, v in
                                    experiment.true_plant(params["plant"]).params().items()}
            config["x0"] = [float(v) for v in experiment.initial_state(params["plant"])]
        except (ConfigError, ValueError) as err:
            errors["true_plant"] = str(err)
    start = datetime.fromtimestamp(start_ns / 1e9, tz=UTC)
    config.update({
        "recorder_start_time": start.isoformat(),
        "recorder_start_time_ns": int(start_ns),
        "namespace": namespace,
        "nodes": dict(nodes),
        "missing_nodes": [n for n in RUN_NODES if n not in params],
        "ros_params_extra": {n: dict(p) for n, p in (extra or {}).items()},
        "revision": int(revision),
        "errors": errors,
    })
    return config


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


@dataclass
class _RemoteNode:
    """Parameter fetching state of one of the run's nodes."""

    name: str
    fqn: str
    list_client: Any
    get_client: Any
    present: bool = False
    state: str = "absent"  # absent | waiting | listing | getting | done
    future: Any = None
    since: float = 0.0
    names: list[str] = field(default_factory=list)
    values: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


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

    def __init__(self, options: RecorderOptions) -> None:
        super().__init__("recorder")
        self.options = options
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._start_ns = time.time_ns()
        self._started = time.monotonic()
        self._clock = self.get_clock()
        self._use_sim_time = bool(self.get_parameter("use_sim_time").value)
        self.bag = BagWriter(options.out, overwrite=options.overwrite,
                             chunk_size=options.chunk_size, compression=options.compression)
        self._closing = False
        self._channels: dict[str, _Channel] = {}
        self._pending: dict[str, _Channel] = {}  # type unknown until a publisher appears
        self._flushed_count = 0
        self._last_flush = time.monotonic()
        self._last_progress = time.monotonic()
        self._config_written: dict[str, dict[str, Any]] | None = None
        self._revision = 0
        self._all_matched = False
        self._all_flowing = False
        self._status_dirty = True
        self._status_pub = self.create_publisher(
            String, STATUS_TOPIC, _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL))
        self.errors: list[str] = []
        for name in self._topic_list(options.topics):
            self._subscribe_or_defer(name)
        ns = self.get_namespace()
        self._remote = {
            n: _RemoteNode(
                n, (ns.rstrip("/") + "/" + n),
                self.create_client(ListParameters, f"{ns.rstrip('/')}/{n}/list_parameters"),
                self.create_client(GetParameters, f"{ns.rstrip('/')}/{n}/get_parameters"))
            for n in RUN_NODES
        }
        self._graph_timer = self.create_timer(_GRAPH_PERIOD_S, self._on_graph_timer)
        self._flush_timer = self.create_timer(min(options.flush_period, 1.0),
                                              self._on_flush_timer)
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
            fields[0][1][1] in _STAMP_TYPES)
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
    def _on_graph_timer(self) -> None:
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
        """Track the run's nodes; fetch the parameters of those that (re)appeared."""
        try:
            present = {(ns.rstrip("/") + "/" + n) for n, ns in
                       self.get_node_names_and_namespaces()}
        except Exception as err:  # context shutting down
            self.get_logger().debug(f"graph query failed: {err}")
            return
        now = time.monotonic()
        for remote in self._remote.values():
            is_present = remote.fqn in present
            if is_present and not remote.present:
                remote.state = "waiting"
            elif not is_present and remote.present and remote.state != "done":
                remote.state = "absent"
            remote.present = is_present
            self._advance(remote, now)
        self._maybe_write_config(now)

    def _advance(self, remote: _RemoteNode, now: float) -> None:
        if remote.state in ("listing", "getting"):
            if remote.future.done():
                self._on_response(remote, now)
            elif now - remote.since > _SERVICE_TIMEOUT_S:
                self.get_logger().warn(f"no answer from {remote.fqn} parameter services "
                                       f"within {_SERVICE_TIMEOUT_S:g} s; retrying")
                remote.state = "waiting" if remote.present else "absent"
        if remote.state == "waiting" and remote.list_client.service_is_ready():
            request = ListParameters.Request()  # no prefixes, depth 0: all, recursively
            remote.future = remote.list_client.call_async(request)
            remote.state, remote.since = "listing", now

    def _on_response(self, remote: _RemoteNode, now: float) -> None:
        try:
            response = remote.future.result()
        except Exception as err:  # service call failed
            self.get_logger().warn(f"parameter service of {remote.fqn} failed: {err}")
            remote.state = "waiting"
            return
        if remote.state == "listing":
            remote.names = list(response.result.names)
            request = GetParameters.Request(names=remote.names)
            remote.future = remote.get_client.call_async(request)
            remote.state, remote.since = "getting", now
            return
        values = [parameter_value_to_python(v) for v in response.values]
        if len(values) != len(remote.names):
            self.get_logger().warn(f"{remote.fqn} returned {len(values)} values for "
                                   f"{len(remote.names)} parameters; asking again")
            remote.state = "waiting"
            return
        own = set(experiment.NODE_PARAMS[remote.name])
        fetched = dict(zip(remote.names, values, strict=True))
        remote.values = {k: _jsonable(v) for k, v in sorted(fetched.items()) if k in own}
        remote.extra = {k: _jsonable(v) for k, v in sorted(fetched.items()) if k not in own}
        remote.state = "done"
        self.get_logger().info(f"got {len(fetched)} parameters of {remote.fqn}")

    def _maybe_write_config(self, now: float, final: bool = False) -> None:
        params = {n: r.values for n, r in self._remote.items() if r.values is not None}
        complete = len(params) == len(RUN_NODES)
        if self._config_written is None:
            timed_out = now - self._started >= self.options.config_timeout
            if not (complete or timed_out or final):
                return
            if not complete:
                missing = [r.fqn for r in self._remote.values() if r.values is None]
                self.get_logger().warn(
                    f"no parameters from {', '.join(missing)} after "
                    f"{now - self._started:.1f} s; writing {CONFIG_RECORD} without them "
                    "(TRUE parameters of missing nodes unknown)")
        elif params == self._config_written:
            return
        self._write_config(params)

    def _write_config(self, params: dict[str, dict[str, Any]]) -> None:
        self._revision += 1
        config = run_config(
            params, start_ns=self._start_ns, namespace=self.get_namespace(),
            nodes={n: r.fqn for n, r in self._remote.items()},
            extra={n: r.extra for n, r in self._remote.items() if r.values is not None},
            revision=self._revision)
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
        finally:
            self._closing = True
            self.bag.close()

    def _error(self, text: str) -> None:
        self.errors.append(text)
        self.get_logger().error(text)


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (its Python package must be installed).

    Raises
    ------
    ImportError, AttributeError
        No such package or type.
    ValueError
        ``msgtype`` is not of the form ``pkg/msg/Type``.
    """
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type must look like 'pkg/msg/Type', got {msgtype!r}")
    pkg, kind, name = parts
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def _spin(node: RecorderNode, executor: Executor, stop: threading.Event) -> None:
    while not stop.is_set() and rclpy.ok():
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
    ns = parser.parse_args(remove_ros_args(argv))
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
    except KeyboardInterrupt:
        pass
    finally:
        if node is not None:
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
