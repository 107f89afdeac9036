"""``hyst-vsc bringup``: plant, actuator and controller as three processes (like a launch).

Usage::

    hyst-vsc bringup PARAMS.yaml [--duration S] [--record OUT_DIR] [--clock {sim,wall}]
                     [--real-time-factor F] [--domain-id N] [--log-dir DIR]
                     [--executor {events,single}]

Each node runs as ``python -m hyst_vsc_ros.nodes.<x>_node --ros-args --params-file
PARAMS -r __node:=<x>`` in its own process group, all with the same ``ROS_DOMAIN_ID``
(``--domain-id``, else the environment's, else derived from the pid) and
``ROS_AUTOMATIC_DISCOVERY_RANGE`` (default ``LOCALHOST``).  ``--clock`` and
``--real-time-factor`` override the file (``-p clock:=...``); ``--executor`` sets
``HYST_VSC_EXECUTOR``.  With ``--record OUT_DIR`` the recorder is started first and
every node gets ``-p wait_for_recorder:=true``: they start the loop only once the
recorder reads their topics, so the log begins at x0 (the same parameter the launch
file's ``record:=true`` sets; docs/clock-modes.md).

The run lasts ``--duration`` seconds (default: ``experiment.duration`` of the file): in
sim mode simulated seconds on ``/clock`` (the run ends once the plant is past
``duration``), in wall mode seconds from the first joint state; or until Ctrl-C /
SIGTERM.  A small rclpy "watcher" node in this process follows ``/clock`` (sim) or
``joint_states`` (wall).  Progress goes to stderr.

Stopping: SIGINT to each process (nodes in reverse start order, the recorder last),
then SIGTERM after ``--grace`` seconds, then SIGKILL.  Exit code: 0 if every process
ran until asked to stop and then exited with 0; 1 if one crashed, needed SIGKILL, or
the loop never closed; 2 for a usage or parameter error (nothing started), or when a
node stopped itself with exit code 2 (e.g. a diverging plant): bringup names the node
and its reason.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from .. import experiment, topics
from ..argtypes import CommandParser, finite_float, params_file
from ..io.yaml_config import ParamsFileError, load_params_file, node_params
from ..offline import check_step_periods
from ..topics import NODES

__all__ = ["NODES", "ProcSpec", "main", "node_command"]

RECORDER_MODULE = "hyst_vsc_ros.commands.record"
#: Seconds to wait for the loop to close (first joint state) before giving up.
LOOP_TIMEOUT = 60.0


@dataclass
class ProcSpec:
    """One process to start: a name, its argv and whether it is stopped last."""

    name: str
    argv: list[str]
    last: bool = False  # stopped after every other process (the recorder)


@dataclass
class _Proc:
    spec: ProcSpec
    popen: subprocess.Popen
    log: IO[Any] | None
    log_path: Path | None
    returncode: int | None = None
    escalated: str = ""  # "", "SIGTERM" or "SIGKILL"
    asked_to_stop: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


def node_command(node: str, params_file: str | Path, python: str = sys.executable,
                 params: dict[str, Any] | None = None) -> list[str]:
    """argv of one node process (``python -m hyst_vsc_ros.nodes.<node>_node --ros-args ...``).

    ``params`` become ``-p name:=value`` after the file (they override it).
    """
    argv = [python, "-m", f"hyst_vsc_ros.nodes.{node}_node", "--ros-args",
            "--params-file", str(params_file), "-r", f"__node:={node}"]
    for name, value in (params or {}).items():
        text = str(value).lower() if isinstance(value, bool) else repr(value) if isinstance(
            value, float) else str(value)
        argv += ["-p", f"{name}:={text}"]
    return argv


def _domain_id(arg: int | None) -> int:
    if arg is not None:
        return arg
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if env.isdigit():
        return int(env)
    return os.getpid() % 100 + 1


def _pdeathsig() -> Any:
    """A ``preexec_fn`` that makes the child get SIGTERM when bringup dies (Linux), or None.

    libc is loaded here, in the parent: the child only calls ``prctl``.
    """
    try:
        import ctypes

        prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None

    def setup() -> None:  # pragma: no cover - runs in the child
        prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG

    return setup


_PREEXEC = _pdeathsig()


def _say(msg: str) -> None:
    print(f"[bringup] {msg}", file=sys.stderr, flush=True)


class _Stop:
    """Set by SIGINT / SIGTERM to this process."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal = 0

    def __call__(self, signum: int, frame: object) -> None:
        self.signal = signum
        self.event.set()


