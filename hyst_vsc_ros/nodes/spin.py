"""Spinning a node process: the executor choice and the body of every node's ``main``.

:func:`run_node` is the body of every node's ``main`` (:func:`run_nodes`, with several
nodes in one executor, that of ``sim_container``): ``rclpy.init(args=args)`` (so
``--ros-args`` remapping, ``-p`` and ``--params-file`` work), SIGINT and SIGTERM end the
spin loop (exit code 0, no traceback), a :class:`ConfigError` at start-up (an invalid
value, an unknown parameter in the node's parameter file sections or a bad ``-p`` rule) is
logged and gives exit code 2, and so does a command line rclpy would answer with a
traceback (a missing ``--params-file``, a remap to an invalid ROS name:
:mod:`.ros_args`); ``--help`` prints the node's usage without starting it.  The
executor is chosen with the environment variable
``HYST_VSC_EXECUTOR``: ``events`` (default; ``rclpy.experimental.EventsExecutor``, falls
back to ``single`` where rclpy has none) or ``single`` (``SingleThreadedExecutor``).
A node's ``rt_priority`` parameter, if > 0, is applied once the node exists
(:mod:`.scheduling`), and the start-up heap is frozen out of the garbage collector's
reach before the spin (:func:`freeze_start_heap`).
See docs/benchmarks.md ("Before the clock modes") for the measurements behind the default.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import threading
from collections.abc import Callable, Collection, Iterable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import (
    InvalidNamespaceException,
    InvalidNodeNameException,
    InvalidTopicNameException,
)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from ..experiment import ConfigError
from ..progress import stdout_gone
from .parameters import check_param_rules
from .ros_args import check_ros_args, usage, wants_help
from .scheduling import apply_rt_priority

__all__ = ["EXECUTOR_ENV", "EXECUTORS", "freeze_start_heap", "ignore_late_signals",
           "make_executor", "run_node", "run_nodes", "StopFlag", "stop_on_signals"]

#: Environment variable selecting the executor of every node process.
EXECUTOR_ENV = "HYST_VSC_EXECUTOR"
#: Accepted values of :data:`EXECUTOR_ENV`; the first is the default.
EXECUTORS: tuple[str, ...] = ("events", "single")


def make_executor(name: str | None = None) -> Executor:
    """``events`` (EventsExecutor, or SingleThreaded where rclpy has none) or ``single``."""
    name = (name or os.environ.get(EXECUTOR_ENV) or EXECUTORS[0]).strip().lower()
    if name not in EXECUTORS:
        raise ConfigError(f"{EXECUTOR_ENV} must be one of {', '.join(EXECUTORS)}; got {name!r}")
    if name == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


def freeze_start_heap() -> None:
    """Collect once, then move every object alive now (the imported modules, numba's
    kernels, the nodes) out of the collector's generations (``gc.freeze``).

    A full collection walks every tracked object: with the start-up heap in the
    generations (about 140 000 objects) one took 60-90 ms, a burst of missed periods of
    a 1 kHz wall-mode loop every few seconds; frozen, a collection walks only what was
    allocated since.  Objects frozen here that later become garbage in a cycle stay
    allocated (bounded by the start-up heap).  Figures: docs/benchmarks.md ("Wall mode in
    one process").
    """
    gc.collect()
    gc.freeze()


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _apply_rt_priority(node: Node) -> None:
    """The node's ``rt_priority`` (:mod:`.scheduling`): applied, or a warning why not."""
    if not node.has_parameter("rt_priority"):
        return
    priority = int(node.get_parameter("rt_priority").value)
    if priority <= 0:
        return
    applied, line = apply_rt_priority(priority)
    if applied:
        node.get_logger().info(line)
    else:
        node.get_logger().warn(line)


def _refuse_args(argv: list[str], name: str, doc: str, stray_ok: bool = False,
                 own_params: Collection[str] = ()) -> int | None:
    """The exit code for a command line that must not start the node (None: start it);
    ``stray_ok``: arguments outside ``--ros-args`` are the caller's (already parsed);
    ``own_params``: the node's parameters outside the specs (``check_param_rules``)."""
    if wants_help(argv):
        try:
            print(usage(name, doc), flush=True)
        except BrokenPipeError:  # `plant --help | head`: the reader left
            stdout_gone()
            return 141
        return 0
    try:
        check_ros_args(argv)
        check_param_rules(argv, own_params)
        stray = remove_ros_args(argv)[1:]
    except ConfigError as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        return 2
    except RCLError as err:
        print(f"{name}: error: invalid ROS arguments: {_first_line(err)}", file=sys.stderr)
        return 2
    if stray and not stray_ok:
        print(f"{name}: error: unexpected argument {stray[0]!r} (ROS arguments go after "
              "--ros-args; --help for usage)", file=sys.stderr)
        return 2
    return None


class StopFlag(threading.Event):
    """Set by SIGINT and SIGTERM (:func:`stop_on_signals`).  While :attr:`starting` names
    a process whose nodes are being built (seconds on a cold numba cache, before any
    loop looks at the flag), the first signal also says, on stderr, that it stops once
    they are: an exception raised into numba's compiler would break it, not stop it."""

    starting = ""


@contextmanager
def stop_on_signals() -> Iterator[StopFlag]:
    """A :class:`StopFlag` that SIGINT and SIGTERM set while in the block (rclpy's
    handlers are not installed); the previous handlers are back after it."""
    stop = StopFlag()

    def on_signal(signum: int, frame: object) -> None:
        if stop.starting and not stop.is_set():
            os.write(2, f"{stop.starting}: stopping as soon as it has started (it is "
                        "building its objects; a first run compiles the numerical "
                        "kernels, seconds)\n".encode())
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             name: str = "hyst_vsc", doc: str = "", own_params: Collection[str] = ()) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM; the exit code of ``main``
    (:func:`run_nodes` with one node)."""
    return run_nodes(lambda: [make_node()], args, name, doc, own_params=own_params)


def run_nodes(make_nodes: Callable[[], Iterable[Node]], args: list[str] | None = None,
              name: str = "hyst_vsc", doc: str = "", *, stray_ok: bool = False,
              before_destroy: Callable[[list[Node], Executor], None] | None = None,
              own_params: Collection[str] = (), own_process: bool | None = None) -> int:
    """Init rclpy, build the nodes into one executor, spin until SIGINT/SIGTERM, a node
    that stopped itself (``exit_code``) or every node's run is over (``finished``).

    rclpy's own signal handlers are not installed: SIGINT and SIGTERM set a flag that
    ends the loop of ``spin_once`` calls (the EventsExecutor's ``spin`` neither returns
    on a context shutdown nor lets Python signal handlers run in this rclpy version).
    The ``rt_priority`` of the first node that has one applies to the executor's thread.
    ``before_destroy(nodes, executor)`` runs after the loop, before the nodes are
    destroyed (``nodes`` is the list they are destroyed from: a hook may take some).
    The exit code is the largest ``exit_code`` of the nodes (0 if none).
    ``own_process`` (default: ``args is None``, the process's own command line): the
    process ends after this call, so a late signal is ignored (:func:`ignore_late_signals`).
    """
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if args is None else args)
    refused = _refuse_args(argv, name, doc, stray_ok, own_params)
    if refused is not None:
        return refused
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:  # e.g. a parameter file rcl cannot parse
        print(f"{name}: error: invalid ROS arguments: {_first_line(err)}", file=sys.stderr)
        return 2
    with stop_on_signals() as stop:
        nodes: list[Node] = []
        executor: Executor | None = None
        code = 0
        try:
            executor = make_executor()
            stop.starting = name  # a signal now: said at once, acted on after the build
            for node in make_nodes():  # kept as each one exists (a generator: destroyed below
                # even when a later one fails)
                nodes.append(node)
            stop.starting = ""
            ranked = [n for n in nodes if n.has_parameter("rt_priority")]
            if ranked:
                _apply_rt_priority(ranked[0])
            for node in nodes:
                executor.add_node(node)
            freeze_start_heap()
            while (not stop.is_set() and rclpy.ok()
                   and not any(getattr(n, "exit_code", 0) for n in nodes)
                   and not all(getattr(n, "finished", False) for n in nodes)):
                executor.spin_once(timeout_sec=0.1)
            # a node that stopped itself says why
            code = max((int(getattr(n, "exit_code", 0)) for n in nodes), default=0)
            if before_destroy is not None:
                before_destroy(nodes, executor)
        except ConfigError as err:
            get_logger(name).error(f"invalid parameters: {err}")
            code = 2
        except (RCLError, InvalidTopicNameException, InvalidNodeNameException,
                InvalidNamespaceException) as err:  # a name rcl refuses when it is used
            get_logger(name).error(f"invalid ROS arguments: {_first_line(err)}")
            code = 2
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            if executor is not None:
                executor.shutdown()
            for node in reversed(nodes):
                node.destroy_node()
            rclpy.try_shutdown()
    if args is None if own_process is None else own_process:
        ignore_late_signals()
    return code


def ignore_late_signals() -> None:
    """From now on SIGINT and SIGTERM are ignored (SIGKILL is not): for a node process
    whose nodes are gone and whose exit code is decided.

    The interpreter's exit (and the middleware's C++ teardown after it) can take seconds
    on a loaded machine, and bringup's SIGTERM after ``--grace`` would kill a node that
    stopped cleanly (exit code -15 instead of its own).  Ignored, not a Python handler:
    the interpreter puts the default action back for its handlers as it finalizes.
    """
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
