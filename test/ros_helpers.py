"""Helpers for the tests that start rclpy: environment, node processes, an in-process probe.

The network rule (LOCALHOST discovery, the run's ROS_DOMAIN_ID) is set up once in
``conftest.py``; :func:`ros_env` repeats it for every subprocess environment.  Tests
that start their own nodes also give them a unique namespace (``--ros-args -r
__ns:=/tN``), so leftovers of one test can never feed another.
"""

from __future__ import annotations

import atexit
import codecs
import contextlib
import fcntl
import itertools
import math
import os
import selectors
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
FIG3 = CONFIG / "fig3.yaml"
PY = sys.executable

DOMAIN_ID = int(os.environ["ROS_DOMAIN_ID"])  # set by conftest.py

_ns_counter = itertools.count(1)

#: Seconds a node process may take to start: its imports and, on a cold numba cache (a
#: fresh clone), the first compilation of its kernels, ~15 s under load.  A deadline
#: for a wait on a condition (the wait ends as soon as it holds), there only so that a
#: node that never starts fails the test instead of hanging it.
START_S = 120.0

#: What a server prints when Fast DDS drops its reply (see :meth:`Probe.param_client`);
#: ``ros_env`` makes Python print that warning every time, not once.
LOST_REPLY = "failed to send response"


class Notifier:
    """Wakes whoever waits in :meth:`wait_until` once its predicate holds, checked by the
    callback or reader thread that calls :meth:`notify` after changing what it looks at.

    The waits of the test helpers are on events, never on a clock tick.  The predicate
    is evaluated in the notifying thread, and the waiting one is woken once, when it
    holds: not at every message (a 1 kHz topic), where each wake-up would take the GIL
    from the executor's thread and, on a loaded machine, stall it for a time slice.  So
    predicates must be cheap and safe to call from another thread.  A notification that
    comes between the first check and the registration of the wait is not lost: the
    predicate is checked again once the wait is registered."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._waits: list[tuple[Callable[[], bool], threading.Event]] = []

    def notify(self, *_: Any) -> None:
        """Wake each waiter whose predicate now holds; any arguments (a callback's
        message, event or future) are ignored, so that this can be the callback itself."""
        with self._lock:
            waits = list(self._waits)
        for predicate, woken in waits:
            if woken.is_set():
                continue
            try:
                holds = predicate()
            except Exception:  # raised again in the waiter's own thread
                holds = True
            if holds:
                woken.set()

    def wait_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Until ``predicate()`` holds (True) or ``timeout`` s have passed (its last value)."""
        if predicate():
            return True
        entry = (predicate, threading.Event())
        with self._lock:
            self._waits.append(entry)
        try:
            if not predicate():
                entry[1].wait(max(0.0, timeout))
            return predicate()
        finally:
            with self._lock:
                self._waits.remove(entry)


def wait_processes_end(pids: Iterable[int], timeout: float | None) -> bool:
    """Until every process of ``pids`` has ended (True) or ``timeout`` s have passed
    (False; None: no deadline): a pidfd of each one, readable once it has exited (Linux
    5.3)."""
    fds = []
    for pid in pids:
        try:
            fds.append(os.pidfd_open(pid))
        except ProcessLookupError:
            pass  # gone already
    try:
        end = None if timeout is None else time.monotonic() + timeout
        with selectors.DefaultSelector() as sel:
            for fd in fds:
                sel.register(fd, selectors.EVENT_READ)
            while sel.get_map():
                left = None if end is None else max(0.0, end - time.monotonic())
                ready = sel.select(left)
                for key, _ in ready:
                    sel.unregister(key.fd)
                if not ready and left == 0.0:
                    return False
        return True
    finally:
        for fd in fds:
            os.close(fd)


def exit_event(popen: subprocess.Popen, notifier: Notifier) -> threading.Event:
    """An Event set, and ``notifier`` notified, when ``popen``'s process exits (a thread
    that waits on its pidfd), for a wait on "this, or the process ended"."""
    ended = threading.Event()

    def watch() -> None:
        wait_processes_end([popen.pid], None)
        ended.set()
        notifier.notify()

    threading.Thread(target=watch, daemon=True, name=f"exit of {popen.pid}").start()
    return ended