class _Watcher:
    """A minimal rclpy node: follows ``/clock`` (sim) or the first joint state (wall)."""

    def __init__(self, sim: bool) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.sim = sim
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("bringup_watcher", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.first_state: float | None = None  # monotonic time the loop closed
        self.sim_time = 0.0  # latest /clock [s]
        if sim:
            from rosgraph_msgs.msg import Clock

            self._sub = self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, 1)
        else:
            from sensor_msgs.msg import JointState

            self._sub = self.node.create_subscription(JointState, topics.JOINT_STATES,
                                                      self._on_state, 10)

    def _on_clock(self, msg: Any) -> None:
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


def _parse(argv: list[str]) -> argparse.Namespace:
    ap = CommandParser(prog="hyst-vsc bringup", description=__doc__.split("\n")[0])
    ap.add_argument("params", type=params_file,
                    help="ROS 2 parameter file (e.g. config/fig3.yaml)")
    ap.add_argument("--duration", type=finite_float, default=None,
                    help="closed-loop seconds to run (default: experiment.duration of the "
                         "file); 0 or less: until Ctrl-C")
    ap.add_argument("--record", metavar="OUT_DIR", default=None,
                    help="also run the recorder, writing to OUT_DIR; the loop starts once "
                         "it reads every topic (wait_for_recorder)")
    ap.add_argument("--overwrite", action="store_true",
                    help="with --record: replace an existing OUT_DIR")
    ap.add_argument("--clock", choices=("sim", "wall"), default=None,
                    help="clock mode of every node (default: the file's 'clock', sim)")
    ap.add_argument("--real-time-factor", type=float, default=None, metavar="F",
                    help="sim mode: at most F simulated seconds per wall second (0: as "
                         "fast as possible; default: the file's, 1)")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="ROS_DOMAIN_ID for every process (default: env, else from the pid)")
    ap.add_argument("--log-dir", default=None,
                    help="write each process's output to DIR/<name>.log (ROS_LOG_DIR=DIR/ros) "
                         "instead of this terminal")
    ap.add_argument("--executor", choices=("events", "single"), default=None,
                    help="rclpy executor of the nodes (HYST_VSC_EXECUTOR; default events)")
    ap.add_argument("--grace", type=float, default=5.0,
                    help="seconds between SIGINT, SIGTERM and SIGKILL when stopping")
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
    try:
        file_duration, clock, period = _check_params(params, overrides)
    except (ParamsFileError, experiment.ConfigError) as err:
        _say(f"error: {err}")
        return 2
    duration = file_duration if args.duration is None else args.duration
    if args.record and Path(args.record).exists() and not args.overwrite:
        _say(f"error: {args.record} exists; pass --overwrite to replace it")
        return 2
    if not math.isfinite(duration):
        _say(f"error: --duration must be finite, got {duration}")
        return 2
    # sim: the plant ends the run at t = duration, as the offline simulation does
    overrides["experiment.duration"] = duration if duration > 0 else (
        experiment.SPECS["experiment.duration"].hi)
    domain = _domain_id(args.domain_id)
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
    if args.record:
        if importlib.util.find_spec(RECORDER_MODULE) is None:
            _say(f"error: cannot record: module {RECORDER_MODULE} is not installed; "
                 f"running WITHOUT recording")
            code = 1
        else:
            out = Path(args.record).resolve()
            specs.append(ProcSpec("recorder", [args.python, "-m", RECORDER_MODULE, str(out),
                                               *(["--overwrite"] if args.overwrite else []),
                                               "--ros-args", "-r", "__node:=recorder"],
                                  last=True))
            overrides["wait_for_recorder"] = True
    specs += [ProcSpec(n, node_command(n, params, args.python,
                                       {k: v for k, v in overrides.items()
                                        if k in experiment.NODE_PARAMS[n]}))
              for n in NODES]
    _say(f"ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE="
         f"{env['ROS_AUTOMATIC_DISCOVERY_RANGE']} params={params} clock={clock}"
         + (f" logs={log_dir}" if log_dir else ""))

    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: list[_Proc] = []
    watcher: _Watcher | None = None
    try:
        watcher = _Watcher(clock == "sim")
        code = max(code, _run(specs, procs, env, log_dir, duration, stop, watcher, period))
    finally:
        code = max(code, _stop_all(procs, args.grace))
        if watcher is not None:
            watcher.close()
        for s, h in old.items():
            signal.signal(s, h)
    _say(f"done, exit code {code}")
    return code


def _start(spec: ProcSpec, env: dict[str, str], log_dir: Path | None) -> _Proc:
    log, log_path = None, None
    if log_dir is not None:
        log_path = log_dir / f"{spec.name}.log"
        log = open(log_path, "w")  # closed in _stop_one
    # own process group: a terminal's Ctrl-C reaches bringup only, which stops the
    # processes in order (the recorder last)
    popen = subprocess.Popen(spec.argv, env=env, stdin=subprocess.DEVNULL,
                             stdout=log if log else None,
                             stderr=subprocess.STDOUT if log else None,
                             process_group=0, preexec_fn=_PREEXEC)
    _say(f"started {spec.name} (pid {popen.pid})")
    return _Proc(spec, popen, log, log_path)


