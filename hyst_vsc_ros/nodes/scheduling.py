"""Real-time scheduling of a node process: the ``rt_priority`` parameter.

With ``rt_priority`` N in 1..99 a node puts its executor's thread (the one that runs
its callbacks: the control step, the integration, the hysteresis) under ``SCHED_FIFO``
with priority N, as ros2_control's controller manager does with its ``thread_priority``
for its update thread: on a loaded machine a wall-clock loop then wakes when its timer or
its data is due instead of waiting for other processes' time slices.  0 (the default)
leaves the normal scheduler.

The middleware's threads that take a writer's lock of the loop's topics, Fast DDS's
receive threads (``dds.shm.<port>``, ``dds.udp.<port>``: a reader's acknowledgements)
and its event thread (``dds.ev.<n>``: heartbeats, resends), get ``SCHED_FIFO`` one below
(:func:`middleware_priority`): under the normal scheduler the executor's thread
preempted one that held the lock, then blocked on it in a publish for 1-18 ms (a
priority inversion).  Every other thread of the process (the others of the middleware,
rclpy's) keeps the normal scheduler at nice :data:`MIDDLEWARE_NICE` (-10).  Without
``CAP_SYS_NICE`` or an ``rtprio`` limit of at least N the node warns and runs with the
normal scheduler.  Why, and what was seen with every thread under SCHED_FIFO:
docs/ros-guide.md#real-time-priority-wall-mode; figures: docs/benchmarks.md ("Wall mode
in one process: the middleware's threads").
"""

from __future__ import annotations

import os
import re
import threading
from collections.abc import Callable

__all__ = ["MIDDLEWARE_FIFO", "MIDDLEWARE_NICE", "apply_rt_priority", "fifo_middleware_threads",
           "middleware_priority", "renice_other_threads", "set_fifo_priority", "threads"]

#: The nice value the other threads of a process get with ``rt_priority`` > 0 (rclpy's,
#: and the middleware's that :data:`MIDDLEWARE_FIFO` leaves out).
MIDDLEWARE_NICE = -10
#: The threads (by the name Fast DDS gives them) that get ``SCHED_FIFO`` just below the
#: executor's thread: the receive threads of its transports and its event thread.  Not
#: its shared-memory watchdog (``dds.shm.wdog``, once a second) nor its asynchronous
#: sender (``dds.asyn.*``: off the path with rmw's synchronous publications; the thread
#: seen spinning under SCHED_FIFO in eProsima/Fast-DDS#5272).
MIDDLEWARE_FIFO = re.compile(r"dds\.(shm|udp|tcp)\.\d+|dds\.ev\.\d+")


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


def middleware_priority(priority: int) -> int:
    """The ``SCHED_FIFO`` priority of the middleware's threads with ``rt_priority``
    ``priority``: one below (at 1 the same), so they never preempt the executor's."""
    return max(priority - 1, 1)


def threads() -> list[tuple[int, str]]:
    """``(thread id, name)`` of every thread of this process (``/proc/self/task``)."""
    out = []
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/comm") as f:
                out.append((int(tid), f.read().strip()))
        except OSError:  # a thread that ended meanwhile
            continue
    return out


def fifo_middleware_threads(priority: int, *,
                            setscheduler: Callable[[int, int, object], None] | None = None,
                            listed: Callable[[], list[tuple[int, str]]] | None = None
                            ) -> tuple[list[str], str | None]:
    """``SCHED_FIFO`` at ``priority`` for each thread of this process that
    :data:`MIDDLEWARE_FIFO` names.  Returns the names of the threads set, and ``None``
    or why not for one (one line; that thread and those after it keep what they had)."""
    if not hasattr(os, "SCHED_FIFO") or not os.path.isdir("/proc/self/task"):
        return [], "this platform cannot set another thread's scheduler"
    setter = setscheduler or os.sched_setscheduler
    done = []
    for tid, name in (listed or threads)():
        if not MIDDLEWARE_FIFO.fullmatch(name):
            continue
        try:
            setter(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
        except OSError as err:
            return done, (f"cannot give the middleware's thread {name} SCHED_FIFO priority "
                          f"{priority}: {err.strerror or err}")
        done.append(name)
    return done, None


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


def apply_rt_priority(priority: int) -> tuple[bool, str]:
    """``rt_priority`` of a process, from its executor's (the calling) thread: that
    thread under ``SCHED_FIFO`` at ``priority``, every other thread at nice
    :data:`MIDDLEWARE_NICE`, then the middleware's threads of :data:`MIDDLEWARE_FIFO`
    under ``SCHED_FIFO`` at :func:`middleware_priority` (module docstring).

    Returns whether the executor's thread got the priority, and one line saying what
    was done (else why not: the process then keeps the normal scheduler; a refusal for
    the other threads leaves them as they were and is said in the line).
    """
    why = set_fifo_priority(priority)
    if why is not None:
        return False, f"{why}; running with the normal scheduler"
    notes = []
    why = renice_other_threads(MIDDLEWARE_NICE)
    if why is not None:
        notes.append(why)
    below = middleware_priority(priority)
    names, why = fifo_middleware_threads(below)
    if why is not None:
        notes.append(why)
    line = (f"SCHED_FIFO priority {priority} for the executor's thread, {below} for "
            f"{len(names)} of the middleware's threads (receive, events), nice "
            f"{MIDDLEWARE_NICE} for the others")
    return True, line + "".join(f" ({n})" for n in notes)