class ProcessOutput:
    """What a child process writes to ``stream`` (a pipe), kept in memory and copied to
    ``log_path``; and the child's exit.  A thread notifies ``notifier`` whenever there is
    new output and at the end, so that a test waits for a line or the exit as an event.

    :meth:`text` first reads what is in the pipe itself (it never blocks): what the child
    wrote before it sent a message is in the text once that message has arrived, as it is
    in a file the child writes (the tests assert on the log of what a node did).
    :attr:`ended` is set once the child has exited and the pipe is drained.  The pipe is
    given 1 MiB, so that a child that logs a lot while this process is busy does not
    block in a write."""

    def __init__(self, popen: subprocess.Popen, stream: Any, log_path: Path | None = None,
                 notifier: Notifier | None = None) -> None:
        self.popen = popen
        self.notifier = notifier or Notifier()
        self.ended = threading.Event()
        self._stream = stream
        self._fd = stream.fileno()
        self._eof = False
        self._decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        self._chunks: list[str] = []
        self._lock = threading.Lock()
        self._log = open(log_path, "w") if log_path is not None else None
        os.set_blocking(self._fd, False)
        with contextlib.suppress(OSError, AttributeError):  # Linux only; else 64 KiB
            fcntl.fcntl(self._fd, fcntl.F_SETPIPE_SZ, 1 << 20)
        pidfd = os.pidfd_open(popen.pid)  # not reaped yet: the pid is still this child's
        threading.Thread(target=self._pump, args=(pidfd,), daemon=True,
                         name=f"output of {popen.pid}").start()

    def _drain(self) -> None:
        """Read everything the pipe holds now (the caller's view is then up to date)."""
        with self._lock:
            if self._eof:
                return
            while not self._eof:
                try:
                    data = os.read(self._fd, 1 << 16)
                except BlockingIOError:
                    return
                self._eof = not data
                text = self._decoder.decode(data, final=self._eof)
                if text:
                    self._chunks.append(text)
                    if self._log is not None:
                        self._log.write(text)
                        self._log.flush()
            self._stream.close()  # at its end
            if self._log is not None:
                self._log.close()

    def _pump(self, pidfd: int) -> None:
        with selectors.DefaultSelector() as sel:
            sel.register(self._fd, selectors.EVENT_READ, "out")
            sel.register(pidfd, selectors.EVENT_READ, "exit")
            while sel.get_map():
                for key, _ in sel.select():
                    if key.data == "exit":  # every write of the child is in the pipe
                        sel.unregister(pidfd)
                        os.close(pidfd)
                        self._drain()
                        self.ended.set()
                    else:
                        self._drain()
                        if self._eof:  # (a grandchild may have held it open)
                            sel.unregister(self._fd)
                self.notifier.notify()  # not under self._lock: a predicate takes it

    def text(self) -> str:
        """Everything the child has written to the stream so far."""
        self._drain()
        with self._lock:
            if len(self._chunks) > 1:
                self._chunks[:] = ["".join(self._chunks)]
            return self._chunks[0] if self._chunks else ""

    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Until ``predicate()`` or the end of the child (:attr:`ended`); the predicate's
        value then."""
        self.notifier.wait_until(lambda: self.ended.is_set() or predicate(), timeout)
        return predicate()


def unique_ns(prefix: str = "t") -> str:
    """A namespace no other test of this run uses, e.g. ``/t3_1234``."""
    return f"/{prefix}{next(_ns_counter)}_{os.getpid()}"


def ros_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of a node subprocess (network rule, package importable, unbuffered)."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONWARNINGS"] = ",".join(
        filter(None, [env.get("PYTHONWARNINGS"), f"always:{LOST_REPLY}:RuntimeWarning"]))
    env.update(extra or {})
    return env


def lockstep_config(tmp_path: Path, source: Path = FIG3) -> Path:
    """``source`` with ``step_timeout: 60``, for the tests that compare a sim run with the
    offline run bit for bit.  The lockstep does not depend on wall time; only the plant's
    way out of a dead loop does (a late step after ``step_timeout`` wall seconds, tested
    in test_nodes_faults).  With the file's 1 s, a stall of one process for a second on a
    loaded machine would be a late step and a different run (``hyst-vsc report`` then
    names it), which is not what those tests are about."""
    text = source.read_text()
    assert text.count("step_timeout: 1.0") == 1, source
    path = Path(tmp_path) / f"lockstep_{source.name}"
    path.write_text(text.replace("step_timeout: 1.0", "step_timeout: 60.0"))
    return path


class NodeProcess:
    """``python -m hyst_vsc_ros.nodes.<kind>_node --ros-args ...`` with its output in a file."""

    def __init__(self, kind: str, log_dir: Path, *, ns: str, params_file: Path | None = FIG3,
                 params: dict[str, Any] | None = None, extra_ros_args: Iterable[str] = (),
                 env: dict[str, str] | None = None, argv: list[str] | None = None) -> None:
        self.kind = kind
        self.ns = ns
        ros_args = ["--ros-args", "-r", f"__ns:={ns}"]
        if params_file is not None:
            ros_args += ["--params-file", str(params_file)]
        for name, value in (params or {}).items():
            ros_args += ["-p", f"{name}:={value}"]
        ros_args += list(extra_ros_args)
        self.argv = argv or [PY, "-m", f"hyst_vsc_ros.nodes.{kind}_node", *ros_args]
        self.log_path = Path(log_dir) / f"{kind}{ns.replace('/', '_')}.log"
        self.popen = subprocess.Popen(self.argv, env=ros_env(env), stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      start_new_session=True)
        self.out = ProcessOutput(self.popen, self.popen.stdout, self.log_path)
        _LIVE.add(self)

    @property
    def running(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        """Its stdout and stderr so far."""
        return self.out.text()

    def wait_for_output(self, text: str, timeout: float = START_S) -> bool:
        """Until ``text`` is in the output (True), or the process ended or ``timeout``
        s passed without it (False)."""
        return self.out.wait_for(lambda: text in self.out.text(), timeout)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 30.0) -> int | None:
        """Send ``sig`` and wait; the exit code, or None if it had to be killed after
        ``timeout`` s (a node's exit takes ~0.25 s of CPU, seconds of wall time at a
        load of 15 on two cores: the wait ends as soon as it has exited)."""
        _LIVE.discard(self)
        if self.running:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
                return None
        return self.popen.returncode


_LIVE: set[NodeProcess] = set()


def end_process(popen: subprocess.Popen, timeout: float = 10.0,
                sig: int = signal.SIGTERM) -> None:
    """End a process that may still run: ``sig`` (SIGTERM), then SIGKILL after
    ``timeout`` s.

    Not SIGKILL first: a process killed while it creates its DDS participant leaves a
    half-created shared-memory segment, on which the next participant given its port
    waits for ever (:mod:`hyst_vsc_ros.nodes.fastdds_shm`).  SIGTERM is acted on
    between Python bytecodes, so the participant is whole by then.
    """
    if popen.poll() is None:
        popen.send_signal(sig)
        try:
            popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            popen.kill()
            popen.wait()


def stderr_at_exit(popen: subprocess.Popen, timeout: float) -> str:
    """All of ``popen``'s stderr (a text pipe) once it exited, at most ``timeout`` s;
    a process that does not end by then is ended (:func:`end_process`) and the test
    fails with what it said, instead of hanging on the pipe."""
    try:
        return popen.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        end_process(popen)
        raise AssertionError(f"the process did not exit within {timeout:g} s: "
                             f"{popen.communicate()[1]}") from None


@atexit.register
def _kill_leftovers() -> None:
    for proc in list(_LIVE):
        end_process(proc.popen)


# ------------------------------------------------------------------ in-process rclpy
_rclpy_ready = False


def ensure_rclpy() -> None:
    """Initialise rclpy once in this process (no signal handlers: pytest keeps Ctrl-C)."""
    global _rclpy_ready
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    if not _rclpy_ready:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        atexit.register(rclpy.try_shutdown)
        _rclpy_ready = True


class InProcess:
    """Nodes of this test process spun by one ``SingleThreadedExecutor`` (the test calls
    :meth:`spin_until`); :meth:`close` closes the bags given (a recorder's, before its
    node goes) and destroys the nodes still here."""

    def __init__(self, *nodes: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor()
        self.nodes = list(nodes)
        for node in self.nodes:
            self.executor.add_node(node)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = START_S) -> bool:
        end = time.monotonic() + timeout
        while not predicate() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def add(self, node: Any) -> None:
        self.nodes.append(node)
        self.executor.add_node(node)

    def remove(self, node: Any) -> None:
        """Take ``node`` out and destroy it (it leaves the graph)."""
        self.nodes.remove(node)
        self.executor.remove_node(node)
        node.destroy_node()

    def close(self, *bags: Any) -> None:
        for bag in bags:
            bag.close()
        for node in list(self.nodes):
            self.remove(node)
        self.executor.shutdown()


def _probe_executor(context: Any) -> Any:
    """The nodes' executor (``EventsExecutor``; ``SingleThreadedExecutor`` where rclpy has
    none).  A probe takes every message of 1 kHz topics (``v`` and the diagnostics: two
    per control step): with the SingleThreadedExecutor that costs ~230 us of CPU per
    message, more than the controller spends on the step, so on a loaded machine the
    probe falls behind without bound (seconds after a few seconds) and waits for rows
    that sit unread in its reader; the EventsExecutor takes ~70 us."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    # EventsExecutor() enables faulthandler on sys.stderr, which needs a file descriptor:
    # under pytest's capsys it has none, so it is given the process's own stderr
    stderr, sys.stderr = sys.stderr, sys.__stderr__
    try:
        return EventsExecutor(context=context)
    finally:
        sys.stderr = stderr


