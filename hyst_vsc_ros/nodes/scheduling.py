"""Real-time scheduling of a node process: the ``rt_priority`` parameter.

With ``rt_priority`` N in 1..99 a node puts its executor's thread (the one that runs
its callbacks: the control step, the integration, the hysteresis) under ``SCHED_FIFO``
with priority N, as ros2_control's controller manager does with its ``thread_priority``
for its update thread: on a loaded machine a wall-clock loop then wakes when its timer or
its data is due instead of waiting for other processes' time slices.  0 (the default)
leaves the normal scheduler.

The middleware's own threads (receive, discovery, the asynchronous writer) stay with
the normal scheduler, at nice :data:`MIDDLEWARE_NICE` (-10): every message passes one
before the executor's thread sees it, and a nice thread that spins cannot starve
anything, while a spinning ``SCHED_FIFO`` thread (Fast DDS's shared-memory locks can
spin) starves the thread it waits for on its CPU.  Without ``CAP_SYS_NICE`` or an
``rtprio`` limit of at least N the node warns and runs with the normal scheduler.  Why,
and what was seen with every thread under SCHED_FIFO:
docs/ros-guide.md#real-time-priority-wall-mode; figures: docs/benchmarks.md ("Wall mode
under load").
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable

__all__ = ["MIDDLEWARE_NICE", "apply_rt_priority", "renice_other_threads", "set_fifo_priority"]

#: The nice value the other threads of a process get with ``rt_priority`` > 0 (the
#: middleware's receive threads: each message passes one before the executor sees it).
MIDDLEWARE_NICE = -10


def set_fifo_priority(priority: int, *,
                      setscheduler: Callable[[int, int, object], None] | None = None
                      ) -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1..99).

    Returns ``None`` on success, else why not (one line, for a warning; the thread then
    keeps the normal scheduler).
    """
    if not 1 <= priority <= 99:
        raise ValueError(f"rt_priority must be in 1..99, got {priority}")
    if not hasattr(os, "SCHED_FIFO"):
        return "this platform has no SCHED_FIFO"
    setter = setscheduler or os.sched_setscheduler
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(priority))  # 0: the calling thread
    except OSError as err:
        return (f"cannot use SCHED_FIFO priority {priority}: {err.strerror or err} "
                "(needs CAP_SYS_NICE or an rtprio limit >= the priority)")
    return None


def renice_other_threads(nice: int, *,
                         setpriority: Callable[[int, int, int], None] | None = None,
                         tasks: Callable[[], list[int]] | None = None) -> str | None:
    """Give every thread of this process but the calling one the nice value ``nice``
    (they keep the normal scheduler: a nice thread that spins cannot starve the
    machine, as a ``SCHED_FIFO`` one can).  Returns ``None``, or why not (one line)."""
    if not hasattr(os, "setpriority") or not os.path.isdir("/proc/self/task"):
        return "this platform cannot set a thread's nice value"
    setter = setpriority or os.setpriority
    me = threading.get_native_id()
    listed = tasks() if tasks else [int(t) for t in os.listdir("/proc/self/task")]
    for tid in listed:
        if tid == me:
            continue
        try:
            setter(os.PRIO_PROCESS, tid, nice)
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
        except OSError as err:
            return (f"cannot give the middleware's threads nice {nice}: "
                    f"{err.strerror or err} (needs CAP_SYS_NICE)")
    return None


def apply_rt_priority(priority: int) -> str | None:
    """``rt_priority`` of a process: the calling (executor's) thread under SCHED_FIFO at
    ``priority``, every other thread of the process at nice :data:`MIDDLEWARE_NICE`.
    Returns ``None``, or why not (the executor's thread then keeps the normal
    scheduler; a refused nice value alone leaves the other threads as they were)."""
    why = set_fifo_priority(priority)
    if why is not None:
        return why
    return renice_other_threads(MIDDLEWARE_NICE)
