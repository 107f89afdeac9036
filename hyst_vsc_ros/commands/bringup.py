"""``hyst-vsc bringup``: plant, actuator and controller as three processes (like a launch).

Usage::

    hyst-vsc bringup PARAMS.yaml [--duration S] [--record OUT_DIR] [--clock {sim,wall}]
                     [--real-time-factor F] [--domain-id N] [--log-dir DIR]
                     [--executor {events,single}] [--single-process]

Each node runs as ``python -m hyst_vsc_ros.nodes.<x>_node --ros-args --params-file
PARAMS -r __node:=<x>`` in its own process group (``--single-process``: all of them, and
the recorder, in one ``sim_container`` process), all on one ``ROS_DOMAIN_ID``
(``--domain-id``, the environment's, or a free one claimed by :mod:`.domain`) with
``ROS_AUTOMATIC_DISCOVERY_RANGE`` (default ``LOCALHOST``); a domain with another system
on it is refused (:mod:`hyst_vsc_ros.nodes.graph_guard`).  ``--clock``,
``--real-time-factor`` and ``--rt-priority`` become ``-p`` rules, ``--executor`` sets
``HYST_VSC_EXECUTOR``; ``--record`` starts the recorder first and sets
``wait_for_recorder``.  A small "watcher" node here follows ``/clock`` (sim) or
``joint_states`` (wall) until ``--duration``; at the end bringup sends the recorder its
``run_end`` record and warns of a degraded run (:func:`hyst_vsc_ros.nodes.timing.degraded`).
Stopping: SIGINT (the nodes in reverse start order, the recorder last), SIGTERM, SIGKILL,
``--grace`` seconds apart.  Exit code 0; 1 for a crash, a SIGKILL or a loop that never
closed; 2 for bad input, another system, or a node that exited with 2.  The details:
docs/user-guide.md#bringup, docs/ros-guide.md#several-systems-side-by-side and
docs/clock-modes.md#a-degraded-run.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import math
import os
import signal
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

from .. import experiment, topics
from ..argtypes import CommandParser, finite_float, params_file, positive_float
from ..io.bag.directory import check_replaceable
from ..io.yaml_config import ParamsFileError, load_params_file, node_params
from ..nodes.fastdds_shm import remove_stale_segments
from ..offline import check_step_periods
from ..topics import NODES
from .domain import claim_free_domain
from .processes import Proc, ProcSpec, crashed, report_crash, start, stop_all
from .processes import say as _say

__all__ = ["NODES", "ProcSpec", "container_command", "main", "node_command"]

RECORDER_MODULE = "hyst_vsc_ros.nodes.recorder_node"
#: ``--single-process``: the process, and its module.
CONTAINER = "sim_container"
CONTAINER_MODULE = "hyst_vsc_ros.nodes.sim_container"
#: Sim mode: seconds between the watcher's readings of ``/clock``.
POLL_S = 0.25
#: Seconds to wait for the loop to close (first joint state) before giving up.
LOOP_TIMEOUT = 60.0
#: Seconds the watcher looks at a given domain for another system before anything starts.
DISCOVERY_S = 2.0
#: Seconds between the watcher's looks at the graph for a second system, once started.
GRAPH_CHECK_S = 0.25
#: Seconds to wait for the recorder to confirm the run-end report.
RUN_END_ACK_S = 3.0
#: Seconds to wait, once the duration is reached, for the plant's next status (it sends
#: one a second): the degraded check reads the whole run's missed periods from it.
FINAL_STATUS_S = 2.5
#: Node names of a run (another node with one of them on the domain is another system).
RUN_NODE_NAMES = (*NODES, "recorder")
#: Topics of a run that only its own nodes publish (a publisher of one is another system).
RUN_TOPICS = (topics.CLOCK, topics.JOINT_STATES, topics.V, topics.U, topics.ACTUATOR_STATE)


def _param_rules(params: dict[str, Any] | None) -> list[str]:
    """``-p name:=value`` for each of ``params`` (after the file: they override it)."""
    argv: list[str] = []
    for name, value in (params or {}).items():
        text = str(value).lower() if isinstance(value, bool) else repr(value) if isinstance(
            value, float) else str(value)
        argv += ["-p", f"{name}:={text}"]
    return argv


def node_command(node: str, params_file: str | Path, python: str = sys.executable,
                 params: dict[str, Any] | None = None) -> list[str]:
    """argv of one node process (``python -m hyst_vsc_ros.nodes.<node>_node --ros-args ...``).

    ``params`` become ``-p name:=value`` after the file (they override it).
    """
    return [python, "-m", f"hyst_vsc_ros.nodes.{node}_node", "--ros-args",
            "--params-file", str(params_file), "-r", f"__node:={node}", *_param_rules(params)]


def container_command(params_file: str | Path, python: str = sys.executable,
                      params: dict[str, Any] | None = None, record: Path | None = None,
                      overwrite: bool = False) -> list[str]:
    """argv of the one process of ``--single-process``
    (:mod:`hyst_vsc_ros.nodes.sim_container`): ``params`` apply to every node in it, and
    there is no ``-r __node:=...`` (it would rename every node of the process)."""
    extra = [] if record is None else ["--record", str(record),
                                       *(["--overwrite"] if overwrite else [])]
    return [python, "-m", CONTAINER_MODULE, *extra, "--ros-args", "--params-file",
            str(params_file), *_param_rules(params)]


def _domain_id(arg: int | None) -> tuple[int, str, Any]:
    """The domain, how it was chosen, and the socket that holds a claimed one (or None)."""
    if arg is not None:
        return arg, "--domain-id", None
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if env:
        if not env.isdigit():
            raise experiment.ConfigError(f"ROS_DOMAIN_ID must be an integer 0..232, got "
                                         f"{env!r}")
        return int(env), "from ROS_DOMAIN_ID", None
    claim = claim_free_domain()
    if claim is None:
        return os.getpid() % 100 + 1, "every domain 1..100 is busy here: from the pid", None
    return claim[0], "free on this machine, picked because ROS_DOMAIN_ID is not set", claim[1]


def _check_record(path: str, overwrite: bool) -> None:
    """``--record`` can be written: refused before anything starts (FileExistsError /
    PermissionError)."""
    out = Path(path).resolve()
    check_replaceable(out, overwrite=overwrite)
    parent = out.parent
    while not parent.exists():
        parent = parent.parent
    if not (parent.is_dir() and os.access(parent, os.W_OK | os.X_OK)):
        raise PermissionError(f"cannot create {out}: {parent} is not writable")


class _Stop:
    """Set by SIGINT / SIGTERM to this process."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal = 0

    def __call__(self, signum: int, frame: object) -> None:
        self.signal = signum
        self.event.set()