class Probe:
    """An in-process node that publishes, records and calls services for a test."""

    def __init__(self, ns: str, name: str = "probe", *, fresh: bool = False) -> None:
        """``fresh``: in a new rclpy context, i.e. a new DDS participant.

        A participant that has existed for a while sometimes discovers a new process
        only after ~1-3 s (the new one's first announcements go unanswered; it is found
        at the next periodic one); one created together with the nodes does not.
        """
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        self.context = None
        if fresh:
            self.context = rclpy.Context()
            rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        else:
            ensure_rclpy()
        self.node = rclpy.create_node(name, namespace=ns, context=self.context)
        self.executor = _probe_executor(self.context)
        self.executor.add_node(self.node)
        self.ns = ns
        self.received: dict[str, list[tuple[float, Any]]] = {}

    def subscribe(self, msg_type: type, topic: str) -> list[tuple[float, Any]]:
        """Record every message of ``topic`` as (monotonic receive time, msg).

        RELIABLE and KEEP_ALL: if this process falls behind (1 kHz topics, a loaded
        machine), messages wait in the reader instead of replacing older ones.
        """
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        box: list[tuple[float, Any]] = self.received.setdefault(topic, [])
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(msg_type, topic,
                                      lambda m: box.append((time.monotonic(), m)), qos)
        return box

    def publisher(self, msg_type: type, topic: str) -> Any:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        return self.node.create_publisher(
            msg_type, topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.01))

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def wait_subscribers(self, pub: Any, n: int = 1, timeout: float = 20.0) -> bool:
        """Until the writer ``pub`` has matched ``n`` readers: before that, what it
        publishes is lost for them (VOLATILE: a writer sends only to the readers it has
        matched).  That the node's reader has matched this writer (its start gate, a
        message it answered) is the other side of the match, and not this one.  A reader
        that matches later than the writer gets what the writer's history still holds
        (RELIABLE, KEEP_LAST ``depth``)."""
        return self.spin_until(lambda: pub.get_subscription_count() >= n, timeout)

    def call(self, future: Any, timeout: float = 20.0) -> Any:
        if not self.spin_until(future.done, timeout):
            raise TimeoutError("service call did not complete")
        return future.result()

    def param_client(self, node_name: str, server_output: Callable[[], str] | None = None,
                     timeout: float = START_S) -> Any:
        """A parameter client of ``<probe ns>/<node_name>`` whose replies reach this probe.

        ``services_are_ready()`` only says that THIS side matched the server.  Fast DDS
        sends a reply only if the server's reply writer has matched the client's reply
        reader within 100 ms of the request (rmw_fastrtps ``__rmw_send_response``);
        otherwise the reply is dropped, the server warns "failed to send response
        (timeout): client will not receive response", and the caller waits for ever.
        So the client's first request is a read-only one (``list_parameters``, depth 1):
        once a reply to it has arrived, the reply path is matched and stays matched.  If
        the server's output (``server_output``) reports the dropped reply, the same
        read-only request is sent again; nothing that changes a parameter is ever re-sent.
        """
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, f"{self.ns.rstrip('/')}/{node_name}")
        deadline = time.monotonic() + timeout
        if not self.spin_until(client.services_are_ready, timeout):
            raise TimeoutError(f"parameter services of {self.ns}/{node_name} not ready")
        lost = server_output().count(LOST_REPLY) if server_output else 0
        future = client.list_parameters(depth=1)
        while not self.spin_until(future.done, 0.2):
            if server_output and (now := server_output().count(LOST_REPLY)) > lost:
                lost = now  # the server says this reply never left: ask again
                future = client.list_parameters(depth=1)
            if time.monotonic() > deadline:
                raise TimeoutError(f"no reply from the parameter services of "
                                   f"{self.ns}/{node_name}")
        return client

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)


