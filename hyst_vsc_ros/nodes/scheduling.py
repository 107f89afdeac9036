"""Real-time scheduling of a node process: the ``rt_priority`` parameter.

With ``rt_priority`` N in 1..99 a node puts every thread of its process (the executor's
and the middleware's, which already exist once the node does) under ``SCHED_FIFO`` with
priority N, as ros2_control's controller manager does with its ``thread_priority``: on
a loaded machine a wall-clock loop then wakes when its timer or its data is due instead
of waiting for other processes' time slices.  0 (the default) leaves the normal
scheduler.  It needs ``CAP_SYS_NICE`` or an ``rtprio`` limit of at least N
(``/etc/security/limits.conf``, as the ROS 2 real-time guide sets up); without it the
node warns and runs with the normal scheduler.  Sim mode does not need it: the lockstep
gives the same run at any speed.
"""

from __future__ import annotations

import os
from collections.abc import Callable

__all__ = ["set_fifo_priority"]


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]  # no /proc: the calling thread only


def set_fifo_priority(priority: int, *, threads: Callable[[], list[int]] = _threads,
                      setscheduler: Callable[[int, int, object], None] | None = None
                      ) -> str | None:
    """Put every thread of this process under SCHED_FIFO at ``priority`` (1..99).

    Returns ``None`` on success, else why not (one line, for a warning); threads that
    were already changed are put back to the normal scheduler then, so that the process
    is never half real-time.
    """
    if not 1 <= priority <= 99:
        raise ValueError(f"rt_priority must be in 1..99, got {priority}")
    if not hasattr(os, "SCHED_FIFO"):
        return "this platform has no SCHED_FIFO"
    setter = setscheduler or os.sched_setscheduler
    done: list[int] = []
    for tid in threads():
        try:
            setter(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as err:
            for back in done:
                try:
                    setter(back, os.SCHED_OTHER, os.sched_param(0))
                except OSError:
                    pass
            return (f"cannot use SCHED_FIFO priority {priority}: {err.strerror or err} "
                    "(needs CAP_SYS_NICE or an rtprio limit >= the priority)")
        done.append(tid)
    return None