class _Watcher:
    """A minimal rclpy node: polls ``/clock`` (sim) or waits for the first joint state (wall).

    Sim: the watcher is no reader of every tick (each one would wake this process and
    cost the plant one more delivery per step).  Every :data:`POLL_S` it subscribes to
    ``/clock``, which the plant writes TRANSIENT_LOCAL, takes the current time and
    unsubscribes; the run's final tick (one step after ``experiment.duration``) stays
    readable after the run, so the end is never missed.
    """

    def __init__(self, sim: bool) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.sim = sim
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        from ..nodes.recorder_node import RUN_END_SENDER, RUN_END_TOPIC, STATUS_TOPIC

        # the recorder believes a run-end report only from this node
        self.node = rclpy.create_node(RUN_END_SENDER, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.first_state: float | None = None  # monotonic time the loop closed
        self.sim_time = 0.0  # latest /clock [s]
        self.plant_status: dict[str, Any] = {}
        self.recorder_status: dict[str, Any] = {}
        self._sub: Any = None
        self._next_poll = 0.0
        #: every publisher of a run topic seen since the start: {topic: {GID: info}}
        self._publishers: dict[str, dict[bytes, Any]] = {}
        from std_msgs.msg import String

        latched = _latched()
        self._String = String
        self.plant_statuses = 0  # how many have come
        self.node.create_subscription(String, topics.PLANT_STATUS, self._on_plant_status,
                                      latched)
        recorder = "/" + RUN_NODE_NAMES[-1] + "/"
        self.node.create_subscription(String, recorder + STATUS_TOPIC[2:],
                                      lambda m: self._json(m, self.recorder_status), latched)
        self.run_end_pub = self.node.create_publisher(String, recorder + RUN_END_TOPIC[2:],
                                                      latched)
        if not sim:
            from sensor_msgs.msg import JointState

            self._sub = self.node.create_subscription(JointState, topics.JOINT_STATES,
                                                      self._on_state, 10)

    def _on_plant_status(self, msg: Any) -> None:
        self._json(msg, self.plant_status)
        self.plant_statuses += 1

    def final_plant_status(self, timeout: float, stop: threading.Event) -> bool:
        """Wait up to ``timeout`` s for a plant status newer than the one here (the plant
        sends one a second, and one when its run is complete), so that the degraded check
        covers the whole run, not the run up to the last second; True if one came."""
        seen = self.plant_statuses
        end = time.monotonic() + timeout
        while (self.plant_statuses == seen and not self.plant_status.get("done")
               and not stop.is_set() and time.monotonic() < end):
            self.spin(0.05)
        return self.plant_statuses > seen or bool(self.plant_status.get("done"))

    @staticmethod
    def _json(msg: Any, into: dict[str, Any]) -> None:
        import json

        try:
            info = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(info, dict):
            into.clear()
            into.update(info)

    def other_system(self, named: bool = True) -> str:
        """A node named like one of the run's, or a publisher of a run topic ('' if none);
        ``named``: only a publisher whose node the graph can name already."""
        node = self.node
        try:
            names = node.get_node_names_and_namespaces()
            found = [ns.rstrip("/") + "/" + n for n, ns in names
                     if ns == "/" and n in RUN_NODE_NAMES]
            if found:
                return f"node {found[0]}"
            for topic in RUN_TOPICS:
                full = node.resolve_topic_name(topic)
                for i in node.get_publishers_info_by_topic(full):
                    if not i.node_name.startswith("_NODE_NAME_UNKNOWN"):
                        # the node first, as when the node list shows it first (which
                        # of the two discovery shows first is chance)
                        return f"node {_endpoint_node(i)} (a publisher of {full})"
                    if not named:
                        return f"a publisher of {full} (its node not named yet)"
        except Exception:  # the graph query failed
            return ""
        return ""

    def second_system(self) -> str:
        """Once the nodes are started: two nodes of one run name now, or two publishers
        of a run topic since the start ('' if neither).

        The publishers are told apart by their endpoint GID and remembered: a run's nodes
        are started once (bringup stops when one exits), so a second publisher of a run
        topic at any time is another system, also one that ended before this check saw
        both at once (a short run next to this one's start: its states, clock and v may
        have reached this run's nodes before its own plant was up)."""
        node = self.node
        try:
            names = node.get_node_names_and_namespaces()
            for name in RUN_NODE_NAMES:
                if sum(1 for n, ns in names if ns == "/" and n == name) > 1:
                    return f"two nodes named /{name}"
            for topic in RUN_TOPICS:
                full = node.resolve_topic_name(topic)
                seen = self._publishers.setdefault(full, {})
                for i in node.get_publishers_info_by_topic(full):
                    seen[bytes(i.endpoint_gid)] = i  # its node's name once the graph has it
                if len(seen) > 1:
                    who = Counter(_endpoint_node(i) for i in seen.values())
                    return (f"{len(seen)} publishers of {full} since this run started: "
                            + ", ".join(f"{name} ({k} of them)" if k > 1 else name
                                        for name, k in sorted(who.items())))
        except Exception:  # the graph query failed
            return ""
        return ""

    def report_run_end(self, info: dict[str, Any], timeout: float) -> bool:
        """Publish how the run ended to the recorder; True once it confirmed."""
        import json

        self.run_end_pub.publish(self._String(data=json.dumps(info)))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.recorder_status.get("run_end"):
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(self.recorder_status.get("run_end"))

    def _poll(self) -> None:
        """Sim: subscribe again every POLL_S (:meth:`_on_clock` unsubscribes)."""
        now = time.monotonic()
        if self._sub is None and now >= self._next_poll:
            from rosgraph_msgs.msg import Clock

            from ..nodes.qos import clock_qos

            self._next_poll = now + POLL_S
            self._sub = self.node.create_subscription(Clock, topics.CLOCK, self._on_clock,
                                                      clock_qos())

    def _on_clock(self, msg: Any) -> None:
        self.node.destroy_subscription(self._sub)  # one tick per poll
        self._sub = None
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec
        if self.first_state is None and self.sim_time > 0:
            self.first_state = time.monotonic()

    def _on_state(self, msg: Any) -> None:
        if self.first_state is None:
            # back-date to the message's stamp (node clock = system clock on this host):
            # this process may have discovered the plant only after its first samples
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            age = min(max(time.time() - stamp, 0.0), 10.0) if stamp > 0 else 0.0
            self.first_state = time.monotonic() - age
            self.node.destroy_subscription(self._sub)  # nothing else is needed of it
            self._sub = None

    def elapsed(self) -> float:
        """Seconds of the run so far: simulated (sim) or wall time since the first state."""
        if self.first_state is None:
            return 0.0
        return self.sim_time if self.sim else time.monotonic() - self.first_state

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            if self.sim:
                self._poll()
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.executor.shutdown()
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            self._rclpy.try_shutdown(context=self.context)


def _endpoint_node(info: Any) -> str:
    """The node of a graph endpoint, as a user names it."""
    if info.node_name.startswith("_NODE_NAME_UNKNOWN"):
        return "a node not named yet"
    return info.node_namespace.rstrip("/") + "/" + info.node_name


def _latched() -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _parse(argv: list[str]) -> argparse.Namespace:
    ap = CommandParser(prog="hyst-vsc bringup", description=__doc__.split("\n")[0])
    ap.add_argument("params", type=params_file,
                    help="ROS 2 parameter file (e.g. config/fig3.yaml)")
    ap.add_argument("--duration", type=finite_float, default=None,
                    help="closed-loop seconds to run, 0..1e6 (default: experiment.duration "
                         "of the file); 0: until Ctrl-C")
    ap.add_argument("--record", metavar="OUT_DIR", default=None,
                    help="also run the recorder, writing to OUT_DIR; the loop starts once "
                         "it reads every topic (wait_for_recorder)")
    ap.add_argument("--overwrite", action="store_true",
                    help="with --record: replace an existing OUT_DIR")
    ap.add_argument("--clock", choices=("sim", "wall"), default=None,
                    help="clock mode of every node (default: the file's 'clock', sim)")
    ap.add_argument("--real-time-factor", type=finite_float, default=None, metavar="F",
                    help="sim mode: at most F simulated seconds per wall second (0: as "
                         "fast as possible; default: the file's, 1)")
    ap.add_argument("--rt-priority", type=int, default=None, metavar="N",
                    help="SCHED_FIFO priority 1-99 of every node (rt_priority; for wall "
                         "mode on a loaded machine; 0: the normal scheduler; default: the "
                         "file's, 0)")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="ROS_DOMAIN_ID for every process (default: the environment's, else "
                         "a free one this run claims)")
    ap.add_argument("--log-dir", default=None,
                    help="write each process's output to DIR/<name>.log (ROS_LOG_DIR=DIR/ros) "
                         "instead of this terminal")
    ap.add_argument("--executor", choices=("events", "single"), default=None,
                    help="rclpy executor of the nodes (HYST_VSC_EXECUTOR; default events)")
    ap.add_argument("--single-process", action="store_true",
                    help="the nodes (and the recorder) in one process and one executor, "
                         "as ROS 2 composition does (the sim_container executable; the "
                         "same run, faster, in either clock mode: docs/benchmarks.md)")
    ap.add_argument("--grace", type=positive_float, default=5.0,
                    help="seconds between SIGINT, SIGTERM and SIGKILL when stopping")
    ap.add_argument("--discovery-timeout", type=positive_float, default=DISCOVERY_S,
                    metavar="S",
                    help="on a given domain, seconds to look for another system before "
                         "starting (it stops looking as soon as it finds one; default "
                         f"{DISCOVERY_S:g})")
    ap.add_argument("--python", default=sys.executable, help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def _check_params(path: Path, overrides: dict[str, Any]) -> tuple[float, str, float]:
    """Validate the file (with ``overrides``) for all three nodes; its duration, clock
    mode and the plant's period."""
    sections = load_params_file(path)
    for node in NODES:
        p = node_params(sections, node)
        p.update({k: v for k, v in overrides.items() if k in experiment.NODE_PARAMS[node]})
        experiment.check(p, node)
    plant = {**node_params(sections, "plant"), **overrides}
    p = {**node_params(sections, "controller"), **overrides}
    clock = str(plant.get("clock", experiment.SPECS["clock"].default))
    check_step_periods(plant, p)
    return float(p.get("experiment.duration", experiment.SPECS["experiment.duration"].default)
                 ), clock, 1.0 / float(plant.get("plant_rate_hz",
                                                 experiment.SPECS["plant_rate_hz"].default))


def main(argv: list[str] | None = None) -> int:
    """Run the bring-up; returns the exit code (see the module docstring)."""
    args = _parse(sys.argv[1:] if argv is None else list(argv))
    params = Path(args.params).resolve()
    overrides: dict[str, Any] = {}
    if args.clock:
        overrides["clock"] = args.clock
    if args.real_time_factor is not None:
        overrides["real_time_factor"] = float(args.real_time_factor)
    if args.rt_priority is not None:
        overrides["rt_priority"] = args.rt_priority
    try:
        file_duration, clock, period = _check_params(params, overrides)
    except (ParamsFileError, experiment.ConfigError) as err:
        _say(f"error: {err}")
        return 2
    duration = file_duration if args.duration is None else args.duration
    spec = experiment.SPECS["experiment.duration"]
    if not (math.isfinite(duration) and spec.lo <= duration <= spec.hi):
        _say(f"error: --duration must be in [{spec.lo:g}, {spec.hi:g}] s (0: until Ctrl-C), "
             f"got {duration:g}")
        return 2
    if args.record:
        try:
            _check_record(args.record, args.overwrite)
        except FileExistsError as err:
            _say(f"error: {err}" if args.overwrite else
                 f"error: {args.record} exists; pass --overwrite to replace it")
            return 2
        except PermissionError as err:
            _say(f"error: {err}")
            return 2
    # sim: the plant ends the run at t = duration, as the offline simulation does (0:
    # open-ended)
    overrides["experiment.duration"] = duration
    overrides["exit_when_done"] = False  # bringup stops the nodes itself, the recorder last
    try:
        domain, how, claim = _domain_id(args.domain_id)
    except experiment.ConfigError as err:
        _say(f"error: {err}")
        return 2
    if not 0 <= domain <= 232:
        _say(f"error: ROS_DOMAIN_ID must be in 0..232, got {domain}")
        return 2
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    if args.executor:
        env["HYST_VSC_EXECUTOR"] = args.executor
    log_dir = Path(args.log_dir).resolve() if args.log_dir else None
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
        env["ROS_LOG_DIR"] = str(log_dir / "ros")
    # this process's watcher node joins the same graph
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]

    specs: list[ProcSpec] = []
    code = 0
    record = None
    if args.record:
        if importlib.util.find_spec(RECORDER_MODULE) is None:
            _say(f"error: cannot record: module {RECORDER_MODULE} is not installed; "
                 f"running WITHOUT recording")
            code = 1
        else:
            record = Path(args.record).resolve()
            overrides["wait_for_recorder"] = True
    if args.single_process:
        specs.append(ProcSpec(CONTAINER, container_command(
            params, args.python, overrides, record, args.overwrite), last=record is not None))
    else:
        if record is not None:
            specs.append(ProcSpec("recorder", [args.python, "-m", RECORDER_MODULE,
                                               str(record),
                                               *(["--overwrite"] if args.overwrite else []),
                                               "--ros-args", "-r", "__node:=recorder"],
                                  last=True))
        specs += [ProcSpec(n, node_command(n, params, args.python,
                                           {k: v for k, v in overrides.items()
                                            if k in experiment.NODE_PARAMS[n]}))
                  for n in NODES]
    _say(f"ROS_DOMAIN_ID={domain} ({how}) ROS_AUTOMATIC_DISCOVERY_RANGE="
         f"{env['ROS_AUTOMATIC_DISCOVERY_RANGE']} params={params} clock={clock}"
         + (f" logs={log_dir}" if log_dir else ""))
    # a node given the port of a half-created shared-memory segment would hang for ever
    # at its start (hyst_vsc_ros.nodes.fastdds_shm)
    removed = remove_stale_segments()
    if removed:
        _say(f"removed {len(removed)} half-created Fast DDS shared-memory segment(s) left "
             f"by a killed process: {', '.join(str(r) for r in removed)}")

    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: list[Proc] = []
    watcher: _Watcher | None = None
    end = _End(duration)
    try:
        watcher = _Watcher(clock == "sim")
        other = "" if claim is not None else _look_for_other_system(
            watcher, stop, args.discovery_timeout)
        if other:
            _say(f"error: another system is on ROS_DOMAIN_ID={domain}: {other}; stop it, "
                 "or give this run another domain (leave ROS_DOMAIN_ID unset and bringup "
                 "picks a free one; docs/ros-guide.md)")
            return 2
        code = max(code, _run(specs, procs, env, log_dir, duration, stop, watcher, period,
                              end))
        if (any(p.spec.last for p in procs) and code != 2) or end.reason != "unknown":
            _finish_run(watcher, procs, end)
    finally:
        code = max(code, stop_all(procs, args.grace))
        if watcher is not None:
            watcher.close()
        if claim is not None:
            claim.close()
        for s, h in old.items():
            signal.signal(s, h)
    _say(f"done, exit code {code}")
    return code