def joint_state(x1: float, x2: float, stamp_ns: int = 0, name: str = "link") -> Any:
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.name = [name]
    msg.position = [float(x1)]
    msg.velocity = [float(x2)]
    return msg


def diag_rows(box: list[tuple[float, Any]], since: float = -math.inf) -> list[dict[str, float]]:
    """``controller/diagnostics`` messages received after ``since`` as dicts by field name."""
    from hyst_vsc_ros import topics

    return [dict(zip(topics.CONTROLLER_DIAG_FIELDS, m.data, strict=True))
            for t, m in box if t > since]


class DiagRows:
    """The rows of a probe's ``controller/diagnostics`` box from index ``start`` on, as
    :func:`diag_rows` gives them, each parsed once: ``rows()`` parses only what arrived
    since its last call, ``times`` holds their receive times.

    For the predicates of :meth:`Probe.spin_until`, which run after every message the
    probe takes.  One that parses every row received so far costs O(rows) per message
    (~0.1 s per check at 1000 rows on a loaded machine): a probe behind a 1 kHz
    controller then falls further behind with each row, and a wait on "a row computed
    after X" times out while such rows wait unread in its reader.
    """

    def __init__(self, box: list[tuple[float, Any]], start: int = 0) -> None:
        self.box = box
        self.start = start
        self.rows: list[dict[str, float]] = []
        self.times: list[float] = []

    def __call__(self) -> list[dict[str, float]]:
        new = self.box[self.start + len(self.rows):]
        self.times += [t for t, _ in new]
        self.rows += diag_rows(new)
        return self.rows


def recorded_run(bag: Path) -> tuple[dict[int, tuple[float, float]], Any, Any]:
    """A recorded run: its joint states by stamp (ns) -> (x1, x2), and /v and /u in order
    (numpy arrays)."""
    import numpy as np

    from hyst_vsc_ros.io.bag import open_bag

    reader = open_bag(bag)
    states = {}
    for item in reader.messages(["/joint_states"]):
        s = item.message.header.stamp
        states[s.sec * 1_000_000_000 + s.nanosec] = (item.message.position[0],
                                                     item.message.velocity[0])
    v = np.array([i.message.data for i in reader.messages(["/v"])])
    u = np.array([i.message.data for i in reader.messages(["/u"])])
    return states, v, u