def _crashed(procs: list[_Proc]) -> _Proc | None:
    for p in procs:
        if p.popen.poll() is not None and not p.asked_to_stop:
            p.returncode = p.popen.returncode
            return p
    return None


def _tail(p: _Proc, lines: int = 15) -> str:
    if p.log_path is None:
        return ""
    with contextlib.suppress(OSError):
        p.log.flush() if p.log else None
        text = p.log_path.read_text(errors="replace").splitlines()[-lines:]
        return "\n".join("    " + t for t in text)
    return ""


def _reason(p: _Proc) -> str:
    """The node's last error line (from its log), if there is one."""
    if p.log_path is None:
        return ""
    with contextlib.suppress(OSError):
        if p.log:
            p.log.flush()
        for line in reversed(p.log_path.read_text(errors="replace").splitlines()):
            if "[ERROR]" in line or "error:" in line:
                return line.split("]: ", 1)[-1].strip()
    return ""


def _report_crash(p: _Proc) -> int:
    """Say which node stopped and why; the exit code for it (2 if the node chose 2)."""
    why = _reason(p)
    _say(f"error: {p.spec.name} stopped with exit code {p.returncode}"
         + (f": {why}" if why else " (its last lines are in its output above)"))
    tail = _tail(p)
    if tail and not why:
        _say(f"last lines of {p.log_path}:\n{tail}")
    return 2 if p.returncode == 2 else 1


def _run(specs: list[ProcSpec], procs: list[_Proc], env: dict[str, str],
         log_dir: Path | None, duration: float, stop: _Stop, watcher: _Watcher,
         period: float) -> int:
    for spec in specs:
        procs.append(_start(spec, env, log_dir))
    # wait for the loop to close
    t_start = time.monotonic()
    while watcher.first_state is None:
        if stop.event.is_set():
            _say(f"stopping on signal {stop.signal} before the loop closed")
            return 0
        if (bad := _crashed(procs)) is not None:
            return _report_crash(bad)
        if time.monotonic() - t_start > LOOP_TIMEOUT:
            _say(f"error: no joint state within {LOOP_TIMEOUT:.0f} s: the loop did not close")
            return 1
        watcher.spin(0.05)
    _say(f"loop closed {watcher.first_state - t_start:.2f} s after start; running "
         + (f"{duration:g} s" if duration > 0 else "until Ctrl-C")
         + (" of simulated time" if watcher.sim else ""))
    # sim: until the plant got the answer to its last state, t = duration: it then moves
    # /clock one step on (the log holds every message of the run)
    end = duration + (period if watcher.sim else 0.0)
    next_report = 1.0
    while True:
        elapsed = watcher.elapsed()
        if duration > 0 and elapsed >= end:
            _say(f"t = {duration:.1f} s: duration reached")
            return 0
        if stop.event.is_set():
            _say(f"t = {elapsed:.1f} s: stopping on signal {stop.signal}")
            return 0
        if (bad := _crashed(procs)) is not None:
            return _report_crash(bad)
        if elapsed >= next_report:
            _say(f"t = {elapsed:.0f} s" + (f" / {duration:g} s" if duration > 0 else ""))
            next_report += 1.0
        watcher.spin(0.05)


def _stop_one(p: _Proc, grace: float) -> None:
    p.asked_to_stop = True
    if p.popen.poll() is None:
        for sig, name in ((signal.SIGINT, ""), (signal.SIGTERM, "SIGTERM"),
                          (signal.SIGKILL, "SIGKILL")):
            with contextlib.suppress(ProcessLookupError):
                p.popen.send_signal(sig)
            p.escalated = name
            try:
                p.popen.wait(timeout=grace)
                break
            except subprocess.TimeoutExpired:
                continue
        else:
            p.popen.wait()
    p.returncode = p.popen.returncode if p.returncode is None else p.returncode
    if p.log:
        p.log.close()


def _stop_all(procs: list[_Proc], grace: float) -> int:
    """Stop the nodes (reverse start order), then the ``last`` ones; 1 if any failed."""
    order = [p for p in reversed(procs) if not p.spec.last]
    order += [p for p in procs if p.spec.last]
    code = 0
    for p in order:
        was_running = p.popen.poll() is None and not p.asked_to_stop
        _stop_one(p, grace)
        how = f" after {p.escalated}" if p.escalated else ""
        if p.returncode != 0 or p.escalated == "SIGKILL" or not was_running:
            code = 1
            _say(f"{p.spec.name}: exit code {p.returncode}{how}"
                 + ("" if was_running else " (had already exited)"))
        else:
            _say(f"{p.spec.name}: stopped cleanly{how}")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