class _End:
    """How the run ended (the recorder's run-end record)."""

    def __init__(self, duration: float) -> None:
        self.planned = duration
        self.reason = "unknown"
        self.detail = ""

    def set(self, reason: str, detail: str) -> None:
        self.reason, self.detail = reason, detail


def _look_for_other_system(watcher: _Watcher, stop: _Stop,
                           timeout: float = DISCOVERY_S) -> str:
    """Another system on the domain, as soon as discovery shows one, or after ``timeout``
    s of discovery ('' if none: discovery has no end, so this is a window)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not stop.event.is_set():
        found = watcher.other_system()
        if found:
            return found
        watcher.spin(0.05)
    return watcher.other_system(named=False)


def _finish_run(watcher: _Watcher, procs: list[Proc], end: _End) -> None:
    """The WARNING lines of a degraded run, and the run-end report to the recorder."""
    from ..nodes.timing import degraded

    bad = degraded(watcher.plant_status) if end.reason == "completed" else []
    for sentence in bad:
        _say(f"WARNING: degraded run: {sentence}")
    if not any(p.spec.last and p.popen.poll() is None for p in procs):
        return  # no recorder (or it is gone)
    info = {"reason": end.reason, "detail": end.detail,
            "planned_duration_s": end.planned, "degraded": bad}
    if not watcher.report_run_end(info, RUN_END_ACK_S):
        _say("warning: the recorder did not confirm the run-end report")


def _crash(bad: Proc, end: _End) -> int:
    code = report_crash(bad)
    end.set("node_failed", f"{bad.spec.name} exited with {bad.returncode}"
            + (f": {bad.extra['reason']}" if bad.extra.get("reason") else ""))
    return code


def _second_system(found: str, end: _End) -> int:
    _say(f"error: a second system on this domain: {found}; this run is not the run of its "
         "file (docs/ros-guide.md)")
    end.set("node_failed", f"a second system on the domain: {found}")
    return 2


def _run(specs: list[ProcSpec], procs: list[Proc], env: dict[str, str],
         log_dir: Path | None, duration: float, stop: _Stop, watcher: _Watcher,
         period: float, end_info: _End | None = None) -> int:
    end_info = _End(duration) if end_info is None else end_info
    for spec in specs:
        procs.append(start(spec, env, log_dir))
    # wait for the loop to close
    t_start = time.monotonic()
    next_check = 0.0
    while watcher.first_state is None:
        if time.monotonic() >= next_check:
            next_check = time.monotonic() + GRAPH_CHECK_S
            if found := watcher.second_system():
                return _second_system(found, end_info)
        if stop.event.is_set():
            _say(f"stopping on signal {stop.signal} before the loop closed")
            end_info.set("interrupted", f"signal {stop.signal} before the loop closed")
            return 0
        if (bad := crashed(procs)) is not None:
            return _crash(bad, end_info)
        if time.monotonic() - t_start > LOOP_TIMEOUT:
            _say(f"error: no joint state within {LOOP_TIMEOUT:.0f} s: the loop did not close")
            end_info.set("node_failed", f"no joint state within {LOOP_TIMEOUT:.0f} s")
            return 1
        watcher.spin(0.05)
    _say(f"loop closed {watcher.first_state - t_start:.2f} s after start; running "
         + (f"{duration:g} s" if duration > 0 else "until Ctrl-C")
         + (" of simulated time" if watcher.sim else ""))
    # sim: until the plant got the answer to its last state, t = duration: it then moves
    # /clock one step on (the log holds every message of the run)
    end = duration + (period if watcher.sim else 0.0)
    next_report = 1.0
    next_check = 0.0
    while True:
        elapsed = watcher.elapsed()
        if time.monotonic() >= next_check or (duration > 0 and elapsed >= end):
            next_check = time.monotonic() + GRAPH_CHECK_S
            if found := watcher.second_system():
                return _second_system(found, end_info)
        if duration > 0 and elapsed >= end:
            _say(f"t = {duration:.1f} s: duration reached")
            end_info.set("completed", f"duration of {duration:g} s reached")
            if not watcher.final_plant_status(FINAL_STATUS_S, stop.event):
                _say("warning: no plant status after the end of the run: the degraded "
                     "check uses the last one")
            return 0
        if stop.event.is_set():
            _say(f"t = {elapsed:.1f} s: stopping on signal {stop.signal}")
            end_info.set("interrupted", f"signal {stop.signal} at t = {elapsed:.3f} s of "
                         + (f"{duration:g} s" if duration > 0 else "an open-ended run"))
            return 0
        if (bad := crashed(procs)) is not None:
            return _crash(bad, end_info)
        if elapsed >= next_report:  # each whole second reached, once (a poll may skip one)
            _say(f"t = {math.floor(elapsed):.0f} s"
                 + (f" / {duration:g} s" if duration > 0 else ""))
            next_report = math.floor(elapsed) + 1.0
        watcher.spin(0.05)


if __name__ == "__main__":
    raise SystemExit(main())
