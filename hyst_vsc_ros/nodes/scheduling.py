"""Real-time scheduling of a node process: the ``rt_priority`` parameter.

With ``rt_priority`` N in 1..99 a node puts its executor's thread (the one that runs
its callbacks: the control step, the integration, the hysteresis) under ``SCHED_FIFO``
with priority N, as ros2_control's controller manager does with its ``thread_priority``
for its update thread: on a loaded machine a wall-clock loop then wakes when its timer or
its data is due instead of waiting for other processes' time slices.  0 (the default)
leaves the normal scheduler.

The middleware's own threads (receive, discovery, the asynchronous writer) stay with
the normal scheduler.  Fast DDS's shared-memory transport waits on interprocess locks
that can spin, and a spinning ``SCHED_FIFO`` thread starves the thread it waits for on
its CPU: with every thread of the processes under SCHED_FIFO, a process of this
package's benchmark once spun at the kernel's real-time throttling limit (94 % of a
core) for minutes, deaf to SIGTERM; the same is reported for Fast DDS with real-time
threads (eProsima/Fast-DDS#5272) and for boost's locks under SCHED_FIFO in ROS 1
(ros/ros_comm#1429).  Threads the executor's thread starts later inherit its policy;
the middleware starts its threads when the node is created, before this is applied.

It needs ``CAP_SYS_NICE`` or an ``rtprio`` limit of at least N
(``/etc/security/limits.conf``, as the ROS 2 real-time guide sets up); without it the
node warns and runs with the normal scheduler.  Sim mode does not need it: the lockstep
gives the same run at any speed.
"""

from __future__ import annotations

import os
from collections.abc import Callable

__all__ = ["set_fifo_priority"]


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
