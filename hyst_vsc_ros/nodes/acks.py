"""Waiting, at the end of a node's work, for its readers to acknowledge what it published.

A reliable writer destroyed before its readers acknowledged its last samples takes them
with it (the last ones, on a loaded machine).  ``Publisher.wait_for_all_acked(timeout)``
blocks the executor for up to ``timeout``: the node then answers no service, parameter
request or Ctrl-C.  :class:`AckWait` asks each writer without waiting
(``wait_for_all_acked`` with a zero timeout) on a wall-clock timer instead, so the
executor goes on serving everything else while the acknowledgements come.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

__all__ = ["AckWait"]

_POLL_S = 0.02
_NOW = Duration(nanoseconds=0)


class AckWait:
    """Poll ``writers`` until every reader has acknowledged them, or ``timeout`` wall s.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose executor runs the poll (a steady-clock timer: ``/clock`` may
        stand still once the run is over).
    writers : iterable of (publisher, str)
        Each writer with what it sent, for the warning (``"the sequence"``).
    timeout : float
        Wall seconds after which the wait ends anyway.
    done : callable
        ``done(unacked)`` once, at the end: the ``(publisher, what)`` pairs whose
        readers had not all acknowledged (empty if all had).
    """

    def __init__(self, node: Node, writers: Iterable[tuple[Any, str]], timeout: float,
                 done: Callable[[list[tuple[Any, str]]], None]) -> None:
        self.node = node
        self.pending = [(pub, what) for pub, what in writers if pub is not None]
        self.deadline = time.monotonic() + timeout
        self._done = done
        self.over = False
        self._timer = node.create_timer(_POLL_S, self._poll,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._poll()

    def _poll(self) -> None:
        if self.over:
            return
        self.pending = [(pub, what) for pub, what in self.pending
                        if not pub.wait_for_all_acked(_NOW)]
        if self.pending and time.monotonic() < self.deadline:
            return
        self.over = True
        self._timer.cancel()
        self.node.destroy_timer(self._timer)
        self._done(self.pending)
