"""Spinning a node process: the executor choice and the body of every node's ``main``.

:func:`run_node` is the body of every node's ``main``: ``rclpy.init(args=args)`` (so
``--ros-args`` remapping, ``-p`` and ``--params-file`` work), SIGINT and SIGTERM end the
spin loop (exit code 0, no traceback), a :class:`ConfigError` at start-up (an invalid
value, an unknown parameter in the node's parameter file sections or a bad ``-p`` rule) is
logged and gives exit code 2.  The executor is chosen with the environment variable
``HYST_VSC_EXECUTOR``: ``events`` (default; ``rclpy.experimental.EventsExecutor``, falls
back to ``single`` where rclpy has none) or ``single`` (``SingleThreadedExecutor``).
A node's ``rt_priority`` parameter, if > 0, is applied once the node exists
(:mod:`.scheduling`).
See docs/benchmarks.md ("Before the clock modes") for the measurements behind the default.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node

from ..experiment import ConfigError
from .parameters import check_param_rules
from .scheduling import set_fifo_priority

__all__ = ["EXECUTOR_ENV", "EXECUTORS", "make_executor", "run_node"]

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


def _apply_rt_priority(node: Node) -> None:
    """The node's ``rt_priority`` (:mod:`.scheduling`): applied, or a warning why not."""
    if not node.has_parameter("rt_priority"):
        return
    priority = int(node.get_parameter("rt_priority").value)
    if priority <= 0:
        return
    why = set_fifo_priority(priority)
    if why is None:
        node.get_logger().info(f"SCHED_FIFO priority {priority} for the executor's thread "
                               "(the middleware's threads keep the normal scheduler)")
    else:
        node.get_logger().warn(f"{why}; running with the normal scheduler")


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             name: str = "hyst_vsc") -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM; the exit code of ``main``.

    rclpy's own signal handlers are not installed: SIGINT and SIGTERM set a flag that
    ends the loop of ``spin_once`` calls (the EventsExecutor's ``spin`` neither returns
    on a context shutdown nor lets Python signal handlers run in this rclpy version).
    """
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: Node | None = None
    executor: Executor | None = None
    code = 0
    try:
        check_param_rules(sys.argv if args is None else args)
        executor = make_executor()
        node = make_node()
        _apply_rt_priority(node)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok() and not getattr(node, "exit_code", 0):
            executor.spin_once(timeout_sec=0.1)
        code = int(getattr(node, "exit_code", 0))  # a node that stopped itself says why
    except ConfigError as err:
        get_logger(name).error(f"invalid parameters: {err}")
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code
